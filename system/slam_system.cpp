#include "system/slam_system.h"

#include <filesystem>
#include <fstream>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/trajectory_eval.h"
#include "core/trajectory_io.h"
#include "core/json.h"
#include "system/stop_signal.h"

namespace geogs::system {
namespace {

torch::Device parseDevice(const std::string& name) {
  if (name == "cpu") return torch::Device(torch::kCPU);
  if (name == "cuda") {
    if (!torch::cuda::is_available())
      throwInputError("--device", "device", name, "needs a CUDA-enabled libtorch and a visible GPU");
    return torch::Device(torch::kCUDA, 0);
  }
  throwInputError("--device", "device", name, "must be 'cpu' or 'cuda'");
}

Trajectory toTrajectory(const std::vector<std::pair<double, Eigen::Isometry3d>>& poses) {
  Trajectory t;
  t.reserve(poses.size());
  for (const auto& [ts, T] : poses) t.push_back({ts, T});
  return t;
}

// cameras.json in the layout 3DGS writes (and its viewers read): per camera the centre
// ("position") and the camera-to-world rotation ("rotation", rows), size and focal lengths.
void writeCamerasJson(const std::string& path, const Trajectory& keyframes, const PinholeIntrinsics& k) {
  JsonWriter w(true);
  w.beginArray();
  for (size_t i = 0; i < keyframes.size(); ++i) {
    const Eigen::Isometry3d& T = keyframes[i].T_world_cam;
    char name[64];
    std::snprintf(name, sizeof(name), "%.6f", keyframes[i].timestamp);
    w.beginObject().field("id", static_cast<int64_t>(i)).field("img_name", std::string(name));
    w.field("width", k.width).field("height", k.height);
    w.key("position").beginArray();
    for (int r = 0; r < 3; ++r) w.value(T.translation()(r));
    w.endArray();
    w.key("rotation").beginArray();
    for (int r = 0; r < 3; ++r) {
      w.beginArray();
      for (int c = 0; c < 3; ++c) w.value(T.linear()(r, c));
      w.endArray();
    }
    w.endArray();
    w.field("fx", k.fx).field("fy", k.fy).field("timestamp", keyframes[i].timestamp).endObject();
  }
  w.endArray();
  writeFileAtomically(path, [&](std::ostream& out) { out << w.str() << '\n'; });
}

/// The feeder's ORB-SLAM3 keyframe rule with the tracker's numbers: ThDepth from the camera file, at least the
/// tracker's count of closest points.
GtFeederOptions orbSeedingRule(GtFeederOptions options, const CameraFileOptions& tracker_settings) {
  options.th_depth_m = tracker_settings.thDepthMetres();
  options.max_points_new_keyframe = orb::TrackerOptions{}.max_points_new_keyframe;
  return options;
}

}  // namespace

const char* toString(SystemMode mode) {
  switch (mode) {
    case SystemMode::kSlam: return "slam";
    case SystemMode::kTrackingOnly: return "tracking_only";
    case SystemMode::kMappingGtPoses: return "mapping_gt_poses";
    case SystemMode::kMappingReplay: return "mapping_replay";
  }
  return "?";
}

void SlamSystemOptions::Check() const {
  const char* s = "SlamSystemOptions";
  GEOGS_CHECK_OPTION(s, *this, device, device == "cpu" || device == "cuda", "'cpu' or 'cuda'");
  GEOGS_CHECK_OPTION(s, *this, stats_poll_ms, stats_poll_ms >= 1, ">= 1");
  GEOGS_CHECK_OPTION(s, *this, final_keyframe_min_gap, final_keyframe_min_gap >= 0, ">= 0 (0 = off)");
  if (mode == SystemMode::kMappingGtPoses) gt_feeder.Check();
  if (mode == SystemMode::kMappingReplay && (!replay_log || !replay_frame_loader))
    throwInputError(s, "replay_log", replay_log_path, "mode mapping_replay needs the record and a frame loader");
  if (record_keyframes && mode == SystemMode::kTrackingOnly)
    throwInputError(s, "record_keyframes", "true", "needs a mapper (the record is what the mapper receives)");
}

void FanOutListener::add(KeyframeListener* listener) {
  if (listener == nullptr) return;
  std::lock_guard<std::mutex> lock(mutex_);
  listeners_.push_back(listener);
}

void FanOutListener::onNewKeyframe(KeyframeMessage kf) {
  keyframes_.fetch_add(1);
  std::lock_guard<std::mutex> lock(mutex_);
  // The last listener gets the message moved in; the others a copy (images are shared by value).
  for (size_t i = 0; i < listeners_.size(); ++i) {
    if (i + 1 == listeners_.size()) listeners_[i]->onNewKeyframe(std::move(kf));
    else listeners_[i]->onNewKeyframe(kf);
  }
}

void FanOutListener::onKeyframePosesChanged(KeyframePoseUpdate update) {
  pose_updates_.fetch_add(1);
  if (update.loop_closure) loop_updates_.fetch_add(1);
  std::lock_guard<std::mutex> lock(mutex_);
  for (size_t i = 0; i < listeners_.size(); ++i) {
    if (i + 1 == listeners_.size()) listeners_[i]->onKeyframePosesChanged(std::move(update));
    else listeners_[i]->onKeyframePosesChanged(update);
  }
}

void FanOutListener::onMapReset() {
  std::lock_guard<std::mutex> lock(mutex_);
  for (KeyframeListener* l : listeners_) l->onMapReset();
}

mapper::GaussianMapperOptions mapperOptionsForMode(mapper::GaussianMapperOptions mo, const SlamSystemOptions& system) {
  if (system.deterministic) {
    // --deterministic is shared with tracking: fixed per-keyframe budget and seeded sampling.
    mo.training.deterministic = true;
    mo.training.budget = mapper::IterationBudget::kFixedPerKeyframe;
  }
  if (system.mode == SystemMode::kMappingGtPoses && system.gt_feeder.seeding == GtSeeding::kGrid &&
      system.gt_feeder.seed_stride > 0) {
    // The feeder's seeds already are de-duplicated depth back-projections; the mapper's
    // depth-at-keypoints seeding would back-project the same pixels again and double every seed.
    mo.seeding.from_depth_at_keypoints = false;
  }
  return mo;  // (checked by the mapper it configures)
}

SlamSystem::SlamSystem(SlamSystemOptions options, std::optional<CameraFileOptions> tracker_settings,
                       std::optional<mapper::GaussianMapperOptions> mapper_options)
    : options_(std::move(options)) {
  options_.Check();
  const bool need_tracker = options_.mode == SystemMode::kSlam || options_.mode == SystemMode::kTrackingOnly;
  const bool need_mapper = options_.mode != SystemMode::kTrackingOnly;
  if (options_.record_keyframes) {
    // Before the mapper: the mapper (the last listener) keeps receiving the messages moved in.
    recorder_ = std::make_unique<KeyframeLogRecorder>();
    fan_out_.add(recorder_.get());
  }
  if (need_mapper) {
    if (!mapper_options) throwInputError("SlamSystem", "mapper options are required in mode " + std::string(toString(options_.mode)));
    const mapper::GaussianMapperOptions mo = mapperOptionsForMode(*mapper_options, options_);
    mapper_ = std::make_unique<mapper::GaussianMapper>(mo, parseDevice(options_.device));
    mapper_listener_ = std::make_unique<mapper::GaussianMapperListener>(*mapper_);
    fan_out_.add(mapper_listener_.get());
  }
  if (need_tracker) {
    if (!tracker_settings) throwInputError("SlamSystem", "tracker settings are required in mode " + std::string(toString(options_.mode)));
    orb::TrackerOptions to;
    to.deterministic = options_.deterministic;
    if (options_.deterministic) to.local_mapping_thread = false;
    to.publish_images = need_mapper;
    to.Check();
    tracker_ = std::make_unique<orb::Tracker>(*tracker_settings, to, &fan_out_);
  } else if (options_.mode == SystemMode::kMappingReplay) {
    ReplayOptions ro = options_.replay_options;
    if (ro.mapping_only_seeds) {
      // The feeder's rule with the camera file's ThDepth, as mapping only runs it.
      if (!tracker_settings)
        throwInputError("SlamSystem", "tracker settings (the camera file's Stereo.ThDepth) are required for a "
                                      "replay with mapping-only seeds");
      ro.feeder = orbSeedingRule(ro.feeder, *tracker_settings);
    }
    replayer_ = std::make_unique<KeyframeReplayer>(options_.replay_log, options_.replay_log_path,
                                                   options_.replay_camera, options_.replay_frame_loader, ro);
  } else if (options_.gt_feeder.seeding == GtSeeding::kOrb) {
    // The SLAM mode's seeding without its tracking: the tracker's extractor with the camera file's settings.
    if (!tracker_settings)
      throwInputError("SlamSystem", "tracker settings (the camera file's ORBextractor.* and Stereo.ThDepth) are "
                                    "required for --gt-poses with ORB seeding");
    const GtFeederOptions fo = orbSeedingRule(options_.gt_feeder, *tracker_settings);
    auto extractor = std::make_shared<orb::OrbExtractor>(orb::extractorOptions(*tracker_settings));
    gt_feeder_ = std::make_unique<GtKeyframeFeeder>(fo, [extractor](const ImageRGB8& rgb) {
      const orb::ExtractedFeatures f = orb::extractFeatures(*extractor, rgb);  // the tracker's own extraction
      std::vector<Eigen::Vector2f> out;
      out.reserve(f.keys.size());
      for (const cv::KeyPoint& kp : f.keys) out.emplace_back(kp.pt.x, kp.pt.y);
      return out;
    });
  } else {
    gt_feeder_ = std::make_unique<GtKeyframeFeeder>(options_.gt_feeder);
  }
  if (mapper_ && !options_.deterministic) mapper_->start();
  monitor_ = std::thread([this] { monitorMain(); });
}

SlamSystem::~SlamSystem() {
  try {
    finish(true);
  } catch (...) {
    // Destructors must not throw; finish() already stopped what it could.
  }
}

void SlamSystem::pollMapperStats() {
  if (!mapper_) return;
  const mapper::MapperStats st = mapper_->stats();
  gaussians_.store(st.gaussians);
  mapping_iterations_.store(st.iterations);
  mapping_busy_seconds_.store(st.training_seconds);
  mapping_wall_seconds_.store(st.training_wall_seconds);
  peak_gpu_memory_.store(st.peak_gpu_memory_bytes);
}

void SlamSystem::monitorMain() {
  bool stop_forwarded = false;
  std::unique_lock<std::mutex> lock(monitor_mutex_);
  while (!monitor_stop_) {
    monitor_cv_.wait_for(lock, std::chrono::milliseconds(options_.stats_poll_ms));
    if (monitor_stop_) break;
    lock.unlock();
    // Ctrl-C while the caller is blocked in finish() (the mapper's remaining budget): stop the
    // mapper after its current iteration so that saving starts promptly.
    if (mapper_ && !stop_forwarded && stopRequested()) {
      mapper_->requestStop();
      stop_forwarded = true;
    }
    if (!options_.deterministic) pollMapperStats();
    lock.lock();
  }
}

PreparedFrame SlamSystem::prepareFrame(Frame frame) const {
  PreparedFrame p;
  if (tracker_) p.features = tracker_->extractFeatures(frame.rgb);
  p.frame = std::move(frame);
  return p;
}

FrameOutcome SlamSystem::processFrame(const Frame& frame, const PinholeIntrinsics& intrinsics,
                                      std::optional<orb::ExtractedFeatures> features) {
  if (finished_) throwInputError("SlamSystem::processFrame", "called after finish()");
  FrameOutcome out;
  out.frame_index = frame.index;
  out.timestamp = frame.timestamp;
  ++frames_;
  if (recorder_) recorder_->beginFrame(static_cast<int64_t>(frame.index), frame.timestamp);
  if (replayer_) {
    const uint64_t keyframes_before = fan_out_.keyframes();
    const KeyframeLogFrame recorded = replayer_->onFrame(frame, fan_out_);
    const bool gt = options_.replay_options.poses == ReplayPoses::kGroundTruth;
    out.tracked = recorded.tracked;
    out.status = !recorded.tracked ? TrackingStatus::kLost : gt ? TrackingStatus::kGroundTruth : TrackingStatus::kTracking;
    out.T_world_cam = recorded.T_world_cam;
    out.keyframe = fan_out_.keyframes() > keyframes_before;
  } else if (tracker_) {
    const orb::TrackResult r = features ? tracker_->track(frame.rgb, frame.depth, frame.timestamp, std::move(*features))
                                        : tracker_->track(frame.rgb, frame.depth, frame.timestamp);
    out.tracked = r.state == orb::TrackingState::Ok;
    out.keyframe = r.new_keyframe;
    out.status = r.state == orb::TrackingState::Lost             ? TrackingStatus::kLost
                 : r.state == orb::TrackingState::NotInitialized ? TrackingStatus::kNotInitialized
                 : r.relocalized                                 ? TrackingStatus::kRelocalized
                                                                 : TrackingStatus::kTracking;
    out.T_world_cam = r.T_cam_world.inverse();
    out.tracking_seconds = r.seconds;
    tracking_seconds_total_ += r.seconds;
    frames_since_keyframe_ = r.new_keyframe ? 0 : frames_since_keyframe_ + 1;
    if (mapper_ && options_.final_keyframe_min_gap > 0) {
      last_rgb_ = frame.rgb;
      last_depth_ = frame.depth;
    }
    if (r.map_reset) {
      ++map_resets_;
      // Said as it happens (also with --quiet): the poses so far belong to a map that is kept, not lost.
      std::fprintf(stderr,
                   "\ntracking lost at frame %zu (t = %.3f s) with too few keyframes to relocalise: map %lld is kept "
                   "(CameraTrajectory_TUM.map%lld.txt), a new map starts%s\n",
                   frame.index, frame.timestamp, static_cast<long long>(map_resets_ - 1),
                   static_cast<long long>(map_resets_ - 1),
                   mapper_ ? "; the Gaussian map restarts with it" : "");
    }
  } else {
    if (frame.T_world_cam) {
      out.tracked = true;
      out.status = TrackingStatus::kGroundTruth;
      out.T_world_cam = *frame.T_world_cam;
      gt_mode_trajectory_.push_back({frame.timestamp, *frame.T_world_cam});
      std::optional<KeyframeMessage> kf = gt_feeder_->offer(static_cast<int64_t>(frame.index), frame.timestamp,
                                                            *frame.T_world_cam, intrinsics, frame.rgb, frame.depth);
      if (kf) {
        out.keyframe = true;
        gt_mode_keyframes_.push_back({frame.timestamp, *frame.T_world_cam});
        fan_out_.onNewKeyframe(std::move(*kf));
      }
    }
  }
  if (!out.tracked) ++frames_lost_;
  if (recorder_) recorder_->setFrameOutcome(out.tracked, out.T_world_cam);
  if (mapper_ && options_.deterministic) {
    // Synchronous mapping in step with the frames: the same inputs give the same map.
    mapper_->processQueuedMessages();
    mapper_->runRemainingBudget();
    pollMapperStats();
  }
  if (observer_) observer_(out);
  return out;
}

void SlamSystem::finish(bool interrupted) {
  if (finished_) return;
  finished_ = true;
  // Every step below runs even when an earlier one throws: the mapper thread and the monitor thread must be
  // joined before ~SlamSystem (a joinable std::thread's destructor terminates). The first error is rethrown.
  std::exception_ptr first_error;
  auto guarded = [&first_error](auto&& step) {
    try {
      step();
    } catch (...) {
      if (!first_error) first_error = std::current_exception();
    }
  };
  if (recorder_) recorder_->beginFinish();
  // Joins local mapping / loop closing: their last keyframes reach the queue.
  guarded([&] {
    if (tracker_) tracker_->shutdown();
  });
  const bool stop_now = interrupted || first_error != nullptr;
  // A replay ends as its recorded run did (its closing keyframe), when it replayed every recorded frame.
  guarded([&] {
    if (replayer_ && !stop_now && !replayer_->onFinish(fan_out_))
      std::fprintf(stderr, "note: the replay stopped before the record's last frame: what the recorded run "
                           "received while it shut down is not replayed\n");
  });
  guarded([&] {
    if (stop_now || !tracker_ || !mapper_ || options_.final_keyframe_min_gap <= 0) return;
    if (frames_since_keyframe_ < options_.final_keyframe_min_gap || last_rgb_.empty()) return;
    std::optional<KeyframeMessage> kf = tracker_->lastFrameForMapping(last_rgb_, last_depth_);
    if (!kf) return;
    fan_out_.onNewKeyframe(std::move(*kf));
    final_keyframe_sent_ = true;
  });
  guarded([&] {
    if (!mapper_) return;
    if (options_.deterministic) {
      if (!stop_now) {
        mapper_->processQueuedMessages();
        if (!mapper_->stats().training_started) mapper_->forceInitialMapping();
        mapper_->runRemainingBudget();
      }
    } else {
      if (stop_now) mapper_->requestStop();
      mapper_->finish();
    }
  });
  {
    std::lock_guard<std::mutex> lock(monitor_mutex_);
    monitor_stop_ = true;
  }
  monitor_cv_.notify_all();
  if (monitor_.joinable()) monitor_.join();
  guarded([&] { pollMapperStats(); });
  if (first_error) std::rethrow_exception(first_error);
}

Trajectory SlamSystem::cameraTrajectory() const {
  if (replayer_) return replayer_->cameraTrajectory();
  if (tracker_) return toTrajectory(tracker_->cameraTrajectory());
  return gt_mode_trajectory_;
}

Trajectory SlamSystem::keyframeTrajectory() const {
  if (replayer_) return replayer_->keyframeTrajectory();
  if (tracker_) return toTrajectory(tracker_->keyFrameTrajectory());
  return gt_mode_keyframes_;
}

std::vector<orb::MapSegment> SlamSystem::mapSegments() const {
  if (!tracker_) return {};
  return tracker_->mapSegments();
}

SystemCounters SlamSystem::counters() const {
  SystemCounters c;
  c.frames = frames_;
  c.frames_lost = frames_lost_;
  c.map_resets = map_resets_;
  c.closing_keyframe = final_keyframe_sent_;
  c.keyframes = static_cast<int64_t>(fan_out_.keyframes());
  // A replay reports the recorded run's map, as that run did (the tracker's keyframes, not counting a closing one).
  if (replayer_ && finished_) c.keyframes = static_cast<int64_t>(replayer_->log().keyframe_trajectory.size());
  if (tracker_ && finished_) {
    c.keyframes = static_cast<int64_t>(tracker_->numKeyframes());
    c.map_points = static_cast<int64_t>(tracker_->numMapPoints());
    // Once finished: the frames without a pose in the saved trajectory (a rolling-shutter camera's first frame
    // reports "not initialised" when it arrives and gets its pose, as the first keyframe, with the second).
    // A frame with a pose in an earlier (archived) map is not lost either.
    int64_t with_pose = 0;
    for (const orb::MapSegment& m : tracker_->mapSegments()) with_pose += static_cast<int64_t>(m.camera.size());
    c.frames_lost = frames_ - with_pose;
  }
  c.tracking_seconds_total = tracking_seconds_total_;
  c.gaussians = gaussians_.load();
  c.mapping_iterations = mapping_iterations_.load();
  c.mapping_busy_seconds = mapping_busy_seconds_.load();
  c.mapping_wall_seconds = mapping_wall_seconds_.load();
  c.peak_gpu_memory_bytes = mapper_ ? peak_gpu_memory_.load() : -1;
  return c;
}

OutputFailures SlamSystem::save(const std::string& out_dir, const PinholeIntrinsics& intrinsics) const {
  namespace fs = std::filesystem;
  const fs::path dir(out_dir);
  const std::string camera = (dir / "CameraTrajectory_TUM.txt").string();
  const std::string keyframes = (dir / "KeyFrameTrajectory_TUM.txt").string();
  OutputFailures failures;
  if (tracker_) {
    failures.attempt(camera, [&] { tracker_->saveCameraTrajectoryTUM(camera); });
    failures.attempt(keyframes, [&] { tracker_->saveKeyFrameTrajectoryTUM(keyframes); });
    const std::string times = (dir / "TrackingTime.txt").string();
    failures.attempt(times, [&] { tracker_->saveTrackingTimes(times); });
    // After a reset the main files hold the last map (the one map.ply was trained in); every map, the
    // last one too, also gets its own pair of files.
    const std::vector<orb::MapSegment> maps = tracker_->mapSegments();
    if (maps.size() > 1) {
      for (const orb::MapSegment& m : maps) {
        const std::string tag = ".map" + std::to_string(m.map_index) + ".txt";
        const std::string cam_m = (dir / ("CameraTrajectory_TUM" + tag)).string();
        const std::string kf_m = (dir / ("KeyFrameTrajectory_TUM" + tag)).string();
        failures.attempt(cam_m, [&] { writeTumTrajectory(cam_m, toTrajectory(m.camera)); });
        failures.attempt(kf_m, [&] { writeTumTrajectory(kf_m, toTrajectory(m.keyframes)); });
      }
    }
  } else {
    // Mapping only: the ground truth's (or --poses') trajectory, or the recorded run's, written as its tracker
    // wrote it.
    const Trajectory cam = cameraTrajectory(), kfs = keyframeTrajectory();
    const TumWriteStyle style = replayer_ ? TumWriteStyle::kOrbSlam3 : TumWriteStyle::kGeoGs;
    if (!cam.empty()) failures.attempt(camera, [&] { writeTumTrajectory(camera, cam, style); });
    if (!kfs.empty()) failures.attempt(keyframes, [&] { writeTumTrajectory(keyframes, kfs, style); });
  }
  if (recorder_) {
    const std::string log = (dir / "keyframes.log").string();
    failures.attempt(log, [&] { recorder_->write(log, cameraTrajectory(), keyframeTrajectory()); });
  }
  if (mapper_) {
    mapper_->save(out_dir, &failures);
    // With pose refinement the map is registered to the refined keyframe poses: every frame's pose with its
    // nearest keyframe's correction is where the map renders that frame (evaluate_rendering reads it).
    if (mapper_->options().optimization.pose_refinement) {
      const std::string refined = (dir / "MapperTrajectory_TUM.txt").string();
      failures.attempt(refined, [&] {
        std::vector<KeyframeCorrection> corrections;
        for (const auto& [id, c] : mapper_->poseCorrections()) corrections.push_back(c);
        writeTumTrajectory(refined, applyKeyframeCorrections(cameraTrajectory(), corrections));
      });
    }
  } else {
    const std::string cams = (dir / "cameras.json").string();
    failures.attempt(cams, [&] { writeCamerasJson(cams, keyframeTrajectory(), intrinsics); });
  }
  return failures;
}

}  // namespace geogs::system
