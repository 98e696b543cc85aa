// view_map: opens a saved Gaussian map (a standard 3DGS PLY: ours, and the binary little-endian files of the
// INRIA code, gsplat and Photo-SLAM) in the viewer's window, offline.
//
//   view_map <map.ply> [camera.yaml] [trajectory.txt] [--pose "tx ty tz qx qy qz qw"] [--screenshot FILE]
//            [--background black|white] [--device cpu|cuda] [--sh-degree N] [--scale-modifier S] [--size WxH]
//            [--window-screenshot FILE] [--benchmark SECONDS]
//
// camera.yaml (an ORB-SLAM3-style camera file with width and height) sets the field of view and the screenshot
// size (default 640x480, fx = fy = 525, the TUM / Kinect camera). trajectory.txt (TUM format) is drawn over the
// map and its first pose is the first view. --pose (TUM order, camera-to-world) sets the first view instead.
// --screenshot FILE renders that one view in a window of exactly the camera's size, reads it back from the
// window (glReadPixels) into FILE (PNG) and exits: the same pixels as render_trajectory's CPU render of the pose.
// --window-screenshot FILE saves the whole window (map pane and panel) once the first full-resolution render is
// in, and exits. --benchmark SECONDS turns the orbit by itself with full-resolution renders and prints the UI
// rate and the map-render rate (a table and one JSON line).
#include <cstdio>
#include <iostream>
#include <sstream>
#include <string>
#include <tuple>

#include "core/camera_file.h"
#include "core/command_line.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/json.h"
#include "core/trajectory_io.h"
#include "gaussian_mapper/ply_io.h"
#include "system/live_source.h"
#include "system/map_render.h"
#include "viewer/viewer_app.h"

using namespace geogs;

namespace {

bool endsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

Eigen::Isometry3d parsePose(const std::string& text) {
  std::istringstream in(text);
  double v[7];
  for (double& x : v)
    if (!(in >> x)) throwInputError("command line", "--pose", text, "must be 7 numbers: tx ty tz qx qy qz qw");
  std::string rest;
  if (in >> rest) throwInputError("command line", "--pose", text, "must be exactly 7 numbers: tx ty tz qx qy qz qw");
  Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
  if (!(q.norm() > 1e-6)) throwInputError("command line", "--pose", text, "has a zero quaternion");
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = q.normalized().toRotationMatrix();
  T.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
  return T;
}

int run(int argc, char** argv) {
  std::vector<std::string> pos;
  std::string background = "black", device_name = "cpu", screenshot, pose_text, size_text, window_screenshot;
  double benchmark_seconds = 0;
  system::MapRenderControls controls;
  CLI::App cli{"Shows a saved Gaussian map (3DGS PLY) in the window: orbit / fly / follow the trajectory; "
               "--screenshot renders one view with the CPU or CUDA rasterizer and exits"};
  cli.add_option("FILES", pos, "map.ply, then optionally camera.yaml (its pinhole part) and a TUM trajectory")
      ->required()
      ->expected(1, 3);
  cli.add_option("--background", background, "black or white")->capture_default_str();
  cli.add_option("--device", device_name, "cpu or cuda")->capture_default_str();
  cli.add_option("--screenshot", screenshot, "render the view to this PNG and exit");
  cli.add_option("--pose", pose_text, "the view's world-from-camera pose \"tx ty tz qx qy qz qw\"");
  cli.add_option("--size", size_text, "window size WxH");
  cli.add_option("--window-screenshot", window_screenshot, "save the whole window (map and panel) to this PNG");
  cli.add_option("--benchmark", benchmark_seconds, "run the UI this many seconds and print its frame rates")
      ->check(geogs::kFinite);
  cli.add_option("--sh-degree", controls.sh_degree, "spherical-harmonics degree shown (-1: the map's)");
  cli.add_option("--scale-modifier", controls.scale_modifier, "Gaussian scale factor")->check(geogs::kFinite);
  if (const auto rc = parseCommandLine(cli, argc, argv)) return *rc;
  if (pos.empty() || pos.size() > 3) throwInputError("command line", "positional arguments", pos.size(), "must be 1 to 3");
  if (background != "black" && background != "white")
    throwInputError("command line", "--background", background, "must be black or white");
  if (controls.sh_degree < -1 || controls.sh_degree > 3)
    throwInputError("command line", "--sh-degree", controls.sh_degree, "must be in [0, 3]");
  if (!(controls.scale_modifier > 0)) throwInputError("command line", "--scale-modifier", controls.scale_modifier, "must be > 0");
  if (benchmark_seconds < 0 || benchmark_seconds > 3600)
    throwInputError("command line", "--benchmark", benchmark_seconds, "must be in (0, 3600] seconds");
  std::string camera_path, trajectory_path;
  for (size_t i = 1; i < pos.size(); ++i) {
    const bool yaml = endsWith(pos[i], ".yaml") || endsWith(pos[i], ".yml");
    std::string& slot = yaml ? camera_path : trajectory_path;
    if (!slot.empty()) throwInputError("command line", "positional arguments", pos[i], "gives a second " + std::string(yaml ? "camera file" : "trajectory"));
    slot = pos[i];
  }

  PinholeIntrinsics k;
  k.width = 640;
  k.height = 480;
  k.fx = k.fy = 525.0;
  k.cx = 319.5;
  k.cy = 239.5;
  if (!camera_path.empty()) {
    k = readCameraYaml(camera_path).intrinsics;
    if (k.width <= 0 || k.height <= 0)
      throwInputError(camera_path, "Camera.width/Camera.height", "(missing)", "are required to show the map");
    k.dist = {0, 0, 0, 0, 0};  // the map lives in undistorted image space
  }
  k.check(camera_path.empty() ? "default camera" : camera_path);
  Trajectory trajectory;
  if (!trajectory_path.empty()) trajectory = readTumTrajectory(trajectory_path);
  std::optional<Eigen::Isometry3d> first_view;
  if (!pose_text.empty()) first_view = parsePose(pose_text);
  else if (!trajectory.empty()) first_view = trajectory.front().T_world_cam;

  // Every input is checked before the map is loaded or a window opens.
  const torch::Device device = system::parseTorchDevice(device_name, "--device");
  mapper::GaussianModel model = mapper::loadPly(pos[0], device);
  std::printf("view_map: %s, %lld Gaussians, SH degree %d\n", pos[0].c_str(), static_cast<long long>(model.size()),
              model.maxShDegree());
  system::MapRenderOptions ro;
  ro.white_background = background == "white";
  system::ModelLiveSource source(std::move(model), k, trajectory, ro);

  if (!screenshot.empty()) {
    if (!first_view) throwInputError("command line", "--screenshot", screenshot, "needs --pose or a trajectory (the view to render)");
    std::string renderer;
    const ImageRGB8 pixels = viewer::windowScreenshot(source, *first_view, k, controls, &renderer);
    writePNG(screenshot, pixels);
    std::printf("view_map: GL_RENDERER %s\nview_map: wrote %s (%dx%d)\n", renderer.c_str(), screenshot.c_str(),
                pixels.width(), pixels.height());
    return 0;
  }
  viewer::ViewerAppOptions o;
  o.offline = true;
  o.title = "view_map: " + pos[0];
  o.initial_T_world_cam = first_view;
  if (!size_text.empty()) {
    std::tie(o.live.window_width, o.live.window_height) = parseWxH("--size", size_text);
  } else {
    o.live.window_width = k.width + 380;  // the panel's column; the map pane is then the camera's size
    o.live.window_height = k.height;
  }
  o.benchmark_seconds = benchmark_seconds;
  if (!window_screenshot.empty()) {
    o.live.screenshot_at_frame = 0;  // as soon as a full-resolution render of the first view is drawn
    o.live.screenshot_path = window_screenshot;
    o.live.close_on_finish = true;
  }
  o.live.Check();
  viewer::ViewerApp app(source, o);
  std::printf("view_map: GL_RENDERER %s\n", app.renderer().c_str());
  const bool done_at_once = !window_screenshot.empty();
  app.run([&] { return done_at_once; }, [] { return false; });
  if (benchmark_seconds > 0) {
    const viewer::ViewerBenchmarkResult b = app.benchmarkResult();
    const int threads = torch::get_num_threads();
    std::printf("| map pane | Gaussians | threads | UI FPS | map renders / s | render ms median | render ms p90 |\n"
                "|---|---|---|---|---|---|---|\n| %dx%d | %lld | %d | %.1f | %.1f | %.1f | %.1f |\n",
                b.width, b.height, static_cast<long long>(source.snapshot(false).gaussians), threads, b.ui_fps,
                b.map_renders_per_second, b.render_ms_median, b.render_ms_p90);
    using geogs::jsonRounded;
    const geogs::Json line = {{"benchmark", "view_map"},
                              {"width", b.width},
                              {"height", b.height},
                              {"gaussians", source.snapshot(false).gaussians},
                              {"threads", threads},
                              {"seconds", jsonRounded(b.seconds, 2)},
                              {"ui_fps", jsonRounded(b.ui_fps, 2)},
                              {"map_renders_per_second", jsonRounded(b.map_renders_per_second, 2)},
                              {"render_ms_median", jsonRounded(b.render_ms_median, 2)},
                              {"render_ms_p90", jsonRounded(b.render_ms_p90, 2)},
                              {"renderer", app.renderer()}};
    std::printf("%s\n", geogs::jsonLine(line).c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const InputError& e) {
    std::cerr << "view_map: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "view_map: error: " << e.what() << "\n";
    return 1;
  }
}
