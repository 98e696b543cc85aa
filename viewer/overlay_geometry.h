// What the viewer draws over the map (trajectory, keyframe frusta, the current camera, map points), reduced to
// 2D segments and points of the map pane. No GL: the window draws the results with ImGui's draw lists.
// Pixel coordinates as everywhere in the project: u = fx x / z + cx, with pixel centres at integers.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <optional>
#include <vector>

#include "core/camera.h"

namespace geogs::viewer {

struct Segment2 {
  Eigen::Vector2d a, b;
};

/// The part of the world segment [a, b] in front of the plane z = z_near of the camera, projected; nullopt when
/// it is entirely behind. The clipped end lies exactly on the plane (a line's perspective image is a line, so
/// clipping in 3D and projecting is exact).
std::optional<Segment2> projectSegment(const Eigen::Vector3d& a_world, const Eigen::Vector3d& b_world,
                                       const Eigen::Isometry3d& T_cam_world, const PinholeIntrinsics& k,
                                       double z_near);
/// nullopt when behind z_near.
std::optional<Eigen::Vector2d> projectPoint(const Eigen::Vector3d& p_world, const Eigen::Isometry3d& T_cam_world,
                                            const PinholeIntrinsics& k, double z_near);

/// A camera drawn as a pyramid: its centre and the four image corners back-projected to `depth` metres, and the
/// 8 edges between them (index pairs into the 5 points: 4 from the centre, 4 around the image rectangle).
struct Frustum {
  std::array<Eigen::Vector3d, 5> points;  ///< centre, then corners (0,0), (w,0), (w,h), (0,h)
  static constexpr std::array<std::array<int, 2>, 8> kEdges{
      {{0, 1}, {0, 2}, {0, 3}, {0, 4}, {1, 2}, {2, 3}, {3, 4}, {4, 1}}};
};
Frustum cameraFrustum(const Eigen::Isometry3d& T_world_cam, const PinholeIntrinsics& k, double depth);

/// Segments of a polyline (consecutive points), each clipped and projected; invisible ones dropped.
std::vector<Segment2> projectPolyline(const std::vector<Eigen::Vector3d>& points_world,
                                      const Eigen::Isometry3d& T_cam_world, const PinholeIntrinsics& k, double z_near);

}  // namespace geogs::viewer
