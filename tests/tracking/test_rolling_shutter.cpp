// Rolling-shutter keypoint compensation (orb_slam3/rolling_shutter.h) against independent references: the
// exact SE(3) motion of the camera during the readout (closed-form exponential), the inverse projection
// model, and the closed form of a constant-velocity step.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.h"
#include "orb_slam3/frame.h"
#include "orb_slam3/rolling_shutter.h"
#include "synthetic_room.h"

namespace geogs::orb {
namespace {

PinholeIntrinsics camera() { return test::testIntrinsics(); }  // 640 x 480, f 525

Eigen::Matrix3d hat(const Eigen::Vector3d& w) {
  Eigen::Matrix3d W;
  W << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  return W;
}

/// Exact SE(3) exponential of the twist s * [omega, v] (Barfoot's closed form), independent of the
/// first-order model inside the code under test.
Eigen::Isometry3d expSE3(const CameraTwist& xi, double s) {
  const Eigen::Vector3d w = s * xi.omega, u = s * xi.velocity;
  const double th = w.norm();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  if (th < 1e-12) {
    T.translation() = u;
    return T;
  }
  const Eigen::Matrix3d W = hat(w);
  T.linear() = Eigen::Matrix3d::Identity() + std::sin(th) / th * W + (1 - std::cos(th)) / (th * th) * W * W;
  const Eigen::Matrix3d V =
      Eigen::Matrix3d::Identity() + (1 - std::cos(th)) / (th * th) * W + (th - std::sin(th)) / (th * th * th) * W * W;
  T.translation() = V * u;
  return T;
}

/// Where a rolling-shutter camera moving exactly along T_world_cam(tau) = T_world_mid Exp(tau xi) sees X:
/// the row is found by fixed-point iteration on that row's exact pose.
bool exactRollingShutterPixel(const PinholeIntrinsics& K, const Eigen::Isometry3d& T_world_mid, const CameraTwist& xi,
                              double readout, const Eigen::Vector3d& X, Eigen::Vector2d* px, double* z) {
  double row = K.cy;
  for (int it = 0; it < 50; ++it) {
    const double tau = rowTimeOffset(row, K.height, readout);
    const Eigen::Vector3d P = (T_world_mid * expSE3(xi, tau)).inverse() * X;
    if (P.z() <= 0) return false;
    *px = {K.fx * P.x() / P.z() + K.cx, K.fy * P.y() / P.z() + K.cy};
    *z = P.z();
    if (std::abs(px->y() - row) < 1e-10) break;
    row = px->y();
  }
  return true;
}

struct Scene {
  std::vector<Eigen::Vector3d> X;
  Eigen::Isometry3d T_world_mid = Eigen::Isometry3d::Identity();
};

Scene scene(uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1), d(0.8, 4.0);
  Scene s;
  s.T_world_mid.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  s.T_world_mid.translation() = Eigen::Vector3d(0.4, -0.2, 1.0);
  for (int i = 0; i < 400; ++i) {
    const double z = d(rng);
    // Named draws, y first: argument evaluation order is unspecified (GCC right to left, clang left to right);
    // this order keeps the fixtures GCC drew from the one-call form.
    const double py = u(rng) * 0.42 * z, px = u(rng) * 0.55 * z;
    const Eigen::Vector3d P(px, py, z);  // inside the 640 x 480 view
    s.X.push_back(s.T_world_mid * P);
  }
  return s;
}

// Handheld motion at the fast end of TUM fr1 (0.8 rad/s, 0.5 m/s) and a full-frame readout.
const CameraTwist kTwist{Eigen::Vector3d(0.35, -0.6, 0.4), Eigen::Vector3d(0.3, -0.2, 0.35)};
constexpr double kReadout = 0.030;

TEST(RollingShutter, CompensationMovesKeypointsToTheMiddleRowPose) {
  const PinholeIntrinsics K = camera();
  const Scene s = scene(3);
  std::vector<cv::Point2f> keys;
  std::vector<float> rows, depth;
  std::vector<Eigen::Vector3d> mid;  // global-shutter projection at the middle row's pose
  for (const Eigen::Vector3d& X : s.X) {
    Eigen::Vector2d px;
    double z;
    ASSERT_TRUE(exactRollingShutterPixel(K, s.T_world_mid, kTwist, kReadout, X, &px, &z));
    const Eigen::Vector3d P = s.T_world_mid.inverse() * X;
    keys.emplace_back(static_cast<float>(px.x()), static_cast<float>(px.y()));
    rows.push_back(static_cast<float>(px.y()));
    depth.push_back(static_cast<float>(z));
    mid.emplace_back(K.fx * P.x() / P.z() + K.cx, K.fy * P.y() / P.z() + K.cy, P.z());
  }
  auto max_err = [&](const std::vector<cv::Point2f>& k, const std::vector<float>& dz, double* depth_err) {
    double e = 0;
    *depth_err = 0;
    for (size_t i = 0; i < k.size(); ++i) {
      e = std::max(e, std::hypot(static_cast<double>(k[i].x) - mid[i].x(), static_cast<double>(k[i].y) - mid[i].y()));
      *depth_err = std::max(*depth_err, std::abs(static_cast<double>(dz[i]) - mid[i].z()));
    }
    return e;
  };
  double dz_before, dz_after;
  const double before = max_err(keys, depth, &dz_before);
  // Without depth: rotation only (a point at infinity), for the same keypoints.
  std::vector<cv::Point2f> keys_rot = keys;
  std::vector<float> no_depth(keys.size(), -1.0f);
  compensateRollingShutter(K, rows, kReadout, kTwist, &keys_rot, &no_depth);
  compensateRollingShutter(K, rows, kReadout, kTwist, &keys, &depth);
  const double after = max_err(keys, depth, &dz_after);
  double unused;
  const double after_rot = max_err(keys_rot, depth, &unused);
  std::printf("max pixel error: uncompensated %.3f px, rotation only %.3f px, with depth %.5f px; depth %.2f -> %.4f mm\n",
              before, after_rot, after, dz_before * 1e3, dz_after * 1e3);
  EXPECT_GT(before, 3.0);       // the effect is real at this motion: several pixels
  EXPECT_LT(after, 0.02);       // second-order remainder of the first-order translation model
  EXPECT_LT(after, before / 200);
  EXPECT_LT(after_rot, before);  // rotation alone removes most of it; depth removes the rest
  EXPECT_LT(dz_after, 1e-4);
  // Depth of keypoints without depth stays unknown.
  for (float d : no_depth) EXPECT_EQ(d, -1.0f);
}

TEST(RollingShutter, ProjectionIsTheInverseOfTheCompensation) {
  const PinholeIntrinsics K = camera();
  const Scene s = scene(5);
  const Eigen::Isometry3d T_cam_world = s.T_world_mid.inverse();
  for (const Eigen::Vector3d& X : s.X) {
    Eigen::Vector2d px;
    double z;
    ASSERT_TRUE(projectRollingShutter(K, T_cam_world, kTwist, kReadout, X, &px, &z));
    std::vector<cv::Point2f> k{{static_cast<float>(px.x()), static_cast<float>(px.y())}};
    std::vector<float> rows{static_cast<float>(px.y())}, d{static_cast<float>(z)};
    compensateRollingShutter(K, rows, kReadout, kTwist, &k, &d);
    const Eigen::Vector3d P = T_cam_world * X;
    EXPECT_NEAR(k[0].x, K.fx * P.x() / P.z() + K.cx, 2e-3);  // float keypoints
    EXPECT_NEAR(k[0].y, K.fy * P.y() / P.z() + K.cy, 2e-3);
    EXPECT_NEAR(d[0], P.z(), 1e-5);
  }
}

TEST(RollingShutter, GlobalShutterAndMiddleRowAreUnchanged) {
  const PinholeIntrinsics K = camera();
  std::vector<cv::Point2f> k{{100.f, 30.f}, {500.f, 239.5f}};
  std::vector<float> rows{30.f, 239.5f}, d{2.f, 1.5f};
  auto k0 = k;
  auto d0 = d;
  compensateRollingShutter(K, rows, 0.0, kTwist, &k, &d);  // readout 0
  EXPECT_EQ(k[0], k0[0]);
  EXPECT_EQ(d[0], d0[0]);
  compensateRollingShutter(K, rows, kReadout, kTwist, &k, &d);
  EXPECT_NE(k[0], k0[0]);       // an upper row moves
  EXPECT_NEAR(k[1].x, k0[1].x, 1e-4);  // the middle row (tau = 0) does not
  EXPECT_NEAR(k[1].y, k0[1].y, 1e-4);
  EXPECT_DOUBLE_EQ(rowTimeOffset(0, 480, kReadout), -kReadout / 2);
  EXPECT_DOUBLE_EQ(rowTimeOffset(479, 480, kReadout), kReadout / 2);
  std::vector<float> short_rows{1.f};
  EXPECT_THROW(compensateRollingShutter(K, short_rows, kReadout, kTwist, &k, &d), InputError);
}

TEST(RollingShutter, TwistFromAConstantVelocityStep) {
  const double dt = 1.0 / 30.0;
  // T_world_cur = T_world_last Exp(dt xi) exactly, with a pure rotation (exact) and a pure translation.
  CameraTwist rot{Eigen::Vector3d(0.4, -0.7, 0.2), Eigen::Vector3d::Zero()};
  const Eigen::Isometry3d T_last_cur = expSE3(rot, dt);
  const CameraTwist r = twistFromStep(T_last_cur.inverse(), dt);  // the tracker stores T_cur_last
  EXPECT_LT((r.omega - rot.omega).norm(), 1e-9);
  EXPECT_LT(r.velocity.norm(), 1e-12);
  CameraTwist tr{Eigen::Vector3d::Zero(), Eigen::Vector3d(0.3, 0.1, -0.5)};
  const CameraTwist t = twistFromStep(expSE3(tr, dt).inverse(), dt);
  EXPECT_LT((t.velocity - tr.velocity).norm(), 1e-12);
  EXPECT_LT(t.omega.norm(), 1e-12);
  EXPECT_THROW(twistFromStep(T_last_cur, 0.0), InputError);
  EXPECT_THROW(twistFromStep(T_last_cur, std::nan("")), InputError);
}

}  // namespace
}  // namespace geogs::orb
