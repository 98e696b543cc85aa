// Trajectory evaluation as in the TUM RGB-D benchmark (Sturm et al., IROS 2012):
//  - association of two timestamp lists (the benchmark's associate.py),
//  - absolute trajectory error (ATE) after a least-squares rigid or similarity alignment
//    (Horn 1987 / Umeyama 1991; evaluate_ate.py),
//  - relative pose error (RPE) over a fixed time or frame interval (Sturm et al. Eq. 1-2).
#pragma once

#include <Eigen/Geometry>
#include <cstddef>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/trajectory_io.h"

namespace geogs {

/// Greedy nearest-timestamp association, exactly as associate.py: every pair (a, b) with
/// |a - (b + offset)| < max_dt is a candidate; candidates are taken in increasing |dt| (ties by a,
/// then b) and each timestamp is used at most once. Result: index pairs (i into first, j into
/// second), sorted by first timestamp.
std::vector<std::pair<size_t, size_t>> associateTimestamps(const std::vector<double>& first,
                                                           const std::vector<double>& second, double max_dt,
                                                           double offset = 0.0);

/// The pose of `poses` at each of `timestamps` by associateTimestamps(timestamps, poses' timestamps, max_dt): one pose
/// at most per timestamp and per sample, nullopt where none is within max_dt. Mapping only from a given trajectory
/// (--poses) reads each frame's pose this way; a run's own trajectory files stamp every frame with its own timestamp.
std::vector<std::optional<Eigen::Isometry3d>> posesAtTimestamps(const Trajectory& poses,
                                                                const std::vector<double>& timestamps, double max_dt);

/// Least-squares alignment dst ~= s * R * src + t of corresponding 3D points (columns).
struct Alignment {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  double scale = 1.0;
  /// Applies the alignment to a point.
  Eigen::Vector3d apply(const Eigen::Vector3d& p) const { return scale * (R * p) + t; }
};
/// Umeyama (1991) closed form; with_scale=false is Horn's rigid solution (the one evaluate_ate.py
/// computes). Needs >= 3 non-collinear points for a unique rotation; throws InputError on fewer than
/// 3 points or non-finite input.
Alignment alignPoints(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst, bool with_scale);

struct ErrorStats {
  size_t count = 0;
  double rmse = 0, mean = 0, median = 0, stddev = 0, min = 0, max = 0;
};
/// Statistics of non-negative errors (stddev is the population std, as numpy.std).
ErrorStats computeStats(std::vector<double> errors);

struct TrajectoryEvalOptions {
  double max_dt = 0.02;   ///< association threshold (s), evaluate_ate.py's --max_difference default
  double offset = 0.0;    ///< time offset added to EST timestamps (s), evaluate_ate.py's --offset
  bool sim3 = false;      ///< align with scale (monocular); false = rigid (RGB-D), as the benchmark
  double rpe_delta = 1.0; ///< RPE interval: seconds (rpe_delta_in_frames=false) or frames
  bool rpe_delta_in_frames = false;
  void Check() const;
};

struct TrajectoryEvalResult {
  std::vector<std::pair<size_t, size_t>> matches;  ///< (gt index, est index)
  Alignment alignment;                             ///< maps EST positions onto GT
  ErrorStats ate;                                  ///< translational ATE (m)
  std::vector<double> ate_errors;                  ///< per match, in match order
  ErrorStats rpe_trans;                            ///< RPE translation (m per interval)
  ErrorStats rpe_rot_deg;                          ///< RPE rotation (degrees per interval)
  double gt_length_m = 0;                          ///< path length of the matched GT poses
};

/// ATE and RPE of EST against GT. Throws InputError when fewer than 3 pairs associate.
/// ATE: e_i = || gt_i - (s R est_i + t) || (evaluate_ate.py). RPE over matched pairs (i, j) with
/// t_j - t_i closest to delta (or j = i + delta frames): E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j),
/// translational error ||trans(E)|| and rotational error angle(E); with sim3 the EST relative
/// translations are multiplied by the alignment scale first.
TrajectoryEvalResult evaluateTrajectory(const Trajectory& gt, const Trajectory& est,
                                        const TrajectoryEvalOptions& options = {});

/// Interpolated pose at time t (linear translation, slerp rotation) between the two samples around t,
/// if both exist and each is within max_gap seconds of t; otherwise returns false.
bool interpolatePose(const Trajectory& traj, double t, double max_gap, Eigen::Isometry3d* T_world_cam);

/// A keyframe's pose correction as a motion of the world: the keyframe is at T_cam_world * W (the mapper's
/// optimization.pose_refinement, GaussianMapper::poseCorrections).
struct KeyframeCorrection {
  double timestamp = 0.0;
  Eigen::Isometry3d W = Eigen::Isometry3d::Identity();
};
/// Every pose moved by the correction of the keyframe nearest to it in time (a tie takes the earlier one):
/// T_cam_world' = T_cam_world * W_k, i.e. T_world_cam' = W_k^-1 * T_world_cam. A keyframe's own pose gets
/// exactly its correction; a frame between keyframes keeps its pose relative to its nearest one. No
/// corrections: the poses unchanged.
Trajectory applyKeyframeCorrections(const Trajectory& poses, std::vector<KeyframeCorrection> corrections);

}  // namespace geogs
