// A record of everything the tracker published to the mapper during a run (keyframes with their poses,
// keypoints and map-point batches, pose updates, map resets), each tagged with the frame during which it
// arrived, plus the run's final trajectories. Images are not stored: a keyframe names its source frame, and
// the replay reads and undistorts that frame again from the sequence. Replaying the record into a mapper
// (system/, --replay-keyframes) re-maps a tracked run with other mapper settings without tracking again; with
// a deterministic recording and the same mapper file the replayed map is the recorded run's, bit for bit.
//
// Format (text, one record per line, fields separated by spaces, doubles written so that they read back
// exactly; poses are the 3x4 upper rows of the 4x4 matrix, row-major):
//   geogs_keyframe_log 1
//   frame <index> <timestamp>                                     a frame began; what follows arrived during it
//   outcome <tracked 0|1> <T_world_cam 12>                        what the run reported for that frame
//   keyframe <id> <frame index> <timestamp> <T_cam_world 12> <fx fy cx cy width height> <mask 0|1>
//            <points> <keypoints>                                 then <points> "point" lines, one "keypoints" line
//   point <id> <x y z> <r g b> <depth in keyframe>
//   keypoints <u v>...
//   pose_update <loop 0|1> <count>                                then <count> "pose" lines
//   pose <keyframe id> <T_cam_world 12>
//   map_reset
//   finish                                                        what follows arrived while the run shut down
//   camera_pose <timestamp> <T_world_cam 12>                      the run's final camera trajectory
//   keyframe_pose <timestamp> <T_world_cam 12>                    and keyframe trajectory
//   end
#pragma once

#include <cstdint>
#include <mutex>
#include <sstream>
#include <string>
#include <vector>

#include "core/keyframe_messages.h"
#include "core/trajectory_io.h"

namespace geogs {

/// One published message. A keyframe's rgb/depth/undistortion_mask are empty; `source_frame` and
/// `had_undistortion_mask` say how to rebuild them.
struct KeyframeLogEvent {
  enum class Kind { kKeyframe, kPoseUpdate, kMapReset };
  Kind kind = Kind::kKeyframe;
  /// Index of the frame during which the event arrived; -1: during the shutdown (after the last frame).
  int64_t during_frame = -1;
  KeyframeMessage keyframe;      ///< kKeyframe
  int64_t source_frame = -1;     ///< kKeyframe: index of the frame the keyframe was made from
  bool had_undistortion_mask = false;
  KeyframePoseUpdate update;     ///< kPoseUpdate
};

/// A frame as the recorded run reported it.
struct KeyframeLogFrame {
  int64_t index = 0;
  double timestamp = 0.0;
  bool tracked = false;
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
};

struct KeyframeLog {
  std::vector<KeyframeLogFrame> frames;  ///< in the order the run processed them
  std::vector<KeyframeLogEvent> events;  ///< in arrival order
  Trajectory camera_trajectory, keyframe_trajectory;
};

/// Records what a run publishes: add it as one more KeyframeListener and tell it when each frame begins.
/// Thread-safe (the tracker's local-mapping and loop-closing threads publish concurrently with tracking).
class KeyframeLogRecorder : public KeyframeListener {
 public:
  /// Frame `index` is about to be processed: events from now on arrived during it.
  void beginFrame(int64_t index, double timestamp);
  /// The frame's outcome, for the replay's per-frame report (tracked or not, the pose then).
  void setFrameOutcome(bool tracked, const Eigen::Isometry3d& T_world_cam);
  /// The run shuts down: events from now on arrived after the last frame.
  void beginFinish();

  void onNewKeyframe(KeyframeMessage kf) override;
  void onKeyframePosesChanged(KeyframePoseUpdate update) override;
  void onMapReset() override;

  /// Writes the record and the final trajectories to `path` atomically (OutputError when it cannot).
  void write(const std::string& path, const Trajectory& camera_trajectory, const Trajectory& keyframe_trajectory) const;

 private:
  mutable std::mutex mutex_;
  std::ostringstream events_;             ///< frame and event lines so far
  std::vector<std::pair<double, int64_t>> frame_times_;  ///< (timestamp, index) of the frames begun
  int64_t current_frame_ = -1;
  bool finishing_ = false;
};

/// Reads a record. Throws InputError "<path>:<line>: ..." for a malformed line, a count that disagrees with the
/// lines that follow, an unknown record, a missing "end" (a truncated file), or an unsupported version.
KeyframeLog readKeyframeLog(const std::string& path);

}  // namespace geogs
