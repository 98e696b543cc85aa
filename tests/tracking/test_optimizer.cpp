// Pose-only optimisation, local bundle adjustment and SE(3) RANSAC against synthetic ground truth.
#include <gtest/gtest.h>

#include <random>

#include "orb_slam3/loop_closing.h"
#include "orb_slam3/map.h"
#include "orb_slam3/optimizer.h"
#include "synthetic_room.h"

namespace geogs::orb {
namespace {

struct Fixture {
  OrbExtractor extractor{OrbExtractorOptions{}};
  std::shared_ptr<FrameCalibration> calib =
      FrameCalibration::create(test::testIntrinsics(), 0.08 * 525.0, 3.2, extractor);
};

Eigen::Isometry3d perturb(const Eigen::Isometry3d& T, double rot_deg, double trans_m, std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  // Random draws go into named values, last coordinate first: the order of a call's argument evaluations is
  // unspecified (GCC runs them right to left, clang left to right), so the one-call form gave clang other
  // fixtures than GCC; this order keeps GCC's.
  const double az = n(rng), ay = n(rng), ax = n(rng);
  const Eigen::Vector3d axis = Eigen::Vector3d(ax, ay, az).normalized();
  const double dz = n(rng), dy = n(rng), dx = n(rng);
  const Eigen::Vector3d dir = Eigen::Vector3d(dx, dy, dz).normalized();
  Eigen::Isometry3d D = Eigen::Isometry3d::Identity();
  D.linear() = Eigen::AngleAxisd(rot_deg * M_PI / 180, axis).toRotationMatrix();
  D.translation() = trans_m * dir;
  return D * T;
}

double rotErrDeg(const Eigen::Isometry3d& A, const Eigen::Isometry3d& B) {
  return Eigen::AngleAxisd(A.rotation().transpose() * B.rotation()).angle() * 180 / M_PI;
}

// A frame observing `n` points of the world with pixel noise `sigma_px` (x scale); every other point has depth.
struct PoseProblem {
  Map map;
  Frame frame;
  Eigen::Isometry3d T_cw_gt;
  std::vector<bool> planted_outlier;
  std::vector<bool> planted_depth_outlier;  ///< right pixel, depth of another surface
};

// depth_outlier_fraction: of the keypoints with depth, this fraction gets the depth of a surface 30%
// farther (a raw-Kinect pixel misregistered across a depth edge) while (u, v) stay correct.
void makePoseProblem(const Fixture& fx, int n, double outlier_fraction, PoseProblem* pp, std::mt19937& rng,
                     double depth_outlier_fraction = 0.0) {
  std::uniform_real_distribution<double> ux(-2, 2), uy(-1.5, 1.5), uz(1.0, 4.0), u01(0, 1);
  std::normal_distribution<double> noise(0, 0.5);
  std::uniform_int_distribution<int> oct(0, 3);
  pp->T_cw_gt = test::cameraPose({0.3, -0.1, 0.5}, 0.7, 0.1).inverse();
  const Eigen::Isometry3d T_wc = pp->T_cw_gt.inverse();
  const FrameCalibration& c = *fx.calib;
  std::vector<cv::KeyPoint> keys;
  std::vector<float> depth;
  std::vector<Eigen::Vector3d> world;
  while (static_cast<int>(keys.size()) < n) {
    const double pz = uz(rng), py = uy(rng), px = ux(rng);  // last first: see perturb()
    const Eigen::Vector3d Pc(px, py, pz);
    const double u = c.fx() * Pc.x() / Pc.z() + c.cx(), v = c.fy() * Pc.y() / Pc.z() + c.cy();
    if (u < 5 || v < 5 || u > 634 || v > 474) continue;
    const int o = oct(rng);
    const double s = c.scale_factors[o];
    const double nv = noise(rng), nu = noise(rng);  // last first: see perturb()
    cv::KeyPoint kp(static_cast<float>(u + s * nu), static_cast<float>(v + s * nv), 31 * s, 0, 0, o);
    const bool outlier = u01(rng) < outlier_fraction;
    if (outlier) {  // an unrelated pixel: far from the true projection
      kp.pt.x = static_cast<float>(std::fmod(u + 80 + 200 * u01(rng), 600.0) + 20);
      kp.pt.y = static_cast<float>(std::fmod(v + 60 + 150 * u01(rng), 440.0) + 20);
    }
    keys.push_back(kp);
    const bool has_depth = keys.size() % 2;
    const bool depth_outlier = depth_outlier_fraction > 0 && has_depth && !outlier && u01(rng) < depth_outlier_fraction;
    depth.push_back(has_depth ? static_cast<float>(Pc.z() * (depth_outlier ? 1.3 : 1 + 0.002 * noise(rng))) : -1.0f);
    pp->planted_depth_outlier.push_back(depth_outlier);
    world.push_back(T_wc * Pc);
    pp->planted_outlier.push_back(outlier);
  }
  pp->frame = Frame::fromKeypoints(0, 0.0, keys, cv::Mat::zeros(n, 32, CV_8U), depth, fx.calib);
  for (int i = 0; i < n; ++i) pp->frame.map_points[i] = pp->map.createMapPoint(world[i], nullptr);
}

TEST(PoseOptimization, RecoversPerturbedPose) {
  Fixture fx;
  std::mt19937 rng(1);
  PoseProblem pp;
  makePoseProblem(fx, 300, 0.0, &pp, rng);
  pp.frame.T_cam_world = perturb(pp.T_cw_gt, 4.0, 0.15, rng);
  ASSERT_GT(rotErrDeg(pp.frame.T_cam_world, pp.T_cw_gt), 3.0);
  const int inliers = optimizePose(pp.frame, OptimizerOptions{});
  EXPECT_GE(inliers, 280);  // chi2 95% bounds: ~5% of clean residuals fall outside
  EXPECT_LT(rotErrDeg(pp.frame.T_cam_world, pp.T_cw_gt), 0.05);
  EXPECT_LT((pp.frame.T_cam_world.translation() - pp.T_cw_gt.translation()).norm(), 0.003);
}

TEST(PoseOptimization, RejectsPlantedOutliers) {
  Fixture fx;
  std::mt19937 rng(2);
  PoseProblem pp;
  makePoseProblem(fx, 400, 0.25, &pp, rng);
  pp.frame.T_cam_world = perturb(pp.T_cw_gt, 2.0, 0.05, rng);
  optimizePose(pp.frame, OptimizerOptions{});
  int planted = 0, caught = 0, clean = 0, false_alarm = 0;
  for (size_t i = 0; i < pp.planted_outlier.size(); ++i) {
    if (pp.planted_outlier[i]) {
      ++planted;
      caught += pp.frame.outlier[i];
    } else {
      ++clean;
      false_alarm += pp.frame.outlier[i];
    }
  }
  ASSERT_GT(planted, 60);
  EXPECT_EQ(caught, planted);
  EXPECT_LT(false_alarm, 0.1 * clean);
  EXPECT_LT(rotErrDeg(pp.frame.T_cam_world, pp.T_cw_gt), 0.1);
  EXPECT_LT((pp.frame.T_cam_world.translation() - pp.T_cw_gt.translation()).norm(), 0.005);
}

// The analytic pose Jacobian (left perturbation) against central differences of the residual, for the
// three residual kinds: (u, v) only, ORB-SLAM's u_r, the disparity with a depth noise model.
TEST(PoseOptimization, AnalyticJacobianMatchesFiniteDifferences) {
  Fixture fx;
  std::mt19937 rng(4);
  PoseProblem pp;
  makePoseProblem(fx, 40, 0.0, &pp, rng);
  const Eigen::Isometry3d T = perturb(pp.T_cw_gt, 1.0, 0.03, rng);
  for (double k : {0.0, 0.003}) {
    OptimizerOptions opt;
    opt.depth_sigma_coeff = k;
    int checked_stereo = 0, checked_mono = 0;
    for (size_t i = 0; i < pp.frame.size(); ++i) {
      const detail::PoseObservation e = detail::makePoseObservation(*pp.frame.feat, i, opt);
      const Eigen::Vector3d X = pp.frame.map_points[i]->pos();
      Eigen::Vector3d r;
      Eigen::Matrix<double, 3, 6> J;
      const int dim = detail::poseResidual(e, X, T, &r, &J);
      ASSERT_GT(dim, 0);
      (dim == 3 ? checked_stereo : checked_mono)++;
      const double h = 1e-6;
      for (int c = 0; c < 6; ++c) {
        Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
        d(c) = h;
        Eigen::Vector3d rp, rm;
        detail::poseResidual(e, X, detail::leftPerturb(d, T), &rp, nullptr);
        detail::poseResidual(e, X, detail::leftPerturb(-d, T), &rm, nullptr);
        const Eigen::Vector3d fd = (rp - rm) / (2 * h);
        for (int row = 0; row < dim; ++row)
          EXPECT_NEAR(J(row, c), fd(row), 1e-4 * std::max(1.0, std::abs(fd(row))))
              << "obs " << i << " row " << row << " col " << c << " k " << k;
      }
    }
    EXPECT_GT(checked_stereo, 10);
    EXPECT_GT(checked_mono, 10);
  }
}

// The analytic Levenberg-Marquardt (default) and the Ceres solve of the same rounds reach the same pose and
// the same inlier set, with outliers, with and without the disparity residual.
TEST(PoseOptimization, AnalyticSolverMatchesCeres) {
  Fixture fx;
  for (double k : {0.0, 0.003}) {
    std::mt19937 rng(7);
    PoseProblem pp;
    makePoseProblem(fx, 400, 0.2, &pp, rng, 0.1);
    const Eigen::Isometry3d T0 = perturb(pp.T_cw_gt, 2.0, 0.05, rng);
    OptimizerOptions a, c;
    a.depth_sigma_coeff = c.depth_sigma_coeff = k;
    c.pose_solver_ceres = true;
    Frame fa = pp.frame, fc = pp.frame;
    fa.T_cam_world = fc.T_cam_world = T0;
    const int na = optimizePose(fa, a), nc = optimizePose(fc, c);
    EXPECT_LT(std::abs(na - nc), 3) << "k " << k;
    EXPECT_LT(rotErrDeg(fa.T_cam_world, fc.T_cam_world), 2e-3) << "k " << k;
    EXPECT_LT((fa.T_cam_world.translation() - fc.T_cam_world.translation()).norm(), 5e-5) << "k " << k;
    int differ = 0;
    for (size_t i = 0; i < fa.size(); ++i) differ += fa.outlier[i] != fc.outlier[i];
    EXPECT_LE(differ, 2) << "k " << k;
    EXPECT_LT(rotErrDeg(fa.T_cam_world, pp.T_cw_gt), 0.1) << "k " << k;
  }
}

// With a depth noise model (disparity residual), an observation whose depth is wrong but whose pixel is
// right is kept without its depth term; with depth_outliers_to_mono off it is rejected as a whole.
TEST(PoseOptimization, KeepsPixelOfObservationWithDepthOutlier) {
  for (bool to_mono : {true, false}) {
    SCOPED_TRACE(to_mono ? "depth outliers to mono" : "depth outliers rejected");
    Fixture fx;
    std::mt19937 rng(3);
    PoseProblem pp;
    makePoseProblem(fx, 400, 0.0, &pp, rng, 0.3);
    pp.frame.T_cam_world = perturb(pp.T_cw_gt, 2.0, 0.05, rng);
    OptimizerOptions opt;
    opt.depth_sigma_coeff = 0.0015;  // Kinect v1 random depth noise, sigma_z ~ 1.5e-3 z^2 (Khoshelham & Elberink 2012)
    opt.depth_outliers_to_mono = to_mono;
    const int inliers = optimizePose(pp.frame, opt);
    int planted = 0, kept = 0;
    for (size_t i = 0; i < pp.planted_depth_outlier.size(); ++i)
      if (pp.planted_depth_outlier[i]) {
        ++planted;
        kept += !pp.frame.outlier[i];
      }
    ASSERT_GT(planted, 40);
    // A 30% depth error is > 40 sigma of the depth term at every depth here: never an inlier with depth.
    if (to_mono) {
      EXPECT_GE(kept, 0.9 * planted);
      EXPECT_GE(inliers, 360);
    } else {
      EXPECT_EQ(kept, 0);
      EXPECT_LE(inliers, 400 - planted);
    }
    EXPECT_LT(rotErrDeg(pp.frame.T_cam_world, pp.T_cw_gt), 0.1);
    EXPECT_LT((pp.frame.T_cam_world.translation() - pp.T_cw_gt.translation()).norm(), 0.005);
  }
}

TEST(LocalBundleAdjustment, ReducesPoseAndPointError) {
  Fixture fx;
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0, 1);
  const FrameCalibration& c = *fx.calib;
  const int n_kf = 6, n_pts = 250;
  const double kNoise = 0.3;  // px
  // (The virtual right coordinate u_r = u - bf/d shares u's noise, as in ORB-SLAM, so the depth of a
  // point absorbs part of it: about z^2 / bf * sigma / sqrt(views) ~ 1-2 cm at 3 m. Hence point
  // errors are bounded relative to the start, pose errors absolutely.)
  std::vector<Eigen::Isometry3d> T_cw_gt;
  for (int k = 0; k < n_kf; ++k) T_cw_gt.push_back(test::cameraPose({0.15 * k, 0.02 * k, 0.05 * k}, 0.05 * k).inverse());
  std::vector<Eigen::Vector3d> pts;
  std::uniform_real_distribution<double> ux(-1.5, 2.0), uy(-1, 1), uz(2.0, 4.0);
  for (int i = 0; i < n_pts; ++i) {
    const double z = uz(rng), y = uy(rng), x = ux(rng);  // last first: see perturb()
    pts.emplace_back(x, y, z);
  }
  Map map;
  std::vector<KeyFrame*> kfs;
  std::vector<std::vector<int>> kp_of_point(n_kf, std::vector<int>(n_pts, -1));
  for (int k = 0; k < n_kf; ++k) {
    std::vector<cv::KeyPoint> keys;
    std::vector<float> depth;
    for (int i = 0; i < n_pts; ++i) {
      const Eigen::Vector3d Pc = T_cw_gt[k] * pts[i];
      const double u = c.fx() * Pc.x() / Pc.z() + c.cx(), v = c.fy() * Pc.y() / Pc.z() + c.cy();
      if (u < 1 || v < 1 || u > 638 || v > 478 || Pc.z() <= 0) continue;
      kp_of_point[k][i] = static_cast<int>(keys.size());
      const double nv = noise(rng), nu = noise(rng);  // last first: see perturb()
      keys.emplace_back(static_cast<float>(u + kNoise * nu), static_cast<float>(v + kNoise * nv), 31.f, 0.f, 0.f, 0);
      depth.push_back(i % 3 ? static_cast<float>(Pc.z()) : -1.0f);
    }
    Frame f = Frame::fromKeypoints(static_cast<uint64_t>(k), k * 0.1, keys,
                                   cv::Mat::zeros(static_cast<int>(keys.size()), 32, CV_8U), depth, fx.calib);
    // Keyframe 0 is the gauge; the others start perturbed.
    f.T_cam_world = k == 0 ? T_cw_gt[0] : perturb(T_cw_gt[k], 1.0, 0.03, rng);
    kfs.push_back(map.createKeyFrame(f));
  }
  std::vector<MapPoint*> mps;
  for (int i = 0; i < n_pts; ++i) {
    const double nz = noise(rng), ny = noise(rng), nx = noise(rng);  // last first: see perturb()
    const Eigen::Vector3d start = pts[i] + 0.03 * Eigen::Vector3d(nx, ny, nz);
    MapPoint* mp = map.createMapPoint(start, kfs[0]);
    for (int k = 0; k < n_kf; ++k) {
      if (kp_of_point[k][i] < 0) continue;
      mp->addObservation(kfs[k], static_cast<size_t>(kp_of_point[k][i]));
      kfs[k]->addMapPoint(mp, static_cast<size_t>(kp_of_point[k][i]));
    }
    mps.push_back(mp);
  }
  for (KeyFrame* kf : kfs) kf->updateConnections();
  for (MapPoint* mp : mps) mp->updateNormalAndDepth();
  auto poseErr = [&]() {
    double e = 0;
    for (int k = 1; k < n_kf; ++k) e += (kfs[k]->cameraCenter() - T_cw_gt[k].inverse().translation()).norm();
    return e / (n_kf - 1);
  };
  auto pointErr = [&]() {
    double e = 0;
    int n = 0;
    for (int i = 0; i < n_pts; ++i)
      if (!mps[i]->isBad()) {
        e += (mps[i]->pos() - pts[i]).norm();
        ++n;
      }
    return e / n;
  };
  const double pose_before = poseErr(), point_before = pointErr();
  auto changed = localBundleAdjustment(kfs.back(), &map, OptimizerOptions{}, nullptr);
  EXPECT_EQ(changed.size(), static_cast<size_t>(n_kf - 1));  // every keyframe but the fixed origin
  const double pose_after = poseErr(), point_after = pointErr();
  EXPECT_LT(pose_after, 0.1 * pose_before) << pose_before << " -> " << pose_after;
  EXPECT_LT(pose_after, 0.003);
  EXPECT_LT(point_after, 0.3 * point_before) << point_before << " -> " << point_after;
  EXPECT_LT(point_after, 0.02);
  EXPECT_EQ(kfs[0]->T_cam_world().matrix(), T_cw_gt[0].matrix());  // gauge untouched
}

TEST(Se3Ransac, RecoversTransformWithOutliers) {
  Fixture fx;
  const FrameCalibration& c = *fx.calib;
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> ux(-1.5, 1.5), uz(1.5, 4), u01(0, 1);
  Eigen::Isometry3d T12 = test::cameraPose({0.2, -0.05, 0.1}, 0.3, 0.05);
  std::vector<Eigen::Vector3d> p1, p2;
  std::vector<cv::Point2f> uv1, uv2;
  std::vector<bool> truth;
  while (p1.size() < 200) {
    const double p2z = uz(rng), p2y = ux(rng) * 0.7, p2x = ux(rng);  // last first: see perturb()
    const Eigen::Vector3d P2(p2x, p2y, p2z);
    Eigen::Vector3d P1 = T12 * P2;
    if (P1.z() <= 0.5) continue;
    const bool outlier = u01(rng) < 0.4;
    if (outlier) {
      const double p1z = uz(rng), p1y = ux(rng), p1x = ux(rng);  // last first: see perturb()
      P1 = Eigen::Vector3d(p1x, p1y, p1z);
    }
    p1.push_back(P1);
    p2.push_back(P2);
    uv1.emplace_back(static_cast<float>(c.fx() * P1.x() / P1.z() + c.cx()), static_cast<float>(c.fy() * P1.y() / P1.z() + c.cy()));
    uv2.emplace_back(static_cast<float>(c.fx() * P2.x() / P2.z() + c.cx()), static_cast<float>(c.fy() * P2.y() / P2.z() + c.cy()));
    truth.push_back(!outlier);
  }
  std::vector<float> s(p1.size(), 1.0f);
  std::mt19937_64 r(7);
  auto res = se3Ransac(p1, p2, uv1, uv2, s, s, c, 200, 20, &r);
  ASSERT_TRUE(res.ok);
  EXPECT_LT((res.T_1_2.matrix() - T12.matrix()).norm(), 1e-6);
  for (size_t i = 0; i < truth.size(); ++i) EXPECT_EQ(res.inlier[i], truth[i]) << i;
}

}  // namespace
}  // namespace geogs::orb
