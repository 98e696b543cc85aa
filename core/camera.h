// Pinhole camera intrinsics with optional radial-tangential (OpenCV / ORB-SLAM3) distortion.
#pragma once

#include <array>
#include <string>

namespace geogs {

struct PinholeIntrinsics {
  int width = 0;   ///< image width in pixels
  int height = 0;  ///< image height in pixels
  double fx = 0, fy = 0, cx = 0, cy = 0;
  /// Distortion k1, k2, p1, p2, k3 (OpenCV order). All zero = undistorted (Replica, synthetic).
  std::array<double, 5> dist{0, 0, 0, 0, 0};

  bool hasDistortion() const {
    for (double d : dist)
      if (d != 0.0) return true;
    return false;
  }
  /// Mean focal length (fx + fy) / 2, used by the camera-aware scale rule (paper Eq. cone).
  double meanFocal() const { return 0.5 * (fx + fy); }
  /// Intrinsics of the image resized by `factor` (e.g. 0.5 for half resolution). Pixel centres
  /// follow the convention that pixel (0,0) covers [0,1)^2, so c' = (c + 0.5) * f - 0.5.
  PinholeIntrinsics scaled(double factor) const;
  /// Throws InputError naming `where` and the field if any value is not finite/positive.
  void check(const std::string& where) const;
};

}  // namespace geogs
