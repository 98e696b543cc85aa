#include "system/live_source.h"

#include <chrono>

#include "core/error.h"
#include "core/rgbd.h"
#include "gaussian_mapper/ply_io.h"
#include "system/image_metrics.h"
#include "system/slam_system.h"
#include "system/stop_signal.h"

namespace geogs::system {

namespace {

double monotonicSeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

/// How long "relocalised" stays on the panel after the frame that relocalised (about a second at 30 Hz).
constexpr int64_t kRelocalisedFrames = 30;

}  // namespace

void ModelSnapshot::savePly(const std::string& path) const { mapper::savePly(model_, path); }

MapView renderModelView(std::shared_ptr<const ModelSnapshot> model, const Eigen::Isometry3d& T_cam_world,
                        const PinholeIntrinsics& intrinsics, MapRenderOptions options, const MapRenderControls& controls) {
  options.sh_degree = controls.sh_degree;
  options.scale_modifier = controls.scale_modifier;
  MapView view;
  const double t0 = monotonicSeconds();
  if (!model || model->size() == 0) {
    view.image = toRgb8(ImageF(intrinsics.width, intrinsics.height, 3, options.white_background ? 1.0f : 0.0f));
  } else {
    view.image = toRgb8(renderMap(model->model(), T_cam_world, intrinsics, options));
    view.snapshot = std::move(model);
  }
  view.render_seconds = monotonicSeconds() - t0;
  return view;
}

// ---- RunLiveSource --------------------------------------------------------------------------------------

void RunLiveSource::attach(const SlamSystem* system, const PinholeIntrinsics& intrinsics, int64_t total_frames) {
  std::lock_guard<std::mutex> lock(mutex_);
  system_ = system;
  raw_intrinsics_ = intrinsics;
  intrinsics_ = intrinsics;
  intrinsics_.dist = {0, 0, 0, 0, 0};  // the map lives in undistorted image space
  total_frames_ = total_frames;
  phase_ = "running";
}

void RunLiveSource::detach() {
  // The window may stay open on the final map after the system is gone: keep what it showed last.
  LiveSnapshot last = snapshot(true);
  std::shared_ptr<const ModelSnapshot> model;
  MapRenderOptions ro;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    model = mapperSnapshotLocked(&ro);
  }
  std::lock_guard<std::mutex> lock(mutex_);
  final_snapshot_ = std::move(last);
  final_model_ = std::move(model);
  final_render_options_ = ro;
  system_ = nullptr;
}

void RunLiveSource::onFrame(const FrameOutcome& outcome, const ImageRGB8& rgb) {
  // The copy happens outside the lock; only the pointer swap is under it.
  std::shared_ptr<const ImageRGB8> copy;
  if (frame_taken_.exchange(false)) {
    ImageRGB8 shown = rgb;
    PinholeIntrinsics k;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      k = raw_intrinsics_;
    }
    if (k.hasDistortion() && k.width == rgb.width() && k.height == rgb.height()) {
      // As the tracker and the mapper see it, so that the residual against the render means something.
      ImageF no_depth(rgb.width(), rgb.height(), 1, 0.0f);
      undistortRgbd(k, shown, no_depth);
    }
    copy = std::make_shared<const ImageRGB8>(std::move(shown));
  }
  std::lock_guard<std::mutex> lock(mutex_);
  ++frames_;
  tracking_seconds_ += outcome.tracking_seconds;
  if (outcome.status == TrackingStatus::kRelocalized) frames_since_relocalisation_ = 0;
  else if (frames_since_relocalisation_ >= 0) ++frames_since_relocalisation_;
  status_ = outcome.status;
  if (outcome.status == TrackingStatus::kTracking && frames_since_relocalisation_ >= 0 &&
      frames_since_relocalisation_ < kRelocalisedFrames)
    status_ = TrackingStatus::kRelocalized;
  if (outcome.tracked) {
    has_pose_ = true;
    T_world_cam_ = outcome.T_world_cam;
    if (outcome.status == TrackingStatus::kGroundTruth) {
      gt_trajectory_.push_back(outcome.T_world_cam.translation());
      if (outcome.keyframe) gt_keyframes_.push_back(outcome.T_world_cam);
    }
  }
  if (copy) {
    frame_rgb_ = std::move(copy);
    frame_T_world_cam_ = outcome.T_world_cam;
    ++frame_id_;
  } else {
    frame_taken_ = false;  // the window has not taken the last one yet
  }
}

void RunLiveSource::setPhase(const std::string& phase) {
  std::lock_guard<std::mutex> lock(mutex_);
  phase_ = phase;
}

void RunLiveSource::setFinished() {
  std::lock_guard<std::mutex> lock(mutex_);
  finished_ = true;
  phase_ = "done";
}

void RunLiveSource::waitWhilePaused() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (paused_ && !stopRequested()) {
    phase_ = "paused";
    pause_cv_.wait_for(lock, std::chrono::milliseconds(100));  // also wakes for a Ctrl-C
  }
  if (phase_ == "paused") phase_ = "running";
}

void RunLiveSource::setPaused(bool paused) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    paused_ = paused;
  }
  pause_cv_.notify_all();
}

bool RunLiveSource::stopRequested() const { return system::stopRequested(); }

void RunLiveSource::requestStop() {
  system::requestStop();
  pause_cv_.notify_all();
}

LiveSnapshot RunLiveSource::snapshot(bool with_map_points) const {
  std::lock_guard<std::mutex> lock(mutex_);
  LiveSnapshot s;
  s.started = system_ != nullptr || finished_;
  s.finished = finished_;
  s.phase = phase_;
  s.frame = frames_;
  s.total_frames = total_frames_;
  s.status = status_;
  s.tracking_fps = tracking_seconds_ > 0 ? frames_ / tracking_seconds_ : 0;
  s.intrinsics = intrinsics_;
  s.has_pose = has_pose_;
  s.T_world_cam = T_world_cam_;
  s.frame_rgb = frame_rgb_;
  s.frame_id = frame_id_;
  s.frame_T_world_cam = frame_T_world_cam_;
  frame_taken_ = true;
  if (!system_) {
    if (!final_snapshot_) return s;
    // After the run: the last state it had, with the phase and progress of now.
    LiveSnapshot f = *final_snapshot_;
    f.started = s.started;
    f.finished = s.finished;
    f.phase = s.phase;
    f.frame = s.frame;
    f.mapping_iterations_per_second = 0;
    return f;
  }
  // Each accessor below copies under its owner's lock; none renders or waits for a training iteration.
  if (const orb::Tracker* tracker = system_->tracker()) {
    for (const auto& [t, T] : tracker->cameraTrajectory()) s.trajectory.push_back(T.translation());
    for (const auto& [t, T] : tracker->keyFrameTrajectory()) s.keyframe_poses.push_back(T);
    if (with_map_points) s.map_points = tracker->mapPointPositions();
    s.map_points.shrink_to_fit();
    s.keyframes = static_cast<int64_t>(s.keyframe_poses.size());
    s.map_point_count = static_cast<int64_t>(tracker->numMapPoints());
  } else {
    s.trajectory = gt_trajectory_;
    s.keyframe_poses = gt_keyframes_;
    s.keyframes = static_cast<int64_t>(gt_keyframes_.size());
  }
  if (const mapper::GaussianMapper* m = system_->gaussianMapper()) {
    const mapper::MapperStats st = m->stats();
    s.gaussians = st.gaussians;
    s.mapping_iterations = st.iterations;
    s.device_memory_bytes = st.peak_gpu_memory_bytes > 0 ? st.peak_gpu_memory_bytes : -1;
    const double now = monotonicSeconds();
    if (last_poll_seconds_ >= 0 && now - last_poll_seconds_ >= 0.5) {
      last_rate_ = (st.iterations - last_poll_iterations_) / (now - last_poll_seconds_);
      last_poll_seconds_ = now;
      last_poll_iterations_ = st.iterations;
    } else if (last_poll_seconds_ < 0) {
      last_poll_seconds_ = now;
      last_poll_iterations_ = st.iterations;
    }
    s.mapping_iterations_per_second = last_rate_;
  }
  return s;
}

std::shared_ptr<const ModelSnapshot> RunLiveSource::mapperSnapshotLocked(MapRenderOptions* ro) const {
  if (!system_ || !system_->gaussianMapper()) return nullptr;
  const mapper::GaussianMapper& m = *system_->gaussianMapper();
  // The mapper's background and clipping planes, so that the viewer renders as its renders/ do.
  ro->white_background = m.options().training.white_background;
  ro->z_near = m.options().training.z_near;
  ro->z_far = m.options().training.z_far;
  return std::make_shared<const ModelSnapshot>(m.snapshotModel());
}

MapView RunLiveSource::renderMap(const Eigen::Isometry3d& T_cam_world, const PinholeIntrinsics& intrinsics,
                                 const MapRenderControls& controls) const {
  std::shared_ptr<const ModelSnapshot> model;
  MapRenderOptions ro;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (system_) {
      // The mapper's own lock is taken (and released) inside: a copy, then the render below without locks.
      model = mapperSnapshotLocked(&ro);
    } else if (final_model_) {
      model = final_model_;
      ro = final_render_options_;
    }
  }
  return renderModelView(std::move(model), T_cam_world, intrinsics, ro, controls);
}

// ---- ModelLiveSource ------------------------------------------------------------------------------------

ModelLiveSource::ModelLiveSource(mapper::GaussianModel model, const PinholeIntrinsics& intrinsics,
                                 Trajectory trajectory, MapRenderOptions render_options)
    : model_(std::make_shared<const ModelSnapshot>(std::move(model))),
      intrinsics_(intrinsics),
      trajectory_(std::move(trajectory)),
      render_options_(render_options) {
  render_options_.Check();
  const mapper::GaussianModel& m = model_->model();
  if (m.size() > 0) {
    // Median centre and the 90th-percentile distance from it: a few stray Gaussians far out (common in trained
    // maps) must not push the initial orbit away from the scene.
    torch::NoGradGuard no_grad;
    const torch::Tensor means = m.means().detach().to(torch::kCPU, torch::kDouble);
    const torch::Tensor c = std::get<0>(means.median(0));
    const torch::Tensor d = (means - c).norm(2, 1);
    scene_radius_ = d.numel() > 1 ? d.quantile(0.9).item<double>() : 0.0;
    scene_center_ = Eigen::Vector3d(c[0].item<double>(), c[1].item<double>(), c[2].item<double>());
  }
}

LiveSnapshot ModelLiveSource::snapshot(bool) const {
  LiveSnapshot s;
  s.started = s.finished = true;
  s.phase = "map";
  s.status = TrackingStatus::kGroundTruth;
  s.gaussians = model_->size();
  s.intrinsics = intrinsics_;
  s.max_sh_degree = model_->model().maxShDegree();
  s.scene_center = scene_center_;
  s.scene_radius = scene_radius_;
  for (const StampedPose& p : trajectory_) s.trajectory.push_back(p.T_world_cam.translation());
  s.frame = static_cast<int64_t>(trajectory_.size());
  return s;
}

MapView ModelLiveSource::renderMap(const Eigen::Isometry3d& T_cam_world, const PinholeIntrinsics& intrinsics,
                                   const MapRenderControls& controls) const {
  return renderModelView(model_, T_cam_world, intrinsics, render_options_, controls);
}

}  // namespace geogs::system
