// Pinhole intrinsics for tests, in one line: pinhole(640, 480, 525, 520, 319.5, 239.5).
#pragma once

#include "core/camera.h"

namespace geogs::test {

/// A distortion-free pinhole camera of `width` x `height` pixels (distortion: set `dist` on the result).
inline PinholeIntrinsics pinhole(int width, int height, double fx, double fy, double cx, double cy) {
  PinholeIntrinsics k;
  k.width = width;
  k.height = height;
  k.fx = fx;
  k.fy = fy;
  k.cx = cx;
  k.cy = cy;
  return k;
}

}  // namespace geogs::test
