// The tracker's options and counters, apart from the Tracker so that what it shares with local mapping and
// loop closing (orb_slam3/tracking_context.h) needs no more than this.
#pragma once

#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include "orb_slam3/dense_depth.h"
#include "orb_slam3/matcher.h"
#include "orb_slam3/optimizer.h"

namespace geogs::orb {

struct TrackerOptions {
  bool deterministic = false;        ///< seeded RANSAC, local mapping + loop closing run in step with tracking
  bool loop_closing = true;          ///< detect and correct loops
  bool local_mapping_thread = true;  ///< false: local mapping runs inside track() (as in deterministic mode)
  uint64_t seed = 42;                ///< RANSAC / vocabulary seed
  /// Keypoints (half of them with depth) needed to initialise the map at 640x480 (ORB-SLAM3: 500); smaller
  /// images need proportionally fewer (by pixel area, at least 50; Tracker::minInitFeatures).
  int min_init_features = 500;
  int min_tracking_inliers = 30;     ///< local-map inliers for tracking to count as successful
  int min_reloc_inliers = 50;        ///< inliers after a relocalisation / recently relocalised
  int reset_if_lost_below_keyframes = 5;  ///< lost with <= this many keyframes: reset the map
  int max_points_new_keyframe = 100;      ///< RGB-D keyframe: at least this many closest points created
  /// A new keyframe is also needed when the frame tracks fewer than this fraction of ALL map points of
  /// its reference keyframe (0 = ORB-SLAM3's rule only). ORB-SLAM3 compares the inliers with 75% of
  /// the reference keyframe's points seen by >= 2 keyframes (min_obs 3), which under sparse keyframes
  /// is a small subset: on the generator's loop 85 of ~600 points, so that rule fired only after the
  /// inliers had fallen from ~480 to ~120 (50 frames, ~1 m, between keyframes 11 and 12 there) and the
  /// sparse keyframes carried 1.9 cm of error through the global BA. RGB-D points have metric depth
  /// from their creation, so all of them measure the overlap. 0.3: chosen on the generated sequences
  /// (loop: 19 -> 29 keyframes; fr1_desk: unchanged, ORB-SLAM's rule fires first there); 0.5 doubles
  /// local-mapping work (75 keyframes on the loop) and the tracking thread's wall time under it.
  double keyframe_min_overlap = 0.3;
  int covisible_for_triangulation = 10;   ///< neighbours searched for new points (ORB-SLAM3 RGB-D: 10)
  int vocabulary_train_keyframes = 10;    ///< keyframes whose descriptors train the online vocabulary
  int vocabulary_words = 1000;
  /// No loop detection until the map has this many keyframes, nor with keyframes fewer than this
  /// many ids older than the current one.
  int loop_min_keyframe_gap = 10;
  int loop_min_matches = 40;              ///< matches (after SE(3) + projection) to accept a loop
  int loop_ransac_iterations = 300;
  /// Consecutive keyframes whose candidates must overlap before verification (ORB-SLAM2: 3). ORB-SLAM3
  /// verifies geometrically in covisible keyframes instead, as we also do (SE(3) RANSAC, >= 40
  /// projected matches, confirmation in a covisible keyframe), so 0 = none: a revisit seen by a single
  /// keyframe (the last one of a sequence) still closes.
  int loop_consistency = 0;
  /// After each loop correction, a global BA over all keyframes and points (ORB-SLAM's
  /// RunGlobalBundleAdjustment; in its own thread unless deterministic / local_mapping_thread off).
  bool global_ba_after_loop = true;
  bool publish_images = true;             ///< undistorted RGB + depth in KeyframeMessage
  OptimizerOptions optimizer;
  MatcherOptions matcher;
  /// Dense depth term of the local-map pose optimisation (off by default: weight 0). The camera
  /// file's Tracking.DenseDepthWeight, when present, sets dense.weight.
  DenseDepthOptions dense;
  void Check() const;
};

/// Counters for benchmarks and tests.
struct TrackerStats {
  size_t loops_closed = 0;
  size_t relocalisations = 0;
  size_t map_resets = 0;
  size_t keyframes_culled = 0;
  size_t local_ba_runs = 0;
  double local_ba_seconds = 0;       ///< total wall time in local BA
  double local_mapping_seconds = 0;  ///< total wall time processing keyframes (incl. BA)
  size_t loop_candidates = 0;        ///< keyframes with place-recognition candidates
  size_t loop_consistent = 0;        ///< ... that passed the temporal consistency check
  size_t loop_rejected_geometry = 0; ///< ... whose SE(3) verification failed
  size_t global_ba_runs = 0;         ///< global BAs merged into the map after a loop correction
  size_t global_ba_aborted = 0;      ///< ... aborted or discarded (newer loop, map reset)
  double global_ba_seconds = 0;      ///< total wall time in global BA (solve + merge)
  std::vector<std::pair<uint64_t, uint64_t>> loop_pairs;  ///< (current kf, loop kf) ids
  /// Self-consistency of the camera model, without ground truth: the (u, v) reprojection error of every
  /// frame's final local-map inliers, whitened by the keypoint's level sigma (chi2 with 2 dof), summed over
  /// the run. A sensor model closer to the real camera (e.g. the right rolling-shutter readout) lowers
  /// the mean track_chi2_sum / track_inliers.
  double track_chi2_sum = 0;
  size_t track_inliers = 0;
};

}  // namespace geogs::orb
