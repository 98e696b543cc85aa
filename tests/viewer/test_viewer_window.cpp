// The viewer's window, for real: a GLFW window on an Xvfb display (Mesa's software GL), pixels read back with
// glReadPixels, compared with the CPU rasterizer's render of the same map and pose (render_trajectory). Also a
// short generated sequence run with --viewer: its outputs equal the headless run's (deterministic mode), a
// screenshot taken mid-run shows exactly the Gaussians it dumped, closing the window stops the run as Ctrl-C
// does, and a run without --viewer never maps a GL library.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

#include "core/image.h"
#include "tests/support/shell.h"
#include "core/image_io.h"
#include "core/json.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;
using geogs::ImageRGB8;

using geogs::test::readFile;
using geogs::test::shell;
using geogs::test::ShellResult;

namespace {

const std::string kBin = std::string(GEOGS_BINARY_DIR) + "/bin/";



/// Largest per-channel difference of two images of the same size (-1 if the sizes differ).
int maxAbsDiff(const ImageRGB8& a, const ImageRGB8& b) {
  if (a.width() != b.width() || a.height() != b.height() || a.channels() != b.channels()) return -1;
  int m = 0;
  for (size_t i = 0; i < a.size(); ++i) m = std::max(m, std::abs(int(a.data()[i]) - int(b.data()[i])));
  return m;
}

/// An Xvfb server of our own for the whole suite (so the tests need no desktop and do not touch one).
class XvfbEnvironment : public ::testing::Environment {
 public:
  void SetUp() override {
    if (shell("command -v Xvfb").rc != 0) {
      why_ = "Xvfb is not installed (scripts/install_deps.sh installs xvfb)";
      return;
    }
    for (int attempt = 0; attempt < 20 && pid_ <= 0; ++attempt) {
      const int display = 90 + (getpid() + attempt * 7) % 400;
      const std::string socket = "/tmp/.X11-unix/X" + std::to_string(display);
      if (fs::exists(socket)) continue;
      const pid_t pid = fork();
      if (pid == 0) {
        const std::string d = ":" + std::to_string(display);
        execlp("Xvfb", "Xvfb", d.c_str(), "-screen", "0", "1600x1200x24", "-nolisten", "tcp", static_cast<char*>(nullptr));
        _exit(127);
      }
      for (int i = 0; i < 100 && !fs::exists(socket); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
      int status = 0;
      if (!fs::exists(socket) || waitpid(pid, &status, WNOHANG) != 0) {
        kill(pid, SIGKILL);
        waitpid(pid, &status, 0);
        continue;
      }
      pid_ = pid;
      display_ = ":" + std::to_string(display);
      setenv("DISPLAY", display_.c_str(), 1);
    }
    if (pid_ <= 0) why_ = "could not start Xvfb";
  }
  void TearDown() override {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      int status = 0;
      waitpid(pid_, &status, 0);
    }
  }
  static const std::string& why() { return why_; }

 private:
  pid_t pid_ = -1;
  std::string display_;
  static inline std::string why_;
};

#define REQUIRE_DISPLAY()                                                      \
  do {                                                                         \
    if (!XvfbEnvironment::why().empty()) GTEST_SKIP() << XvfbEnvironment::why(); \
  } while (0)

/// A small standard 3DGS PLY (SH degree 0) written here, independently of the project's writer: Gaussians
/// scattered 1.5-3 m in front of the identity camera.
void writeTestPly(const fs::path& path, int n, unsigned seed) {
  std::ofstream out(path, std::ios::binary);
  out << "ply\nformat binary_little_endian 1.0\nelement vertex " << n << "\n";
  const char* props[] = {"x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2", "opacity",
                         "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"};
  for (const char* p : props) out << "property float " << p << "\n";
  out << "end_header\n";
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  for (int i = 0; i < n; ++i) {
    const float z = 1.5f + 1.5f * u(rng);
    const float v[17] = {(u(rng) - 0.5f) * 1.6f * z / 1.5f, (u(rng) - 0.5f) * 1.2f * z / 1.5f, z, 0, 0, 0,
                         (u(rng) - 0.5f) * 3, (u(rng) - 0.5f) * 3, (u(rng) - 0.5f) * 3, 2.0f * u(rng),
                         std::log(0.02f + 0.08f * u(rng)), std::log(0.02f + 0.08f * u(rng)), std::log(0.01f),
                         1, u(rng) - 0.5f, u(rng) - 0.5f, u(rng) - 0.5f};
    out.write(reinterpret_cast<const char*>(v), sizeof(v));
  }
}

void writeCamera(const fs::path& path, int w, int h, double f) {
  std::ofstream c(path);
  c << "%YAML:1.0\nFile.version: \"1.0\"\nCamera.type: \"PinHole\"\nCamera1.fx: " << f << "\nCamera1.fy: " << f
    << "\nCamera1.cx: " << (w - 1) / 2.0 << "\nCamera1.cy: " << (h - 1) / 2.0
    << "\nCamera1.k1: 0.0\nCamera1.k2: 0.0\nCamera1.p1: 0.0\nCamera1.p2: 0.0\nCamera.width: " << w
    << "\nCamera.height: " << h << "\n";
}

/// render_trajectory's CPU render of `pose` (TUM order, camera-to-world).
ImageRGB8 cpuRender(const fs::path& dir, const fs::path& ply, const fs::path& camera, const std::string& pose) {
  const fs::path traj = dir / "pose.txt";
  std::ofstream(traj) << "1.000000 " << pose << "\n";
  const fs::path out = dir / "cpu";
  fs::remove_all(out);
  const ShellResult r = shell(kBin + "render_trajectory " + ply.string() + " " + camera.string() + " " +
                              traj.string() + " " + out.string());
  EXPECT_EQ(r.rc, 0) << r.output;
  return geogs::readImageRGB8((out / "1.000000.png").string());
}

fs::path tempDir(const std::string& name) { return geogs::test::freshTempDir("viewer_" + name); }

}  // namespace

TEST(ViewerWindow, ViewMapScreenshotEqualsTheCpuRasterizer) {
  REQUIRE_DISPLAY();
  const fs::path dir = tempDir("screenshot");
  writeTestPly(dir / "map.ply", 400, 3);
  writeCamera(dir / "camera.yaml", 200, 150, 180.0);
  const std::string poses[2] = {"0 0 0 0 0 0 1", "0.15 -0.05 0.1 0.02 -0.05 0.01 0.998"};
  ImageRGB8 shots[2];
  for (int i = 0; i < 2; ++i) {
    const fs::path shot = dir / ("shot" + std::to_string(i) + ".png");
    const ShellResult r = shell(kBin + "view_map " + (dir / "map.ply").string() + " " + (dir / "camera.yaml").string() +
                                " --pose \"" + poses[i] + "\" --screenshot " + shot.string());
    ASSERT_EQ(r.rc, 0) << r.output;
    const size_t at = r.output.find("GL_RENDERER");
    ASSERT_NE(at, std::string::npos) << r.output;
    std::printf("%s\n", r.output.substr(at, r.output.find('\n', at) - at).c_str());  // which GL drew it
    shots[i] = geogs::readImageRGB8(shot.string());
    const ImageRGB8 cpu = cpuRender(dir, dir / "map.ply", dir / "camera.yaml", poses[i]);
    ASSERT_EQ(shots[i].width(), 200);
    ASSERT_EQ(shots[i].height(), 150);
    // Byte-equal: the window shows the CPU render 1:1, nothing resampled, nothing drawn over it.
    EXPECT_EQ(maxAbsDiff(shots[i], cpu), 0) << "pose " << poses[i];
    EXPECT_TRUE(shots[i].vector() == cpu.vector());
  }
  // The test could not pass on a blank window: the map covers part of the view, and the two poses differ.
  size_t lit = 0;
  for (uint8_t v : shots[0].vector()) lit += v > 10;
  EXPECT_GT(lit, shots[0].size() / 10);
  EXPECT_GT(maxAbsDiff(shots[0], shots[1]), 50);
}

TEST(ViewerWindow, ViewMapRejectsBadInput) {
  const fs::path dir = tempDir("badinput");
  writeTestPly(dir / "map.ply", 10, 1);
  ShellResult r = shell(kBin + "view_map " + (dir / "map.ply").string() + " --pose \"0 0 0 0 0 0\" --screenshot x.png");
  EXPECT_EQ(r.rc, 2) << r.output;
  EXPECT_NE(r.output.find("--pose"), std::string::npos) << r.output;
  r = shell(kBin + "view_map " + (dir / "missing.ply").string() + " --pose \"0 0 0 0 0 0 1\" --screenshot x.png");
  EXPECT_EQ(r.rc, 2) << r.output;
  EXPECT_NE(r.output.find("missing.ply"), std::string::npos) << r.output;
  r = shell(kBin + "view_map " + (dir / "map.ply").string() + " --screenshot x.png");
  EXPECT_EQ(r.rc, 2) << r.output;  // no view to render
}

class ViewerRun : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = fs::temp_directory_path() / ("geogs_viewer_run_" + std::to_string(getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_);
    const ShellResult g = shell(kBin + "generate_synthetic --out " + (root_ / "seq").string() +
                                " --format tum --frames 40 --width 320 --height 240 --seed 5");
    ok_ = g.rc == 0;
    ASSERT_TRUE(ok_) << g.output;
    std::ofstream c(root_ / "camera.yaml");
    c << readFile(root_ / "seq" / "camera.yaml") << "\n";
    std::ifstream ref(std::string(GEOGS_SOURCE_DIR) + "/cfg/orb_slam3/sevenscenes.yaml");
    std::string line;
    while (std::getline(ref, line))
      if (line.rfind("ORBextractor.", 0) == 0 || line.rfind("Stereo.", 0) == 0 || line.rfind("Camera.fps", 0) == 0 ||
          line.rfind("Camera.RGB", 0) == 0)
        c << line << "\n";
    c.close();
    std::ofstream m(root_ / "mapper.yaml");
    // Training starts at the second keyframe (not Photo-SLAM's 10th), so that a mid-run window shows a map.
    m << "keyframes:\n  min_num_initial_map_kfs: 2\noptimization: {}\ndensification: {}\nseeding: {}\nerror_guided: {}\n"
         "training:\n  budget: fixed_per_keyframe\n  iterations_per_keyframe: 30\n  resolution_scale: 0.5\n"
         "output:\n  save_keyframe_renders: false\n";
  }
  static ShellResult runTum(const std::string& out, const std::string& extra) {
    return shell("OMP_NUM_THREADS=2 " + kBin + "tum_rgbd " + (root_ / "camera.yaml").string() + " " +
                 (root_ / "mapper.yaml").string() + " " + (root_ / "seq").string() + " " + (root_ / out).string() +
                 " --deterministic --quiet " + extra);
  }
  static inline fs::path root_;
  static inline bool ok_ = false;
};

TEST_F(ViewerRun, LiveViewerLeavesTheOutputsAsTheHeadlessRunAndItsScreenshotShowsTheDumpedMap) {
  REQUIRE_DISPLAY();
  ASSERT_TRUE(ok_);
  const ShellResult headless = runTum("headless", "");
  ASSERT_EQ(headless.rc, 0) << headless.output;
  // The window: a map pane of exactly the sequence's 320x240 camera (the panel column is 380 pixels).
  const fs::path shot = root_ / "live_shot.png";
  const ShellResult live =
      runTum("live", "--viewer --viewer-close-on-finish --viewer-no-overlays --viewer-size 700x240 --realtime "
                     "--viewer-screenshot 15 " + shot.string());
  ASSERT_EQ(live.rc, 0) << live.output;
  EXPECT_EQ(live.output.find("running headless"), std::string::npos) << live.output;
  // (training_log.csv and TrackingTime.txt hold wall times; everything else must be identical.)
  for (const char* f : {"CameraTrajectory_TUM.txt", "KeyFrameTrajectory_TUM.txt", "map.ply", "cameras.json"}) {
    ASSERT_TRUE(fs::exists(root_ / "live" / f)) << f;
    EXPECT_TRUE(readFile(root_ / "headless" / f) == readFile(root_ / "live" / f)) << f << " differs with --viewer";
  }
  // The mid-run screenshot: the window, and beside it the map pane with the Gaussians, pose and camera it drew.
  ASSERT_TRUE(fs::exists(shot)) << live.output;
  const fs::path stem = root_ / "live_shot";
  // Taken mid-run (--realtime paces the 40 frames over 1.3 s), with Gaussians in the map it drew.
  const std::string info = readFile(stem.string() + "_map.json");
  const double frame = geogs::jsonNumberField(info, "frame").value_or(-1);
  EXPECT_GE(frame, 15) << info;
  EXPECT_LT(frame, 40) << info;
  EXPECT_GT(geogs::jsonNumberField(info, "gaussians_drawn").value_or(0), 100) << info;
  const ImageRGB8 window = geogs::readImageRGB8(shot.string());
  EXPECT_EQ(window.width(), 700);
  EXPECT_EQ(window.height(), 240);
  const ImageRGB8 pane = geogs::readImageRGB8(stem.string() + "_map.png");
  ASSERT_EQ(pane.width(), 320);
  std::ifstream pose_in(stem.string() + "_map_pose.txt");
  std::string line, pose;
  while (std::getline(pose_in, line))
    if (!line.empty() && line[0] != '#') pose = line.substr(line.find(' ') + 1);
  ASSERT_FALSE(pose.empty());
  const ImageRGB8 cpu = cpuRender(root_, stem.string() + "_map.ply", stem.string() + "_map_camera.yaml", pose);
  EXPECT_LE(maxAbsDiff(pane, cpu), 1);
  size_t lit = 0;
  for (uint8_t v : pane.vector()) lit += v > 10;
  EXPECT_GT(lit, pane.size() / 20) << "the mid-run map pane is nearly blank";
  // The pane is the top-left of the window screenshot (no overlays, the panel is to its right).
  ImageRGB8 crop(320, 240, 3);
  for (int y = 0; y < 240; ++y)
    for (int x = 0; x < 320; ++x)
      for (int c = 0; c < 3; ++c) crop.at(x, y, c) = window.at(x, y, c);
  EXPECT_EQ(maxAbsDiff(crop, pane), 0);
}

TEST_F(ViewerRun, AfterTheRunTheWindowShowsTheFinalMap) {
  REQUIRE_DISPLAY();
  ASSERT_TRUE(ok_);
  // A screenshot owed past the last frame is taken once the run has saved: the window still shows the map.
  const fs::path shot = root_ / "final_shot.png";
  const ShellResult r = runTum("final", "--viewer --viewer-close-on-finish --viewer-no-overlays --viewer-size 700x240 "
                                        "--viewer-screenshot 99999 " + shot.string());
  ASSERT_EQ(r.rc, 0) << r.output;
  const std::string info = readFile(root_ / "final_shot_map.json");
  EXPECT_EQ(geogs::jsonStringField(info, "phase").value_or(""), "done") << info;
  // The Gaussians it drew are the saved map's (map.ply's vertex count).
  const std::string ply = readFile(root_ / "final" / "map.ply");
  const size_t at = ply.find("element vertex ");
  ASSERT_NE(at, std::string::npos);
  const long vertices = std::stol(ply.substr(at + 15, ply.find('\n', at) - at - 15));
  EXPECT_GT(vertices, 100);
  EXPECT_EQ(geogs::jsonNumberField(info, "gaussians_drawn").value_or(-1), vertices) << info;
  const ImageRGB8 pane = geogs::readImageRGB8((root_ / "final_shot_map.png").string());
  size_t lit = 0;
  for (uint8_t v : pane.vector()) lit += v > 10;
  EXPECT_GT(lit, pane.size() / 20) << "the window went blank after the run";
}

TEST_F(ViewerRun, ClosingTheWindowStopsTheRunAsCtrlCDoes) {
  REQUIRE_DISPLAY();
  ASSERT_TRUE(ok_);
  // The test seam closes the window as a user would (glfwSetWindowShouldClose) once frame 10 is in.
  const ShellResult r = shell("GEOGS_VIEWER_CLOSE_AT_FRAME=10 OMP_NUM_THREADS=2 " + kBin + "tum_rgbd " +
                              (root_ / "camera.yaml").string() + " " + (root_ / "mapper.yaml").string() + " " +
                              (root_ / "seq").string() + " " + (root_ / "closed").string() +
                              " --deterministic --quiet --viewer --viewer-size 700x240");
  EXPECT_EQ(r.rc, 130) << r.output;
  const std::string summary = readFile(root_ / "closed" / "summary.json");
  EXPECT_NE(summary.find("\"interrupted\": true"), std::string::npos) << summary;
  EXPECT_TRUE(fs::exists(root_ / "closed" / "CameraTrajectory_TUM.txt"));
  EXPECT_TRUE(fs::exists(root_ / "closed" / "map.ply"));
}

TEST_F(ViewerRun, WithoutADisplayTheRunSaysSoAndGoesOnHeadless) {
  ASSERT_TRUE(ok_);
  const ShellResult r = shell("env -u DISPLAY -u WAYLAND_DISPLAY OMP_NUM_THREADS=2 " + kBin + "tum_rgbd " +
                              (root_ / "camera.yaml").string() + " " + (root_ / "mapper.yaml").string() + " " +
                              (root_ / "seq").string() + " " + (root_ / "nodisplay").string() +
                              " --deterministic --quiet --viewer --max-frames 5 --no-mapping");
  EXPECT_EQ(r.rc, 0) << r.output;
  EXPECT_NE(r.output.find("--viewer: no display"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("running headless"), std::string::npos) << r.output;
}

TEST(ViewerLinkage, RgbdExamplesLinkNoViewerLibrary) {
  // The examples link no GL, GLFW or ImGui of their own (Debian's libopencv_core itself needs libGLX, so libGL
  // is mapped in any OpenCV program; what --viewer adds is GLFW, ImGui and a GL context)...
  for (const char* exe : {"tum_rgbd", "replica_rgbd", "sevenscenes_rgbd"}) {
    const ShellResult needed = shell("readelf -d " + kBin + exe + " | grep NEEDED");
    ASSERT_EQ(needed.rc, 0) << needed.output;
    EXPECT_EQ(needed.output.find("libGL"), std::string::npos) << exe << ":\n" << needed.output;
    EXPECT_EQ(needed.output.find("glfw"), std::string::npos) << exe << ":\n" << needed.output;
    const ShellResult all = shell("ldd " + kBin + exe);
    EXPECT_EQ(all.output.find("libglfw"), std::string::npos) << exe << ":\n" << all.output;
  }
  // ...while the library they load with --viewer does (so the check above is not vacuous).
  const ShellResult lib = shell("ldd " + std::string(GEOGS_BINARY_DIR) + "/lib/libgeogs_live_viewer.so");
  EXPECT_NE(lib.output.find("libglfw"), std::string::npos) << lib.output;
}

TEST_F(ViewerRun, OnlyViewerRunsLoadTheViewerLibrary) {
  ASSERT_TRUE(ok_);
  // The dynamic loader's own record of every library it maps, dlopen included.
  auto loaded = [&](const std::string& extra, const std::string& out) {
    return shell("LD_DEBUG=files OMP_NUM_THREADS=2 " + kBin + "tum_rgbd " + (root_ / "camera.yaml").string() + " " +
                 (root_ / "mapper.yaml").string() + " " + (root_ / "seq").string() + " " + (root_ / out).string() +
                 " --quiet --no-mapping --max-frames 3 " + extra);
  };
  const ShellResult plain = loaded("", "ld_plain");
  EXPECT_EQ(plain.rc, 0) << plain.output.substr(0, 2000);
  EXPECT_EQ(plain.output.find("libgeogs_live_viewer"), std::string::npos);
  EXPECT_EQ(plain.output.find("libglfw"), std::string::npos);
  if (!XvfbEnvironment::why().empty()) GTEST_SKIP() << "the --viewer half needs a display: " << XvfbEnvironment::why();
  const ShellResult viewer = loaded("--viewer --viewer-close-on-finish", "ld_viewer");
  EXPECT_EQ(viewer.rc, 0) << viewer.output.substr(0, 2000);
  EXPECT_NE(viewer.output.find("libgeogs_live_viewer"), std::string::npos);
  EXPECT_NE(viewer.output.find("libglfw"), std::string::npos);
}

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  ::testing::AddGlobalTestEnvironment(new XvfbEnvironment);
  return RUN_ALL_TESTS();
}
