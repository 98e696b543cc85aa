#include "viewer/viewer_app.h"

#include <GLFW/glfw3.h>
#include <imgui.h>

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <utility>

#include "core/atomic_file.h"
#include "core/camera_file.h"
#include "core/image_io.h"
#include "core/json.h"
#include "viewer/camera_control.h"
#include "viewer/gl_window.h"
#include "viewer/overlay_geometry.h"

namespace geogs::viewer {

namespace {

using Clock = std::chrono::steady_clock;
double secondsSince(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

/// Width of the panel column right of the map pane (screen pixels). A window of (camera width + kPanelWidth) x
/// camera height shows the map pane exactly at the sequence's camera.
constexpr int kPanelWidth = 380;
constexpr double kOverlayNear = 0.02;  ///< m: overlays clip at this depth

struct RenderJob {
  uint64_t id = 0;
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
  PinholeIntrinsics k;  ///< at render resolution
  system::MapRenderControls controls;
  int divisor = 1;  ///< pane pixels per render pixel
  bool operator==(const RenderJob& o) const {
    return T_world_cam.matrix() == o.T_world_cam.matrix() && k.width == o.k.width && k.height == o.k.height &&
           k.fx == o.k.fx && k.fy == o.k.fy && k.cx == o.k.cx && k.cy == o.k.cy &&
           controls.sh_degree == o.controls.sh_degree && controls.scale_modifier == o.controls.scale_modifier;
  }
};

struct RenderDone {
  RenderJob job;
  system::MapView view;
  std::shared_ptr<const ImageRGB8> frame;  ///< tracked-pose renders: the input frame they are compared with
};

/// One thread that renders the newest requested view (map pane) and, in between, the tracked-pose view.
class RenderWorker {
 public:
  RenderWorker(system::LiveSource& source, double max_main_hz) : source_(source), max_main_hz_(max_main_hz) {
    thread_ = std::thread([this] { loop(); });
  }
  ~RenderWorker() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }
  void submitMain(const RenderJob& job) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      main_job_ = job;
    }
    cv_.notify_all();
  }
  void submitTracked(const RenderJob& job, std::shared_ptr<const ImageRGB8> frame) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      tracked_job_ = job;
      tracked_frame_ = std::move(frame);
    }
    cv_.notify_all();
  }
  std::optional<RenderDone> takeMain() {
    std::lock_guard<std::mutex> lock(mutex_);
    return std::exchange(main_done_, std::nullopt);
  }
  std::optional<RenderDone> takeTracked() {
    std::lock_guard<std::mutex> lock(mutex_);
    return std::exchange(tracked_done_, std::nullopt);
  }
  /// Every main render's time (ms) so far.
  std::vector<double> renderTimesMs() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return render_ms_;
  }
  /// Main renders per second over the last two seconds, and the last one's time.
  void rates(double* hz, double* last_ms, std::string* error) const {
    std::lock_guard<std::mutex> lock(mutex_);
    *hz = hz_;
    *last_ms = last_ms_;
    *error = error_;
  }

 private:
  void loop() {
    // Below the run and the window: on a full CPU (2 cores: tracking, mapping, the window) a map render waits,
    // the UI and the SLAM threads do not. Linux nice values are per thread; the render's OpenMP team, created
    // by this thread's first parallel region, inherits it.
    errno = 0;
    const int nice_now = getpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)));
    if (errno == 0) setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), std::min(19, nice_now + 5));
    std::unique_lock<std::mutex> lock(mutex_);
    auto window_start = Clock::now();
    int in_window = 0;
    while (true) {
      const double min_interval = max_main_hz_ > 0 ? 1.0 / max_main_hz_ : 0.0;
      const bool main_due = main_job_ && secondsSince(last_main_) >= min_interval;
      if (stop_) return;
      if (!main_due && !tracked_job_) {
        if (main_job_) cv_.wait_for(lock, std::chrono::duration<double>(min_interval - secondsSince(last_main_)));
        else cv_.wait(lock);
        continue;
      }
      const bool do_main = main_due;
      RenderJob job = do_main ? *main_job_ : *tracked_job_;
      std::shared_ptr<const ImageRGB8> frame = do_main ? nullptr : tracked_frame_;
      (do_main ? main_job_ : tracked_job_) = std::nullopt;
      if (do_main) last_main_ = Clock::now();
      lock.unlock();
      RenderDone done;
      std::string error;
      try {
        done.job = job;
        done.view = source_.renderMap(job.T_world_cam.inverse(), job.k, job.controls);
        done.frame = std::move(frame);
      } catch (const std::exception& e) {
        error = e.what();  // shown on the panel; the run goes on
      }
      lock.lock();
      error_ = error;
      if (!error.empty()) continue;
      if (do_main) {
        last_ms_ = done.view.render_seconds * 1e3;
        render_ms_.push_back(last_ms_);
        main_done_ = std::move(done);
        ++in_window;
        const double span = secondsSince(window_start);
        if (span >= 2.0) {
          hz_ = in_window / span;
          in_window = 0;
          window_start = Clock::now();
        } else if (hz_ == 0 && span > 0.25) {
          hz_ = in_window / span;
        }
      } else {
        tracked_done_ = std::move(done);
      }
    }
  }

  system::LiveSource& source_;
  const double max_main_hz_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::optional<RenderJob> main_job_, tracked_job_;
  std::shared_ptr<const ImageRGB8> tracked_frame_;
  std::optional<RenderDone> main_done_, tracked_done_;
  Clock::time_point last_main_{};
  double hz_ = 0, last_ms_ = 0;
  std::vector<double> render_ms_;
  std::string error_;
  std::thread thread_;
};

/// Mean of 2x2 blocks (the PinholeIntrinsics::scaled(0.5) convention: c' = (c + 0.5) / 2 - 0.5).
ImageRGB8 halve(const ImageRGB8& in) {
  ImageRGB8 out(in.width() / 2, in.height() / 2, 3);
  for (int y = 0; y < out.height(); ++y)
    for (int x = 0; x < out.width(); ++x)
      for (int c = 0; c < 3; ++c) {
        const int s = in.at(2 * x, 2 * y, c) + in.at(2 * x + 1, 2 * y, c) + in.at(2 * x, 2 * y + 1, c) +
                      in.at(2 * x + 1, 2 * y + 1, c);
        out.at(x, y, c) = static_cast<uint8_t>((s + 2) / 4);
      }
  return out;
}

/// |a - b| per channel, times `gain` (clamped); the mean absolute difference (0..255) in *mean.
ImageRGB8 residual(const ImageRGB8& a, const ImageRGB8& b, int gain, double* mean) {
  ImageRGB8 out(a.width(), a.height(), 3);
  double sum = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const int d = std::abs(static_cast<int>(a.data()[i]) - static_cast<int>(b.data()[i]));
    sum += d;
    out.data()[i] = static_cast<uint8_t>(std::min(255, d * gain));
  }
  *mean = a.size() ? sum / a.size() : 0;
  return out;
}

std::string formatBytes(int64_t b) {
  char buf[32];
  if (b < 0) return "n/a (CPU)";
  std::snprintf(buf, sizeof(buf), "%.1f MiB", b / (1024.0 * 1024.0));
  return buf;
}

void writePose(const std::string& path, const Eigen::Isometry3d& T_world_cam) {
  writeFileAtomically(path, [&](std::ostream& out) {
    const Eigen::Quaterniond q(T_world_cam.linear());
    const Eigen::Vector3d t = T_world_cam.translation();
    out.precision(17);
    out << "# timestamp tx ty tz qx qy qz qw (camera-to-world, TUM order)\n0 " << t.x() << " " << t.y() << " "
        << t.z() << " " << q.x() << " " << q.y() << " " << q.z() << " " << q.w() << "\n";
  });
}

enum class CameraMode { kFollow, kOrbit, kFly };

}  // namespace

struct ViewerApp::Impl {
  Impl(system::LiveSource& s, ViewerAppOptions o)
      : source(s),
        options(std::move(o)),
        window(options.live.window_width, options.live.window_height, options.title),
        worker(s, options.offline ? 0.0 : options.max_map_renders_per_second) {
    show_overlays = options.live.overlays;
    // Test seam: close the window as a user would once this input frame is in (GEOGS_VIEWER_CLOSE_AT_FRAME=N).
    if (const char* env = std::getenv("GEOGS_VIEWER_CLOSE_AT_FRAME"); env && *env) close_at_frame = std::atoll(env);
    mode = options.offline || options.live.follow == "orbit" ? CameraMode::kOrbit
           : options.live.follow == "fly"                    ? CameraMode::kFly
                                                             : CameraMode::kFollow;
  }

  system::LiveSource& source;
  ViewerAppOptions options;
  GlWindow window;
  RenderWorker worker;
  Texture map_tex, frame_tex, tracked_tex, residual_tex;

  system::LiveSnapshot snap;
  Clock::time_point last_snapshot{};
  CameraMode mode = CameraMode::kFollow;
  OrbitCamera orbit;
  FlyCamera fly;
  FollowCamera follow;
  bool view_initialised = false;
  Eigen::Vector3d up = Eigen::Vector3d(0, -1, 0);
  bool show_overlays = true, show_trajectory = true, show_keyframes = true, show_camera = true, show_points = false;
  int resolution_choice = 0;  ///< 0 auto, 1 full, 2 half, 3 quarter
  int auto_divisor = 1;
  system::MapRenderControls controls;
  bool paused = false;
  int trajectory_index = 0;

  uint64_t next_job_id = 1;
  RenderJob last_submitted;
  bool have_submitted = false;
  std::optional<RenderJob> displayed;  ///< job of the texture in map_tex
  std::shared_ptr<const system::MapSnapshot> displayed_snapshot;
  Clock::time_point last_camera_change = Clock::now();
  uint64_t tracked_frame_submitted = 0;
  double residual_mean = -1;

  // Screenshots: a request waits for a full-resolution render of the current view, then reads it back.
  bool capture_pending = false;
  uint64_t capture_job_id = 0;
  std::string capture_stem;
  int screenshot_counter = 0;
  bool auto_capture_done = false;
  int64_t close_at_frame = -1;
  std::string last_message;

  ViewerBenchmarkResult bench;
  std::optional<Clock::time_point> bench_start;
  size_t bench_first_render = 0;

  std::vector<double> frame_work_ms;  ///< wall time of each UI frame's work (the sleep to 60 Hz excluded)
  Clock::time_point run_start = Clock::now();
  int64_t run_frames = 0;
  double ui_fps = 0;
  int ui_frames = 0;
  Clock::time_point ui_window_start = Clock::now();

  Eigen::Isometry3d viewPose() const {
    switch (mode) {
      case CameraMode::kFollow: return follow.pose(snap.has_pose ? snap.T_world_cam : Eigen::Isometry3d::Identity());
      case CameraMode::kOrbit: return orbit.pose();
      case CameraMode::kFly: return fly.pose();
    }
    return Eigen::Isometry3d::Identity();
  }

  void initialiseView() {
    if (view_initialised) return;
    if (options.initial_T_world_cam) {
      up = -options.initial_T_world_cam->linear().col(1);
      orbit = OrbitCamera(*options.initial_T_world_cam, std::max(0.5, snap.scene_radius), up);
      fly = FlyCamera(*options.initial_T_world_cam, up);
      view_initialised = true;
      return;
    }
    if (options.offline) {
      // Outside the map, looking at its centre from the -z side of the world (the first camera's usual view).
      const double r = snap.scene_radius > 0 ? snap.scene_radius : 1.0;
      const Eigen::Vector3d eye = snap.scene_center + Eigen::Vector3d(0, -0.5 * r, -2.0 * r);
      const Eigen::Isometry3d T = lookAt(eye, snap.scene_center, up);
      orbit = OrbitCamera(T, (snap.scene_center - eye).norm(), up);
      fly = FlyCamera(T, up);
      view_initialised = true;
      return;
    }
    if (snap.has_pose) {
      // World up = the first tracked camera's up (-y): TUM, Replica and 7-Scenes sequences start level.
      up = -snap.T_world_cam.linear().col(1);
      orbit = OrbitCamera(follow.pose(snap.T_world_cam), 2.0, up);
      fly = FlyCamera(follow.pose(snap.T_world_cam), up);
      view_initialised = true;
    }
  }

  void setMode(CameraMode m) {
    if (m == mode) return;
    const Eigen::Isometry3d current = viewPose();
    if (m == CameraMode::kOrbit) orbit = OrbitCamera(current, orbit.distance > 0 ? orbit.distance : 2.0, up);
    if (m == CameraMode::kFly) fly = FlyCamera(current, up);
    mode = m;
    last_camera_change = Clock::now();
  }

  void handleInput(int pane_w, int pane_h, const PinholeIntrinsics& pane_k) {
    ImGuiIO& io = ImGui::GetIO();
    const ImVec2 m = io.MousePos;
    const bool in_pane = m.x >= 0 && m.y >= 0 && m.x < pane_w && m.y < pane_h;
    const double f = pane_k.fy;
    bool changed = false;
    if (!io.WantCaptureMouse && in_pane) {
      const ImVec2 d = io.MouseDelta;
      const bool left = ImGui::IsMouseDragging(ImGuiMouseButton_Left, 0.0f);
      const bool right = ImGui::IsMouseDragging(ImGuiMouseButton_Right, 0.0f) ||
                         ImGui::IsMouseDragging(ImGuiMouseButton_Middle, 0.0f);
      if ((left || right || io.MouseWheel != 0) && mode == CameraMode::kFollow) setMode(CameraMode::kOrbit);
      if (mode == CameraMode::kOrbit) {
        if (left && (d.x != 0 || d.y != 0)) orbit.rotate(d.x, d.y, f), changed = true;
        if (right && (d.x != 0 || d.y != 0)) orbit.pan(d.x, d.y, f), changed = true;
        if (io.MouseWheel != 0) orbit.zoom(io.MouseWheel), changed = true;
      } else if (mode == CameraMode::kFly) {
        if (left && (d.x != 0 || d.y != 0)) fly.look(d.x, d.y, f), changed = true;
        if (io.MouseWheel != 0) fly.move({0, 0, 0.1 * static_cast<double>(io.MouseWheel)}), changed = true;
      }
    }
    // Dear ImGui 1.86 indexes keys by the GLFW backend's key codes.
    if (!io.WantCaptureKeyboard) {
      if (mode == CameraMode::kFly) {
        const double step = static_cast<double>(io.DeltaTime) * (io.KeyShift ? 3.0 : 1.0);  // 1 m/s, 3 with shift
        Eigen::Vector3d mv = Eigen::Vector3d::Zero();
        if (ImGui::IsKeyDown(GLFW_KEY_W)) mv.z() += step;
        if (ImGui::IsKeyDown(GLFW_KEY_S)) mv.z() -= step;
        if (ImGui::IsKeyDown(GLFW_KEY_D)) mv.x() += step;
        if (ImGui::IsKeyDown(GLFW_KEY_A)) mv.x() -= step;
        if (ImGui::IsKeyDown(GLFW_KEY_E)) mv.y() -= step;  // up = -y
        if (ImGui::IsKeyDown(GLFW_KEY_Q)) mv.y() += step;
        if (mv.squaredNorm() > 0) fly.move(mv), changed = true;
      }
      if (ImGui::IsKeyPressed(GLFW_KEY_1) && !options.offline) setMode(CameraMode::kFollow);
      if (ImGui::IsKeyPressed(GLFW_KEY_2)) setMode(CameraMode::kOrbit);
      if (ImGui::IsKeyPressed(GLFW_KEY_3)) setMode(CameraMode::kFly);
      if (ImGui::IsKeyPressed(GLFW_KEY_SPACE) && !options.offline) togglePause();
      if (ImGui::IsKeyPressed(GLFW_KEY_F12)) requestScreenshot("");
    }
    if (changed) last_camera_change = Clock::now();
  }

  void togglePause() {
    paused = !paused;
    source.setPaused(paused);
  }

  void requestScreenshot(const std::string& path) {
    if (capture_pending) return;
    if (path.empty()) {
      char name[64];
      std::snprintf(name, sizeof(name), "geogs_screenshot_%03d.png", screenshot_counter++);
      capture_stem = name;
    } else {
      capture_stem = path;
    }
    capture_pending = true;
    capture_job_id = 0;  // set by the next submission (forced to full resolution)
  }

  int divisor() const {
    if (capture_pending || options.benchmark_seconds > 0) return 1;
    switch (resolution_choice) {
      case 1: return 1;
      case 2: return 2;
      case 3: return 4;
      default: break;
    }
    // Full resolution once the camera has rested (offline: the view refines; live: the map keeps changing).
    if (options.offline && secondsSince(last_camera_change) > 0.3) return 1;
    return auto_divisor;
  }

  void submitMainRender(int pane_w, int pane_h) {
    const int d = divisor();
    RenderJob job;
    job.T_world_cam = viewPose();
    job.k = paneIntrinsics(snap.intrinsics, pane_w, pane_h);
    if (d > 1) {
      const int w = std::max(1, pane_w / d), h = std::max(1, pane_h / d);
      // Scaled about the pixel-centre convention, to the integer size that fits.
      job.k = paneIntrinsics(snap.intrinsics, pane_w, pane_h).scaled(static_cast<double>(w) / pane_w);
      job.k.width = w;
      job.k.height = h;
    }
    job.controls = controls;
    job.divisor = d;
    // Live: re-render continuously (the map changes); offline: only when the view or the controls change.
    if (options.offline && have_submitted && job == last_submitted && job.divisor == last_submitted.divisor &&
        !capture_pending)
      return;
    if (capture_pending && capture_job_id != 0) return;  // the capture's render is on its way
    job.id = next_job_id++;
    if (capture_pending) capture_job_id = job.id;
    worker.submitMain(job);
    last_submitted = job;
    have_submitted = true;
  }

  void receiveRenders() {
    if (std::optional<RenderDone> done = worker.takeMain()) {
      map_tex.upload(done->view.image);
      displayed = done->job;
      displayed_snapshot = done->view.snapshot;
      // Adapt the live resolution: keep a render under ~0.15 s, go back up when it is well under that.
      const double s = done->view.render_seconds;
      if (done->job.divisor == auto_divisor) {
        if (s > 0.15 && auto_divisor < 4) auto_divisor *= 2;
        else if (s < 0.03 && auto_divisor > 1) auto_divisor /= 2;
      }
    }
    if (std::optional<RenderDone> done = worker.takeTracked()) {
      tracked_tex.upload(done->view.image);
      if (done->frame && done->frame->width() / 2 == done->view.image.width() &&
          done->frame->height() / 2 == done->view.image.height()) {
        const ImageRGB8 small = halve(*done->frame);
        residual_tex.upload(residual(small, done->view.image, 4, &residual_mean));
      }
    }
  }

  void submitTrackedRender() {
    if (options.offline || !snap.has_pose || !snap.frame_rgb || snap.frame_id == tracked_frame_submitted) return;
    if (snap.intrinsics.width < 2) return;
    frame_tex.upload(*snap.frame_rgb);
    RenderJob job;
    job.T_world_cam = snap.frame_T_world_cam;
    job.k = snap.intrinsics.scaled(0.5);
    job.k.width = snap.intrinsics.width / 2;
    job.k.height = snap.intrinsics.height / 2;
    job.id = next_job_id++;
    worker.submitTracked(job, snap.frame_rgb);
    tracked_frame_submitted = snap.frame_id;
  }

  void drawOverlays(int pane_w, int pane_h) {
    if (!show_overlays || !displayed) return;
    ImDrawList* dl = ImGui::GetBackgroundDrawList();
    const Eigen::Isometry3d T_cam_world = displayed->T_world_cam.inverse();
    const PinholeIntrinsics k = paneIntrinsics(snap.intrinsics, pane_w, pane_h);
    dl->PushClipRect(ImVec2(0, 0), ImVec2(static_cast<float>(pane_w), static_cast<float>(pane_h)));
    auto line = [&](const Segment2& s, ImU32 col, float width) {
      dl->AddLine(ImVec2(static_cast<float>(s.a.x() + 0.5), static_cast<float>(s.a.y() + 0.5)),
                  ImVec2(static_cast<float>(s.b.x() + 0.5), static_cast<float>(s.b.y() + 0.5)), col, width);
    };
    const double frustum_depth = 0.1;
    if (show_points) {
      // At most ~20k dots: a dense map's points would cost the UI rate and hide the map anyway.
      const size_t stride = std::max<size_t>(1, snap.map_points.size() / 20000);
      for (size_t i = 0; i < snap.map_points.size(); i += stride)
        if (auto p = projectPoint(snap.map_points[i], T_cam_world, k, kOverlayNear))
          dl->AddRectFilled(ImVec2(static_cast<float>(p->x()), static_cast<float>(p->y())),
                            ImVec2(static_cast<float>(p->x() + 2), static_cast<float>(p->y() + 2)),
                            IM_COL32(255, 80, 80, 255));
    }
    if (show_trajectory)
      for (const Segment2& s : projectPolyline(snap.trajectory, T_cam_world, k, kOverlayNear))
        line(s, IM_COL32(255, 210, 0, 255), 1.5f);
    if (show_keyframes)
      for (const Eigen::Isometry3d& T : snap.keyframe_poses) {
        const Frustum fr = cameraFrustum(T, snap.intrinsics, frustum_depth);
        for (const auto& e : Frustum::kEdges)
          if (auto s = projectSegment(fr.points[e[0]], fr.points[e[1]], T_cam_world, k, kOverlayNear))
            line(*s, IM_COL32(80, 160, 255, 255), 1.0f);
      }
    if (show_camera && snap.has_pose && !options.offline) {
      const Frustum fr = cameraFrustum(snap.T_world_cam, snap.intrinsics, 2 * frustum_depth);
      for (const auto& e : Frustum::kEdges)
        if (auto s = projectSegment(fr.points[e[0]], fr.points[e[1]], T_cam_world, k, kOverlayNear))
          line(*s, IM_COL32(40, 255, 80, 255), 2.0f);
    }
    dl->PopClipRect();
  }

  void drawPanel(int pane_w, int fb_h) {
    ImGui::SetNextWindowPos(ImVec2(static_cast<float>(pane_w), 0));
    ImGui::SetNextWindowSize(ImVec2(static_cast<float>(kPanelWidth), static_cast<float>(fb_h)));
    ImGui::Begin("GeoGS-SLAM", nullptr, ImGuiWindowFlags_NoMove | ImGuiWindowFlags_NoResize |
                                            ImGuiWindowFlags_NoCollapse | ImGuiWindowFlags_NoTitleBar);
    if (!options.offline) {
      const ImVec4 colour = snap.status == system::TrackingStatus::kTracking || snap.status == system::TrackingStatus::kGroundTruth
                                ? ImVec4(0.3f, 1.0f, 0.3f, 1.0f)
                            : snap.status == system::TrackingStatus::kRelocalized ? ImVec4(1.0f, 0.8f, 0.2f, 1.0f)
                                                                                  : ImVec4(1.0f, 0.35f, 0.35f, 1.0f);
      ImGui::TextColored(colour, "%s", system::toString(snap.status));
      ImGui::SameLine();
      ImGui::Text("| %s", snap.phase.c_str());
      const float progress = snap.total_frames > 0 ? static_cast<float>(snap.frame) / snap.total_frames : 0.0f;
      char label[64];
      std::snprintf(label, sizeof(label), "frame %lld / %lld", static_cast<long long>(snap.frame),
                    static_cast<long long>(snap.total_frames));
      ImGui::ProgressBar(progress, ImVec2(-1, 0), label);
      ImGui::Text("tracking %.1f FPS   mapping %.1f it/s", snap.tracking_fps, snap.mapping_iterations_per_second);
      ImGui::Text("keyframes %lld   map points %lld", static_cast<long long>(snap.keyframes),
                  static_cast<long long>(snap.map_point_count));
    }
    if (options.offline)
      ImGui::Text("Gaussians %lld   SH degree %d", static_cast<long long>(snap.gaussians), snap.max_sh_degree);
    else
      ImGui::Text("Gaussians %lld   iterations %lld", static_cast<long long>(snap.gaussians),
                  static_cast<long long>(snap.mapping_iterations));
    ImGui::Text("device memory %s", formatBytes(snap.device_memory_bytes).c_str());
    double hz = 0, ms = 0;
    std::string error;
    worker.rates(&hz, &ms, &error);
    ImGui::Text("UI %.0f FPS   map renders %.1f /s (%.0f ms, 1/%d)", ui_fps, hz, ms, displayed ? displayed->divisor : 1);
    if (!error.empty()) ImGui::TextColored(ImVec4(1, 0.4f, 0.4f, 1), "render error: %s", error.c_str());
    ImGui::Separator();
    if (!options.offline && ImGui::Button(paused ? "Resume (space)" : "Pause (space)")) togglePause();
    if (!options.offline) ImGui::SameLine();
    if (ImGui::Button("Screenshot (F12)")) requestScreenshot("");
    if (!last_message.empty()) ImGui::TextWrapped("%s", last_message.c_str());
    ImGui::Separator();
    int m = static_cast<int>(mode);
    if (!options.offline) {
      if (ImGui::RadioButton("follow (1)", &m, 0)) setMode(CameraMode::kFollow);
      ImGui::SameLine();
    }
    if (ImGui::RadioButton("orbit (2)", &m, 1)) setMode(CameraMode::kOrbit);
    ImGui::SameLine();
    if (ImGui::RadioButton("fly (3)", &m, 2)) setMode(CameraMode::kFly);
    ImGui::TextDisabled("drag: rotate/look, right drag: pan, wheel: zoom, WASDQE: fly");
    ImGui::Checkbox("overlays", &show_overlays);
    if (show_overlays) {
      ImGui::SameLine();
      ImGui::Checkbox("trajectory", &show_trajectory);
      if (!options.offline) {
        ImGui::Checkbox("keyframes", &show_keyframes);
        ImGui::SameLine();
        ImGui::Checkbox("camera", &show_camera);
        ImGui::SameLine();
        ImGui::Checkbox("map points", &show_points);
      }
    }
    const char* resolutions[] = {"auto", "full", "1/2", "1/4"};
    ImGui::Combo("resolution", &resolution_choice, resolutions, 4);
    if (options.offline) {
      int sh = controls.sh_degree < 0 ? std::max(0, snap.max_sh_degree) : controls.sh_degree;
      if (ImGui::SliderInt("SH degree", &sh, 0, std::max(0, snap.max_sh_degree))) controls.sh_degree = sh;
      float scale = static_cast<float>(controls.scale_modifier);
      if (ImGui::SliderFloat("scale modifier", &scale, 0.05f, 2.0f, "%.2f")) controls.scale_modifier = scale;
      if (!snap.trajectory.empty() && options.initial_T_world_cam) {
        ImGui::TextDisabled("trajectory of %zu poses (overlay)", snap.trajectory.size());
      }
    } else {
      // Input and the map from its tracked pose side by side, the residual under them.
      const float w = 0.5f * (kPanelWidth - 28.0f);
      auto image = [&](const Texture& t) {
        if (t.empty()) {
          ImGui::Dummy(ImVec2(w, 0.75f * w));
          return;
        }
        ImGui::Image(reinterpret_cast<ImTextureID>(static_cast<intptr_t>(t.id())),
                     ImVec2(w, w * t.height() / std::max(1, t.width())));
      };
      ImGui::Separator();
      ImGui::TextUnformatted("input frame  |  map from its tracked pose");
      image(frame_tex);
      ImGui::SameLine();
      image(tracked_tex);
      if (residual_mean >= 0) {
        ImGui::Text("residual x4 (mean |diff| %.1f / 255)", residual_mean);
        image(residual_tex);
      }
    }
    ImGui::End();
  }

  /// The frame's part of a screenshot: the map pane alone (read right after the blit, before any overlay), the
  /// Gaussians it drew, its pose and camera; the whole window comes after the panel is drawn.
  void captureMapPane(int pane_w, int pane_h) {
    const std::filesystem::path stem = std::filesystem::path(capture_stem).replace_extension("");
    try {
      writePNG(stem.string() + "_map.png", window.readPixels(0, 0, pane_w, pane_h));
      writePose(stem.string() + "_map_pose.txt", displayed->T_world_cam);
      writeCameraYaml(stem.string() + "_map_camera.yaml", displayed->k, 0.0);  // render_trajectory reads it
      if (displayed_snapshot) displayed_snapshot->savePly(stem.string() + "_map.ply");
      const Json info = {{"frame", snap.frame},
                         {"total_frames", snap.total_frames},
                         {"gaussians_drawn", displayed_snapshot ? displayed_snapshot->size() : 0},
                         {"mapping_iterations", snap.mapping_iterations},
                         {"phase", snap.phase}};
      writeFileAtomically(stem.string() + "_map.json", [&](std::ostream& out) { out << jsonLine(info) << '\n'; });
    } catch (const std::exception& e) {
      last_message = std::string("screenshot failed: ") + e.what();
      capture_pending = false;
    }
  }

  void captureWindow(int fb_w, int fb_h) {
    try {
      const std::string path = std::filesystem::path(capture_stem).replace_extension(".png").string();
      writePNG(path, window.readPixels(0, 0, fb_w, fb_h));
      last_message = "saved " + path;
      std::fprintf(stderr, "viewer: screenshot %s (map pane %s_map.png)\n", path.c_str(),
                   std::filesystem::path(capture_stem).replace_extension("").string().c_str());
    } catch (const std::exception& e) {
      last_message = std::string("screenshot failed: ") + e.what();
    }
    capture_pending = false;
  }

  void finishBenchmark(double seconds) {
    std::vector<double> ms = worker.renderTimesMs();
    ms.erase(ms.begin(), ms.begin() + static_cast<std::ptrdiff_t>(std::min(bench_first_render, ms.size())));
    bench.seconds = seconds;
    bench.map_renders = static_cast<int64_t>(ms.size());
    bench.ui_fps = bench.ui_frames / seconds;
    bench.map_renders_per_second = ms.size() / seconds;
    std::sort(ms.begin(), ms.end());
    if (!ms.empty()) {
      bench.render_ms_median = ms[ms.size() / 2];
      bench.render_ms_p90 = ms[std::min(ms.size() - 1, ms.size() * 9 / 10)];
    }
    int fb_w = 0, fb_h = 0;
    window.framebufferSize(&fb_w, &fb_h);
    bench.width = std::max(1, fb_w - kPanelWidth);
    bench.height = fb_h;
  }

  bool loop(const std::function<bool()>& finished, const std::function<bool()>& failed) {
    while (true) {
      const auto frame_start = Clock::now();
      if (window.shouldClose()) return !finished();
      // A requested screenshot is taken before the window closes on its own, even when the run ends first.
      const bool screenshot_owed = options.live.screenshot_at_frame >= 0 && (!auto_capture_done || capture_pending);
      if (finished() && (failed() || ((options.live.close_on_finish || source.stopRequested()) && !screenshot_owed)))
        return false;
      if (secondsSince(last_snapshot) >= 0.1 || !snap.started) {
        snap = source.snapshot(show_overlays && show_points);
        last_snapshot = Clock::now();
      }
      initialiseView();
      if (options.benchmark_seconds > 0 && view_initialised) {
        if (!bench_start) {
          bench_start = Clock::now();
          bench_first_render = worker.renderTimesMs().size();
        }
        const double t = secondsSince(*bench_start);
        if (t >= options.benchmark_seconds) {
          finishBenchmark(t);
          return false;
        }
        if (mode == CameraMode::kFollow) setMode(CameraMode::kOrbit);
        orbit.yaw += 0.5 * static_cast<double>(ImGui::GetIO().DeltaTime);  // the view changes every UI frame: a render is always due
        ++bench.ui_frames;
      }
      window.beginFrame();
      int fb_w = 0, fb_h = 0;
      window.framebufferSize(&fb_w, &fb_h);
      const int pane_w = std::max(1, fb_w - kPanelWidth), pane_h = std::max(1, fb_h);
      const PinholeIntrinsics pane_k = paneIntrinsics(snap.intrinsics, pane_w, pane_h);
      handleInput(pane_w, pane_h, pane_k);
      if (close_at_frame >= 0 && snap.frame >= close_at_frame) window.requestClose();
      if (options.live.screenshot_at_frame >= 0 && !auto_capture_done &&
          ((snap.frame >= options.live.screenshot_at_frame && snap.gaussians > 0) || snap.finished)) {
        requestScreenshot(options.live.screenshot_path);
        auto_capture_done = true;
      }
      if (snap.started && snap.intrinsics.width > 0) submitMainRender(pane_w, pane_h);
      submitTrackedRender();
      receiveRenders();
      if (displayed) window.blit(map_tex, 0, 0, pane_w, pane_h);
      const bool capturing_now = capture_pending && displayed && displayed->id == capture_job_id &&
                                 displayed->divisor == 1 && map_tex.width() == pane_w && map_tex.height() == pane_h;
      if (capturing_now) captureMapPane(pane_w, pane_h);
      drawOverlays(pane_w, pane_h);
      drawPanel(pane_w, fb_h);
      window.renderImGui();
      if (capturing_now && capture_pending) captureWindow(fb_w, fb_h);
      window.swap();
      ++ui_frames;
      ++run_frames;
      if (secondsSince(ui_window_start) >= 1.0) {
        ui_fps = ui_frames / secondsSince(ui_window_start);
        ui_frames = 0;
        ui_window_start = Clock::now();
      }
      frame_work_ms.push_back(1e3 * secondsSince(frame_start));
      // ~60 Hz: the window needs no more, and every spare cycle goes to tracking and mapping.
      const double left = 1.0 / 60.0 - secondsSince(frame_start);
      if (left > 0) std::this_thread::sleep_for(std::chrono::duration<double>(left));
    }
  }
};

ViewerApp::ViewerApp(system::LiveSource& source, ViewerAppOptions options)
    : impl_(std::make_unique<Impl>(source, std::move(options))) {}

ViewerApp::~ViewerApp() {
  if (impl_->options.benchmark_seconds > 0 || impl_->run_frames == 0) return;
  // What the window achieved over the run (BENCHMARKS.md quotes it): its own rate and the map renders'.
  const double s = secondsSince(impl_->run_start);
  std::vector<double> ms = impl_->worker.renderTimesMs();
  std::sort(ms.begin(), ms.end());
  std::vector<double> work = impl_->frame_work_ms;
  std::sort(work.begin(), work.end());
  std::fprintf(stderr,
               "viewer: %.1f s, UI %.1f FPS (frame work median %.1f ms, p90 %.1f ms), map renders %.2f / s (median %.0f ms), "
               "%zu renders\n",
               s, impl_->run_frames / s, work.empty() ? 0.0 : work[work.size() / 2],
               work.empty() ? 0.0 : work[work.size() * 9 / 10], ms.size() / s, ms.empty() ? 0.0 : ms[ms.size() / 2],
               ms.size());
}

bool ViewerApp::run(const std::function<bool()>& finished, const std::function<bool()>& failed) {
  return impl_->loop(finished, failed);
}

std::string ViewerApp::renderer() const { return impl_->window.renderer(); }

ViewerBenchmarkResult ViewerApp::benchmarkResult() const { return impl_->bench; }

ImageRGB8 windowScreenshot(system::LiveSource& source, const Eigen::Isometry3d& T_world_cam,
                           const PinholeIntrinsics& intrinsics, const system::MapRenderControls& controls,
                           std::string* renderer) {
  const system::MapView view = source.renderMap(T_world_cam.inverse(), intrinsics, controls);
  GlWindow window(intrinsics.width, intrinsics.height, "view_map", false);
  if (renderer) *renderer = window.renderer();
  int fb_w = 0, fb_h = 0;
  window.framebufferSize(&fb_w, &fb_h);
  if (fb_w != intrinsics.width || fb_h != intrinsics.height)
    throw std::runtime_error("the window's framebuffer is " + std::to_string(fb_w) + "x" + std::to_string(fb_h) +
                             ", not the camera's " + std::to_string(intrinsics.width) + "x" +
                             std::to_string(intrinsics.height) + " (a screen smaller than the camera?)");
  Texture tex;
  window.beginFrame();
  tex.upload(view.image);
  window.blit(tex, 0, 0, fb_w, fb_h);
  ImageRGB8 pixels = window.readPixels(0, 0, fb_w, fb_h);
  window.renderImGui();
  window.swap();
  return pixels;
}

}  // namespace geogs::viewer
