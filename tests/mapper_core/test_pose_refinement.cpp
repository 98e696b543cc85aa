// Mapper-side pose refinement (gaussian_mapper/pose_refinement.h) on the CPU rasterizer: the closed-form
// gradient against central differences of renders of the scene moved by T^-1 Exp(delta) T, the identity that
// moving the scene renders what moving the camera renders, the twist's motion and the Adam step.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <Eigen/Geometry>
#include <cmath>

#include "gaussian_mapper/pose_refinement.h"
#include "gaussian_mapper/rasterize_function.h"
#include "core/error.h"
#include "test_util.h"
#include "tests/support/intrinsics.h"

namespace geogs::mapper {
namespace {

constexpr int kW = 40, kH = 30;

// A pose that is neither identity nor axis-aligned, so R and t enter every term.
Eigen::Isometry3d testPose() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(0.4, Eigen::Vector3d(0.3, -1.0, 0.2).normalized())).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.3, -0.2, 0.5);
  return T;
}

// The scene moved by the world motion W (means and orientations), in double.
test::Scene moved(const test::Scene& s, const Eigen::Isometry3d& W) {
  test::Scene m = s;
  m.means = s.means.clone();
  m.rotations = s.rotations.clone();
  auto means = m.means.accessor<double, 2>();
  auto rot = m.rotations.accessor<double, 2>();
  const Eigen::Quaterniond q_W(W.linear());
  for (int64_t i = 0; i < m.means.size(0); ++i) {
    const Eigen::Vector3d p = W * Eigen::Vector3d(means[i][0], means[i][1], means[i][2]);
    for (int k = 0; k < 3; ++k) means[i][k] = p[k];
    const Eigen::Quaterniond q = q_W * Eigen::Quaterniond(rot[i][0], rot[i][1], rot[i][2], rot[i][3]);
    rot[i][0] = q.w(), rot[i][1] = q.x(), rot[i][2] = q.y(), rot[i][3] = q.z();
  }
  return m;
}

// The random scene of the rasterizer tests, built in the camera frame in front of the camera and moved into
// the world by T_world_cam (means and orientations).
test::Scene worldScene(const Eigen::Isometry3d& T_cam_world, int sh_coeffs) {
  return moved(test::randomScene(30, sh_coeffs, torch::kFloat64, 11), T_cam_world.inverse());
}

PinholeIntrinsics intrinsics() { return geogs::test::pinhole(kW, kH, 40.0, 42.0, 19.7, 15.2); }

struct Loss {
  torch::Tensor w_color, w_depth, w_alpha;
  double at(const test::Scene& s, const Eigen::Isometry3d& T, const raster::RasterSettings& set) const {
    torch::NoGradGuard ng;
    const RenderResult r = rasterizeGaussians(s.means, s.scales, s.rotations, s.opacities, s.sh, torch::Tensor(),
                                              makeCameraParams(intrinsics(), T), set);
    return ((r.color * w_color).sum() + (r.depth * w_depth).sum() + (r.alpha * w_alpha).sum()).item<double>();
  }
};

struct PoseScene {
  Eigen::Isometry3d T = testPose();
  test::Scene scene;
  raster::RasterSettings settings;
  Loss loss;
  explicit PoseScene(int sh_degree) : scene(worldScene(T, (sh_degree + 1) * (sh_degree + 1))) {
    settings.sh_degree = sh_degree;
    settings.sh_coeffs = (sh_degree + 1) * (sh_degree + 1);
    torch::manual_seed(5);
    const auto o = torch::TensorOptions().dtype(torch::kFloat64);
    loss = {torch::randn({3, kH, kW}, o), torch::randn({1, kH, kW}, o), torch::randn({1, kH, kW}, o)};
  }
  Vector6d closedForm() const {
    const torch::Tensor means = scene.means.clone().requires_grad_(true);
    const torch::Tensor rotations = scene.rotations.clone().requires_grad_(true);
    const RenderResult r = rasterizeGaussians(means, scene.scales, rotations, scene.opacities, scene.sh, torch::Tensor(),
                                              makeCameraParams(intrinsics(), T), settings);
    ((r.color * loss.w_color).sum() + (r.depth * loss.w_depth).sum() + (r.alpha * loss.w_alpha).sum()).backward();
    return poseTwistGradient(scene.means, scene.rotations, means.grad(), rotations.grad(), T);
  }
  // Central differences in double of the loss of the scene moved by W(delta) = T^-1 Exp(delta) T, rendered at T:
  // the render at Exp(delta) T without the camera's float32 rounding (CameraParams), so h can be small enough
  // that no pixel crosses a Gaussian's 3-sigma or 1/255 cut-off (at h = 1e-5 through the float camera one does).
  Vector6d centralDifferences(double h) const {
    Vector6d out;
    for (int j = 0; j < 6; ++j) {
      const Vector6d d = Vector6d::Unit(j) * h;
      const double plus = loss.at(moved(scene, T.inverse() * twistMotion(d) * T), T, settings);
      const double minus = loss.at(moved(scene, T.inverse() * twistMotion(-d) * T), T, settings);
      out[j] = (plus - minus) / (2 * h);
    }
    return out;
  }
};

double relativeError(const Vector6d& a, const Vector6d& b) { return (a - b).cwiseAbs().maxCoeff() / a.cwiseAbs().maxCoeff(); }

TEST(PoseRefinement, GradientMatchesCentralDifferencesOfTheMovedScene) {
  const PoseScene s(0);
  const Vector6d a = s.closedForm(), n = s.centralDifferences(1e-7);
  std::printf("relative error %.3g\n", relativeError(a, n));
  // Measured 4.3e-10 (h^2 and rounding); a wrong sign, axis or a missing orientation term is O(1).
  EXPECT_LT(relativeError(a, n), 1e-8) << "closed form " << a.transpose() << "\ndifferences " << n.transpose();
  EXPECT_GT(a.tail<3>().norm(), 0.1 * a.head<3>().norm());  // both halves carry signal
}

TEST(PoseRefinement, MovingTheSceneRendersWhatMovingTheCameraRenders) {
  // The identity the closed form rests on, for SH degree 0: render(W(delta) scene, T) = render(scene, Exp(delta) T).
  const PoseScene s(0);
  Vector6d d;
  d << 0.004, -0.003, 0.002, 0.003, -0.002, 0.004;
  torch::NoGradGuard ng;
  const test::Scene m = moved(s.scene, s.T.inverse() * twistMotion(d) * s.T);
  const RenderResult by_scene = rasterizeGaussians(m.means, m.scales, m.rotations, m.opacities, m.sh, torch::Tensor(),
                                                   makeCameraParams(intrinsics(), s.T), s.settings);
  const RenderResult by_camera =
      rasterizeGaussians(s.scene.means, s.scene.scales, s.scene.rotations, s.scene.opacities, s.scene.sh, torch::Tensor(),
                         makeCameraParams(intrinsics(), twistMotion(d) * s.T), s.settings);
  const RenderResult still = rasterizeGaussians(s.scene.means, s.scene.scales, s.scene.rotations, s.scene.opacities,
                                                s.scene.sh, torch::Tensor(), makeCameraParams(intrinsics(), s.T), s.settings);
  const double diff = (by_scene.color - by_camera.color).abs().max().item<double>();
  const double moved_by = (by_camera.color - still.color).abs().max().item<double>();
  std::printf("difference %.3g, change %.3g\n", diff, moved_by);
  // Measured 5.4e-8 against a change of 0.072: float32 camera rounding.
  EXPECT_LT(diff, 1e-5 * moved_by) << diff << " vs " << moved_by;
}

TEST(PoseRefinement, ExactForTheMovedSceneAtShDegreeThree) {
  // With view-dependent colour the closed form is still the gradient of the moved scene's render (what the
  // mapper optimises); it differs from the moved camera's only by the view direction's turn (see the header).
  const PoseScene s(3);
  const double err = relativeError(s.closedForm(), s.centralDifferences(1e-7));
  std::printf("relative error %.3g\n", err);
  EXPECT_LT(err, 1e-8);  // measured 1.0e-9
}

TEST(PoseRefinement, TwistMotionIsTheFirstOrderExponential) {
  Vector6d d;
  d << 0.01, -0.02, 0.03, 0.002, 0.001, -0.003;
  const Eigen::Isometry3d M = twistMotion(d);
  const Eigen::Vector3d p(0.4, -0.3, 2.0);
  const Eigen::Vector3d first_order = p + d.tail<3>().cross(p) + d.head<3>();
  EXPECT_LT((M * p - first_order).norm(), 1e-4);  // second order in |omega| |p|
  EXPECT_NEAR(Eigen::AngleAxisd(M.linear()).angle(), d.tail<3>().norm(), 1e-12);
}

TEST(PoseRefinement, AdamStepDescendsAndSkipsNonFiniteGradients) {
  PoseAdamState state;
  Eigen::Isometry3d C = Eigen::Isometry3d::Identity();
  Vector6d g;
  g << 1.0, 0.0, -2.0, 0.0, 0.5, 0.0;
  ASSERT_TRUE(poseAdamStep(state, g, 0.003, 0.001, C));
  // Adam's first step has size lr along -sign(g).
  EXPECT_NEAR(C.translation().x(), -0.001, 1e-9);
  EXPECT_NEAR(C.translation().z(), 0.001, 1e-9);
  EXPECT_NEAR(Eigen::AngleAxisd(C.linear()).angle(), 0.003, 1e-9);
  Vector6d bad = g;
  bad[2] = std::nan("");
  const Eigen::Isometry3d before = C;
  EXPECT_FALSE(poseAdamStep(state, bad, 0.003, 0.001, C));
  EXPECT_TRUE(C.isApprox(before, 0));
  EXPECT_EQ(state.steps, 1);
}

TEST(PoseRefinement, SumsRefuseMismatchedShapes) {
  const auto o = torch::TensorOptions().dtype(torch::kFloat64);
  EXPECT_THROW(poseGradientSums(torch::zeros({4, 3}, o), torch::zeros({4, 4}, o), torch::zeros({3, 3}, o),
                                torch::zeros({4, 4}, o)),
               InputError);
  EXPECT_THROW(poseGradientSums(torch::zeros({4, 3}, o), torch::zeros({4, 3}, o), torch::zeros({4, 3}, o),
                                torch::zeros({4, 3}, o)),
               InputError);
}

}  // namespace
}  // namespace geogs::mapper
