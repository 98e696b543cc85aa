// SlamSystem: Photo-SLAM's decoupled design wired together.
//
//   caller's thread:  frames -> orb::Tracker::track()  (local mapping + loop closing in the
//                     tracker's own threads, or in step with tracking when deterministic)
//                             |  KeyframeListener (FanOutListener: mapper + optional observers)
//                             v
//   mapper thread:    mapper::GaussianMapper (its lock-protected BlockingQueue, its own thread)
//   monitor thread:   polls the mapper's stats for the progress line, so that the tracking thread
//                     never waits on the mapper's model mutex.
//
// Four modes: full SLAM, tracking only (--no-mapping), mapping only from ground-truth poses (--gt-poses,
// GtKeyframeFeeder replaces the tracker) and mapping only from a recorded run (--replay-keyframes,
// KeyframeReplayer replaces it).
// Deterministic mode runs everything in the caller's thread: tracking in step, then the mapper's
// synchronous step API drains the queue and spends the fixed per-keyframe budget after each frame,
// so the map depends on the inputs only, not on thread timing.
#pragma once

#include <atomic>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "core/atomic_file.h"
#include "core/camera_file.h"
#include "core/keyframe_messages.h"
#include "datasets/sequence.h"
#include "gaussian_mapper/gaussian_mapper.h"
#include "orb_slam3/tracker.h"
#include "core/keyframe_log.h"
#include "system/gt_feeder.h"
#include "system/keyframe_replay.h"
#include "system/live_view.h"

namespace geogs::system {

/// kMappingReplay: mapping only from a recorded run's keyframe messages (KeyframeReplayer).
enum class SystemMode { kSlam, kTrackingOnly, kMappingGtPoses, kMappingReplay };
const char* toString(SystemMode mode);  ///< "slam", "tracking_only", "mapping_gt_poses", "mapping_replay"

struct SlamSystemOptions {
  SystemMode mode = SystemMode::kSlam;
  /// In-step tracking and synchronous mapping in the caller's thread (see the header comment).
  bool deterministic = false;
  std::string device = "cpu";  ///< mapper device, "cpu" or "cuda"
  GtFeederOptions gt_feeder;   ///< kMappingGtPoses only
  /// Monitor-thread polling period for the progress counters (ms). 200 ms = the progress line's
  /// refresh rate on a terminal; cheap (one mutex acquisition of the mapper per poll).
  int stats_poll_ms = 200;
  /// SLAM mode with a mapper: when the sequence ends on a view the keyframe rules did not cover (the last
  /// frame tracked, not a keyframe, at least this many frames after the last keyframe), that frame goes
  /// to the mapper as one more keyframe (not into the tracker's map), so the map covers where the camera
  /// ended (ORB-SLAM3's rules alone left the demo's last 37 frames without a keyframe). 0 = off.
  int final_keyframe_min_gap = 10;
  /// kMappingReplay: the record (read and checked by the caller before any output exists), its path for error
  /// messages, the sequence's (distorted) camera and the loader of the frames its keyframes were made from.
  std::shared_ptr<const KeyframeLog> replay_log;
  std::string replay_log_path;
  PinholeIntrinsics replay_camera;
  ReplayOptions replay_options;  ///< what the replay takes from elsewhere than the record (default: nothing)
  KeyframeReplayer::FrameLoader replay_frame_loader;
  /// With a mapper: record every message it receives, and the final trajectories, in save()'s
  /// keyframes.log (core/keyframe_log.h), for a later kMappingReplay run with other mapper settings.
  bool record_keyframes = false;
  void Check() const;
};

/// The mapper options a system in `system`'s mode runs with: --deterministic's fixed per-keyframe budget and
/// seeded sampling, and, mapping only with grid seeds, no second depth seeding of the same pixels. Idempotent;
/// the driver writes its result as the run's effective mapper.yaml, SlamSystem applies it to what it is given.
mapper::GaussianMapperOptions mapperOptionsForMode(mapper::GaussianMapperOptions options,
                                                   const SlamSystemOptions& system);

/// Forwards every keyframe and pose update to several listeners (the mapper now, a live viewer
/// later). Thread-safe: the tracker's threads call it concurrently; listeners must be too.
class FanOutListener : public KeyframeListener {
 public:
  void add(KeyframeListener* listener);
  void onNewKeyframe(KeyframeMessage kf) override;
  void onKeyframePosesChanged(KeyframePoseUpdate update) override;
  void onMapReset() override;
  uint64_t keyframes() const { return keyframes_.load(); }
  uint64_t poseUpdates() const { return pose_updates_.load(); }
  uint64_t loopUpdates() const { return loop_updates_.load(); }

 private:
  std::mutex mutex_;
  std::vector<KeyframeListener*> listeners_;
  std::atomic<uint64_t> keyframes_{0}, pose_updates_{0}, loop_updates_{0};
};

/// Per-frame result handed to an optional observer (e.g. a viewer) and to the driver.
struct FrameOutcome {
  size_t frame_index = 0;
  double timestamp = 0;
  bool tracked = false;           ///< tracking state OK (or a ground-truth pose in kMappingGtPoses)
  bool keyframe = false;          ///< this frame became a keyframe
  TrackingStatus status = TrackingStatus::kNotInitialized;  ///< kRelocalized: tracked again after a loss
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
  double tracking_seconds = 0;    ///< time of Tracker::track (0 in kMappingGtPoses)
};

struct SystemCounters {
  int64_t frames = 0, frames_lost = 0, keyframes = 0, map_points = 0;
  int64_t gaussians = 0, mapping_iterations = 0;
  int64_t map_resets = 0;           ///< tracker maps archived after a loss (a new map started each time)
  bool closing_keyframe = false;    ///< the last frame went to the mapper as one more keyframe
  double mapping_busy_seconds = 0;  ///< time inside training iterations
  double mapping_wall_seconds = 0;  ///< first training iteration's start to the last one's end
  double tracking_seconds_total = 0;
  int64_t peak_gpu_memory_bytes = -1;
};

/// A frame and, when the system tracks, its ORB features extracted ahead (SlamSystem::prepareFrame).
struct PreparedFrame {
  Frame frame;
  std::optional<orb::ExtractedFeatures> features;
};

class SlamSystem {
 public:
  /// `tracker_settings` is required unless kMappingGtPoses; `mapper_options` unless kTrackingOnly.
  SlamSystem(SlamSystemOptions options, std::optional<CameraFileOptions> tracker_settings,
             std::optional<mapper::GaussianMapperOptions> mapper_options);
  ~SlamSystem();
  SlamSystem(const SlamSystem&) = delete;
  SlamSystem& operator=(const SlamSystem&) = delete;

  /// Extra listener for keyframes / pose updates (a viewer). Call before the first frame.
  void addListener(KeyframeListener* listener) { fan_out_.add(listener); }
  /// Called in the caller's thread after every frame.
  void setFrameObserver(std::function<void(const FrameOutcome&)> observer) { observer_ = std::move(observer); }

  /// Tracks (or, with ground-truth poses, feeds) one frame in the caller's thread. Throws
  /// InputError for a frame whose size disagrees with the camera.
  /// `features`: the frame's ORB features extracted ahead by prepareFrame (a frame pipeline: the next frame's
  /// extraction overlaps this one's tracking); the outcome is the same as without them.
  FrameOutcome processFrame(const Frame& frame, const PinholeIntrinsics& intrinsics,
                            std::optional<orb::ExtractedFeatures> features = std::nullopt);
  /// The frame with its ORB features extracted by the tracker's extractor (none without a tracker). Safe on
  /// any thread, also while processFrame runs on another.
  PreparedFrame prepareFrame(Frame frame) const;

  /// Stops everything. interrupted=false: tracker shuts down after draining, the mapper drains its
  /// queue and runs the remaining budget. interrupted=true (Ctrl-C): the mapper stops after its
  /// current iteration. Idempotent.
  void finish(bool interrupted);

  /// Writes what exists into out_dir (which must exist): CameraTrajectory_TUM.txt,
  /// KeyFrameTrajectory_TUM.txt, TrackingTime.txt (when tracking ran), the mapper's outputs
  /// (map.ply, cameras.json, renders/, training_log.csv, mapper_stats.json) or, without a mapper,
  /// cameras.json from the keyframe trajectory. Call after finish(). Every output is written atomically and
  /// attempted even when another failed; the failed ones are returned (empty: all written).
  OutputFailures save(const std::string& out_dir, const PinholeIntrinsics& intrinsics) const;

  /// The tracker's maps (orb::MapSegment): several after map resets, one otherwise; empty without a tracker.
  std::vector<orb::MapSegment> mapSegments() const;

  /// Estimated (or, in kMappingGtPoses, ground-truth) camera trajectory of every processed frame.
  Trajectory cameraTrajectory() const;
  Trajectory keyframeTrajectory() const;

  /// Counters; mapper values are the monitor thread's last poll (exact after finish()).
  SystemCounters counters() const;
  SystemMode mode() const { return options_.mode; }
  const mapper::GaussianMapper* gaussianMapper() const { return mapper_.get(); }
  const orb::Tracker* tracker() const { return tracker_.get(); }

 private:
  void pollMapperStats();
  void monitorMain();

  SlamSystemOptions options_;
  FanOutListener fan_out_;
  std::unique_ptr<mapper::GaussianMapper> mapper_;
  std::unique_ptr<mapper::GaussianMapperListener> mapper_listener_;
  std::unique_ptr<orb::Tracker> tracker_;
  std::unique_ptr<GtKeyframeFeeder> gt_feeder_;
  std::unique_ptr<KeyframeReplayer> replayer_;
  std::unique_ptr<KeyframeLogRecorder> recorder_;
  std::function<void(const FrameOutcome&)> observer_;

  // Bookkeeping of the caller's thread.
  int64_t frames_ = 0, frames_lost_ = 0, map_resets_ = 0;
  // The last frame's images and how many frames came since the last keyframe (final_keyframe_min_gap).
  ImageRGB8 last_rgb_;
  ImageF last_depth_;
  int64_t frames_since_keyframe_ = 0;
  bool final_keyframe_sent_ = false;
  double tracking_seconds_total_ = 0;
  uint64_t keyframes_seen_ = 0;
  Trajectory gt_mode_trajectory_, gt_mode_keyframes_;
  bool finished_ = false;

  // Mapper counters, written by the monitor thread (or after synchronous steps).
  std::atomic<int64_t> gaussians_{0}, mapping_iterations_{0}, peak_gpu_memory_{-1};
  std::atomic<double> mapping_busy_seconds_{0}, mapping_wall_seconds_{0};
  std::thread monitor_;
  std::mutex monitor_mutex_;
  std::condition_variable monitor_cv_;
  bool monitor_stop_ = false;
};

}  // namespace geogs::system
