#include "core/keyframe_log.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/text_parse.h"

namespace geogs {
namespace {

constexpr const char* kMagic = "geogs_keyframe_log";
constexpr int kVersion = 1;

/// A source frame is found by the keyframe's timestamp: the tracker stamps a keyframe with its frame's time.
/// 1 us is far below any frame interval and above the rounding of any timestamp read from a file.
constexpr double kFrameMatchSeconds = 1e-6;

void putPose(std::ostream& os, const Eigen::Isometry3d& T) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) os << ' ' << exactDoubleText(T.matrix()(r, c));
}

/// Splits a record line at single spaces (the writer's separator).
std::vector<std::string> splitSpaces(const std::string& line) {
  std::vector<std::string> out;
  size_t start = 0;
  while (start <= line.size()) {
    const size_t end = line.find(' ', start);
    const size_t stop = end == std::string::npos ? line.size() : end;
    if (stop > start) out.push_back(line.substr(start, stop - start));
    if (end == std::string::npos) break;
    start = end + 1;
  }
  return out;
}

/// Cursor over one line's fields, with errors naming "<path>:<line>".
class Fields {
 public:
  Fields(std::vector<std::string> fields, std::string where, const std::string& line)
      : f_(std::move(fields)), where_(std::move(where)), line_(line) {}
  const std::string& kind() const { return f_.front(); }
  void expectCount(size_t n) const {
    if (f_.size() != n)
      throwInputError(where_, "'" + kind() + "' record has " + std::to_string(f_.size()) + " fields, expected " +
                                  std::to_string(n));
  }
  size_t size() const { return f_.size(); }
  double real() { return parseFiniteDouble(next(), where_, line_); }
  float real32() {
    const double v = real();
    if (std::abs(v) > static_cast<double>(std::numeric_limits<float>::max()))
      throwInputError(where_, "field '" + f_[i_ - 1] + "' is out of the float range");
    return static_cast<float>(v);
  }
  int64_t integer(int64_t min_value, int64_t max_value = std::numeric_limits<int64_t>::max()) {
    const std::string& s = next();
    char* end = nullptr;
    errno = 0;
    const long long v = std::strtoll(s.c_str(), &end, 10);
    if (s.empty() || *end != '\0' || errno != 0 || v < min_value || v > max_value)
      throwInputError(where_, "field '" + s + "' must be an integer in [" + std::to_string(min_value) + ", " +
                                  std::to_string(max_value) + "]");
    return v;
  }
  bool flag() {
    const int64_t v = integer(0);
    if (v > 1) throwInputError(where_, "field '" + std::to_string(v) + "' must be 0 or 1");
    return v == 1;
  }
  Eigen::Isometry3d pose() {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) m(r, c) = real();
    // A record holds rigid motions only: an orthonormal rotation to the writer's printing precision.
    const double err = (m.topLeftCorner<3, 3>() * m.topLeftCorner<3, 3>().transpose() - Eigen::Matrix3d::Identity())
                           .cwiseAbs()
                           .maxCoeff();
    if (err > 1e-6 || m.topLeftCorner<3, 3>().determinant() < 0)
      throwInputError(where_, "pose is not a rotation and translation (|R R^T - I| = " + std::to_string(err) + ")");
    Eigen::Isometry3d T;
    T.matrix() = m;
    return T;
  }
  const std::string& where() const { return where_; }

 private:
  const std::string& next() { return f_.at(i_++); }
  std::vector<std::string> f_;
  std::string where_;
  const std::string& line_;
  size_t i_ = 1;
};

}  // namespace

void KeyframeLogRecorder::beginFrame(int64_t index, double timestamp) {
  std::lock_guard<std::mutex> lock(mutex_);
  current_frame_ = index;
  frame_times_.emplace_back(timestamp, index);
  events_ << "frame " << index << ' ' << exactDoubleText(timestamp) << '\n';
}

void KeyframeLogRecorder::setFrameOutcome(bool tracked, const Eigen::Isometry3d& T_world_cam) {
  std::lock_guard<std::mutex> lock(mutex_);
  events_ << "outcome " << (tracked ? 1 : 0);
  putPose(events_, T_world_cam);
  events_ << '\n';
}

void KeyframeLogRecorder::beginFinish() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (finishing_) return;
  finishing_ = true;
  events_ << "finish\n";
}

void KeyframeLogRecorder::onNewKeyframe(KeyframeMessage kf) {
  std::lock_guard<std::mutex> lock(mutex_);
  // The keyframe's source frame: the latest frame begun with its timestamp (a keyframe from local mapping
  // arrives some frames after its own).
  int64_t source = -1;
  for (auto it = frame_times_.rbegin(); it != frame_times_.rend(); ++it) {
    if (std::abs(it->first - kf.timestamp) <= kFrameMatchSeconds) {
      source = it->second;
      break;
    }
  }
  const PinholeIntrinsics& k = kf.intrinsics;
  events_ << "keyframe " << kf.id << ' ' << source << ' ' << exactDoubleText(kf.timestamp);
  putPose(events_, kf.T_cam_world);
  events_ << ' ' << exactDoubleText(k.fx) << ' ' << exactDoubleText(k.fy) << ' ' << exactDoubleText(k.cx) << ' '
          << exactDoubleText(k.cy) << ' ' << k.width << ' ' << k.height << ' ' << (kf.undistortion_mask.empty() ? 0 : 1)
          << ' ' << kf.new_points.size() << ' ' << kf.keypoints.size() << '\n';
  for (const MapPointSeed& p : kf.new_points) {
    events_ << "point " << p.id;
    for (int i = 0; i < 3; ++i) events_ << ' ' << exactDoubleText(p.point_in_world[i]);
    for (int i = 0; i < 3; ++i) events_ << ' ' << exactDoubleText(p.color[i]);
    events_ << ' ' << exactDoubleText(p.depth_in_keyframe) << '\n';
  }
  events_ << "keypoints";
  for (const Eigen::Vector2f& uv : kf.keypoints) events_ << ' ' << exactDoubleText(uv.x()) << ' ' << exactDoubleText(uv.y());
  events_ << '\n';
}

void KeyframeLogRecorder::onKeyframePosesChanged(KeyframePoseUpdate update) {
  std::lock_guard<std::mutex> lock(mutex_);
  events_ << "pose_update " << (update.loop_closure ? 1 : 0) << ' ' << update.T_cam_world.size() << '\n';
  for (const auto& [id, T] : update.T_cam_world) {
    events_ << "pose " << id;
    putPose(events_, T);
    events_ << '\n';
  }
}

void KeyframeLogRecorder::onMapReset() {
  std::lock_guard<std::mutex> lock(mutex_);
  events_ << "map_reset\n";
}

void KeyframeLogRecorder::write(const std::string& path, const Trajectory& camera_trajectory,
                                const Trajectory& keyframe_trajectory) const {
  std::string events;
  bool finishing = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    events = events_.str();
    finishing = finishing_;
  }
  writeFileAtomically(path, [&](std::ostream& os) {
    os << kMagic << ' ' << kVersion << '\n' << events;
    if (!finishing) os << "finish\n";
    for (const auto& [kind, trajectory] : {std::pair{"camera_pose", &camera_trajectory},
                                           std::pair{"keyframe_pose", &keyframe_trajectory}})
      for (const StampedPose& p : *trajectory) {
        os << kind << ' ' << exactDoubleText(p.timestamp);
        putPose(os, p.T_world_cam);
        os << '\n';
      }
    os << "end\n";
  });
}

KeyframeLog readKeyframeLog(const std::string& path) {
  std::vector<std::string> lines;
  {
    std::ifstream in(path);
    if (!in) throwInputError(path, "cannot open keyframe log (missing or unreadable)");
    for (std::string line; std::getline(in, line);) lines.push_back(line);
  }
  auto where = [&](size_t i) { return path + ":" + std::to_string(i + 1); };
  if (lines.empty()) throwInputError(path, "keyframe log is empty");
  {
    const std::vector<std::string> head = splitSpaces(lines[0]);
    if (head.size() != 2 || head[0] != kMagic)
      throwInputError(where(0), std::string("not a keyframe log (the first line must be '") + kMagic + " " +
                                    std::to_string(kVersion) + "')");
    if (head[1] != std::to_string(kVersion))
      throwInputError(where(0), "keyframe log version " + head[1] + " is not supported (this build reads " +
                                    std::to_string(kVersion) + ")");
  }
  KeyframeLog log;
  int64_t during = -1;
  // A frame's outcome follows what arrived during it; a frame that failed (a bad image) has none.
  bool finishing = false, ended = false, outcome_open = false;
  for (size_t i = 1; i < lines.size(); ++i) {
    if (ended) throwInputError(where(i), "text after 'end'");
    Fields f(splitSpaces(lines[i]), where(i), lines[i]);
    if (f.size() == 0) throwInputError(where(i), "empty line");
    const std::string kind = f.kind();
    if (kind == "frame") {
      f.expectCount(3);
      if (finishing) throwInputError(where(i), "'frame' after 'finish'");
      KeyframeLogFrame fr;
      fr.index = f.integer(0);
      fr.timestamp = f.real();
      if (!log.frames.empty() && fr.index <= log.frames.back().index)
        throwInputError(where(i), "frame " + std::to_string(fr.index) + " does not follow frame " +
                                      std::to_string(log.frames.back().index));
      during = fr.index;
      log.frames.push_back(fr);
      outcome_open = true;
    } else if (kind == "outcome") {
      f.expectCount(2 + 12);
      if (!outcome_open || finishing) throwInputError(where(i), "'outcome' without its 'frame' (or a second one)");
      log.frames.back().tracked = f.flag();
      log.frames.back().T_world_cam = f.pose();
      outcome_open = false;
    } else if (kind == "keyframe") {
      f.expectCount(4 + 12 + 6 + 3);
      KeyframeLogEvent e;
      e.kind = KeyframeLogEvent::Kind::kKeyframe;
      e.during_frame = finishing ? -1 : during;
      KeyframeMessage& kf = e.keyframe;
      kf.id = static_cast<uint64_t>(f.integer(0));
      e.source_frame = f.integer(-1);
      kf.timestamp = f.real();
      kf.T_cam_world = f.pose();
      kf.intrinsics.fx = f.real();
      kf.intrinsics.fy = f.real();
      kf.intrinsics.cx = f.real();
      kf.intrinsics.cy = f.real();
      // An image side far beyond any sensor's (2^16) is a damaged record, not a camera.
      kf.intrinsics.width = static_cast<int>(f.integer(1, 1 << 16));
      kf.intrinsics.height = static_cast<int>(f.integer(1, 1 << 16));
      e.had_undistortion_mask = f.flag();
      const int64_t n_points = f.integer(0), n_keypoints = f.integer(0);
      if (e.source_frame < 0)
        throwInputError(where(i), "keyframe " + std::to_string(kf.id) + " names no source frame (its timestamp " +
                                      exactDoubleText(kf.timestamp) + " is no recorded frame's)");
      if (i + static_cast<size_t>(n_points) + 1 >= lines.size())
        throwInputError(where(i), "keyframe " + std::to_string(kf.id) + " announces " + std::to_string(n_points) +
                                      " points and a keypoints line, and the file ends before them");
      kf.new_points.reserve(static_cast<size_t>(n_points));
      for (int64_t p = 0; p < n_points; ++p) {
        ++i;
        Fields pf(splitSpaces(lines[i]), where(i), lines[i]);
        if (pf.size() == 0 || pf.kind() != "point")
          throwInputError(where(i), "expected 'point' " + std::to_string(p + 1) + " of " + std::to_string(n_points) +
                                        " of keyframe " + std::to_string(kf.id));
        pf.expectCount(1 + 1 + 3 + 3 + 1);
        MapPointSeed s;
        s.id = static_cast<uint64_t>(pf.integer(0));
        for (int c = 0; c < 3; ++c) s.point_in_world[c] = pf.real();
        for (int c = 0; c < 3; ++c) s.color[c] = pf.real32();
        s.depth_in_keyframe = pf.real();
        kf.new_points.push_back(s);
      }
      ++i;
      Fields kp(splitSpaces(lines[i]), where(i), lines[i]);
      if (kp.size() == 0 || kp.kind() != "keypoints")
        throwInputError(where(i), "expected the 'keypoints' line of keyframe " + std::to_string(kf.id));
      kp.expectCount(1 + 2 * static_cast<size_t>(n_keypoints));
      kf.keypoints.reserve(static_cast<size_t>(n_keypoints));
      for (int64_t p = 0; p < n_keypoints; ++p) {
        const float u = kp.real32();
        const float v = kp.real32();
        kf.keypoints.emplace_back(u, v);
      }
      log.events.push_back(std::move(e));
    } else if (kind == "pose_update") {
      f.expectCount(3);
      KeyframeLogEvent e;
      e.kind = KeyframeLogEvent::Kind::kPoseUpdate;
      e.during_frame = finishing ? -1 : during;
      e.update.loop_closure = f.flag();
      const int64_t n = f.integer(0);
      if (i + static_cast<size_t>(n) >= lines.size())
        throwInputError(where(i), "pose update announces " + std::to_string(n) + " poses and the file ends before them");
      for (int64_t p = 0; p < n; ++p) {
        ++i;
        Fields pf(splitSpaces(lines[i]), where(i), lines[i]);
        if (pf.size() == 0 || pf.kind() != "pose")
          throwInputError(where(i), "expected 'pose' " + std::to_string(p + 1) + " of " + std::to_string(n));
        pf.expectCount(2 + 12);
        const uint64_t id = static_cast<uint64_t>(pf.integer(0));
        e.update.T_cam_world.emplace_back(id, pf.pose());
      }
      log.events.push_back(std::move(e));
    } else if (kind == "map_reset") {
      f.expectCount(1);
      KeyframeLogEvent e;
      e.kind = KeyframeLogEvent::Kind::kMapReset;
      e.during_frame = finishing ? -1 : during;
      log.events.push_back(std::move(e));
    } else if (kind == "finish") {
      f.expectCount(1);
      if (finishing) throwInputError(where(i), "a second 'finish'");
      finishing = true;
      outcome_open = false;
    } else if (kind == "camera_pose" || kind == "keyframe_pose") {
      f.expectCount(2 + 12);
      if (!finishing) throwInputError(where(i), "'" + kind + "' before 'finish'");
      StampedPose p;
      p.timestamp = f.real();
      p.T_world_cam = f.pose();
      (kind == "camera_pose" ? log.camera_trajectory : log.keyframe_trajectory).push_back(p);
    } else if (kind == "end") {
      f.expectCount(1);
      ended = true;
    } else {
      throwInputError(where(i), "unknown record '" + kind + "'");
    }
  }
  if (!ended) throwInputError(path, "keyframe log has no 'end' line (the file is truncated)");
  return log;
}

}  // namespace geogs
