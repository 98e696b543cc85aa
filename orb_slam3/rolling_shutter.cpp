#include "orb_slam3/rolling_shutter.h"

#include <cmath>

#include "core/error.h"

namespace geogs::orb {

namespace {
Eigen::Matrix3d expSO3(const Eigen::Vector3d& w) {
  const double a = w.norm();
  if (a < 1e-12) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, w / a).toRotationMatrix();
}
}  // namespace

CameraTwist twistFromStep(const Eigen::Isometry3d& T_cur_last, double dt) {
  if (!(dt > 0) || !std::isfinite(dt)) throwInputError("twistFromStep", "dt", dt, "must be finite and > 0 (seconds)");
  // T_world_cur = T_world_last * T_last_cur and T_last_cur = Exp(dt * xi): to first order the body-frame
  // rotation vector and translation of T_last_cur, divided by dt.
  const Eigen::Isometry3d T_last_cur = T_cur_last.inverse();
  const Eigen::AngleAxisd aa(T_last_cur.linear());
  CameraTwist t;
  t.omega = aa.axis() * aa.angle() / dt;
  t.velocity = T_last_cur.translation() / dt;
  return t;
}

double rowTimeOffset(double row, int image_height, double readout_seconds) {
  const double last = std::max(1, image_height - 1);
  return (row / last - 0.5) * readout_seconds;
}

void compensateRollingShutter(const PinholeIntrinsics& K, const std::vector<float>& rows, double readout_seconds,
                              const CameraTwist& twist, std::vector<cv::Point2f>* keys_un, std::vector<float>* depth) {
  const size_t n = keys_un->size();
  if (rows.size() != n || depth->size() != n)
    throwInputError("compensateRollingShutter", "rows / depth size", std::to_string(rows.size()) + " / " +
                                                                         std::to_string(depth->size()),
                    "must equal the number of keypoints (" + std::to_string(n) + ")");
  if (readout_seconds == 0) return;
  for (size_t i = 0; i < n; ++i) {
    const double tau = rowTimeOffset(static_cast<double>(rows[i]), K.height, readout_seconds);
    cv::Point2f& p = (*keys_un)[i];
    const Eigen::Vector3d b((static_cast<double>(p.x) - K.cx) / K.fx, (static_cast<double>(p.y) - K.cy) / K.fy, 1.0);
    const Eigen::Matrix3d R_mid_row = expSO3(tau * twist.omega);
    const float d = (*depth)[i];
    Eigen::Vector3d P = R_mid_row * b;
    if (d > 0) P = static_cast<double>(d) * P + tau * twist.velocity;
    if (!(P.z() > 1e-9)) continue;  // a bearing turned behind the camera: far outside any real readout
    p.x = static_cast<float>(K.fx * P.x() / P.z() + K.cx);
    p.y = static_cast<float>(K.fy * P.y() / P.z() + K.cy);
    if (d > 0) (*depth)[i] = static_cast<float>(P.z());
  }
}

bool projectRollingShutter(const PinholeIntrinsics& K, const Eigen::Isometry3d& T_cam_world, const CameraTwist& twist,
                           double readout_seconds, const Eigen::Vector3d& X_world, Eigen::Vector2d* pixel,
                           double* depth) {
  // Row r's camera: T_world_row = T_world_mid * Exp(tau xi), i.e. X_row = Exp(tau xi)^-1 X_mid, with the
  // same first-order translation as the compensation above: X_row = R^T (X_mid - tau v).
  const Eigen::Vector3d X_mid = T_cam_world * X_world;
  double row = K.cy;
  Eigen::Vector3d X_row = X_mid;
  for (int it = 0; it < 20; ++it) {
    const double tau = rowTimeOffset(row, K.height, readout_seconds);
    X_row = expSO3(tau * twist.omega).transpose() * (X_mid - tau * twist.velocity);
    if (!(X_row.z() > 1e-9)) return false;
    const double new_row = K.fy * X_row.y() / X_row.z() + K.cy;
    const bool done = std::abs(new_row - row) < 1e-9;
    row = new_row;
    if (done) break;
  }
  *pixel = {K.fx * X_row.x() / X_row.z() + K.cx, row};
  *depth = X_row.z();
  return true;
}

}  // namespace geogs::orb
