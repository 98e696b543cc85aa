// Test fixture: a textured box room ray-cast with exact depth (independent of the tracker's code),
// and camera paths with exact ground truth. Texture: random grey cells at three scales (0.3 m, 0.1 m,
// 0.033 m), so that every pyramid level finds corners; 2 x 2 supersampling anti-aliases the edges.
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <vector>

#include "core/camera.h"
#include "core/image.h"

namespace geogs::orb::test {

inline uint32_t hash3(int a, int b, int c) {
  uint32_t h = static_cast<uint32_t>(a) * 73856093u ^ static_cast<uint32_t>(b) * 19349663u ^
               static_cast<uint32_t>(c) * 83492791u;
  h ^= h >> 13;
  h *= 0x5bd1e995u;
  h ^= h >> 15;
  return h;
}

/// Grey level in [0, 1] of wall `wall` at wall coordinates (s, t) in metres.
inline double roomTexture(int wall, double s, double t) {
  auto cell = [&](double size, int salt) {
    return static_cast<double>(hash3(static_cast<int>(std::floor(s / size)) + 7919 * salt,
                                     static_cast<int>(std::floor(t / size)), wall * 31 + salt) %
                               1000u) /
           999.0;
  };
  return 0.45 * cell(0.3, 1) + 0.35 * cell(0.1, 2) + 0.20 * cell(0.033, 3);
}

struct Room {
  Eigen::Vector3d half_extent{2.5, 1.5, 2.5};  ///< box [-h, h]^3 around the origin, camera inside
};

/// Intersects the ray o + t d (o inside the box) with the walls; returns t and the texture value.
inline double castRay(const Room& room, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double* gray) {
  double t_best = 1e30;
  int axis_best = 0, sign_best = 1;
  for (int a = 0; a < 3; ++a) {
    if (std::fabs(d[a]) < 1e-12) continue;
    const int sign = d[a] > 0 ? 1 : -1;
    const double t = (sign * room.half_extent[a] - o[a]) / d[a];
    if (t > 0 && t < t_best) {
      t_best = t;
      axis_best = a;
      sign_best = sign;
    }
  }
  const Eigen::Vector3d p = o + t_best * d;
  const int u_axis = (axis_best + 1) % 3, v_axis = (axis_best + 2) % 3;
  *gray = roomTexture(axis_best * 2 + (sign_best > 0), p[u_axis], p[v_axis]);
  return t_best;
}

/// Renders RGB (grey replicated, 2x2 supersampled) and exact z-depth (pixel-centre ray). `row_poses` (may
/// be null, else [K.height]): a rolling-shutter camera, row y seen from row_poses[y] (T_world_cam unused).
inline void renderRoom(const Room& room, const PinholeIntrinsics& K, const Eigen::Isometry3d& T_world_cam,
                       ImageRGB8* rgb, ImageF* depth, const std::vector<Eigen::Isometry3d>* row_poses = nullptr) {
  *rgb = ImageRGB8(K.width, K.height, 3);
  *depth = ImageF(K.width, K.height, 1);
  for (int y = 0; y < K.height; ++y) {
    const Eigen::Isometry3d& T = row_poses ? (*row_poses)[static_cast<size_t>(y)] : T_world_cam;
    const Eigen::Matrix3d R = T.rotation();
    const Eigen::Vector3d o = T.translation();
    for (int x = 0; x < K.width; ++x) {
      double acc = 0;
      for (int sy = 0; sy < 2; ++sy)
        for (int sx = 0; sx < 2; ++sx) {
          const double u = x + 0.25 + 0.5 * sx, v = y + 0.25 + 0.5 * sy;
          const Eigen::Vector3d dc((u - K.cx - 0.5) / K.fx, (v - K.cy - 0.5) / K.fy, 1.0);
          double g;
          castRay(room, o, R * dc, &g);
          acc += g;
        }
      const uint8_t val = static_cast<uint8_t>(std::lround(20 + 215 * acc / 4));
      for (int c = 0; c < 3; ++c) rgb->at(x, y, c) = val;
      // Pixel (x, y) is centred at (x, y) in the tracker's convention (cx = image centre - 0.5).
      const Eigen::Vector3d dc((x - K.cx) / K.fx, (y - K.cy) / K.fy, 1.0);
      double g;
      const double t = castRay(room, o, R * dc, &g);
      depth->at(x, y) = static_cast<float>(t);  // dc has z = 1, so the ray parameter is the z-depth
    }
  }
}

inline PinholeIntrinsics testIntrinsics() {
  PinholeIntrinsics K;
  K.width = 640;
  K.height = 480;
  K.fx = K.fy = 525.0;
  K.cx = 319.5;
  K.cy = 239.5;
  return K;
}

/// Camera yawing by `yaw` (rad) around the vertical (world y points down, as the camera's y).
inline Eigen::Isometry3d cameraPose(const Eigen::Vector3d& position, double yaw, double pitch = 0.0) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = position;
  return T;
}

/// The pose at (fractional) step i of circlePath(frames, turns, radius).
inline Eigen::Isometry3d circlePose(double i, int frames, double turns, double radius) {
  const double phi = 2 * M_PI * turns * i / frames;
  const Eigen::Vector3d p(radius * std::sin(phi), 0.1 * std::sin(3 * phi), radius * std::cos(phi));
  return cameraPose(p, phi + 0.4, 0.08 * std::sin(2 * phi));
}

/// A circle of radius r walked in `frames` steps covering `turns` * 360 degrees, looking outward.
inline std::vector<Eigen::Isometry3d> circlePath(int frames, double turns, double radius) {
  std::vector<Eigen::Isometry3d> path;
  for (int i = 0; i < frames; ++i) path.push_back(circlePose(i, frames, turns, radius));
  return path;
}

}  // namespace geogs::orb::test
