// Mapping only from a recorded run (--replay-keyframes): hands the mapper what a SLAM run's tracker published,
// read from its keyframes.log (core/keyframe_log.h), each message during the frame it arrived in, with the
// keyframe's images read again from the sequence and undistorted by the same path the tracker uses
// (core/rgbd.h). The mapper cannot tell the replay from the run: the same mapper file, in deterministic
// mode, gives the recorded run's map.
#pragma once

#include <cstddef>  // size_t for core/image.h

#include <functional>
#include <map>
#include <memory>
#include <string>

#include "core/camera.h"
#include "core/keyframe_log.h"
#include "core/keyframe_messages.h"
#include "datasets/sequence.h"
#include "system/gt_feeder.h"

namespace geogs::system {

/// The poses a replay gives its keyframes. A substituted pose moves the keyframe's map points with it (point' =
/// T_world_cam_new * T_cam_world_recorded * point: they stay where its image shows them), and pose updates carry it
/// (the keyframes they name still count as adjusted for the mapper's times of use).
enum class ReplayPoses {
  kRecorded,     ///< as the tracker published them, refined by its updates as the run went
  kGroundTruth,  ///< the frames' ground truth; the run's trajectories become the ground truth's
  kFinal,        ///< from its arrival on, the pose the recorded run ended with (its line of the record's final
                 ///< keyframe trajectory, else of the camera trajectory): the poses without their refinement
};

/// What a replay may take from elsewhere than the record, one factor at a time, to measure what separates a
/// SLAM run's mapping from mapping only (--gt-poses) on the same keyframes. Default: everything recorded.
struct ReplayOptions {
  ReplayPoses poses = ReplayPoses::kRecorded;
  /// Every keyframe's map points are replaced by the ones mapping only hands over (GtKeyframeFeeder's ORB-SLAM3
  /// RGB-D rule over the keyframe's own recorded keypoints, one per world voxel over the run).
  bool mapping_only_seeds = false;
  /// mapping_only_seeds: the feeder's rule (ThDepth, voxel, depth range; keyframe_every is ignored).
  GtFeederOptions feeder;
};

class KeyframeReplayer {
 public:
  /// Loads frame `index` of the sequence (the driver's loader; a keyframe from the tracker's local-mapping
  /// thread may arrive frames after its own).
  using FrameLoader = std::function<Frame(size_t index)>;

  /// `log_path` names the record in errors; `camera` is the sequence's (distorted) camera.
  KeyframeReplayer(std::shared_ptr<const KeyframeLog> log, std::string log_path, PinholeIntrinsics camera,
                   FrameLoader loader, ReplayOptions options = {});

  /// Frame `frame` is being processed: hands `out` every message recorded during it (and any recorded during
  /// earlier frames this run did not process). Returns the recorded run's report of the frame (with kGroundTruth
  /// poses: tracked where the frame has a ground-truth pose, at that pose). Throws
  /// InputError when the frame is not the recorded run's (index or timestamp differ: another sequence), or a
  /// keyframe's images do not give the recorded intrinsics (another camera file).
  KeyframeLogFrame onFrame(const Frame& frame, KeyframeListener& out);
  /// The run shuts down: hands `out` what arrived while the recorded run shut down (its closing keyframe),
  /// when this run processed every recorded frame; otherwise nothing (returns false).
  bool onFinish(KeyframeListener& out);

  const KeyframeLog& log() const { return *log_; }
  /// The run's trajectories: the record's, or with kGroundTruth poses the ground truth at the frames replayed and
  /// at the record's keyframe timestamps.
  Trajectory cameraTrajectory() const;
  Trajectory keyframeTrajectory() const;

 private:
  void deliver(const KeyframeLogEvent& event, const Frame* current, KeyframeListener& out);
  /// The keyframe's pose as options_.poses says (its source frame for the ground truth).
  Eigen::Isometry3d substitutedTWorldCam(const KeyframeMessage& kf, const Frame& source, int64_t source_index) const;

  std::shared_ptr<const KeyframeLog> log_;
  std::string path_;
  PinholeIntrinsics camera_;
  FrameLoader loader_;
  ReplayOptions options_;
  std::unique_ptr<GtKeyframeFeeder> feeder_;                        // mapping_only_seeds
  std::map<uint64_t, Eigen::Isometry3d> substituted_T_cam_world_;  // poses other than kRecorded: per keyframe id
  Trajectory gt_frames_;                                             // kGroundTruth: the frames replayed
  size_t next_frame_ = 0, next_event_ = 0;
  bool saw_last_frame_ = false;
};

}  // namespace geogs::system
