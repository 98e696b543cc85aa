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

#include "core/camera_file.h"
#include "core/image.h"
#include "core/keyframe_messages.h"
#include "orb_slam3/dense_depth.h"
#include "orb_slam3/frame.h"
#include "orb_slam3/map.h"
#include "orb_slam3/matcher.h"
#include "orb_slam3/optimizer.h"
#include "orb_slam3/orb_extractor.h"
#include "orb_slam3/tracker_options.h"
#include "orb_slam3/tracking_context.h"
#include "orb_slam3/vocabulary.h"

namespace geogs::orb {


/// The camera file's ORBextractor.* values as the extractor's options (the tracker's own extractor; the
/// mapping-only feeder seeds with the same).
OrbExtractorOptions extractorOptions(const CameraFileOptions& settings);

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


/// ORB features of one colour image, extracted ahead of Tracker::track (see Tracker::extractFeatures).
struct ExtractedFeatures {
  std::vector<cv::KeyPoint> keys;  ///< as detected (distorted image), level-0 pixel coordinates
  cv::Mat descriptors;             ///< one 32-byte row (CV_8U) per keypoint
  int width = 0, height = 0;       ///< size of the image they were extracted from
  double seconds = 0;              ///< wall time of the extraction, grey conversion included
};

/// Grey conversion (images arrive in R, G, B order) and ORB extraction of `rgb` with `extractor`: the tracker's
/// frame features, and the mapping-only feeder's keyframe keypoints.
ExtractedFeatures extractFeatures(const OrbExtractor& extractor, const ImageRGB8& rgb);

/// The poses of one map. A reset (tracking lost while the map has too few keyframes to relocalise in)
/// starts a new map in a new world frame, as ORB-SLAM3's Atlas does; the earlier map's poses are kept as
/// they were at the reset, not dropped.
struct MapSegment {
  size_t map_index = 0;  ///< 0 for the first map, +1 per reset
  std::vector<std::pair<double, Eigen::Isometry3d>> camera;     ///< (timestamp, T_world_cam) per tracked frame
  std::vector<std::pair<double, Eigen::Isometry3d>> keyframes;  ///< (timestamp, T_world_cam) per keyframe
};

class LocalMapper;

class Tracker {
 public:
  Tracker(CameraFileOptions settings, TrackerOptions options, KeyframeListener* listener);
  ~Tracker();
  Tracker(const Tracker&) = delete;
  Tracker& operator=(const Tracker&) = delete;

  /// rgb: 3 channels (R, G, B); depth_m: metres, 0 = invalid, same size. Timestamps must increase.
  TrackResult track(const ImageRGB8& rgb, const ImageF& depth_m, double timestamp);
  /// The same with this image's ORB features extracted beforehand by extractFeatures(rgb), e.g. on another
  /// thread while the previous frame was tracked (a frame pipeline): the result is the one track(rgb, ...)
  /// gives, and extract_seconds no longer contains the extraction (features.seconds has it).
  TrackResult track(const ImageRGB8& rgb, const ImageF& depth_m, double timestamp, ExtractedFeatures features);
  /// Grey conversion (Camera.RGB order) and ORB extraction of `rgb` with the tracker's extractor. Safe to
  /// call from any thread, also while track() runs: it reads only the extractor's fixed configuration.
  ExtractedFeatures extractFeatures(const ImageRGB8& rgb) const;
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
  const CameraFileOptions& settings() const { return settings_; }

 private:
  /// track() with the frame's features extracted here (features == nullptr) or given.
  TrackResult trackFrame(const ImageRGB8& rgb, const ImageF& depth_m, double timestamp, ExtractedFeatures* features);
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

  CameraFileOptions settings_;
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

  mutable std::mutex stats_mutex_;
  TrackerStats stats_;
  /// What local mapping and loop closing share with tracking (references to the members above).
  TrackingContext context_;
  std::unique_ptr<LocalMapper> local_mapper_;  ///< (its loop closer inside)
  std::atomic<bool> shut_down_{false};
};

}  // namespace geogs::orb
