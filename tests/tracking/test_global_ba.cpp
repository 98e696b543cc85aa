// Global bundle adjustment after a loop correction (ORB-SLAM's RunGlobalBundleAdjustment): a closed
// circle of keyframes with a planted drift that grows along the path, and the merge of keyframes and
// points created while the BA ran.
#include <gtest/gtest.h>

#include <random>

#include "core/error.h"
#include "orb_slam3/map.h"
#include "orb_slam3/optimizer.h"
#include "synthetic_room.h"

namespace geogs::orb {
namespace {

/// Keyframes on a closed circle (radius 1 m, looking outward) observing points on a cylinder (radius
/// 3.5 m). Estimated keyframe k carries the drift Drift_k (a rotation about the vertical of k * drift_deg
/// and a translation of k * drift_step, applied in the world frame: the error dead reckoning
/// accumulates); each point is initialised from its first observer's drifted pose, so consecutive
/// keyframes agree and only the loop (the last keyframes see the first ones' points) reveals the drift.
struct DriftedLoop {
  OrbExtractor extractor{OrbExtractorOptions{}};
  std::shared_ptr<FrameCalibration> calib =
      FrameCalibration::create(test::testIntrinsics(), 0.08 * 525.0, 3.2, extractor);
  Map map;
  std::vector<Eigen::Isometry3d> T_wc_gt;
  std::vector<Eigen::Vector3d> pts;
  std::vector<KeyFrame*> kfs;
  std::vector<MapPoint*> mps;  ///< per true point (null if unseen)

  Eigen::Isometry3d drift(int k, double drift_deg, const Eigen::Vector3d& drift_step) const {
    Eigen::Isometry3d D = Eigen::Isometry3d::Identity();
    D.linear() = Eigen::AngleAxisd(k * drift_deg * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
    D.translation() = k * drift_step;
    return D;
  }

  /// A keyframe at true pose T_wc observing every visible true point (pixel noise kNoisePx, exact depth
  /// on two points of three); returns the keypoint index of each true point (-1: not seen).
  KeyFrame* makeKeyFrame(int k, const Eigen::Isometry3d& T_wc, const Eigen::Isometry3d& T_wc_est,
                         std::vector<int>* kp_of_point, std::mt19937& rng) {
    constexpr double kNoisePx = 0.3;
    std::normal_distribution<double> noise(0, 1);
    const FrameCalibration& c = *calib;
    const Eigen::Isometry3d T_cw = T_wc.inverse();
    std::vector<cv::KeyPoint> keys;
    std::vector<float> depth;
    kp_of_point->assign(pts.size(), -1);
    for (size_t i = 0; i < pts.size(); ++i) {
      const Eigen::Vector3d Pc = T_cw * pts[i];
      if (Pc.z() <= 0.1) continue;
      const double u = c.fx() * Pc.x() / Pc.z() + c.cx(), v = c.fy() * Pc.y() / Pc.z() + c.cy();
      if (u < 1 || v < 1 || u > 638 || v > 478) continue;
      (*kp_of_point)[i] = static_cast<int>(keys.size());
      // Named draws, the second coordinate first: argument evaluation order is unspecified (GCC right to left,
      // clang left to right), and the one-call form gave clang other fixtures than GCC; this order keeps GCC's.
      const double nv = noise(rng), nu = noise(rng);
      keys.emplace_back(static_cast<float>(u + kNoisePx * nu), static_cast<float>(v + kNoisePx * nv), 31.f, 0.f, 0.f, 0);
      depth.push_back(i % 3 ? static_cast<float>(Pc.z()) : -1.0f);
    }
    Frame f = Frame::fromKeypoints(static_cast<uint64_t>(k), k * 0.1, keys,
                                   cv::Mat::zeros(static_cast<int>(keys.size()), 32, CV_8U), depth, calib);
    f.T_cam_world = T_wc_est.inverse();
    return map.createKeyFrame(f);
  }

  DriftedLoop(int n_kf, double drift_deg, const Eigen::Vector3d& drift_step) {
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> uphi(0, 2 * M_PI), uy(-1.2, 1.2);
    for (int i = 0; i < 1500; ++i) {
      const double phi = uphi(rng);
      pts.emplace_back(3.5 * std::sin(phi), uy(rng), 3.5 * std::cos(phi));
    }
    T_wc_gt = test::circlePath(n_kf, 1.0, 1.0);
    mps.assign(pts.size(), nullptr);
    for (int k = 0; k < n_kf; ++k) {
      const Eigen::Isometry3d T_wc_est = drift(k, drift_deg, drift_step) * T_wc_gt[k];
      std::vector<int> kp;
      KeyFrame* kf = makeKeyFrame(k, T_wc_gt[k], T_wc_est, &kp, rng);
      for (size_t i = 0; i < pts.size(); ++i) {
        if (kp[i] < 0) continue;
        if (!mps[i]) {  // first observer: the point is where the drifted keyframe believes it is
          const Eigen::Vector3d p_est = T_wc_est * (T_wc_gt[k].inverse() * pts[i]);
          mps[i] = map.createMapPoint(p_est, kf);
        }
        mps[i]->addObservation(kf, static_cast<size_t>(kp[i]));
        kf->addMapPoint(mps[i], static_cast<size_t>(kp[i]));
      }
      kfs.push_back(kf);
    }
    for (KeyFrame* kf : kfs) kf->updateConnections();
    for (MapPoint* mp : mps)
      if (mp) mp->updateNormalAndDepth();
  }

  double meanCenterError() const {
    double e = 0;
    for (size_t k = 1; k < kfs.size(); ++k) e += (kfs[k]->cameraCenter() - T_wc_gt[k].translation()).norm();
    return e / static_cast<double>(kfs.size() - 1);
  }
  double meanPointError() const {
    double e = 0;
    int n = 0;
    for (size_t i = 0; i < pts.size(); ++i)
      if (mps[i] && !mps[i]->isBad()) {
        e += (mps[i]->pos() - pts[i]).norm();
        ++n;
      }
    return e / n;
  }
};

const Eigen::Vector3d kDriftStep(0.004, 0.001, -0.003);  // 5 mm per keyframe: 7.5 cm after 15
constexpr double kDriftDeg = 0.1;                         // 1.5 degrees after 15 keyframes

TEST(GlobalBundleAdjustment, RemovesPlantedLoopDrift) {
  // Reference: the same observations (same noise) without drift. Its global BA optimum is the noise
  // floor (~7 mm mean camera error here: depth through u_r is weak at 3.5 m); the drifted problem must
  // reach the same optimum.
  DriftedLoop ref(16, 0.0, Eigen::Vector3d::Zero());
  GlobalBAResult r_ref = globalBundleAdjustment(&ref.map, OptimizerOptions{}, nullptr);
  ASSERT_TRUE(r_ref.ok);
  applyGlobalBundleAdjustment(&ref.map, r_ref);

  DriftedLoop loop(16, kDriftDeg, kDriftStep);
  // The loop is closed in the data: the last keyframe shares points with the origin.
  ASSERT_GT(loop.kfs.back()->weight(loop.kfs.front()), 30);
  const double pose_before = loop.meanCenterError(), point_before = loop.meanPointError();
  ASSERT_GT(pose_before, 0.03);
  const Eigen::Matrix4d T_origin = loop.kfs[0]->T_cam_world().matrix();
  GlobalBAResult r = globalBundleAdjustment(&loop.map, OptimizerOptions{}, nullptr);
  ASSERT_TRUE(r.ok);
  EXPECT_EQ(r.T_cam_world.size(), loop.kfs.size());
  EXPECT_LT(r.final_cost, 0.01 * r.initial_cost);
  EXPECT_NEAR(r.final_cost, r_ref.final_cost, 1e-3 * r_ref.final_cost);  // the same optimum
  // The solution is not in the map until merged.
  EXPECT_NEAR(loop.meanCenterError(), pose_before, 1e-12);
  const int epoch = loop.map.big_change.load();
  const auto changed = applyGlobalBundleAdjustment(&loop.map, r);
  EXPECT_EQ(changed.size(), loop.kfs.size());
  EXPECT_EQ(loop.map.big_change.load(), epoch + 1);
  for (size_t k = 0; k < loop.kfs.size(); ++k)
    EXPECT_LT((loop.kfs[k]->cameraCenter() - ref.kfs[k]->cameraCenter()).norm(), 1e-3) << "keyframe " << k;
  const double pose_after = loop.meanCenterError(), point_after = loop.meanPointError();
  EXPECT_LT(pose_after, 0.25 * pose_before) << pose_before << " -> " << pose_after;
  // Points keep a depth error of about z^2 / bf * sigma_px / sqrt(views) ~ 1-2 cm at 3.5-4.5 m (the
  // u_r residual shares u's pixel noise, ORB-SLAM's model), so they are bounded relative to the drift.
  EXPECT_LT(point_after, 0.5 * point_before) << point_before << " -> " << point_after;
  EXPECT_EQ(loop.kfs[0]->T_cam_world().matrix(), T_origin);  // gauge untouched
}

// Keyframes and points created while the BA ran follow their spanning-tree parent / reference
// keyframe rigidly (ORB-SLAM's merge).
TEST(GlobalBundleAdjustment, MergeCorrectsKeyFramesCreatedDuringTheSolve) {
  DriftedLoop loop(16, kDriftDeg, kDriftStep);
  GlobalBAResult r = globalBundleAdjustment(&loop.map, OptimizerOptions{}, nullptr);
  ASSERT_TRUE(r.ok);
  // A new keyframe next to the last one (with the last one's drift), observing its points, and a new point.
  std::mt19937 rng(5);
  const Eigen::Isometry3d T_wc_true = loop.T_wc_gt.back() * test::cameraPose({0.05, 0, 0.02}, 0.05);
  const Eigen::Isometry3d T_wc_est = loop.drift(16, kDriftDeg, kDriftStep) * T_wc_true;
  std::vector<int> kp;
  KeyFrame* kf_new = loop.makeKeyFrame(16, T_wc_true, T_wc_est, &kp, rng);
  for (size_t i = 0; i < loop.pts.size(); ++i)
    if (kp[i] >= 0 && loop.mps[i]) {
      loop.mps[i]->addObservation(kf_new, static_cast<size_t>(kp[i]));
      kf_new->addMapPoint(loop.mps[i], static_cast<size_t>(kp[i]));
    }
  kf_new->updateConnections();
  KeyFrame* parent = kf_new->parent();
  ASSERT_NE(parent, nullptr);
  ASSERT_TRUE(r.T_cam_world.count(parent));
  const Eigen::Vector3d p_in_new_cam(0.1, -0.2, 2.0);
  MapPoint* mp_new = loop.map.createMapPoint(kf_new->T_world_cam() * p_in_new_cam, kf_new);
  const Eigen::Isometry3d T_new_parent = kf_new->T_cam_world() * parent->T_world_cam();
  const double err_before = (kf_new->cameraCenter() - T_wc_true.translation()).norm();

  const auto changed = applyGlobalBundleAdjustment(&loop.map, r);
  EXPECT_EQ(changed.size(), loop.kfs.size() + 1);
  const Eigen::Isometry3d T_new_parent_after = kf_new->T_cam_world() * parent->T_world_cam();
  EXPECT_LT((T_new_parent_after.matrix() - T_new_parent.matrix()).norm(), 1e-9);
  EXPECT_LT((kf_new->T_cam_world() * mp_new->pos() - p_in_new_cam).norm(), 1e-9);
  const double err_after = (kf_new->cameraCenter() - T_wc_true.translation()).norm();
  EXPECT_LT(err_after, 0.2 * err_before) << err_before << " -> " << err_after;
}

TEST(GlobalBundleAdjustment, AbortAndStaleSolutionsAreNotMerged) {
  DriftedLoop loop(16, kDriftDeg, kDriftStep);
  std::atomic<bool> abort{true};
  EXPECT_FALSE(globalBundleAdjustment(&loop.map, OptimizerOptions{}, &abort).ok);
  GlobalBAResult r = globalBundleAdjustment(&loop.map, OptimizerOptions{}, nullptr);
  ASSERT_TRUE(r.ok);
  const double before = loop.meanCenterError();
  loop.map.big_change++;  // a newer loop correction happened meanwhile
  EXPECT_TRUE(applyGlobalBundleAdjustment(&loop.map, r).empty());
  EXPECT_EQ(loop.meanCenterError(), before);
}

TEST(GlobalBundleAdjustment, OptionsCheckNamesTheField) {
  OptimizerOptions o;
  o.global_ba_iterations = 0;
  try {
    o.Check();
    FAIL() << "no error";
  } catch (const geogs::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("global_ba_iterations"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace geogs::orb
