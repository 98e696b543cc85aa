// What a live viewer may see of a run, and how the run hands it the main thread. GL-free: the window
// itself lives in viewer/ (a library above system/), loaded at run time only with --viewer, so nothing
// here or below depends on GL and a run without --viewer never maps a GL library.
//
//   driver (main thread)  --LiveViewer::run(source, work)-->  window loop on the main thread (GLFW wants it)
//                                                              work() on a worker thread: the whole run
//   window / render thread --LiveSource::snapshot()/renderMap()--> copies under the owners' locks
//
// The viewer only reads, through snapshots: a snapshot costs a copy under the owner's lock (the tracker's
// map mutex, the mapper's model mutex), never a render; rendering runs on the viewer's thread on the copy,
// so tracking and mapping never wait for the window.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/image.h"

namespace geogs::system {

/// The tracker's state as a user reads it (kGroundTruth: mapping-only runs, poses from the dataset).
enum class TrackingStatus { kNotInitialized, kTracking, kLost, kRelocalized, kGroundTruth };
const char* toString(TrackingStatus status);  ///< "not initialised", "tracking", "lost", "relocalised", "ground truth"

/// Everything but the Gaussians, copied out for one window frame.
struct LiveSnapshot {
  bool started = false;   ///< the system exists (files parsed, sequence opened)
  bool finished = false;  ///< work() returned: outputs are saved
  std::string phase = "starting";  ///< "starting", "running", "paused", "final mapping", "saving", "done"
  int64_t frame = 0, total_frames = 0;
  TrackingStatus status = TrackingStatus::kNotInitialized;
  double tracking_fps = 0;                   ///< frames per second of tracking time (as summary.json)
  double mapping_iterations_per_second = 0;  ///< over the last poll interval of the window
  int64_t keyframes = 0, gaussians = 0, mapping_iterations = 0, map_point_count = 0;
  int64_t device_memory_bytes = -1;  ///< CUDA caching allocator peak; -1 on the CPU
  PinholeIntrinsics intrinsics;      ///< undistorted camera of the sequence (width 0 before start)
  std::vector<Eigen::Vector3d> trajectory;       ///< camera centres (world) of the tracked frames, in order
  std::vector<Eigen::Isometry3d> keyframe_poses; ///< T_world_cam of the current keyframes
  std::vector<Eigen::Vector3d> map_points;       ///< the tracker's map points (world), when asked for
  bool has_pose = false;
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();  ///< the latest tracked pose
  uint64_t frame_id = 0;  ///< increments with every input frame that `frame_rgb` shows
  std::shared_ptr<const ImageRGB8> frame_rgb;  ///< the latest input frame (undistorted colour)
  Eigen::Isometry3d frame_T_world_cam = Eigen::Isometry3d::Identity();  ///< its pose (has_pose)
  // A saved map only (view_map): where the Gaussians are, for the initial orbit, and their SH degree.
  Eigen::Vector3d scene_center = Eigen::Vector3d::Zero();
  double scene_radius = 0;  ///< 0: unknown
  int max_sh_degree = -1;   ///< -1: unknown
};

/// A copy of the Gaussian map as one render used it (so that a screenshot can dump what it drew).
class MapSnapshot {
 public:
  virtual ~MapSnapshot() = default;
  virtual int64_t size() const = 0;
  /// Standard 3DGS PLY of exactly the Gaussians that were rendered (smoothing filter baked in).
  virtual void savePly(const std::string& path) const = 0;
};

/// What the viewer's panel may change about a render (view_map's SH-degree and scale-modifier controls).
struct MapRenderControls {
  int sh_degree = -1;           ///< -1: the map's active degree; else clamped to [0, its maximum]
  double scale_modifier = 1.0;  ///< multiplies every Gaussian's scale (as the INRIA viewer's slider)
};

struct MapView {
  ImageRGB8 image;  ///< intrinsics.width x intrinsics.height RGB, clamped and rounded as renders/ PNGs
  std::shared_ptr<const MapSnapshot> snapshot;  ///< null when the map was empty
  double render_seconds = 0;  ///< the render alone (not the snapshot copy)
};

/// The run as the viewer sees it. Every method is thread-safe and may be called from any viewer thread.
class LiveSource {
 public:
  virtual ~LiveSource() = default;
  /// with_map_points = false skips the copy of the tracker's points (the overlay is off).
  virtual LiveSnapshot snapshot(bool with_map_points) const = 0;
  /// Renders the current Gaussian map at T_cam_world (a copy taken under the mapper's lock, then rendered
  /// without it; on the mapper's device). Intrinsics are pinhole, undistorted.
  virtual MapView renderMap(const Eigen::Isometry3d& T_cam_world, const PinholeIntrinsics& intrinsics,
                            const MapRenderControls& controls) const = 0;
  /// Pauses / resumes the input between frames (the mapper keeps training on what it has).
  virtual void setPaused(bool paused) = 0;
  /// Stops the run the way Ctrl-C does (outputs saved, exit 130).
  virtual void requestStop() = 0;
  /// True once the run was asked to stop (Ctrl-C, SIGTERM, requestStop()): the window closes when work() ends.
  virtual bool stopRequested() const = 0;
};

struct LiveViewerOptions {
  int window_width = 1280, window_height = 720;  ///< initial window size (screen pixels)
  /// Close the window (and return from run()) when work() has finished; otherwise it stays open on the
  /// final map until the user closes it.
  bool close_on_finish = false;
  /// Screenshot of the window (PNG) when the run reaches this input frame (-1: never); the map pane is
  /// also saved alone, beside it, with the Gaussians it drew (PLY) and its pose and camera (scripts, tests).
  int64_t screenshot_at_frame = -1;
  std::string screenshot_path;
  bool overlays = true;       ///< trajectory, keyframes, camera, map points drawn over the map
  std::string follow = "follow";  ///< initial camera: "follow" (the tracked camera), "orbit" or "fly"
  void Check() const;
};

/// A window that owns the main thread for the length of a run.
class LiveViewer {
 public:
  virtual ~LiveViewer() = default;
  /// Runs work() on a worker thread and the window on the calling (main) thread; returns after work()
  /// has returned and, unless close_on_finish, the user closed the window. Closing it early calls
  /// source.requestStop() and waits for work() to save. An exception from work() is rethrown here.
  virtual void run(LiveSource& source, const std::function<void()>& work) = 0;
};

/// Loads the viewer library (libgeogs_live_viewer.so beside the binary's lib/ folder) and opens its window.
/// Returns null and sets *why when there is no display, the library was not built (GEOGS_WITH_VIEWER) or the
/// window cannot open: the caller then runs headless. Only this call maps GL libraries into the process.
std::unique_ptr<LiveViewer> openLiveViewer(const LiveViewerOptions& options, std::string* why);

/// The symbol the viewer library exports (C linkage, so dlsym finds it): creates the window or returns null
/// with a reason in `why` (at most why_size bytes, NUL-terminated). `abi` must equal kLiveViewerAbi.
constexpr int kLiveViewerAbi = 1;
using CreateLiveViewerFn = LiveViewer* (*)(int abi, const LiveViewerOptions* options, char* why, size_t why_size);
constexpr const char* kCreateLiveViewerSymbol = "geogs_create_live_viewer";

}  // namespace geogs::system
