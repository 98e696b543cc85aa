#include "core/rgbd.h"

#include <algorithm>
#include <cmath>

namespace geogs {

PinholeIntrinsics undistortRgbd(const PinholeIntrinsics& k, ImageRGB8& rgb, ImageF& depth, Image<uint8_t>* valid) {
  PinholeIntrinsics out = k;
  out.dist = {0, 0, 0, 0, 0};
  if (valid) *valid = Image<uint8_t>();
  if (!k.hasDistortion()) return out;
  const double k1 = k.dist[0], k2 = k.dist[1], p1 = k.dist[2], p2 = k.dist[3], k3 = k.dist[4];
  const int w = rgb.width(), h = rgb.height();
  ImageRGB8 rgb_u(w, h, 3, 0);
  ImageF depth_u(depth.empty() ? 0 : w, depth.empty() ? 0 : h, 1, 0.0f);
  Image<uint8_t> valid_u(valid ? w : 0, valid ? h : 0, 1, 0);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      // Normalised undistorted coordinates, then the forward (Brown-Conrady) distortion.
      const double x = (u - k.cx) / k.fx, y = (v - k.cy) / k.fy;
      const double r2 = x * x + y * y;
      const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
      const double xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
      const double yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
      const double su = k.fx * xd + k.cx, sv = k.fy * yd + k.cy;
      if (!(su >= 0 && sv >= 0 && su <= w - 1 && sv <= h - 1)) continue;
      if (valid) valid_u.at(u, v) = 255;
      const int u0 = std::min(static_cast<int>(su), w - 2 < 0 ? 0 : w - 2);
      const int v0 = std::min(static_cast<int>(sv), h - 2 < 0 ? 0 : h - 2);
      const double fu = su - u0, fv = sv - v0;
      const int u1 = std::min(u0 + 1, w - 1), v1 = std::min(v0 + 1, h - 1);
      for (int c = 0; c < 3; ++c) {
        const double val = (1 - fu) * (1 - fv) * rgb.at(u0, v0, c) + fu * (1 - fv) * rgb.at(u1, v0, c) +
                           (1 - fu) * fv * rgb.at(u0, v1, c) + fu * fv * rgb.at(u1, v1, c);
        rgb_u.at(u, v, c) = static_cast<uint8_t>(std::lround(std::min(255.0, std::max(0.0, val))));
      }
      if (!depth.empty()) depth_u.at(u, v) = depth.at(static_cast<int>(std::lround(su)), static_cast<int>(std::lround(sv)));
    }
  }
  rgb = std::move(rgb_u);
  if (!depth.empty()) depth = std::move(depth_u);
  if (valid) *valid = std::move(valid_u);
  return out;
}

}  // namespace geogs
