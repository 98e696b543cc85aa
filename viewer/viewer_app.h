// The viewer's window: the Gaussian map rendered from a free orbit / fly camera or following the tracked camera,
// the latest input frame beside the render of the map from its tracked pose and their residual, overlays
// (trajectory, keyframe frusta, the current camera, map points) and a panel (tracking state and rates, counts,
// memory, progress, pause, screenshot, camera and render controls). Used by the live viewer (--viewer) and by
// view_map (a saved PLY).
//
// Threads: the window runs on the calling thread; one render thread asks the LiveSource for map renders (a copy
// of the map, rendered without any of the run's locks) and the window shows the newest one, so the UI rate does
// not depend on the map-render rate (both are on the panel). The map pane is shown 1:1 whenever the render is at
// full resolution; when renders are slow the resolution drops (1/2, 1/4) so the view keeps up with the camera.
#pragma once

#include <Eigen/Geometry>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "core/camera.h"
#include "core/image.h"
#include "system/live_view.h"

namespace geogs::viewer {

struct ViewerAppOptions {
  system::LiveViewerOptions live;
  bool offline = false;  ///< view_map: a fixed map (SH-degree and scale controls; no input-frame panes)
  std::string title = "GeoGS-SLAM";
  /// First view (camera-to-world); else the tracked camera (live) or an orbit around the map (offline).
  std::optional<Eigen::Isometry3d> initial_T_world_cam;
  /// Live runs: at most this many map renders per second (each costs a render's CPU or GPU time that the
  /// mapper would otherwise use); 0 = as fast as they come.
  double max_map_renders_per_second = 10;
  /// > 0: a benchmark of this many seconds (view_map --benchmark): the orbit turns by itself at 0.5 rad/s, the
  /// map renders at full resolution, then the window closes and benchmarkResult() has the figures.
  double benchmark_seconds = 0;
};

struct ViewerBenchmarkResult {
  double seconds = 0;
  int64_t ui_frames = 0, map_renders = 0;
  double ui_fps = 0, map_renders_per_second = 0;
  double render_ms_median = 0, render_ms_p90 = 0;  ///< the render alone (source.renderMap's render_seconds)
  int width = 0, height = 0;                        ///< map pane
};

class ViewerApp {
 public:
  /// Opens the window (throws std::runtime_error with the reason when it cannot).
  ViewerApp(system::LiveSource& source, ViewerAppOptions options);
  ~ViewerApp();
  ViewerApp(const ViewerApp&) = delete;
  ViewerApp& operator=(const ViewerApp&) = delete;

  /// Runs the window until the user closes it, or `finished()` returns true and the run was stopped, failed
  /// (`failed()`) or close_on_finish is set. Returns true when the user closed it before the run finished
  /// (the caller then stops the run).
  bool run(const std::function<bool()>& finished, const std::function<bool()>& failed);

  /// GL_RENDERER / GL_VERSION of the window's context.
  std::string renderer() const;
  /// After run() with benchmark_seconds > 0.
  ViewerBenchmarkResult benchmarkResult() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

/// view_map --screenshot: opens a window of exactly the camera's size, draws the map render of T_world_cam
/// into it 1:1 (no overlays, no panel) and returns the window's pixels read back with glReadPixels.
/// `renderer` (optional) receives GL_RENDERER / GL_VERSION.
ImageRGB8 windowScreenshot(system::LiveSource& source, const Eigen::Isometry3d& T_world_cam,
                           const PinholeIntrinsics& intrinsics, const system::MapRenderControls& controls,
                           std::string* renderer = nullptr);

}  // namespace geogs::viewer
