// End to end: generate a short synthetic sequence with exact ground truth, run the full system
// (tum_rgbd: tracking + Gaussian mapping, deterministic), check every output file, the ATE against
// the generator's ground truth and the rendering PSNR of evaluate_rendering on the whole
// trajectory; then mapping only from ground-truth poses (--gt-poses), tracking only (--no-mapping), a
// Ctrl-C run and bad input.
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "core/image.h"
#include "tests/support/camera_file.h"
#include "tests/support/shell.h"
#include "core/image_io.h"
#include "core/json.h"
#include "core/trajectory_io.h"


namespace fs = std::filesystem;
using geogs::jsonNumberField;
using geogs::jsonStringField;

using geogs::test::readFile;
using geogs::test::shell;
using geogs::test::ShellResult;

namespace {

const std::string kBin = std::string(GEOGS_BINARY_DIR) + "/bin/";

// Sequence used by every test: 320x240 (a quarter of the Kinect's pixels, CPU-friendly), 60 frames
// = 2 s at 30 Hz of the generator's hand-held motion.
constexpr int kFrames = 60;
// --gt-poses keyframe spacing: 5 keyframes, 55 held-out frames.
constexpr int kGtKeyframeEvery = 12;

std::string lastLine(const std::string& s) {
  std::string t = s;
  while (!t.empty() && t.back() == '\n') t.pop_back();
  const size_t p = t.rfind('\n');
  return p == std::string::npos ? t : t.substr(p + 1);
}


size_t countDataLines(const fs::path& p) {
  std::ifstream in(p);
  std::string line;
  size_t n = 0;
  while (std::getline(in, line))
    if (!line.empty() && line[0] != '#') ++n;
  return n;
}

class EndToEnd : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = fs::temp_directory_path() / ("geogs_e2e_" + std::to_string(::getpid()));
    fs::create_directories(root_);
    const ShellResult g = shell(kBin + "generate_synthetic --out " + (root_ / "seq").string() +
                        " --format tum --frames " + std::to_string(kFrames) + " --width 320 --height 240 --seed 5");
    generated_ = g.rc == 0;
    generator_log_ = g.output;
    if (!generated_) return;
    // Tracker camera file: the generator's intrinsics + depth factor, plus the ORB-SLAM3 RGB-D
    // parameters of the repository's Kinect camera files.
    std::ofstream(root_ / "camera.yaml") << geogs::test::trackerCameraText(root_ / "seq" / "camera.yaml");
    // Mapper: a small fixed budget at half resolution so that the test stays quick on 2 CPU cores.
    std::ofstream m(root_ / "mapper.yaml");
    m << "keyframes: {}\noptimization: {}\ndensification: {}\nseeding: {}\nerror_guided: {}\n"
         "training:\n  budget: fixed_per_keyframe\n  iterations_per_keyframe: 40\n  resolution_scale: 0.5\n"
         "output:\n  save_keyframe_renders: false\n";
  }
  static void TearDownTestSuite() {
    if (!root_.empty() && std::getenv("GEOGS_KEEP_E2E") == nullptr) fs::remove_all(root_);
  }
  void SetUp() override {
    ASSERT_TRUE(generated_) << generator_log_;
  }
  static std::string args(const std::string& out) {
    return (root_ / "camera.yaml").string() + " " + (root_ / "mapper.yaml").string() + " " + (root_ / "seq").string() +
           " " + (root_ / out).string();
  }
  static fs::path root_;
  static bool generated_;
  static std::string generator_log_;
};
fs::path EndToEnd::root_;
bool EndToEnd::generated_ = false;
std::string EndToEnd::generator_log_;

}  // namespace

TEST_F(EndToEnd, FullSlamWritesEveryOutputTracksAndRenders) {
  const ShellResult r = shell(kBin + "tum_rgbd " + args("slam") + " --deterministic --quiet");
  ASSERT_EQ(r.rc, 0) << r.output;
  const fs::path out = root_ / "slam";
  for (const char* f : {"CameraTrajectory_TUM.txt", "KeyFrameTrajectory_TUM.txt", "TrackingTime.txt", "map.ply",
                        "cameras.json", "summary.json"})
    EXPECT_TRUE(fs::exists(out / f)) << f << " missing";
  const std::string summary = readFile(out / "summary.json");
  EXPECT_EQ(jsonStringField(summary, "mode").value_or(""), "slam");
  EXPECT_EQ(jsonNumberField(summary, "frames").value_or(0), kFrames);
  EXPECT_GE(jsonNumberField(summary, "keyframes").value_or(0), 2);
  EXPECT_GT(jsonNumberField(summary, "gaussians").value_or(0), 1000);
  EXPECT_GT(jsonNumberField(summary, "mapping_iterations").value_or(0), 0);
  EXPECT_GT(jsonNumberField(summary, "tracking_fps").value_or(0), 0);
  EXPECT_GT(jsonNumberField(summary, "peak_memory_bytes").value_or(0), 0);
  // The whole trajectory is tracked, and its ATE against the exact ground truth is small: 2 cm is
  // a tenth of the synthetic room's texture scale and ~3x what ORB-SLAM3 reaches on TUM fr1/xyz.
  EXPECT_EQ(countDataLines(out / "CameraTrajectory_TUM.txt"), static_cast<size_t>(kFrames));
  const double ate = jsonNumberField(summary, "ate_rmse_m").value_or(1e9);
  EXPECT_LT(ate, 0.02) << summary;
  EXPECT_EQ(lastLine(r.output).front(), '{');

  const ShellResult e = shell(kBin + "evaluate_rendering " + out.string() + " " + (root_ / "seq").string() + " --strips 2");
  ASSERT_EQ(e.rc, 0) << e.output;
  const std::string j = lastLine(e.output);
  EXPECT_EQ(jsonNumberField(j, "frames").value_or(0), kFrames) << j;
  // Every pose rendered, not only keyframes. A map trained for 40 iterations per keyframe at half
  // resolution is far from converged: measured 20.0 dB over all poses (24.1 on the 4 keyframes);
  // 18 dB is the floor. The mapping-only test below checks that training is what gets it there.
  EXPECT_GT(jsonNumberField(j, "psnr").value_or(0), 18.0) << j;
  EXPECT_GT(jsonNumberField(j, "ssim").value_or(0), 0.5) << j;
  EXPECT_GT(jsonNumberField(j, "non_keyframes").value_or(0), 0) << j;
  EXPECT_NE(e.output.find("LPIPS not computed"), std::string::npos);
  EXPECT_EQ(countDataLines(out / "eval" / "per_frame.csv"), static_cast<size_t>(kFrames) + 1);  // + header
  for (const char* f : {"psnr_along_trajectory.png", "trajectory_topdown.png", "summary.json"})
    EXPECT_TRUE(fs::exists(out / "eval" / f)) << f;
  int strips = 0;
  for (const auto& entry : fs::directory_iterator(out / "eval"))
    if (entry.path().filename().string().rfind("strip_", 0) == 0) ++strips;
  EXPECT_EQ(strips, 2);
}

TEST_F(EndToEnd, MappingOnlyFromGroundTruthRendersHeldOutViews) {
  const ShellResult r = shell(kBin + "tum_rgbd " + args("gt") + " --gt-poses --keyframe-every " +
                      std::to_string(kGtKeyframeEvery) + " --gt-seeding grid --seed-stride 16 --deterministic --quiet");
  ASSERT_EQ(r.rc, 0) << r.output;
  const fs::path out = root_ / "gt";
  const std::string summary = readFile(out / "summary.json");
  EXPECT_EQ(jsonStringField(summary, "mode").value_or(""), "mapping_gt_poses");
  EXPECT_EQ(jsonNumberField(summary, "keyframes").value_or(0), kFrames / kGtKeyframeEvery);
  EXPECT_FALSE(fs::exists(out / "TrackingTime.txt"));  // no tracking ran
  const ShellResult e = shell(kBin + "evaluate_rendering " + out.string() + " " + (root_ / "seq").string() + " --strips 0");
  ASSERT_EQ(e.rc, 0) << e.output;
  const std::string j = lastLine(e.output);
  // Held-out views: the frames between the keyframes were never trained on.
  EXPECT_EQ(jsonNumberField(j, "non_keyframes").value_or(0), kFrames - kFrames / kGtKeyframeEvery) << j;
  EXPECT_GT(jsonNumberField(j, "psnr_non_keyframes").value_or(0), 18.0) << j;
  EXPECT_NEAR(jsonNumberField(j, "ate_rmse_m").value_or(1), 0.0, 1e-6) << "ground-truth trajectory vs itself";
  // Scored at half the sensor's size into its own folder: the same poses, 160x120 frames, the full-size files kept;
  // a scale the mapper cannot train at is refused naming the option.
  const ShellResult h = shell(kBin + "evaluate_rendering " + out.string() + " " + (root_ / "seq").string() +
                              " --strips 0 --resolution-scale 0.5 --eval-subdir eval_half");
  ASSERT_EQ(h.rc, 0) << h.output;
  const std::string jh = lastLine(h.output);
  EXPECT_EQ(jsonNumberField(jh, "width").value_or(0), 160) << jh;
  EXPECT_EQ(jsonNumberField(jh, "height").value_or(0), 120) << jh;
  EXPECT_EQ(jsonNumberField(jh, "frames").value_or(0), jsonNumberField(j, "frames").value_or(-1)) << jh;
  EXPECT_EQ(jsonNumberField(j, "width").value_or(0), 320) << j;
  EXPECT_EQ(jsonNumberField(readFile(out / "eval" / "summary.json"), "width").value_or(0), 320);
  EXPECT_EQ(jsonNumberField(readFile(out / "eval_half" / "summary.json"), "width").value_or(0), 160);
  const ShellResult bad = shell(kBin + "evaluate_rendering " + out.string() + " " + (root_ / "seq").string() +
                                " --strips 0 --resolution-scale 0.3");
  EXPECT_EQ(bad.rc, 2) << bad.output;
  EXPECT_NE(bad.output.find("--resolution-scale = 0.3"), std::string::npos) << bad.output;
  // The same seeds trained for 1 iteration per keyframe: the held-out PSNR must be clearly lower
  // (measured: 24.8 dB after 40 iterations per keyframe).
  const ShellResult r1 = shell(kBin + "tum_rgbd " + args("gt1") + " --gt-poses --keyframe-every " +
                               std::to_string(kGtKeyframeEvery) +
                               " --gt-seeding grid --seed-stride 16 --deterministic --quiet --iterations-per-keyframe 1");
  ASSERT_EQ(r1.rc, 0) << r1.output;
  const ShellResult e1 = shell(kBin + "evaluate_rendering " + (root_ / "gt1").string() + " " + (root_ / "seq").string() +
                               " --strips 0");
  ASSERT_EQ(e1.rc, 0) << e1.output;
  const std::string j1 = lastLine(e1.output);
  EXPECT_GT(jsonNumberField(j, "psnr_non_keyframes").value_or(0), jsonNumberField(j1, "psnr_non_keyframes").value_or(99) + 2.0)
      << "trained: " << j << "\n1 iteration/keyframe: " << j1;
}

TEST_F(EndToEnd, MappingOnlyFromAGivenTrajectoryUsesItsPoses) {
  // Reference: mapping only from the ground truth. Then the same from trajectory files holding that ground truth in
  // other world frames (a rigid change of coordinates, as a SLAM run's or COLMAP's poses are): the run must take the
  // file's poses, report the file's ATE against the ground truth (zero after the rigid alignment), and render as the
  // reference does, a world frame being a choice that changes no image.
  const std::string common = " --gt-poses --keyframe-every " + std::to_string(kGtKeyframeEvery) +
                             " --gt-seeding grid --seed-stride 16 --deterministic --quiet --max-frames 36";
  const ShellResult ref = shell(kBin + "tum_rgbd " + args("gt_ref") + common);
  ASSERT_EQ(ref.rc, 0) << ref.output;
  const geogs::Trajectory gt = geogs::readTumTrajectory((root_ / "gt_ref" / "CameraTrajectory_TUM.txt").string());
  ASSERT_EQ(gt.size(), 36u);
  auto psnrOf = [](const fs::path& run) {
    const ShellResult e = shell(kBin + "evaluate_rendering " + run.string() + " " + (root_ / "seq").string() + " --strips 0");
    EXPECT_EQ(e.rc, 0) << e.output;
    return jsonNumberField(lastLine(e.output), "psnr").value_or(0);
  };
  auto runWith = [&](const std::string& name, const Eigen::Isometry3d& S, int drop_frame) {
    geogs::Trajectory moved = gt;
    for (geogs::StampedPose& p : moved) p.T_world_cam = S * p.T_world_cam;
    if (drop_frame >= 0) moved.erase(moved.begin() + drop_frame);
    // Written newest first: a file need not be in time order (exports often are not).
    geogs::writeTumTrajectory((root_ / (name + "_TUM.txt")).string(), geogs::Trajectory(moved.rbegin(), moved.rend()));
    const ShellResult r = shell(kBin + "tum_rgbd " + args(name) + common + " --poses " + (root_ / (name + "_TUM.txt")).string());
    EXPECT_EQ(r.rc, 0) << r.output;
    return std::make_pair(moved, r.output);
  };
  const double psnr_ref = psnrOf(root_ / "gt_ref");
  EXPECT_GT(psnr_ref, 18.0);
  // A shift of the world: every step of the mapper is the same but for the rounding of shifted means; measured
  // 0.001 dB from the reference.
  runWith("gt_shifted", Eigen::Isometry3d(Eigen::Translation3d(0.5, -1.25, 2.0)), -1);
  EXPECT_NEAR(psnrOf(root_ / "gt_shifted"), psnr_ref, 0.01);
  // A rotated and shifted world without frame 5's pose: that frame is skipped (it is no keyframe: 5 % 12 != 0).
  const Eigen::Isometry3d S = Eigen::Translation3d(0.5, -1.25, 2.0) * Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ());
  const auto [moved, output] = runWith("gt_given", S, 5);
  EXPECT_NE(output.find("has no pose for 1 of the 36 frames"), std::string::npos) << output;
  const geogs::Trajectory used = geogs::readTumTrajectory((root_ / "gt_given" / "CameraTrajectory_TUM.txt").string());
  ASSERT_EQ(used.size(), moved.size());
  for (size_t i = 0; i < used.size(); ++i) {
    EXPECT_NEAR(used[i].timestamp, moved[i].timestamp, 1e-6);
    // Both files hold 9 decimals: a pose read and written again agrees to their last digit.
    EXPECT_LT((used[i].T_world_cam.matrix() - moved[i].T_world_cam.matrix()).cwiseAbs().maxCoeff(), 5e-9) << i;
  }
  const std::string summary = readFile(root_ / "gt_given" / "summary.json");
  EXPECT_EQ(jsonStringField(summary, "poses_file").value_or(""), (root_ / "gt_given_TUM.txt").string());
  EXPECT_LT(jsonNumberField(summary, "ate_rmse_m").value_or(1), 1e-6) << summary;
  EXPECT_EQ(jsonNumberField(summary, "keyframes").value_or(0), 3) << summary;
  // Rotated, the quaternions' per-component Adam steps are not those of the reference (Adam is not invariant to a
  // rotation of coordinates), and the mean is over 35 frames: measured 0.04 dB (0.02 with every frame).
  EXPECT_NEAR(psnrOf(root_ / "gt_given"), psnr_ref, 0.1);
  // A file whose timestamps match no frame is refused before any output, naming the file and the rule.
  geogs::Trajectory late = moved;
  for (geogs::StampedPose& p : late) p.timestamp += 1000.0;
  const fs::path late_file = root_ / "late_TUM.txt";
  geogs::writeTumTrajectory(late_file.string(), late);
  const ShellResult bad = shell(kBin + "tum_rgbd " + args("gt_late") + common + " --poses " + late_file.string());
  EXPECT_EQ(bad.rc, 2) << bad.output;
  EXPECT_NE(bad.output.find(late_file.string() + ": poses = 35 at t = "), std::string::npos) << bad.output;
  EXPECT_NE(bad.output.find("within 1 ms"), std::string::npos) << bad.output;
  EXPECT_FALSE(fs::exists(root_ / "gt_late" / "summary.json"));
}

TEST_F(EndToEnd, AReplayedRecordGivesTheRecordedRunsMap) {
  // A deterministic SLAM run records what its mapper received; mapping only from that record with the same mapper
  // file must give the same map, bit for bit (the mapper cannot tell the replay from the run). A small radial
  // distortion makes the keyframes carry the undistortion's border mask, which the replay must rebuild too.
  const std::string camera = " --set Camera1.k1=0.02 --deterministic --quiet";
  const ShellResult rec = shell(kBin + "tum_rgbd " + args("rec") + camera + " --record-keyframes");
  ASSERT_EQ(rec.rc, 0) << rec.output;
  const fs::path log = root_ / "rec" / "keyframes.log";
  ASSERT_TRUE(fs::exists(log));
  const ShellResult rep = shell(kBin + "tum_rgbd " + args("rep") + camera + " --replay-keyframes " + log.string());
  ASSERT_EQ(rep.rc, 0) << rep.output;
  for (const char* f : {"map.ply", "cameras.json", "CameraTrajectory_TUM.txt", "KeyFrameTrajectory_TUM.txt"})
    EXPECT_TRUE(readFile(root_ / "rec" / f) == readFile(root_ / "rep" / f)) << f << " differs";
  EXPECT_FALSE(fs::exists(root_ / "rep" / "TrackingTime.txt"));  // nothing was tracked
  const std::string summary = readFile(root_ / "rep" / "summary.json");
  const std::string rec_summary = readFile(root_ / "rec" / "summary.json");
  EXPECT_EQ(jsonStringField(summary, "mode").value_or(""), "mapping_replay");
  EXPECT_EQ(jsonStringField(summary, "replay_keyframes").value_or(""), log.string());
  EXPECT_EQ(jsonNumberField(summary, "keyframes"), jsonNumberField(rec_summary, "keyframes"));
  EXPECT_EQ(jsonNumberField(summary, "ate_rmse_m"), jsonNumberField(rec_summary, "ate_rmse_m"));
  EXPECT_EQ(jsonNumberField(summary, "gaussians"), jsonNumberField(rec_summary, "gaussians"));
  // Other mapper settings on the same keyframes: another map.
  const ShellResult other =
      shell(kBin + "tum_rgbd " + args("rep20") + camera + " --iterations-per-keyframe 20 --replay-keyframes " + log.string());
  ASSERT_EQ(other.rc, 0) << other.output;
  EXPECT_EQ(2 * jsonNumberField(readFile(root_ / "rep20" / "summary.json"), "mapping_iterations").value_or(0),
            jsonNumberField(summary, "mapping_iterations").value_or(-1));  // 20 against 40 per keyframe
  EXPECT_FALSE(readFile(root_ / "rep20" / "map.ply") == readFile(root_ / "rep" / "map.ply"));
  // One factor from mapping only at a time. Ground-truth poses: the trajectory is the generator's ground truth (ATE 0),
  // the keyframes are the recorded ones.
  const ShellResult gt = shell(kBin + "tum_rgbd " + args("rep_gt") + camera + " --replay-poses ground-truth --replay-keyframes " +
                               log.string());
  ASSERT_EQ(gt.rc, 0) << gt.output;
  const std::string gt_summary = readFile(root_ / "rep_gt" / "summary.json");
  EXPECT_LT(jsonNumberField(gt_summary, "ate_rmse_m").value_or(1), 1e-6) << gt_summary;
  EXPECT_EQ(jsonStringField(gt_summary, "replay_poses").value_or(""), "ground-truth");
  EXPECT_EQ(countDataLines(root_ / "rep_gt" / "KeyFrameTrajectory_TUM.txt"),
            countDataLines(root_ / "rec" / "KeyFrameTrajectory_TUM.txt"));
  // The end poses from the start: the trajectory and keyframes are the recorded ones, the map another (the recorded
  // run refined its keyframes' poses while it mapped).
  const ShellResult fin = shell(kBin + "tum_rgbd " + args("rep_final") + camera + " --replay-poses final --replay-keyframes " +
                                log.string());
  ASSERT_EQ(fin.rc, 0) << fin.output;
  EXPECT_TRUE(readFile(root_ / "rep_final" / "CameraTrajectory_TUM.txt") == readFile(root_ / "rec" / "CameraTrajectory_TUM.txt"));
  EXPECT_FALSE(readFile(root_ / "rep_final" / "map.ply") == readFile(root_ / "rec" / "map.ply"));
  // Mapping-only seeds: other map points from the same keypoints (the rule keeps one per 2 cm voxel; the tracker
  // hands over what local mapping kept), on the same keyframes.
  const ShellResult feed = shell(kBin + "tum_rgbd " + args("rep_feed") + camera + " --replay-seeds mapping-only --replay-keyframes " +
                                 log.string());
  ASSERT_EQ(feed.rc, 0) << feed.output;
  const std::string rec_stats = readFile(root_ / "rec" / "mapper_stats.json");
  const std::string feed_stats = readFile(root_ / "rep_feed" / "mapper_stats.json");
  EXPECT_GT(jsonNumberField(feed_stats, "map_point_seeds").value_or(0), 0);
  EXPECT_NE(jsonNumberField(feed_stats, "map_point_seeds"), jsonNumberField(rec_stats, "map_point_seeds"));
  EXPECT_EQ(jsonNumberField(feed_stats, "keyframes"), jsonNumberField(rec_stats, "keyframes"));
  const ShellResult bad = shell(kBin + "tum_rgbd " + args("rep_bad") + " --replay-seeds mapping-only");
  EXPECT_EQ(bad.rc, 2) << bad.output;
  EXPECT_NE(bad.output.find("replay_seeds = mapping-only: needs --replay-keyframes"), std::string::npos) << bad.output;
  // Stopped before the record's end: what arrived while the recorded run shut down is not replayed, and it says so.
  const ShellResult part = shell(kBin + "tum_rgbd " + args("rep_part") + camera + " --max-frames 30 --replay-keyframes " + log.string());
  ASSERT_EQ(part.rc, 0) << part.output;
  EXPECT_NE(part.output.find("stopped before the record's last frame"), std::string::npos) << part.output;
  // Another camera file (no distortion: no border mask) is refused at the first keyframe, naming the record.
  const ShellResult cam = shell(kBin + "tum_rgbd " + args("rep_cam") + " --deterministic --quiet --replay-keyframes " + log.string());
  EXPECT_EQ(cam.rc, 2) << cam.output;
  EXPECT_NE(cam.output.find(log.string() + ": keyframe 0 intrinsics"), std::string::npos) << cam.output;
  EXPECT_NE(cam.output.find("another camera file"), std::string::npos) << cam.output;
  // A record of another sequence (here: frame 3 five seconds late) stops at that frame, naming it.
  std::string text = readFile(log);
  const size_t at = text.find("\nframe 3 ");
  ASSERT_NE(at, std::string::npos);
  const size_t end = text.find('\n', at + 1);
  const std::string ts = text.substr(at + 9, end - at - 9);
  text.replace(at + 9, end - at - 9, std::to_string(std::stod(ts) + 5.0));
  const fs::path other_log = root_ / "other_keyframes.log";
  std::ofstream(other_log) << text;
  const ShellResult seq = shell(kBin + "tum_rgbd " + args("rep_seq") + camera + " --replay-keyframes " + other_log.string());
  EXPECT_EQ(seq.rc, 2) << seq.output;
  EXPECT_NE(seq.output.find(other_log.string() + ": frame 3 timestamp"), std::string::npos) << seq.output;
  // A truncated record is refused before any output exists.
  std::ofstream(root_ / "cut_keyframes.log") << readFile(log).substr(0, readFile(log).size() / 2);
  const ShellResult cut = shell(kBin + "tum_rgbd " + args("rep_cut") + camera + " --replay-keyframes " + (root_ / "cut_keyframes.log").string());
  EXPECT_EQ(cut.rc, 2) << cut.output;
  EXPECT_NE(cut.output.find("cut_keyframes.log"), std::string::npos) << cut.output;
  EXPECT_FALSE(fs::exists(root_ / "rep_cut"));
}

TEST_F(EndToEnd, TheEffectiveConfigsReproduceTheRun) {
  // A run with command-line overrides writes camera.yaml and mapper.yaml (every key, after defaults and
  // overrides); a second run given those two files and no override must give the same outputs, byte for byte.
  const ShellResult a = shell(kBin + "tum_rgbd " + args("cfg_a") +
                              " --deterministic --quiet --set training.iterations_per_keyframe=15"
                              " --set seeding.knn_k=4 --set output.log_interval=5"
                              " --set ORBextractor.nFeatures=900 --set Camera.fps=25");
  ASSERT_EQ(a.rc, 0) << a.output;
  const fs::path out_a = root_ / "cfg_a", out_b = root_ / "cfg_b";
  const std::string summary = readFile(out_a / "summary.json");
  EXPECT_EQ(jsonStringField(summary, "effective_camera_yaml").value_or(""), "camera.yaml");
  EXPECT_EQ(jsonStringField(summary, "effective_mapper_yaml").value_or(""), "mapper.yaml");
  EXPECT_NE(summary.find("\"seeding.knn_k=4\""), std::string::npos) << summary;
  // Camera-file keys go to the camera file: the tracker and the loader read it with them.
  const geogs::Json camera_sets = geogs::Json::parse(summary).value("camera_overrides", geogs::Json::array());
  EXPECT_EQ(camera_sets, geogs::Json::parse(R"(["ORBextractor.nFeatures=900", "Camera.fps=25"])")) << summary;
  const geogs::Json build = geogs::Json::parse(summary).value("build", geogs::Json::object());
  const std::string commit = build.value("commit", "");
  EXPECT_TRUE(commit == "unknown" ||
              (commit.size() == 40 && commit.find_first_not_of("0123456789abcdef") == std::string::npos))
      << commit;
  EXPECT_TRUE(build.contains("build_type") && build["build_type"].is_string()) << summary;
  // The overrides took effect: 15 iterations per keyframe (the test's file says 40), k = 4 in the file.
  // (The mapper's keyframes: the tracker's plus the closing keyframe.)
  const std::string stats = readFile(out_a / "mapper_stats.json");
  EXPECT_EQ(jsonNumberField(stats, "iterations").value_or(0), 15 * jsonNumberField(stats, "keyframes").value_or(-1))
      << stats;
  const std::string mapper = readFile(out_a / "mapper.yaml");
  EXPECT_NE(mapper.find("  knn_k: 4\n"), std::string::npos) << mapper;
  // The effective camera file names every key the run read, defaults included (the test's file leaves some out).
  const std::string camera = readFile(out_a / "camera.yaml");
  for (const char* key : {"Camera1.fx:", "Camera.fps:", "Stereo.b:", "RGBD.DepthNoiseCoeff:", "Tracking.DenseDepthWeight:",
                          "Camera1.RollingShutterReadout:", "ORBextractor.minThFAST:"})
    EXPECT_NE(camera.find(key), std::string::npos) << key << " missing in\n" << camera;
  EXPECT_NE(camera.find("\nORBextractor.nFeatures: 900\n"), std::string::npos) << camera;
  EXPECT_NE(camera.find("\nCamera.fps: 25\n"), std::string::npos) << camera;
  // (If the tracker had run on the file's 1000 features, the reproduction below, on 900, would differ.)

  const ShellResult b = shell(kBin + "tum_rgbd " + (out_a / "camera.yaml").string() + " " +
                              (out_a / "mapper.yaml").string() + " " + (root_ / "seq").string() + " " +
                              out_b.string() + " --deterministic --quiet");
  ASSERT_EQ(b.rc, 0) << b.output;
  for (const char* f : {"CameraTrajectory_TUM.txt", "KeyFrameTrajectory_TUM.txt", "map.ply", "cameras.json",
                        "mapper.yaml", "camera.yaml"}) {
    const std::string fa = readFile(out_a / f), fb = readFile(out_b / f);
    EXPECT_FALSE(fa.empty()) << f;
    EXPECT_TRUE(fa == fb) << f << " differs between the run and its reproduction";
  }
}

TEST_F(EndToEnd, CtrlCStopsAndSavesWhatExists) {
  // --realtime paces the 60 frames over 2 s. SIGINT is sent 0.5 s after the run created its output
  // folder (which it does right before installing the handler), i.e. mid-sequence.
  const fs::path out = root_ / "interrupted";
  const std::string bin = kBin + "tum_rgbd";
  const std::string cam = (root_ / "camera.yaml").string(), map = (root_ / "mapper.yaml").string();
  const std::string seq = (root_ / "seq").string(), outs = out.string(), log = (root_ / "interrupted.log").string();
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    FILE* f = std::freopen(log.c_str(), "w", stdout);
    (void)f;
    execl(bin.c_str(), bin.c_str(), cam.c_str(), map.c_str(), seq.c_str(), outs.c_str(), "--realtime", "--quiet",
          static_cast<char*>(nullptr));
    _exit(127);
  }
  for (int i = 0; i < 600 && !fs::exists(out); ++i) usleep(50000);  // up to 30 s of start-up
  usleep(500000);
  kill(pid, SIGINT);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status)) << "killed by signal " << (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
  EXPECT_EQ(WEXITSTATUS(status), 130) << readFile(log);
  const std::string summary = readFile(out / "summary.json");
  ASSERT_FALSE(summary.empty()) << readFile(log);
  EXPECT_NE(summary.find("\"interrupted\": true"), std::string::npos) << summary;
  const double frames = jsonNumberField(summary, "frames").value_or(0);
  EXPECT_GT(frames, 0);
  EXPECT_LT(frames, kFrames);
  EXPECT_EQ(countDataLines(out / "CameraTrajectory_TUM.txt"), static_cast<size_t>(frames));
  EXPECT_TRUE(fs::exists(out / "map.ply"));
  EXPECT_TRUE(fs::exists(out / "TrackingTime.txt"));
}

TEST_F(EndToEnd, SigtermDuringTheFinalMappingSavesAndExits143) {
  // Mapping only from ground truth reads the 60 frames in well under a second, and a budget of 3000
  // iterations per keyframe keeps the mapper busy for minutes after that: a SIGTERM 3 s after the output
  // folder appears arrives during the final mapping. The run must save, say so and exit 128 + 15.
  const fs::path out = root_ / "sigterm";
  const std::string bin = kBin + "tum_rgbd";
  const std::string cam = (root_ / "camera.yaml").string(), map = (root_ / "mapper.yaml").string();
  const std::string seq = (root_ / "seq").string(), outs = out.string(), log = (root_ / "sigterm.log").string();
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    FILE* f = std::freopen(log.c_str(), "w", stdout);
    (void)f;
    execl(bin.c_str(), bin.c_str(), cam.c_str(), map.c_str(), seq.c_str(), outs.c_str(), "--gt-poses",
          "--iterations-per-keyframe", "3000", "--quiet", static_cast<char*>(nullptr));
    _exit(127);
  }
  for (int i = 0; i < 600 && !fs::exists(out); ++i) usleep(50000);
  usleep(3000000);
  const auto t0 = std::chrono::steady_clock::now();
  kill(pid, SIGTERM);
  int status = 0;
  waitpid(pid, &status, 0);
  const double stop_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(WIFEXITED(status)) << "killed by signal " << (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
  EXPECT_EQ(WEXITSTATUS(status), 143) << readFile(log);
  const std::string summary = readFile(out / "summary.json");
  ASSERT_FALSE(summary.empty()) << readFile(log);
  EXPECT_EQ(jsonNumberField(summary, "frames").value_or(0), kFrames) << "the signal came before the last frame";
  EXPECT_NE(summary.find("\"interrupted\": true"), std::string::npos) << summary;
  const double iterations = jsonNumberField(summary, "mapping_iterations").value_or(0);
  EXPECT_GT(iterations, 0);
  EXPECT_LT(iterations, 5 * 3000);  // stopped early
  EXPECT_TRUE(fs::exists(out / "map.ply"));
  EXPECT_TRUE(fs::exists(out / "mapper_stats.json"));
  EXPECT_LT(stop_s, 30.0) << "stopping took " << stop_s << " s";
}

TEST_F(EndToEnd, AFailedOutputIsReportedAndTheOthersAreStillWritten) {
  // GEOGS_FAIL_OUTPUTS (core/atomic_file.h) makes the named output's commit fail as a full disk would.
  for (const std::string victim : {"map.ply", "CameraTrajectory_TUM.txt", "summary.json"}) {
    const fs::path out = root_ / ("fail_" + victim);
    const ShellResult r = shell("GEOGS_FAIL_OUTPUTS=" + victim + " " + kBin + "tum_rgbd " +
                                args("fail_" + victim) + " --gt-poses --quiet");
    EXPECT_EQ(r.rc, 2) << victim << "\n" << r.output;
    EXPECT_NE(r.output.find("output not written: " + (out / victim).string()), std::string::npos) << r.output;
    EXPECT_FALSE(fs::exists(out / victim)) << victim;
    for (const char* other : {"map.ply", "CameraTrajectory_TUM.txt", "KeyFrameTrajectory_TUM.txt", "cameras.json",
                              "training_log.csv", "mapper_stats.json", "summary.json"})
      if (other != victim) {
        EXPECT_TRUE(fs::exists(out / other)) << other << " missing when " << victim << " failed";
      }
    for (const auto& e : fs::directory_iterator(out))
      EXPECT_EQ(e.path().filename().string().find(".tmp-"), std::string::npos) << "temporary left: " << e.path();
    if (victim != "summary.json") {
      const std::string summary = readFile(out / "summary.json");
      const size_t list = summary.find("\"failed_outputs\"");
      ASSERT_NE(list, std::string::npos) << summary;
      EXPECT_NE(summary.find("\"path\": \"" + (out / victim).string() + "\"", list), std::string::npos) << summary;
    }
  }
  // Without a fault the list is empty.
  const ShellResult clean = shell(kBin + "tum_rgbd " + args("no_fail") + " --gt-poses --quiet");
  ASSERT_EQ(clean.rc, 0) << clean.output;
  std::string summary = readFile(root_ / "no_fail" / "summary.json");
  summary.erase(std::remove_if(summary.begin(), summary.end(), [](char c) { return std::isspace(static_cast<unsigned char>(c)); }),
                summary.end());
  EXPECT_NE(summary.find("\"failed_outputs\":[]"), std::string::npos) << summary;
}

TEST_F(EndToEnd, AReusedOrBusyOutputDirectoryIsRefused) {
  const fs::path out = root_ / "reused";
  const std::string cmd = kBin + "tum_rgbd " + args("reused") + " --gt-poses --quiet --max-frames 24";
  ASSERT_EQ(shell(cmd).rc, 0);
  const std::string first = readFile(out / "summary.json");
  // A second run into it would mix its files with the first one's (evaluate_rendering would score the old
  // map against the new trajectory): refused, naming the directory and the way out.
  const ShellResult again = shell(cmd);
  EXPECT_EQ(again.rc, 2) << again.output;
  EXPECT_NE(again.output.find(out.string()), std::string::npos) << again.output;
  EXPECT_NE(again.output.find("--overwrite"), std::string::npos) << again.output;
  EXPECT_EQ(readFile(out / "summary.json"), first);  // untouched
  // --overwrite replaces our files only: a file of the user's (also inside renders/) survives.
  std::ofstream(out / "notes.txt") << "mine";
  fs::create_directories(out / "renders");
  std::ofstream(out / "renders" / "kf_999.png") << "not a png, but ours by name";
  std::ofstream(out / "renders" / "my_figure.svg") << "mine";
  const ShellResult over = shell(cmd + " --overwrite");
  EXPECT_EQ(over.rc, 0) << over.output;
  EXPECT_TRUE(fs::exists(out / "notes.txt"));
  EXPECT_TRUE(fs::exists(out / "renders" / "my_figure.svg"));
  EXPECT_FALSE(fs::exists(out / "renders" / "kf_999.png"));
  EXPECT_TRUE(fs::exists(out / "summary.json"));
  // A directory another process is writing into (its lock held) is refused outright.
  const fs::path busy = root_ / "busy";
  fs::create_directories(busy);
  const int fd = ::open((busy / ".geogs-run.lock").c_str(), O_RDWR | O_CREAT, 0644);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::flock(fd, LOCK_EX | LOCK_NB), 0);
  const ShellResult locked = shell(kBin + "tum_rgbd " + args("busy") + " --gt-poses --quiet --max-frames 12");
  ::close(fd);
  EXPECT_EQ(locked.rc, 2) << locked.output;
  EXPECT_NE(locked.output.find("another run is writing"), std::string::npos) << locked.output;
  EXPECT_FALSE(fs::exists(busy / "summary.json"));
}

namespace {
/// The generated sequence with the colour images `black` replaced by black frames and their depth by 0
/// (a covered lens): no keypoint, no depth.
fs::path sequenceWithBlackFrames(const fs::path& root, const std::string& name, const std::vector<size_t>& black) {
  const fs::path seq = root / name;
  fs::remove_all(seq);
  fs::copy(root / "seq", seq, fs::copy_options::recursive);
  std::vector<fs::path> rgb, depth;
  for (const auto& e : fs::directory_iterator(seq / "rgb")) rgb.push_back(e.path());
  for (const auto& e : fs::directory_iterator(seq / "depth")) depth.push_back(e.path());
  std::sort(rgb.begin(), rgb.end());
  std::sort(depth.begin(), depth.end());
  for (size_t i : black) {
    geogs::writePNG(rgb[i].string(), geogs::ImageRGB8(320, 240, 3, 0));
    geogs::writePNG16(depth[i].string(), geogs::ImageU16(320, 240, 1, 0));
  }
  return seq;
}
}  // namespace

TEST_F(EndToEnd, ALossThatResetsTheMapKeepsTheEarlierMapsPoses) {
  // Frame 6 black: lost while the map has too few keyframes to relocalise in, so the tracker starts a new
  // map. The first map's 6 poses must survive (as ORB-SLAM3's Atlas keeps its maps), in their own files,
  // counted in summary.json and said on the console.
  const fs::path seq = sequenceWithBlackFrames(root_, "seq_black6", {6});
  const fs::path out = root_ / "black6";
  const ShellResult r = shell(kBin + "tum_rgbd " + (root_ / "camera.yaml").string() + " " +
                              (root_ / "mapper.yaml").string() + " " + seq.string() + " " + out.string() +
                              " --no-mapping --deterministic --quiet");
  ASSERT_EQ(r.rc, 0) << r.output;
  EXPECT_NE(r.output.find("tracking lost at frame 6"), std::string::npos) << r.output;
  const std::string summary = readFile(out / "summary.json");
  EXPECT_EQ(jsonNumberField(summary, "map_resets").value_or(-1), 1) << summary;
  ASSERT_TRUE(fs::exists(out / "CameraTrajectory_TUM.map0.txt"));
  ASSERT_TRUE(fs::exists(out / "CameraTrajectory_TUM.map1.txt"));
  const size_t map0 = countDataLines(out / "CameraTrajectory_TUM.map0.txt");
  const size_t map1 = countDataLines(out / "CameraTrajectory_TUM.map1.txt");
  EXPECT_EQ(map0, 6u);  // frames 0-5
  EXPECT_GE(map1, static_cast<size_t>(kFrames - 7 - 2));
  // The main files are the last map (the one a Gaussian map would be trained in).
  EXPECT_EQ(readFile(out / "CameraTrajectory_TUM.txt").size() > 0, true);
  EXPECT_EQ(countDataLines(out / "CameraTrajectory_TUM.txt"), map1);
  // Only the black frame (and at most the new map's first frame) is without a pose.
  EXPECT_LE(jsonNumberField(summary, "frames_lost").value_or(99), 2) << summary;
  // Each map is evaluated against the ground truth on its own.
  const geogs::Json parsed = geogs::Json::parse(summary);
  ASSERT_TRUE(parsed.contains("maps") && parsed["maps"].is_array()) << summary;
  const geogs::Json& maps = parsed["maps"];
  double map1_ate = -1;
  for (size_t i = 0; i < maps.size(); ++i)
    if (maps[i].value("map", -1) == 1) map1_ate = maps[i].value("ate_rmse_m", 1.0);
  ASSERT_GE(map1_ate, 0) << "no row for map 1 in\n" << summary;
  EXPECT_LT(map1_ate, 0.02) << summary;
}

TEST_F(EndToEnd, ARunWithoutAnyPoseExitsNonZero) {
  std::vector<size_t> all;
  for (size_t i = 0; i < 12; ++i) all.push_back(i);
  const fs::path seq = sequenceWithBlackFrames(root_, "seq_black_all", all);
  const ShellResult r = shell(kBin + "tum_rgbd " + (root_ / "camera.yaml").string() + " " +
                              (root_ / "mapper.yaml").string() + " " + seq.string() + " " +
                              (root_ / "no_pose").string() + " --no-mapping --quiet --max-frames 12");
  EXPECT_EQ(r.rc, 2) << r.output;
  EXPECT_NE(r.output.find("no frame of the 12 got a pose"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(root_ / "no_pose" / "summary.json"));
}

TEST_F(EndToEnd, SmallFramesInitialise) {
  // 160x120 frames have a sixteenth of a Kinect frame's corners: ORB-SLAM3's fixed 500 keypoints were never
  // reached and no frame got a pose. The threshold scales with the image area (orb::Tracker::minInitFeatures).
  const fs::path seq = root_ / "seq160";
  const ShellResult g = shell(kBin + "generate_synthetic --out " + seq.string() +
                              " --format tum --frames 40 --width 160 --height 120 --seed 5 --overwrite");
  ASSERT_EQ(g.rc, 0) << g.output;
  std::string cam = readFile(seq / "camera.yaml");
  std::ifstream ref(std::string(GEOGS_SOURCE_DIR) + "/cfg/orb_slam3/sevenscenes.yaml");
  std::string line;
  while (std::getline(ref, line))
    if (line.rfind("ORBextractor.", 0) == 0 || line.rfind("Stereo.", 0) == 0 || line.rfind("Camera.RGB", 0) == 0)
      cam += line + "\n";
  std::ofstream(root_ / "camera160.yaml") << cam;
  const ShellResult r = shell(kBin + "tum_rgbd " + (root_ / "camera160.yaml").string() + " unused.yaml " +
                              seq.string() + " " + (root_ / "small").string() + " --no-mapping --deterministic --quiet");
  ASSERT_EQ(r.rc, 0) << r.output;
  const std::string summary = readFile(root_ / "small" / "summary.json");
  EXPECT_LE(jsonNumberField(summary, "frames_lost").value_or(99), 2) << summary;
  // Measured 3.13 cm (deterministic, 0 lost): a quarter of the 320x240 runs' resolution costs accuracy, but a
  // tracker that did not really track would be decimetres off.
  EXPECT_LT(jsonNumberField(summary, "ate_rmse_m").value_or(1), 0.045) << summary;
}

TEST_F(EndToEnd, TheMapperGetsAClosingKeyframeAndTrackingIsUnchanged) {
  // 60 frames; the tracker's last keyframe comes well before the end. The last frame goes to the mapper as
  // one more keyframe (mapper's cameras.json), not into the tracker's map: in deterministic mode the
  // camera trajectory is byte-identical with and without it.
  const std::string base = kBin + "tum_rgbd " + (root_ / "camera.yaml").string() + " " + (root_ / "mapper.yaml").string() +
                           " " + (root_ / "seq").string() + " ";
  const ShellResult on = shell(base + (root_ / "closing_on").string() + " --deterministic --quiet");
  const ShellResult off = shell(base + (root_ / "closing_off").string() + " --deterministic --quiet --closing-keyframe-gap 0");
  ASSERT_EQ(on.rc, 0) << on.output;
  ASSERT_EQ(off.rc, 0) << off.output;
  EXPECT_EQ(readFile(root_ / "closing_on" / "CameraTrajectory_TUM.txt"), readFile(root_ / "closing_off" / "CameraTrajectory_TUM.txt"));
  EXPECT_EQ(readFile(root_ / "closing_on" / "KeyFrameTrajectory_TUM.txt"),
            readFile(root_ / "closing_off" / "KeyFrameTrajectory_TUM.txt"));
  auto entries = [](const std::string& cams) {
    size_t n = 0;
    for (size_t p = cams.find("\"img_name\""); p != std::string::npos; p = cams.find("\"img_name\"", p + 1)) ++n;
    return n;
  };
  const std::string cams_on = readFile(root_ / "closing_on" / "cameras.json");
  const size_t tracker_kfs = countDataLines(root_ / "closing_on" / "KeyFrameTrajectory_TUM.txt");
  const std::string summary = readFile(root_ / "closing_on" / "summary.json");
  ASSERT_NE(summary.find("\"closing_keyframe\": true"), std::string::npos) << summary;
  EXPECT_EQ(entries(cams_on), tracker_kfs + 1);
  EXPECT_EQ(entries(readFile(root_ / "closing_off" / "cameras.json")), tracker_kfs);
  // Its timestamp is the last frame's (59 / 30 s).
  EXPECT_NE(cams_on.find("\"timestamp\": 1.96666"), std::string::npos) << cams_on;
}

TEST_F(EndToEnd, CorruptFrameMidSequenceSavesWhatExistsAndExits2) {
  // The generator's sequence with colour image 31 truncated: the run must stop there with exit 2, name the
  // file, and still write the trajectories, the map and summary.json for the 30 frames before it.
  const fs::path seq = root_ / "seq_corrupt";
  fs::remove_all(seq);
  fs::copy(root_ / "seq", seq, fs::copy_options::recursive);
  std::vector<fs::path> rgb;
  for (const auto& e : fs::directory_iterator(seq / "rgb")) rgb.push_back(e.path());
  std::sort(rgb.begin(), rgb.end());
  ASSERT_GT(rgb.size(), 31u);
  fs::resize_file(rgb[30], 100);
  const fs::path out = root_ / "corrupt";
  const ShellResult r = shell(kBin + "tum_rgbd " + (root_ / "camera.yaml").string() + " " +
                              (root_ / "mapper.yaml").string() + " " + seq.string() + " " + out.string() + " --quiet");
  EXPECT_EQ(r.rc, 2) << r.output;
  EXPECT_NE(r.output.find(rgb[30].filename().string()), std::string::npos) << r.output;
  const std::string summary = readFile(out / "summary.json");
  ASSERT_FALSE(summary.empty()) << r.output;
  EXPECT_EQ(jsonNumberField(summary, "frames").value_or(-1), 30) << summary;
  EXPECT_NE(jsonStringField(summary, "error").value_or("").find(rgb[30].filename().string()), std::string::npos)
      << summary;
  EXPECT_EQ(countDataLines(out / "CameraTrajectory_TUM.txt"), 30u);
  EXPECT_TRUE(fs::exists(out / "map.ply"));
  EXPECT_TRUE(fs::exists(out / "TrackingTime.txt"));
}

TEST_F(EndToEnd, TrackingOnlyWritesTrajectoriesAndCamerasWithoutAMap) {
  const ShellResult r = shell(kBin + "tum_rgbd " + args("tracking") + " --no-mapping --quiet");
  ASSERT_EQ(r.rc, 0) << r.output;
  const fs::path out = root_ / "tracking";
  const std::string summary = readFile(out / "summary.json");
  EXPECT_EQ(jsonStringField(summary, "mode").value_or(""), "tracking_only");
  EXPECT_EQ(jsonNumberField(summary, "gaussians").value_or(-1), 0);
  EXPECT_EQ(jsonNumberField(summary, "peak_gpu_memory_bytes").value_or(0), -1);  // no mapper
  EXPECT_LT(jsonNumberField(summary, "ate_rmse_m").value_or(1e9), 0.02) << summary;
  EXPECT_FALSE(fs::exists(out / "map.ply"));
  EXPECT_TRUE(fs::exists(out / "TrackingTime.txt"));
  // cameras.json comes from the keyframe trajectory: one entry per keyframe line.
  const std::string cams = readFile(out / "cameras.json");
  size_t entries = 0;
  for (size_t p = cams.find("\"img_name\""); p != std::string::npos; p = cams.find("\"img_name\"", p + 1)) ++entries;
  EXPECT_EQ(entries, countDataLines(out / "KeyFrameTrajectory_TUM.txt"));
  EXPECT_GE(entries, 1u);
}

TEST_F(EndToEnd, BadInputIsReportedWithTheFileName) {
  const ShellResult r = shell(kBin + "tum_rgbd " + (root_ / "camera.yaml").string() + " " + (root_ / "nope.yaml").string() +
                      " " + (root_ / "seq").string() + " " + (root_ / "bad").string() + " --quiet");
  EXPECT_EQ(r.rc, 2) << r.output;
  EXPECT_NE(r.output.find("nope.yaml"), std::string::npos) << r.output;
  const ShellResult u = shell(kBin + "tum_rgbd a b c d --device tpu");
  EXPECT_EQ(u.rc, 2);
  EXPECT_NE(u.output.find("tpu"), std::string::npos) << u.output;
}
