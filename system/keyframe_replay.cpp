#include "system/keyframe_replay.h"

#include <cmath>
#include <utility>

#include "core/error.h"
#include "core/rgbd.h"
#include "core/text_parse.h"

namespace geogs::system {
namespace {

/// The record's timestamps and intrinsics were written exactly; a sequence read again gives the same numbers,
/// so these only absorb a file rewritten with fewer digits.
constexpr double kTimestampTolerance = 1e-6;
constexpr double kIntrinsicsTolerance = 1e-6;

bool sameIntrinsics(const PinholeIntrinsics& a, const PinholeIntrinsics& b) {
  return a.width == b.width && a.height == b.height && std::abs(a.fx - b.fx) <= kIntrinsicsTolerance &&
         std::abs(a.fy - b.fy) <= kIntrinsicsTolerance && std::abs(a.cx - b.cx) <= kIntrinsicsTolerance &&
         std::abs(a.cy - b.cy) <= kIntrinsicsTolerance;
}

std::string describe(const PinholeIntrinsics& k) {
  return std::to_string(k.width) + "x" + std::to_string(k.height) + " fx " + exactDoubleText(k.fx) + " fy " +
         exactDoubleText(k.fy) + " cx " + exactDoubleText(k.cx) + " cy " + exactDoubleText(k.cy);
}

}  // namespace

KeyframeReplayer::KeyframeReplayer(std::shared_ptr<const KeyframeLog> log, std::string log_path,
                                   PinholeIntrinsics camera, FrameLoader loader, ReplayOptions options)
    : log_(std::move(log)), path_(std::move(log_path)), camera_(camera), loader_(std::move(loader)),
      options_(std::move(options)) {
  if (!log_) throwInputError("KeyframeReplayer", "no keyframe log");
  if (options_.mapping_only_seeds) {
    // Only seedAtKeypoints is used, on the record's keypoints: offer() and its detector never run, so the
    // feeder is built as one that detects nothing (seeding governs offer() only).
    GtFeederOptions fo = options_.feeder;
    fo.seeding = GtSeeding::kGrid;
    feeder_ = std::make_unique<GtKeyframeFeeder>(fo);
  }
}

Trajectory KeyframeReplayer::cameraTrajectory() const {
  return options_.poses == ReplayPoses::kGroundTruth ? gt_frames_ : log_->camera_trajectory;
}

Trajectory KeyframeReplayer::keyframeTrajectory() const {
  if (options_.poses != ReplayPoses::kGroundTruth) return log_->keyframe_trajectory;
  Trajectory out;
  for (const StampedPose& k : log_->keyframe_trajectory)
    for (const StampedPose& f : gt_frames_)
      if (std::abs(f.timestamp - k.timestamp) <= kTimestampTolerance) out.push_back({k.timestamp, f.T_world_cam});
  return out;
}

KeyframeLogFrame KeyframeReplayer::onFrame(const Frame& frame, KeyframeListener& out) {
  const std::vector<KeyframeLogFrame>& frames = log_->frames;
  // A frame the recorded run did not process (it stopped earlier) ends the replay's messages, not the run.
  while (next_frame_ < frames.size() && frames[next_frame_].index < static_cast<int64_t>(frame.index)) ++next_frame_;
  if (next_frame_ == frames.size() || frames[next_frame_].index != static_cast<int64_t>(frame.index)) {
    if (next_frame_ == frames.size()) return KeyframeLogFrame{};
    throwInputError(path_, "frame", frame.index, "is not in the record (it was not processed by the recorded run)");
  }
  const KeyframeLogFrame& recorded = frames[next_frame_];
  if (std::abs(recorded.timestamp - frame.timestamp) > kTimestampTolerance)
    throwInputError(path_, "frame " + std::to_string(frame.index) + " timestamp", exactDoubleText(frame.timestamp),
                    "must be the recorded run's, " + exactDoubleText(recorded.timestamp) +
                        " (the record belongs to another sequence)");
  ++next_frame_;
  saw_last_frame_ = next_frame_ == frames.size();
  const std::vector<KeyframeLogEvent>& events = log_->events;
  while (next_event_ < events.size() && events[next_event_].during_frame >= 0 &&
         events[next_event_].during_frame <= recorded.index) {
    deliver(events[next_event_], &frame, out);
    ++next_event_;
  }
  if (options_.poses != ReplayPoses::kGroundTruth) return recorded;
  KeyframeLogFrame gt = recorded;
  gt.tracked = frame.T_world_cam.has_value();
  if (frame.T_world_cam) {
    gt.T_world_cam = *frame.T_world_cam;
    gt_frames_.push_back({frame.timestamp, *frame.T_world_cam});
  }
  return gt;
}

bool KeyframeReplayer::onFinish(KeyframeListener& out) {
  if (!saw_last_frame_) return false;
  const std::vector<KeyframeLogEvent>& events = log_->events;
  for (; next_event_ < events.size(); ++next_event_) deliver(events[next_event_], nullptr, out);
  return true;
}

void KeyframeReplayer::deliver(const KeyframeLogEvent& event, const Frame* current, KeyframeListener& out) {
  switch (event.kind) {
    case KeyframeLogEvent::Kind::kPoseUpdate: {
      if (options_.poses == ReplayPoses::kRecorded) {
        out.onKeyframePosesChanged(event.update);
        return;
      }
      // The substituted poses do not move; the update still says which keyframes were adjusted (times of use).
      KeyframePoseUpdate u;
      u.loop_closure = event.update.loop_closure;
      for (const auto& id_and_pose : event.update.T_cam_world) {
        const auto it = substituted_T_cam_world_.find(id_and_pose.first);
        if (it != substituted_T_cam_world_.end()) u.T_cam_world.emplace_back(it->first, it->second);
      }
      out.onKeyframePosesChanged(std::move(u));
      return;
    }
    case KeyframeLogEvent::Kind::kMapReset: out.onMapReset(); return;
    case KeyframeLogEvent::Kind::kKeyframe: break;
  }
  KeyframeMessage kf = event.keyframe;
  const bool is_current = current != nullptr && static_cast<int64_t>(current->index) == event.source_frame;
  Frame loaded;
  if (!is_current) loaded = loader_(static_cast<size_t>(event.source_frame));
  const Frame& source = is_current ? *current : loaded;
  if (std::abs(source.timestamp - kf.timestamp) > kTimestampTolerance)
    throwInputError(path_, "keyframe " + std::to_string(kf.id) + " timestamp", exactDoubleText(kf.timestamp),
                    "must be its source frame's (" + std::to_string(event.source_frame) + ": " +
                        exactDoubleText(source.timestamp) + "; the record belongs to another sequence)");
  if (options_.poses != ReplayPoses::kRecorded) {
    const Eigen::Isometry3d T_world_cam = substitutedTWorldCam(kf, source, event.source_frame);
    const Eigen::Isometry3d move = T_world_cam * kf.T_cam_world;  // the recorded world -> the substituted one
    for (MapPointSeed& p : kf.new_points) p.point_in_world = move * p.point_in_world;
    kf.T_cam_world = T_world_cam.inverse();
    substituted_T_cam_world_[kf.id] = kf.T_cam_world;
  }
  kf.rgb = source.rgb;
  kf.depth = source.depth;
  const PinholeIntrinsics undistorted = undistortRgbd(camera_, kf.rgb, kf.depth, &kf.undistortion_mask);
  if (!sameIntrinsics(undistorted, kf.intrinsics) || kf.undistortion_mask.empty() == event.had_undistortion_mask)
    throwInputError(path_, "keyframe " + std::to_string(kf.id) + " intrinsics", describe(kf.intrinsics),
                    "must be those of this run's camera, undistorted: " + describe(undistorted) +
                        (kf.undistortion_mask.empty() ? " without" : " with") +
                        " a border mask (the record was made with another camera file)");
  if (feeder_) {
    kf.new_points.clear();
    feeder_->seedAtKeypoints(&kf, kf.T_cam_world.inverse());
  }
  out.onNewKeyframe(std::move(kf));
}

Eigen::Isometry3d KeyframeReplayer::substitutedTWorldCam(const KeyframeMessage& kf, const Frame& source,
                                                         int64_t source_index) const {
  if (options_.poses == ReplayPoses::kGroundTruth) {
    if (!source.T_world_cam)
      throwInputError(path_, "keyframe " + std::to_string(kf.id) + " source frame", source_index,
                      "has no ground-truth pose (replaying with ground-truth poses needs one for every keyframe)");
    return *source.T_world_cam;
  }
  const StampedPose* final_pose = nullptr;
  for (const Trajectory* t : {&log_->keyframe_trajectory, &log_->camera_trajectory}) {
    for (const StampedPose& p : *t)
      if (std::abs(p.timestamp - kf.timestamp) <= kTimestampTolerance) final_pose = &p;
    if (final_pose) break;
  }
  if (!final_pose)
    throwInputError(path_, "keyframe " + std::to_string(kf.id) + " timestamp", exactDoubleText(kf.timestamp),
                    "has no pose in the record's final trajectories (--replay-poses final needs one)");
  return final_pose->T_world_cam;
}

}  // namespace geogs::system
