#include "viewer/camera_control.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace geogs::viewer {

namespace {

/// (e1, e2, u) right-handed, e1 and e2 spanning the plane normal to the unit vector u.
void basisAround(const Eigen::Vector3d& u, Eigen::Vector3d* e1, Eigen::Vector3d* e2) {
  // The world axis least aligned with u gives the best-conditioned projection.
  Eigen::Vector3d a = Eigen::Vector3d::Zero();
  int axis = 0;
  u.cwiseAbs().minCoeff(&axis);
  a[axis] = 1.0;
  *e1 = (a - a.dot(u) * u).normalized();
  *e2 = u.cross(*e1);
}

Eigen::Vector3d directionFrom(double yaw, double pitch, const Eigen::Vector3d& u) {
  Eigen::Vector3d e1, e2;
  basisAround(u, &e1, &e2);
  return std::cos(pitch) * (std::cos(yaw) * e1 + std::sin(yaw) * e2) + std::sin(pitch) * u;
}

/// (yaw, pitch) of the unit direction d about u (inverse of directionFrom).
void anglesOf(const Eigen::Vector3d& d, const Eigen::Vector3d& u, double* yaw, double* pitch) {
  Eigen::Vector3d e1, e2;
  basisAround(u, &e1, &e2);
  *pitch = std::asin(std::clamp(d.dot(u), -1.0, 1.0));
  *yaw = std::atan2(d.dot(e2), d.dot(e1));
}

double clampPitch(double p) { return std::clamp(p, -OrbitCamera::kMaxPitch, OrbitCamera::kMaxPitch); }

}  // namespace

Eigen::Isometry3d lookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up) {
  const Eigen::Vector3d view = target - eye;
  if (view.norm() < 1e-12) throw std::invalid_argument("lookAt: eye and target coincide");
  const Eigen::Vector3d z = view.normalized();
  const Eigen::Vector3d xr = z.cross(up);
  if (xr.norm() < 1e-9 * std::max(1.0, up.norm())) throw std::invalid_argument("lookAt: view direction parallel to up");
  // OpenCV axes: x right, y down, z forward. x = z x up puts up at -y (upwards in the image).
  const Eigen::Vector3d x = xr.normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = y;
  T.linear().col(2) = z;
  T.translation() = eye;
  return T;
}

// ---- orbit -------------------------------------------------------------------------------------------

OrbitCamera::OrbitCamera(const Eigen::Isometry3d& T_world_cam, double distance_m, const Eigen::Vector3d& up_dir)
    : up(up_dir.normalized()), distance(std::max(distance_m, 1e-3)) {
  const Eigen::Vector3d forward = T_world_cam.linear().col(2).normalized();
  target = T_world_cam.translation() + distance * forward;
  anglesOf(-forward, up, &yaw, &pitch);
  pitch = clampPitch(pitch);
}

Eigen::Vector3d OrbitCamera::offsetDirection() const { return directionFrom(yaw, pitch, up.normalized()); }

void OrbitCamera::horizontalBasis(Eigen::Vector3d* e1, Eigen::Vector3d* e2) const { basisAround(up.normalized(), e1, e2); }

Eigen::Isometry3d OrbitCamera::pose() const { return lookAt(target + distance * offsetDirection(), target, up); }

void OrbitCamera::rotate(double dx_px, double dy_px, double focal_px) {
  yaw += dx_px / focal_px;
  pitch = clampPitch(pitch + dy_px / focal_px);
}

void OrbitCamera::pan(double dx_px, double dy_px, double focal_px) {
  const Eigen::Isometry3d T = pose();
  // A translation t parallel to the image plane shifts a point at depth z by f t / z pixels.
  target -= (dx_px * T.linear().col(0) + dy_px * T.linear().col(1)) * (distance / focal_px);
}

void OrbitCamera::zoom(double steps) { distance = std::clamp(distance * std::pow(0.9, steps), 1e-3, 1e4); }

// ---- fly ---------------------------------------------------------------------------------------------

FlyCamera::FlyCamera(const Eigen::Isometry3d& T_world_cam, const Eigen::Vector3d& up_dir)
    : position(T_world_cam.translation()), up(up_dir.normalized()) {
  anglesOf(T_world_cam.linear().col(2).normalized(), up, &yaw, &pitch);
  pitch = clampPitch(pitch);
}

Eigen::Vector3d FlyCamera::forward() const { return directionFrom(yaw, pitch, up.normalized()); }

Eigen::Isometry3d FlyCamera::pose() const { return lookAt(position, position + forward(), up); }

void FlyCamera::look(double dx_px, double dy_px, double focal_px) {
  // d forward / d yaw = up x forward = -x: a larger yaw turns left, so turning right lowers it.
  yaw -= dx_px / focal_px;
  pitch = clampPitch(pitch - dy_px / focal_px);
}

void FlyCamera::move(const Eigen::Vector3d& delta_in_cam) { position += pose().linear() * delta_in_cam; }

// ---- follow ------------------------------------------------------------------------------------------

Eigen::Isometry3d FollowCamera::pose(const Eigen::Isometry3d& T_world_tracked) const {
  const Eigen::Vector3d eye = T_world_tracked * Eigen::Vector3d(0, -height, -back);
  const Eigen::Vector3d target = T_world_tracked * Eigen::Vector3d(0, 0, ahead);
  return lookAt(eye, target, -T_world_tracked.linear().col(1));
}

// ---- pane ---------------------------------------------------------------------------------------------

PinholeIntrinsics paneIntrinsics(const PinholeIntrinsics& camera, int pw, int ph) {
  PinholeIntrinsics k;
  k.width = pw;
  k.height = ph;
  if (camera.width == pw && camera.height == ph) {
    k.fx = camera.fx;
    k.fy = camera.fy;
    k.cx = camera.cx;
    k.cy = camera.cy;
    return k;
  }
  // Same vertical field of view and pixel aspect; the principal point in the middle of the pane.
  const double fy = camera.height > 0 && camera.fy > 0 ? camera.fy * ph / camera.height
                                                       : 0.5 * ph / std::tan(0.5 * 60.0 * M_PI / 180.0);
  k.fy = fy;
  k.fx = camera.fy > 0 ? fy * camera.fx / camera.fy : fy;
  k.cx = 0.5 * (pw - 1);
  k.cy = 0.5 * (ph - 1);
  return k;
}

}  // namespace geogs::viewer
