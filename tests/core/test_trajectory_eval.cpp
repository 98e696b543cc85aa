#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <set>
#include <tuple>

#include "core/error.h"
#include "core/trajectory_eval.h"
#include "core/trajectory_io.h"

using namespace geogs;

namespace {

// associate.py written out literally (O(N*M) candidate list, sorted tuples, greedy removal), as an
// independent reference for the indexed implementation.
std::vector<std::pair<size_t, size_t>> referenceAssociate(const std::vector<double>& a, const std::vector<double>& b,
                                                          double max_dt, double offset) {
  std::vector<std::tuple<double, double, double, size_t, size_t>> cand;
  for (size_t i = 0; i < a.size(); ++i)
    for (size_t j = 0; j < b.size(); ++j)
      if (std::abs(a[i] - (b[j] + offset)) < max_dt) cand.emplace_back(std::abs(a[i] - (b[j] + offset)), a[i], b[j], i, j);
  std::sort(cand.begin(), cand.end());
  std::set<size_t> ua, ub;
  std::vector<std::pair<size_t, size_t>> m;
  for (const auto& c : cand) {
    const size_t i = std::get<3>(c), j = std::get<4>(c);
    if (ua.count(i) || ub.count(j)) continue;
    ua.insert(i);
    ub.insert(j);
    m.emplace_back(i, j);
  }
  std::sort(m.begin(), m.end(), [&](const auto& x, const auto& y) { return a[x.first] < a[y.first]; });
  return m;
}

// Normal draws as a vector / quaternion, the last coordinate first: a call's argument evaluation order is
// unspecified (GCC runs them right to left, clang left to right), so Vector3d(N(rng), N(rng), N(rng)) gave clang
// other fixtures than GCC (and a tolerance missed by 3 %); this order keeps GCC's.
Eigen::Vector3d normal3(std::normal_distribution<double>& N, std::mt19937& rng) {
  const double z = N(rng), y = N(rng), x = N(rng);
  return Eigen::Vector3d(x, y, z);
}
Eigen::Quaterniond normalQuaternion(std::normal_distribution<double>& N, std::mt19937& rng) {
  const double z = N(rng), y = N(rng), x = N(rng), w = N(rng);
  return Eigen::Quaterniond(w, x, y, z);
}

Eigen::Isometry3d randomPose(std::mt19937& rng, double t_sigma = 1.0) {
  std::normal_distribution<double> N(0, 1);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = normalQuaternion(N, rng).normalized().toRotationMatrix();
  T.translation() = t_sigma * normal3(N, rng);
  return T;
}

Trajectory randomWalk(std::mt19937& rng, int n, double dt) {
  Trajectory t;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  std::normal_distribution<double> N(0, 1);
  for (int i = 0; i < n; ++i) {
    Eigen::Isometry3d step = Eigen::Isometry3d::Identity();
    step.linear() = Eigen::AngleAxisd(0.02, normal3(N, rng).normalized()).toRotationMatrix();
    step.translation() = 0.01 * normal3(N, rng);
    T = T * step;
    t.push_back({i * dt, T});
  }
  return t;
}

}  // namespace

TEST(Associate, MatchesLiteralAssociatePy) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> U(0, 1);
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<double> a, b;
    double ta = 100, tb = 100.005;
    for (int i = 0; i < 200; ++i) a.push_back(ta += 0.01 + 0.03 * U(rng));  // irregular, ~30 Hz
    for (int i = 0; i < 150; ++i) b.push_back(tb += 0.02 + 0.03 * U(rng));
    // Exact ties exercise the (diff, a, b) tie-break order.
    b[10] = a[20] + 0.005;
    b[11] = a[21] + 0.005;
    const double offset = trial % 2 ? 0.003 : 0.0;
    const auto got = associateTimestamps(a, b, 0.02, offset);
    const auto want = referenceAssociate(a, b, 0.02, offset);
    ASSERT_EQ(got, want) << "trial " << trial;
    std::set<size_t> used;
    for (const auto& m : got) {
      EXPECT_LT(std::abs(a[m.first] - (b[m.second] + offset)), 0.02);
      EXPECT_TRUE(used.insert(m.second).second);
    }
  }
  EXPECT_THROW(associateTimestamps({1.0}, {1.0}, 0.0), InputError);
}

TEST(PosesAtTimestamps, EachFrameTakesTheSampleAssociatedWithItsOwnTimestamp) {
  // Samples at 30 Hz stamped with 6 decimals (as trajectory files store them), one frame missing, one sample far off.
  Trajectory poses;
  for (int i = 0; i < 10; ++i) {
    if (i == 4) continue;
    StampedPose p;
    p.timestamp = std::round(i / 30.0 * 1e6) / 1e6;
    p.T_world_cam = Eigen::Translation3d(i, 2.0 * i, 0) * Eigen::AngleAxisd(0.1 * i, Eigen::Vector3d::UnitZ());
    poses.push_back(p);
  }
  std::vector<double> frames;
  for (int i = 0; i < 10; ++i) frames.push_back(i / 30.0);
  frames.push_back(5.0);  // no sample near it
  const auto got = posesAtTimestamps(poses, frames, 1e-3);
  ASSERT_EQ(got.size(), frames.size());
  for (int i = 0; i < 10; ++i) {
    if (i == 4) {
      EXPECT_FALSE(got[i].has_value()) << "frame 4 has no sample within 1 ms (its neighbours are 33 ms away)";
      continue;
    }
    ASSERT_TRUE(got[i].has_value()) << i;
    EXPECT_DOUBLE_EQ(got[i]->translation().x(), i);
    EXPECT_DOUBLE_EQ(got[i]->translation().y(), 2.0 * i);
  }
  EXPECT_FALSE(got[10].has_value());
  EXPECT_TRUE(posesAtTimestamps({}, frames, 1e-3)[0] == std::nullopt);
}

TEST(Align, RecoversRigidAndSimilarityTransformsLikeEigenUmeyama) {
  std::mt19937 rng(11);
  std::normal_distribution<double> N(0, 1);
  Eigen::Matrix3Xd src(3, 40);
  for (int i = 0; i < 40; ++i) src.col(i) = normal3(N, rng);
  const Eigen::Isometry3d T = randomPose(rng, 3.0);
  const double s = 1.7;
  const Eigen::Matrix3Xd dst_rigid = (T.linear() * src).colwise() + T.translation();
  const Eigen::Matrix3Xd dst_sim = ((s * T.linear()) * src).colwise() + T.translation();
  const Alignment r = alignPoints(src, dst_rigid, false);
  EXPECT_LT((r.R - T.linear()).norm(), 1e-10);
  EXPECT_LT((r.t - T.translation()).norm(), 1e-10);
  EXPECT_DOUBLE_EQ(r.scale, 1.0);
  const Alignment a = alignPoints(src, dst_sim, true);
  EXPECT_NEAR(a.scale, s, 1e-10);
  EXPECT_LT((a.R - T.linear()).norm(), 1e-10);
  // Noisy data: compare with Eigen's independent implementation.
  Eigen::Matrix3Xd noisy = dst_sim;
  for (int i = 0; i < noisy.cols(); ++i) noisy.col(i) += 0.05 * normal3(N, rng);
  for (bool with_scale : {false, true}) {
    const Alignment mine = alignPoints(src, noisy, with_scale);
    const Eigen::Matrix4d ref = Eigen::umeyama(src, noisy, with_scale);
    Eigen::Matrix4d got = Eigen::Matrix4d::Identity();
    got.topLeftCorner<3, 3>() = mine.scale * mine.R;
    got.topRightCorner<3, 1>() = mine.t;
    EXPECT_LT((got - ref).cwiseAbs().maxCoeff(), 1e-9) << "with_scale " << with_scale;
    EXPECT_GT(mine.R.determinant(), 0.0);
  }
  EXPECT_THROW(alignPoints(src.leftCols(2), dst_rigid.leftCols(2), false), InputError);
}

TEST(Ate, ReproducesTumBenchmarkOnFreiburg1Xyz) {
  const std::string root = std::string(GEOGS_SHARED_DATA) + "/trajectories/";
  if (!std::filesystem::exists(root + "freiburg1_xyz-groundtruth.txt")) GTEST_SKIP() << "no shared data";
  const Trajectory gt = readTumTrajectory(root + "freiburg1_xyz-groundtruth.txt");
  const Trajectory est = readTumTrajectory(root + "freiburg1_xyz-rgbdslam.txt");
  const TrajectoryEvalResult r = evaluateTrajectory(gt, est);
  // evaluate_ate.py (rigid, max_difference 0.02): "compared_pose_pairs 786 pairs",
  // "absolute_translational_error.rmse 0.013473 m".
  EXPECT_EQ(r.matches.size(), 786u);
  EXPECT_NEAR(r.ate.rmse, 0.013473, 1e-6);
  EXPECT_DOUBLE_EQ(r.alignment.scale, 1.0);
  // With Sim(3) the error can only decrease (one more degree of freedom).
  TrajectoryEvalOptions sim;
  sim.sim3 = true;
  const TrajectoryEvalResult rs = evaluateTrajectory(gt, est, sim);
  EXPECT_LE(rs.ate.rmse, r.ate.rmse + 1e-12);
  EXPECT_NE(rs.alignment.scale, 1.0);
}

TEST(Ate, ZeroForTransformedCopyAndInvariantToEstimateFrame) {
  std::mt19937 rng(5);
  const Trajectory gt = randomWalk(rng, 300, 0.033);
  const Eigen::Isometry3d G = randomPose(rng, 2.0);
  Trajectory est = gt;
  for (auto& p : est) p.T_world_cam = G * p.T_world_cam;  // same motion, other world frame
  const TrajectoryEvalResult r = evaluateTrajectory(gt, est);
  EXPECT_EQ(r.matches.size(), 300u);
  EXPECT_LT(r.ate.rmse, 1e-9);
  EXPECT_LT(r.rpe_trans.rmse, 1e-9);
  EXPECT_LT(r.rpe_rot_deg.rmse, 1e-5);
  // Noise on EST: the value must not depend on EST's world frame.
  std::normal_distribution<double> N(0, 0.01);
  Trajectory noisy = gt;
  for (auto& p : noisy) p.T_world_cam.translation() += normal3(N, rng);
  Trajectory moved = noisy;
  for (auto& p : moved) p.T_world_cam = G * p.T_world_cam;
  const double a = evaluateTrajectory(gt, noisy).ate.rmse, b = evaluateTrajectory(gt, moved).ate.rmse;
  EXPECT_GT(a, 0.005);
  EXPECT_NEAR(a, b, 1e-9);
  // Scaled estimate: rigid ATE > 0, Sim(3) ATE 0 and scale recovered.
  Trajectory scaled = gt;
  for (auto& p : scaled) p.T_world_cam.translation() *= 0.5;
  TrajectoryEvalOptions sim;
  sim.sim3 = true;
  const TrajectoryEvalResult rs = evaluateTrajectory(gt, scaled, sim);
  EXPECT_LT(rs.ate.rmse, 1e-9);
  EXPECT_NEAR(rs.alignment.scale, 2.0, 1e-9);
  EXPECT_LT(rs.rpe_trans.rmse, 1e-9);  // relative translations rescaled by the alignment scale
  EXPECT_GT(evaluateTrajectory(gt, scaled).ate.rmse, 1e-3);
}

TEST(Rpe, ClosedFormTranslationAndRotationDrift) {
  // GT: 1 m/s along x, no rotation. EST: 1.1 m/s -> over 1 s the relative translation is off by 0.1 m.
  Trajectory gt, est;
  for (int i = 0; i < 91; ++i) {
    const double t = i / 30.0;
    StampedPose g{t, Eigen::Isometry3d::Identity()}, e{t, Eigen::Isometry3d::Identity()};
    g.T_world_cam.translation() = Eigen::Vector3d(t, 0, 0);
    e.T_world_cam.translation() = Eigen::Vector3d(1.1 * t, 0, 0);
    gt.push_back(g);
    est.push_back(e);
  }
  TrajectoryEvalResult r = evaluateTrajectory(gt, est);
  ASSERT_EQ(r.rpe_trans.count, 61u);  // pairs (i, i+30) for i = 0..60
  EXPECT_NEAR(r.rpe_trans.rmse, 0.1, 1e-9);
  EXPECT_NEAR(r.rpe_trans.min, 0.1, 1e-9);
  EXPECT_NEAR(r.rpe_trans.max, 0.1, 1e-9);
  EXPECT_NEAR(r.rpe_rot_deg.rmse, 0.0, 1e-9);
  // Per frame: 0.1 / 30 m.
  TrajectoryEvalOptions frames;
  frames.rpe_delta = 1;
  frames.rpe_delta_in_frames = true;
  r = evaluateTrajectory(gt, est, frames);
  EXPECT_EQ(r.rpe_trans.count, 90u);
  EXPECT_NEAR(r.rpe_trans.mean, 0.1 / 30.0, 1e-9);

  // Rotation: GT turns 10 deg/s about z, EST 12 deg/s (positions fixed... but ATE needs 3
  // non-collinear points for the alignment, so put positions on a circle shared by both).
  Trajectory g2, e2;
  for (int i = 0; i < 61; ++i) {
    const double t = i / 30.0;
    StampedPose g{t, Eigen::Isometry3d::Identity()}, e{t, Eigen::Isometry3d::Identity()};
    const Eigen::Vector3d pos(std::cos(t), std::sin(t), 0.1 * t);
    g.T_world_cam.linear() = Eigen::AngleAxisd(10.0 * M_PI / 180 * t, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    e.T_world_cam.linear() = Eigen::AngleAxisd(12.0 * M_PI / 180 * t, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    g.T_world_cam.translation() = pos;
    e.T_world_cam.translation() = pos;
    g2.push_back(g);
    e2.push_back(e);
  }
  r = evaluateTrajectory(g2, e2);
  EXPECT_LT(r.ate.rmse, 1e-12);
  EXPECT_NEAR(r.rpe_rot_deg.mean, 2.0, 1e-6);
  EXPECT_NEAR(r.rpe_rot_deg.max, 2.0, 1e-6);
}

TEST(TrajectoryEval, StatsInterpolationAndOptionChecks) {
  const ErrorStats s = computeStats({3, 1, 2, 4});
  EXPECT_DOUBLE_EQ(s.median, 2.5);
  EXPECT_DOUBLE_EQ(s.mean, 2.5);
  EXPECT_DOUBLE_EQ(s.rmse, std::sqrt(7.5));
  EXPECT_DOUBLE_EQ(s.stddev, std::sqrt(1.25));
  EXPECT_DOUBLE_EQ(computeStats({5, 1, 3}).median, 3.0);

  Trajectory t;
  Eigen::Isometry3d a = Eigen::Isometry3d::Identity(), b = Eigen::Isometry3d::Identity();
  b.linear() = Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitY()).toRotationMatrix();
  b.translation() = Eigen::Vector3d(1, 2, 3);
  t.push_back({10.0, a});
  t.push_back({10.01, b});
  Eigen::Isometry3d m;
  ASSERT_TRUE(interpolatePose(t, 10.0025, 0.02, &m));
  EXPECT_LT((m.translation() - Eigen::Vector3d(0.25, 0.5, 0.75)).norm(), 1e-9);
  EXPECT_NEAR(Eigen::AngleAxisd(m.linear()).angle(), 0.1, 1e-9);
  EXPECT_FALSE(interpolatePose(t, 9.0, 0.02, &m));
  EXPECT_FALSE(interpolatePose(t, 10.02, 0.02, &m));

  TrajectoryEvalOptions bad;
  bad.max_dt = 0;
  try {
    bad.Check();
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("max_dt"), std::string::npos);
  }
  TrajectoryEvalOptions frac;
  frac.rpe_delta_in_frames = true;
  frac.rpe_delta = 1.5;
  EXPECT_THROW(frac.Check(), InputError);
  // Too few associated pairs is an error, not a NaN.
  Trajectory far = t;
  for (auto& p : far) p.timestamp += 100;
  EXPECT_THROW(evaluateTrajectory(t, far), InputError);
}

TEST(TrajectoryEval, KeyframeCorrectionsMoveEachPoseByItsNearestKeyframes) {
  auto pose = [](double angle, const Eigen::Vector3d& t) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(angle, Eigen::Vector3d(0.2, 1.0, -0.3).normalized()).toRotationMatrix();
    T.translation() = t;
    return T;
  };
  Trajectory frames;
  for (int i = 0; i < 7; ++i) frames.push_back({1.0 + 0.25 * i, pose(0.05 * i, Eigen::Vector3d(0.1 * i, 0, 0.02 * i))});
  // Keyframes at frames 1 and 5 (given out of order); frame 3 is as near to both (exactly, in binary) and takes
  // the earlier.
  const Eigen::Isometry3d W1 = pose(0.02, Eigen::Vector3d(0.01, -0.02, 0.0));
  const Eigen::Isometry3d W5 = pose(-0.03, Eigen::Vector3d(0.0, 0.01, 0.03));
  const Trajectory out = applyKeyframeCorrections(frames, {{2.25, W5}, {1.25, W1}});
  ASSERT_EQ(out.size(), frames.size());
  for (size_t i = 0; i < frames.size(); ++i) {
    const Eigen::Isometry3d& W = i <= 3 ? W1 : W5;
    EXPECT_EQ(out[i].timestamp, frames[i].timestamp);
    // T_cam_world' = T_cam_world W: what the mapper renders a keyframe at, and a frame keeps its pose relative
    // to its keyframe (T_i' T_k'^-1 = T_i T_k^-1).
    EXPECT_TRUE(out[i].T_world_cam.inverse().isApprox(frames[i].T_world_cam.inverse() * W, 1e-12)) << i;
  }
  const size_t k = 1;
  const Eigen::Isometry3d rel_before = frames[0].T_world_cam.inverse() * frames[k].T_world_cam;
  const Eigen::Isometry3d rel_after = out[0].T_world_cam.inverse() * out[k].T_world_cam;
  EXPECT_TRUE(rel_after.isApprox(rel_before, 1e-12));
  // No corrections: unchanged, bit for bit.
  const Trajectory same = applyKeyframeCorrections(frames, {});
  for (size_t i = 0; i < frames.size(); ++i) EXPECT_TRUE(same[i].T_world_cam.isApprox(frames[i].T_world_cam, 0));
}
