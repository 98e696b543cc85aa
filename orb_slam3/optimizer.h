// Non-linear least squares with Ceres (ORB-SLAM's g2o problems, re-expressed):
//  * pose-only optimisation of a frame against fixed map points (Huber, 4 rounds of chi2 outlier
//    classification with 5.991 for 2-dof monocular and 7.815 for 3-dof RGB-D residuals);
//  * local bundle adjustment (sparse Schur) over a keyframe's covisible window;
//  * essential-graph pose optimisation after a loop correction.
// RGB-D residuals are (u, v) plus the depth term: ORB-SLAM's u_r = u - bf / z, or (default) the
// disparity bf / z weighted by the depth sensor's noise model.
#pragma once

#include <Eigen/Geometry>
#include <atomic>
#include <map>
#include <set>
#include <vector>

#include "orb_slam3/dense_depth.h"
#include "orb_slam3/frame.h"
#include "orb_slam3/map.h"
#include "orb_slam3/pose_params.h"

namespace geogs::orb {

struct OptimizerOptions {
  double chi2_mono = 5.991;    ///< chi2(2 dof) 95%: outlier bound for (u, v) residuals (in sigma units)
  double chi2_stereo = 7.815;  ///< chi2(3 dof) 95%: outlier bound for (u, v, u_r) residuals
  /// RGB-D depth noise sigma_z = k z^2 (1/m). > 0: the third residual of an observation with depth
  /// is its disparity u - u_r = bf / z with sigma = bf k. 0 (ORB-SLAM3): the u_r residual, whose sigma
  /// is the keypoint's (1 px x scale, i.e. ~20 cm of depth at 3 m) and which shares u's noise: robust
  /// to depth misregistered from colour (raw Kinect: on 7-Scenes k = 0 gives 2.8 cm ATE, k = 0.003
  /// 3.1 cm), but it under-uses exact depth (synthetic arc: 7.7 mm with k = 0, 2.5 mm with k = 0.003).
  /// The tracker takes it from the camera file's RGBD.DepthNoiseCoeff when that key is present.
  double depth_sigma_coeff = 0.0;
  /// With the disparity residual (depth_sigma_coeff > 0): an observation whose depth term fails the
  /// chi2 bound while its (u, v) passes the 2-dof bound is kept without its depth (instead of being
  /// rejected as a whole). A depth noise model tight enough for the sensor's random noise
  /// (Kinect v1: k ~ 0.0015) otherwise rejects every keypoint on a depth edge or a mixed pixel, and
  /// the lost inliers trigger a keyframe nearly every frame. No effect on the u_r residual (k = 0).
  bool depth_outliers_to_mono = true;
  int pose_rounds = 4;         ///< outlier classification rounds of the pose-only optimisation
  int pose_iterations = 10;    ///< Levenberg-Marquardt iterations per round
  /// Pose-only optimisation solver. false (default): our Levenberg-Marquardt on SE(3) with analytic
  /// Jacobians and Huber IRLS weights (ORB-SLAM's g2o pose edges), ~5x cheaper than building a Ceres problem
  /// per round with autodiff (it was half the tracking thread's time). true: the Ceres solve (same residuals,
  /// same Huber kernel), kept as the reference the analytic solver is tested against.
  bool pose_solver_ceres = false;
  int ba_iterations_first = 5;    ///< local BA with Huber before outlier removal
  /// Local BA after outlier removal (ORB-SLAM2: 10). 5 halves the cost; the problem is nearly
  /// converged after the first stage (synthetic fr1_desk ATE unchanged).
  int ba_iterations_second = 5;
  /// Moving keyframes of local BA: the new one and its most covisible neighbours. Bounds the cost on
  /// fast motion (fr1_desk-like paths reach 40 covisible keyframes: 0.5 s per BA on this machine).
  int ba_max_local_keyframes = 20;
  int essential_graph_min_weight = 100;  ///< covisibility edges of the essential graph (ORB-SLAM: 100)
  int pose_graph_iterations = 20;
  /// Levenberg-Marquardt iterations of the global BA that follows a loop correction (ORB-SLAM: 10;
  /// the essential graph already brings it close, so it converges within them).
  int global_ba_iterations = 10;
  void Check() const;
};

namespace detail {
/// Whitened residual of one observation of a fixed point X_world by a camera at T_cam_world, as the pose
/// optimisation uses it: (u, v) and, with depth, the third row (u_r or disparity, see depth_sigma_coeff).
/// J (may be null): d r / d delta for the left perturbation T' = [Exp(omega) R, Exp(omega) t + rho],
/// delta = [omega, rho]. Returns the residual dimension (2 or 3), or 0 if X is not in front of the camera.
/// `e` is an opaque observation built by makePoseObservation (exposed for the finite-difference test).
struct PoseObservation {
  double u, v, ur, fx, fy, cx, cy, bf, w, w_disp;
  bool stereo;
};
PoseObservation makePoseObservation(const Features& f, size_t i, const OptimizerOptions& opt);
int poseResidual(const PoseObservation& e, const Eigen::Vector3d& X_world, const Eigen::Isometry3d& T_cam_world,
                 Eigen::Vector3d* r, Eigen::Matrix<double, 3, 6>* J);
/// T' = [Exp(omega) R, Exp(omega) t + rho] (the retraction the Jacobians above are taken for).
Eigen::Isometry3d leftPerturb(const Eigen::Matrix<double, 6, 1>& delta, const Eigen::Isometry3d& T);
}  // namespace detail

/// Pose-only optimisation of frame.T_cam_world against its matched map points; sets frame.outlier.
/// Returns the number of inlier correspondences. The map mutex must be held.
/// `dense` (may be null): a dense depth term solved jointly with the features; it is re-associated
/// at the pose estimate of every outlier round.
int optimizePose(Frame& frame, const OptimizerOptions& opt, DenseDepthTerm* dense = nullptr);

/// Local BA around `kf` (it and its covisible keyframes move, keyframes that also see the points stay
/// fixed). Takes the map mutex itself and releases it while solving. `abort` (may be null) stops the
/// solve early. Returns the keyframes whose pose changed.
std::vector<KeyFrame*> localBundleAdjustment(KeyFrame* kf, Map* map, const OptimizerOptions& opt,
                                             const std::atomic<bool>* abort);

/// Essential graph (spanning tree, loop edges, covisibility >= min weight, the new loop connections)
/// optimised in SE(3); `non_corrected` holds poses before the loop correction (edge measurements),
/// `loop_connections` the new edges. Map points follow their reference keyframe. The map mutex must be
/// held. Returns the keyframes whose pose changed.
std::vector<KeyFrame*> optimizeEssentialGraph(
    Map* map, KeyFrame* loop_kf, KeyFrame* cur_kf,
    const std::map<KeyFrame*, Eigen::Isometry3d, IdLess<KeyFrame>>& non_corrected,
    const std::map<KeyFrame*, std::set<KeyFrame*, IdLess<KeyFrame>>, IdLess<KeyFrame>>& loop_connections,
    const OptimizerOptions& opt);

/// Solution of a global bundle adjustment, before it is merged into the map.
struct GlobalBAResult {
  bool ok = false;  ///< false: nothing to optimise, or aborted
  int epoch = 0;    ///< Map::big_change when the problem was read (the merge discards stale solutions)
  std::map<KeyFrame*, Eigen::Isometry3d, IdLess<KeyFrame>> T_cam_world;
  std::map<MapPoint*, Eigen::Vector3d, IdLess<MapPoint>> point_in_world;
  double initial_cost = 0, final_cost = 0;  ///< Ceres costs (Huber), for tests and logs
};

/// ORB-SLAM's global BA: every keyframe and map point of the map, reprojection (+ depth) residuals
/// with Huber kernels, sparse Schur, the origin keyframe fixed (the gauge: RGB-D fixes the scale).
/// Takes the map mutex to read the problem and releases it while solving; `abort` (may be null)
/// stops the solve, and then the result is not ok.
GlobalBAResult globalBundleAdjustment(Map* map, const OptimizerOptions& opt, const std::atomic<bool>* abort);

/// Merges a global BA solution into the map as ORB-SLAM's RunGlobalBundleAdjustment does: optimised
/// keyframes and points take the solution; keyframes created during the BA follow their spanning-tree
/// parent's correction (T_child_new = T_child_parent * T_parent_new), points not in the BA follow
/// their reference keyframe's correction. Caller holds the map mutex. Returns the changed keyframes
/// (empty if the map changed by a loop correction / reset since `r.epoch`); increments big_change.
std::vector<KeyFrame*> applyGlobalBundleAdjustment(Map* map, const GlobalBAResult& r);

}  // namespace geogs::orb
