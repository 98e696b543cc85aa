// The RGB-D SLAM front end: tracking (this thread), local mapping and loop closing (own threads, or
// run in step with tracking in deterministic mode), in ORB-SLAM3's design.
#pragma once

#include <Eigen/Geometry>
#include <atomic>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "core/image.h"
#include "core/keyframe_messages.h"
#include "orb_slam3/frame.h"
#include "orb_slam3/map.h"
#include "orb_slam3/dense_depth.h"
#include "orb_slam3/matcher.h"
#include "orb_slam3/optimizer.h"
#include "orb_slam3/orb_extractor.h"
#include "orb_slam3/settings.h"
#include "orb_slam3/vocabulary.h"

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

/// The camera file's ORBextractor.* values as the extractor's options (the tracker's own extractor; the
/// mapping-only feeder seeds with the same).
OrbExtractorOptions extractorOptions(const OrbSlamSettings& settings);

/// NotInitialized: no map yet (or after a reset). Ok: tracked. Lost: not tracked; every following
/// frame tries to relocalise (ORB-SLAM3's RECENTLY_LOST interval is an IMU feature, not used here).
enum class TrackingState { NotInitialized, Ok, Lost };
const char* toString(TrackingState s);

struct TrackResult {
  TrackingState state = TrackingState::NotInitialized;
  Eigen::Isometry3d T_cam_world = Eigen::Isometry3d::Identity();
  bool new_keyframe = false;
  double seconds = 0;  ///< wall time of track()
  double cpu_seconds = 0;  ///< CPU time of the calling thread in track() (independent of machine load)
  double extract_seconds = 0;  ///< of which building the frame: grey image, ORB extraction, undistortion, depth
  double track_map_seconds = 0;  ///< of which tracking against the map (motion model / reference / local map)
  double keyframe_seconds = 0;   ///< of which the keyframe decision (and creating one)
  int inliers = 0;              ///< map points matched as inliers after local-map tracking
  double wait_seconds = 0;     ///< of which waiting for the map lock (local mapping / loop closing)
  bool map_reset = false;      ///< tracking was lost with too few keyframes: the map was archived, a new one starts
  bool relocalized = false;    ///< this frame was lost before and is tracked again by relocalisation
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

/// The poses of one map. A reset (tracking lost while the map has too few keyframes to relocalise in)
/// starts a new map in a new world frame, as ORB-SLAM3's Atlas does; the earlier map's poses are kept as
/// they were at the reset, not dropped.
struct MapSegment {
  size_t map_index = 0;  ///< 0 for the first map, +1 per reset
  std::vector<std::pair<double, Eigen::Isometry3d>> camera;     ///< (timestamp, T_world_cam) per tracked frame
  std::vector<std::pair<double, Eigen::Isometry3d>> keyframes;  ///< (timestamp, T_world_cam) per keyframe
};

class LocalMapper;
class LoopCloser;

class Tracker {
 public:
  Tracker(OrbSlamSettings settings, TrackerOptions options, KeyframeListener* listener);
  ~Tracker();
  Tracker(const Tracker&) = delete;
  Tracker& operator=(const Tracker&) = delete;

  /// rgb: 3 channels (R, G, B); depth_m: metres, 0 = invalid, same size. Timestamps must increase.
  TrackResult track(const ImageRGB8& rgb, const ImageF& depth_m, double timestamp);
  /// Joins the local mapping and loop closing threads (after they drain their queues). Idempotent. Rethrows
  /// the first error those threads met (they log it and carry on), once the threads are joined.
  void shutdown();

  /// Every tracked frame: pose stored relative to its reference keyframe (so corrections reach it).
  void saveCameraTrajectoryTUM(const std::string& path) const;
  void saveKeyFrameTrajectoryTUM(const std::string& path) const;
  void saveTrackingTimes(const std::string& path) const;
  size_t numKeyframes() const;
  size_t numMapPoints() const;
  /// World positions of the current map's points (not bad), copied under the map lock (for a viewer).
  std::vector<Eigen::Vector3d> mapPointPositions() const;

  /// (timestamp, T_world_cam) of every tracked frame, as saved by saveCameraTrajectoryTUM.
  std::vector<std::pair<double, Eigen::Isometry3d>> cameraTrajectory() const;
  std::vector<std::pair<double, Eigen::Isometry3d>> keyFrameTrajectory() const;
  /// Every map of the run in order: those archived at a reset, then the current one (the trajectories
  /// above). One element when the map was never reset.
  std::vector<MapSegment> mapSegments() const;
  /// The last frame as a keyframe message for the mapper (images undistorted as publishKeyFrame does, its
  /// keypoints, its pose in the current map, no new map points, the next keyframe id), for a view that the
  /// keyframe rules did not cover when the sequence ends. It is NOT added to the tracker's map: tracking
  /// results stay as they are. nullopt when the last frame has no pose. Call after shutdown().
  std::optional<KeyframeMessage> lastFrameForMapping(const ImageRGB8& rgb, const ImageF& depth) const;
  TrackerStats stats() const;
  const OrbSlamSettings& settings() const { return settings_; }

 private:
  friend class LocalMapper;
  friend class LoopCloser;
  // track()'s steps, each with the map mutex held:
  /// Initialises the map from the current frame (or, with a rolling shutter, keeps it for the next one). Returns
  /// whether the current frame is to be tracked against the map now; sets result->new_keyframe on initialising.
  bool initializeOrDefer(const ImageRGB8& rgb, const ImageF& depth, TrackResult* result);
  /// Motion model or reference keyframe (relocalisation when lost), then the local map. *from_relocalisation:
  /// the pose came from relocalisation.
  bool trackAgainstMap(bool* from_relocalisation);
  /// After a tracked frame: the motion model's step, the temporary points dropped, a keyframe if ORB-SLAM3's
  /// rules ask for one (returns whether it was made), the outliers' matches cleared.
  bool decideKeyframe(const ImageRGB8& rgb, const ImageF& depth);
  /// After a failed frame: lost, or (returns true) a map too small to relocalise in, to be reset.
  bool markLost();
  void initialize(const ImageRGB8& rgb, const ImageF& depth);
  /// options_.min_init_features scaled to this camera's image size.
  int minInitFeatures() const;
  /// cameraTrajectory() / keyFrameTrajectory() of the current map; caller holds map_.mutex and records_mutex_.
  std::vector<std::pair<double, Eigen::Isometry3d>> cameraTrajectoryLocked() const;
  std::vector<std::pair<double, Eigen::Isometry3d>> keyFrameTrajectoryLocked() const;
  struct FrameRecord;
  /// T_cam_world of a recorded frame (r.ref non-null); caller holds map_.mutex.
  Eigen::Isometry3d recordPose(const FrameRecord& r) const;
  /// A frame's undistorted keypoints as the keyframe message carries them.
  static std::vector<Eigen::Vector2f> mapperKeypoints(const Features& f);
  bool trackWithMotionModel();
  int discardOutliersAndCountMapMatches();
  bool trackReferenceKeyFrame();
  bool trackLocalMap();
  bool relocalize();
  /// The camera's twist between two frames from descriptor matches and PnP RANSAC (first's depth points,
  /// second's keypoints); false if too few matches. Used for the first keyframe of a rolling-shutter camera.
  bool estimateInitialMotion(const Frame& first, const Frame& second, CameraTwist* motion) const;
  void updateLocalMap();
  void searchLocalPoints();
  bool needNewKeyFrame();
  void createNewKeyFrame(const ImageRGB8& rgb, const ImageF& depth);
  /// New map point at keypoint i of `kf`, back-projected at its depth reading, coloured from `rgb`.
  MapPoint* createPointFromDepth(KeyFrame* kf, size_t i, const ImageRGB8& rgb);
  void updateLastFrame();
  void resetMap();
  void publishKeyFrame(KeyFrame* kf, const ImageRGB8& rgb, const ImageF& depth);
  void publishPoses(const std::vector<KeyFrame*>& kfs, bool loop);

  OrbSlamSettings settings_;
  TrackerOptions options_;
  KeyframeListener* listener_;
  OrbExtractor extractor_;
  std::shared_ptr<FrameCalibration> calib_;
  Matcher matcher_;
  mutable Map map_;

  TrackingState state_ = TrackingState::NotInitialized;
  Frame cur_, last_;
  uint64_t frame_counter_ = 0;
  KeyFrame* ref_kf_ = nullptr;
  KeyFrame* last_kf_ = nullptr;
  uint64_t last_kf_frame_id_ = 0;
  uint64_t last_reloc_frame_id_ = 0;
  int matches_inliers_ = 0;
  bool velocity_valid_ = false;
  Eigen::Isometry3d velocity_ = Eigen::Isometry3d::Identity();  ///< T_cur_last of the last step
  double velocity_dt_ = 0;  ///< seconds between the two frames of that step
  /// Rolling shutter: the first frame of a map, kept until the next frame gives the motion during it.
  struct PendingInit {
    Frame frame;
    ImageRGB8 rgb;
    ImageF depth;
    std::shared_ptr<const DepthImageModel> dense;
  };
  std::unique_ptr<PendingInit> rs_init_;
  /// Makes the pending frame the current one and initialises the map from it; its "not initialised" record
  /// becomes the first keyframe. Caller holds the map mutex. Returns false if it could not initialise.
  bool initializeFromPending(PendingInit&& p);
  bool last_tracked_ = false;  ///< last_ has a pose (it initialised the map or was tracked)
  std::vector<std::unique_ptr<MapPoint>> temp_points_;  ///< visual-odometry points of the last frame
  std::vector<KeyFrame*> local_kfs_;
  std::vector<MapPoint*> local_mps_;
  int last_big_change_ = 0;
  double last_timestamp_ = -1;
  // Dense depth term (options_.dense.weight > 0): rays of the camera, the current frame's depth and
  // the depth of the last keyframe (last_kf_), the reference of the dense alignment.
  std::shared_ptr<const RayTable> dense_rays_;
  std::shared_ptr<const DepthImageModel> cur_dense_, ref_dense_;

  // Trajectory records.
  struct FrameRecord {
    double timestamp;
    KeyFrame* ref;               ///< null: not tracked
    Eigen::Isometry3d T_cam_ref;
    uint64_t map_epoch;          ///< frames before a map reset are not reported
  };
  std::vector<FrameRecord> records_;
  std::vector<double> times_;
  uint64_t map_epoch_ = 0;
  std::vector<MapSegment> archived_maps_;  ///< maps before the last reset (guarded by records_mutex_)
  mutable std::mutex records_mutex_;

  std::unique_ptr<LocalMapper> local_mapper_;
  std::unique_ptr<LoopCloser> loop_closer_;
  std::atomic<bool> shut_down_{false};
  mutable std::mutex stats_mutex_;
  TrackerStats stats_;
};

}  // namespace geogs::orb
