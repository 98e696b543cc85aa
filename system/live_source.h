// The two LiveSource implementations (system/live_view.h): a running SlamSystem (the examples' --viewer) and a
// fixed map loaded from a PLY (view_map). GL-free.
#pragma once

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <optional>

#include "core/trajectory_io.h"
#include "gaussian_mapper/gaussian_model.h"
#include "system/live_view.h"
#include "system/map_render.h"

namespace geogs::system {

class SlamSystem;
struct FrameOutcome;

/// The Gaussians of one render, kept so that a screenshot can save exactly what it drew.
class ModelSnapshot : public MapSnapshot {
 public:
  explicit ModelSnapshot(mapper::GaussianModel model) : model_(std::move(model)) {}
  int64_t size() const override { return model_.size(); }
  void savePly(const std::string& path) const override;
  const mapper::GaussianModel& model() const { return model_; }

 private:
  mapper::GaussianModel model_;
};

/// Renders `model` (its own device) and rounds it as the mapper's renders/ PNGs are rounded.
MapView renderModelView(std::shared_ptr<const ModelSnapshot> model, const Eigen::Isometry3d& T_cam_world,
                        const PinholeIntrinsics& intrinsics, MapRenderOptions options, const MapRenderControls& controls);

/// A run in progress. The driver owns it, attaches the SlamSystem once it exists and detaches it before the
/// system is destroyed; between frames the driver reports each frame and honours pause and stop.
class RunLiveSource : public LiveSource {
 public:
  RunLiveSource() = default;
  /// `system` must outlive the matching detach(). `intrinsics`: the sequence's undistorted camera.
  void attach(const SlamSystem* system, const PinholeIntrinsics& intrinsics, int64_t total_frames);
  void detach();
  /// After every processed frame (driver thread): pose, status, the frame's colour (copied only when the
  /// window has taken the previous one, so a slow window costs at most one copy per window frame).
  void onFrame(const FrameOutcome& outcome, const ImageRGB8& rgb);
  void setPhase(const std::string& phase);
  void setFinished();
  /// Driver thread, between frames: blocks while paused. Returns at once when not paused or once a stop was
  /// requested.
  void waitWhilePaused();

  LiveSnapshot snapshot(bool with_map_points) const override;
  MapView renderMap(const Eigen::Isometry3d& T_cam_world, const PinholeIntrinsics& intrinsics,
                    const MapRenderControls& controls) const override;
  void setPaused(bool paused) override;
  void requestStop() override;
  bool stopRequested() const override;

 private:
  /// A copy of the running mapper's Gaussians and its render options (null without a mapper). Caller holds mutex_.
  std::shared_ptr<const ModelSnapshot> mapperSnapshotLocked(MapRenderOptions* ro) const;

  mutable std::mutex mutex_;
  std::condition_variable pause_cv_;
  const SlamSystem* system_ = nullptr;
  bool paused_ = false, finished_ = false;
  std::string phase_ = "starting";
  PinholeIntrinsics intrinsics_, raw_intrinsics_;
  int64_t total_frames_ = 0, frames_ = 0;
  double tracking_seconds_ = 0;
  int64_t frames_since_relocalisation_ = -1;  ///< "relocalised" stays on the panel for a second
  TrackingStatus status_ = TrackingStatus::kNotInitialized;
  bool has_pose_ = false;
  Eigen::Isometry3d T_world_cam_ = Eigen::Isometry3d::Identity();
  // Ground-truth mode keeps its own trajectory (the system's is the driver thread's alone there).
  std::vector<Eigen::Vector3d> gt_trajectory_;
  std::vector<Eigen::Isometry3d> gt_keyframes_;
  std::shared_ptr<const ImageRGB8> frame_rgb_;
  Eigen::Isometry3d frame_T_world_cam_ = Eigen::Isometry3d::Identity();
  uint64_t frame_id_ = 0;
  mutable std::atomic<bool> frame_taken_{true};
  // What the viewer shows once the system is gone (detach() keeps it): the window stays on the final map.
  std::optional<LiveSnapshot> final_snapshot_;
  std::shared_ptr<const ModelSnapshot> final_model_;
  MapRenderOptions final_render_options_;
  // For the iterations-per-second figure between two snapshots.
  mutable double last_poll_seconds_ = -1;
  mutable int64_t last_poll_iterations_ = 0;
  mutable double last_rate_ = 0;
};

/// A saved map (view_map): fixed Gaussians and, optionally, a trajectory to overlay.
class ModelLiveSource : public LiveSource {
 public:
  ModelLiveSource(mapper::GaussianModel model, const PinholeIntrinsics& intrinsics, Trajectory trajectory,
                  MapRenderOptions render_options);
  LiveSnapshot snapshot(bool with_map_points) const override;
  MapView renderMap(const Eigen::Isometry3d& T_cam_world, const PinholeIntrinsics& intrinsics,
                    const MapRenderControls& controls) const override;
  void setPaused(bool) override {}
  void requestStop() override {}
  bool stopRequested() const override { return false; }

 private:
  std::shared_ptr<const ModelSnapshot> model_;
  PinholeIntrinsics intrinsics_;
  Trajectory trajectory_;
  MapRenderOptions render_options_;
  Eigen::Vector3d scene_center_ = Eigen::Vector3d::Zero();
  double scene_radius_ = 0;
};

}  // namespace geogs::system
