// Shared fixtures of the mapper-core tests.
#pragma once

#include <torch/torch.h>

#include <string>

#include "cuda_rasterizer/rasterizer.h"
#include "tests/support/torch_scene.h"

namespace geogs::mapper::test {

/// A camera at the world origin looking down +z (T_cam_world = identity).
inline raster::CameraParams frontCamera(int width, int height, float f = 40.0f) {
  raster::CameraParams c;
  c.width = width;
  c.height = height;
  c.fx = f;
  c.fy = f * 1.05f;  // fx != fy so the two focal lengths are not confused
  c.cx = 0.5f * static_cast<float>(width) - 0.3f;   // off-centre principal point (full pinhole)
  c.cy = 0.5f * static_cast<float>(height) + 0.2f;
  return c;
}

/// The mapper-core tests' random scene (tests/support/torch_scene.h).
using Scene = geogs::test::TensorScene;
inline Scene randomScene(int n, int k, torch::Dtype dtype, uint64_t seed, float half_extent_xy = 0.25f) {
  return geogs::test::randomTensorScene(n, k, dtype, seed, half_extent_xy);
}

}  // namespace geogs::mapper::test
