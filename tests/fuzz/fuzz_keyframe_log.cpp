// Fuzz target: the keyframes.log reader (core/keyframe_log.cpp), as --replay-keyframes calls it on a file a user
// names. An accepted record must be one the replay can follow: frames in increasing order, every event during a
// recorded frame or the shutdown, every keyframe from a frame, finite numbers, rigid poses.
#include <cmath>
#include <string>

#include "core/error.h"
#include "core/keyframe_log.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

bool isRigid(const Eigen::Isometry3d& T) {
  const Eigen::Matrix3d R = T.linear();
  return T.matrix().allFinite() && (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() <= 1e-6 &&
         R.determinant() > 0;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace geogs;
  static const std::string path = fuzz::scratchPath("keyframes.log");
  fuzz::writeBytes(path, data, size);
  try {
    const KeyframeLog log = readKeyframeLog(path);
    for (size_t i = 0; i < log.frames.size(); ++i) {
      const KeyframeLogFrame& f = log.frames[i];
      if (!std::isfinite(f.timestamp) || !isRigid(f.T_world_cam)) fuzz::fuzzFail("a frame with a non-finite or non-rigid pose");
      if (i > 0 && f.index <= log.frames[i - 1].index) fuzz::fuzzFail("frame indices that do not increase");
    }
    const int64_t last = log.frames.empty() ? -1 : log.frames.back().index;
    for (const KeyframeLogEvent& e : log.events) {
      if (e.during_frame < -1 || e.during_frame > last) fuzz::fuzzFail("an event during no recorded frame");
      if (e.kind == KeyframeLogEvent::Kind::kKeyframe) {
        const KeyframeMessage& k = e.keyframe;
        if (e.source_frame < 0) fuzz::fuzzFail("a keyframe without a source frame");
        if (!std::isfinite(k.timestamp) || !isRigid(k.T_cam_world)) fuzz::fuzzFail("a keyframe with a bad pose");
        if (k.intrinsics.width < 1 || k.intrinsics.height < 1 || !std::isfinite(k.intrinsics.fx))
          fuzz::fuzzFail("a keyframe with bad intrinsics");
        for (const MapPointSeed& p : k.new_points)
          if (!p.point_in_world.allFinite() || !p.color.allFinite()) fuzz::fuzzFail("a non-finite map point");
        for (const Eigen::Vector2f& uv : k.keypoints)
          if (!uv.allFinite()) fuzz::fuzzFail("a non-finite keypoint");
      } else if (e.kind == KeyframeLogEvent::Kind::kPoseUpdate) {
        for (const auto& [id, T] : e.update.T_cam_world)
          if (!isRigid(T)) fuzz::fuzzFail("a pose update with a non-rigid pose");
      }
    }
    for (const Trajectory* t : {&log.camera_trajectory, &log.keyframe_trajectory})
      for (const StampedPose& p : *t)
        if (!std::isfinite(p.timestamp) || !isRigid(p.T_world_cam)) fuzz::fuzzFail("a trajectory pose that is not rigid");
  } catch (const InputError&) {
  }
  return 0;
}
