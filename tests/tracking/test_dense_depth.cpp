// Dense point-to-plane depth alignment against exact ray-cast depth maps of a box corner.
#include <gtest/gtest.h>

#include <limits>

#include "core/error.h"
#include "orb_slam3/dense_depth.h"
#include "tests/support/intrinsics.h"

namespace geogs::orb {
namespace {

PinholeIntrinsics camera640() {
  PinholeIntrinsics c = geogs::test::pinhole(640, 480, 525, 525, 319.5, 239.5);
  return c;
}

// Inside of a box corner: left wall x = -1, floor y = 0.8 (y points down), back wall z = 3, and a
// right wall x = 1.2 (world = reference camera frame). Three non-parallel planes fix all 6 dof.
struct Plane {
  Eigen::Vector3d n;
  double c;  // n . X = c
};
const std::vector<Plane> kBox = {{{1, 0, 0}, -1.0}, {{0, 1, 0}, 0.8}, {{0, 0, 1}, 3.0}, {{1, 0, 0}, 1.2}};

// Exact depth of every pixel of a pinhole camera (no distortion) at T_cam_world, by ray casting.
cv::Mat renderDepth(const PinholeIntrinsics& cam, const Eigen::Isometry3d& T_cam_world) {
  const Eigen::Isometry3d T_wc = T_cam_world.inverse();
  const Eigen::Vector3d C = T_wc.translation();
  cv::Mat depth(cam.height, cam.width, CV_32F, cv::Scalar(0));
  for (int v = 0; v < cam.height; ++v)
    for (int u = 0; u < cam.width; ++u) {
      const Eigen::Vector3d d_cam((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0);  // z = 1: t is depth
      const Eigen::Vector3d d_w = T_wc.linear() * d_cam;
      double best = std::numeric_limits<double>::infinity();
      for (const Plane& p : kBox) {
        const double den = p.n.dot(d_w);
        if (std::abs(den) < 1e-12) continue;
        const double t = (p.c - p.n.dot(C)) / den;
        if (t > 0 && t < best) best = t;
      }
      if (std::isfinite(best)) depth.at<float>(v, u) = static_cast<float>(best);
    }
  return depth;
}

Eigen::Isometry3d motion(double rot_deg, const Eigen::Vector3d& axis, const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(rot_deg * M_PI / 180.0, axis.normalized()).toRotationMatrix();
  T.translation() = t;
  return T;
}

double rotErrDeg(const Eigen::Isometry3d& A, const Eigen::Isometry3d& B) {
  return Eigen::AngleAxisd(A.rotation().transpose() * B.rotation()).angle() * 180 / M_PI;
}

TEST(DenseDepth, RecoversKnownPoseBetweenBoxCornerDepthMaps) {
  const PinholeIntrinsics cam = camera640();
  auto rays = std::make_shared<const RayTable>(cam);
  DenseDepthOptions opt;
  opt.weight = 1.0;
  // Reference camera pitched 20 deg toward the floor (not the identity, so that T_ref_world is
  // exercised). Seen at grazing angles (pitch < 0) the floor's correspondences are gated out at the
  // first association and the planes left constrain only 5 dof: the dense term alone is then
  // degenerate, which in the tracker the features resolve.
  const Eigen::Isometry3d T_ref_world = motion(20.0, {1, 0.3, 0.1}, {0.05, -0.02, 0.1});
  // Current camera: 3 deg about a tilted axis and 6 cm away (a fast frame-to-keyframe motion).
  const Eigen::Isometry3d T_cur_world = motion(3.0, {1, 0.4, -0.2}, {-0.04, 0.03, 0.02}) * T_ref_world;
  auto ref = std::make_shared<const DepthImageModel>(rays, renderDepth(cam, T_ref_world), opt);
  const DepthImageModel cur(rays, renderDepth(cam, T_cur_world), opt);
  DenseDepthTerm term(ref, T_ref_world, cur, opt);
  ASSERT_GT(term.numSamples(), 2000);  // 53 x 40 samples, minus the normal-less plane intersections

  // Initial guess: the reference pose (zero motion), 3 deg / 5.4 cm from the truth.
  const Eigen::Isometry3d T0 = T_ref_world;
  ASSERT_GT(rotErrDeg(T0, T_cur_world), 2.9);
  const Eigen::Isometry3d T = alignDepth(term, T0, 10, 10);
  EXPECT_LT(rotErrDeg(T, T_cur_world), 0.01);
  EXPECT_LT((T.inverse().translation() - T_cur_world.inverse().translation()).norm(), 5e-4);
  // At the solution the exact depth maps agree up to float depth rounding and the few samples next
  // to a plane intersection whose nearest reference pixel lies on the other plane.
  term.associate(T);
  EXPECT_GT(term.numCorrespondences(), term.numSamples() * 9 / 10);
  EXPECT_LT(term.rmsDistance(), 3e-4);
}

TEST(DenseDepth, WithoutWeightAddsNothingAndCannotMovePose) {
  const PinholeIntrinsics cam = camera640();
  auto rays = std::make_shared<const RayTable>(cam);
  DenseDepthOptions opt;  // weight 0 = off
  const Eigen::Isometry3d T_ref = Eigen::Isometry3d::Identity();
  const Eigen::Isometry3d T_cur = motion(2.0, {0, 1, 0}, {0.03, 0, 0});
  auto ref = std::make_shared<const DepthImageModel>(rays, renderDepth(cam, T_ref), opt);
  DenseDepthTerm term(ref, T_ref, DepthImageModel(rays, renderDepth(cam, T_cur), opt), opt);
  const Eigen::Isometry3d T = alignDepth(term, T_ref);
  EXPECT_LT(rotErrDeg(T, T_ref), 1e-9);
  EXPECT_LT(T.translation().norm(), 1e-12);
}

TEST(DenseDepth, DistanceGateRejectsFarSurfaces) {
  // A current frame displaced by >= 10 cm normal to every wall: with a 5 cm gate and the identity
  // pose (almost) no correspondence survives; at the true pose (almost) all samples do.
  const PinholeIntrinsics cam = camera640();
  auto rays = std::make_shared<const RayTable>(cam);
  DenseDepthOptions opt;
  opt.weight = 1.0;
  const Eigen::Isometry3d T_ref = Eigen::Isometry3d::Identity();
  const Eigen::Isometry3d T_cur = motion(0.0, {0, 1, 0}, {0.15, -0.12, -0.15});
  auto ref = std::make_shared<const DepthImageModel>(rays, renderDepth(cam, T_ref), opt);
  DenseDepthTerm term(ref, T_ref, DepthImageModel(rays, renderDepth(cam, T_cur), opt), opt);
  const int at_identity = term.associate(T_ref);
  const int at_truth = term.associate(T_cur);
  EXPECT_LT(at_identity, term.numSamples() / 20);
  EXPECT_GT(at_truth, term.numSamples() * 9 / 10);
}

TEST(DenseDepth, RayTableProjectionInvertsUndistortion) {
  PinholeIntrinsics cam = camera640();
  cam.dist = {0.262, -0.953, -0.005, 0.002, 1.163};  // TUM fr1's colour camera
  const RayTable rays(cam);
  for (int v = 8; v < cam.height - 8; v += 37)
    for (int u = 8; u < cam.width - 8; u += 41) {
      const Eigen::Vector2d r = rays.ray(u, v);
      const Eigen::Vector3d p(r.x() * 2.0, r.y() * 2.0, 2.0);
      int pu = -1, pv = -1;
      ASSERT_TRUE(rays.project(p, &pu, &pv));
      EXPECT_EQ(pu, u);
      EXPECT_EQ(pv, v);
    }
  int pu = 0, pv = 0;
  EXPECT_FALSE(rays.project({0, 0, -1}, &pu, &pv));
}

TEST(DenseDepth, OptionsCheckNamesFieldAndRule) {
  DenseDepthOptions o;
  EXPECT_NO_THROW(o.Check());
  o.weight = -0.5;
  try {
    o.Check();
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("weight"), std::string::npos) << m;
    EXPECT_NE(m.find("-0.5"), std::string::npos) << m;
    EXPECT_NE(m.find(">= 0"), std::string::npos) << m;
  }
  o = DenseDepthOptions{};
  o.max_depth_m = 0.05;  // below min_depth_m
  EXPECT_THROW(o.Check(), InputError);
  o = DenseDepthOptions{};
  o.stride = 0;
  EXPECT_THROW(o.Check(), InputError);
  o = DenseDepthOptions{};
  o.max_normal_angle_deg = 120;
  EXPECT_THROW(o.Check(), InputError);
}

}  // namespace
}  // namespace geogs::orb
