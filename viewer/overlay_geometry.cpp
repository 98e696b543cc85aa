#include "viewer/overlay_geometry.h"

namespace geogs::viewer {

namespace {

Eigen::Vector2d project(const Eigen::Vector3d& p_cam, const PinholeIntrinsics& k) {
  return {k.fx * p_cam.x() / p_cam.z() + k.cx, k.fy * p_cam.y() / p_cam.z() + k.cy};
}

}  // namespace

std::optional<Segment2> projectSegment(const Eigen::Vector3d& a_world, const Eigen::Vector3d& b_world,
                                       const Eigen::Isometry3d& T_cam_world, const PinholeIntrinsics& k,
                                       double z_near) {
  Eigen::Vector3d a = T_cam_world * a_world, b = T_cam_world * b_world;
  const bool a_in = a.z() >= z_near, b_in = b.z() >= z_near;
  if (!a_in && !b_in) return std::nullopt;
  if (!a_in || !b_in) {
    // The point of [a, b] on z = z_near replaces the end behind it.
    const double t = (z_near - a.z()) / (b.z() - a.z());
    const Eigen::Vector3d on_plane = a + t * (b - a);
    (a_in ? b : a) = on_plane;
  }
  return Segment2{project(a, k), project(b, k)};
}

std::optional<Eigen::Vector2d> projectPoint(const Eigen::Vector3d& p_world, const Eigen::Isometry3d& T_cam_world,
                                            const PinholeIntrinsics& k, double z_near) {
  const Eigen::Vector3d p = T_cam_world * p_world;
  if (p.z() < z_near) return std::nullopt;
  return project(p, k);
}

Frustum cameraFrustum(const Eigen::Isometry3d& T_world_cam, const PinholeIntrinsics& k, double depth) {
  Frustum f;
  f.points[0] = T_world_cam.translation();
  // Image corners at the outer pixel edges (centres at integers: the image spans [-0.5, w - 0.5]).
  const double us[4] = {-0.5, k.width - 0.5, k.width - 0.5, -0.5};
  const double vs[4] = {-0.5, -0.5, k.height - 0.5, k.height - 0.5};
  for (int i = 0; i < 4; ++i) {
    const Eigen::Vector3d p_cam((us[i] - k.cx) / k.fx * depth, (vs[i] - k.cy) / k.fy * depth, depth);
    f.points[i + 1] = T_world_cam * p_cam;
  }
  return f;
}

std::vector<Segment2> projectPolyline(const std::vector<Eigen::Vector3d>& points_world,
                                      const Eigen::Isometry3d& T_cam_world, const PinholeIntrinsics& k,
                                      double z_near) {
  std::vector<Segment2> out;
  for (size_t i = 1; i < points_world.size(); ++i)
    if (auto s = projectSegment(points_world[i - 1], points_world[i], T_cam_world, k, z_near)) out.push_back(*s);
  return out;
}

}  // namespace geogs::viewer
