// SlamSystem in-process, on generated frames: the API a program embedding the system uses (options structs, no
// files for the configs), against two independent references: the generator's exact ground truth, and the
// tum_rgbd binary (the command-line driver) given the same configs as files. In deterministic mode the
// two must write the same bytes: the driver adds nothing to what the system computes.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "core/camera_file.h"
#include "core/trajectory_eval.h"
#include "datasets/sequence.h"
#include "datasets/synthetic_dataset.h"
#include "gaussian_mapper/mapper_options.h"
#include "system/slam_system.h"
#include "tests/support/camera_file.h"
#include "tests/support/shell.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;
using namespace geogs;
using namespace geogs::system;

namespace {

using geogs::test::readFile;

TEST(SlamSystemInProcess, MatchesTheBinaryByteForByteAndTracksTheGroundTruth) {
  const fs::path root = test::freshTempDir("inprocess");
  SyntheticOptions so;
  so.out_dir = (root / "seq").string();
  so.format = DatasetFormat::kTum;
  so.frames = 60;
  so.width = 320;
  so.height = 240;
  so.seed = 5;
  generateSyntheticSequence(so);

  // The configs as text, once: parsed here for the API, written to files for the binary.
  const std::string camera = geogs::test::trackerCameraText(root / "seq" / "camera.yaml");
  const std::string mapper =
      "keyframes: {}\noptimization: {}\ndensification: {}\nseeding: {}\nerror_guided: {}\n"
      "training:\n  budget: fixed_per_keyframe\n  iterations_per_keyframe: 15\n  resolution_scale: 0.5\n"
      "output:\n  save_keyframe_renders: false\n";
  std::ofstream(root / "camera.yaml") << camera;
  std::ofstream(root / "mapper.yaml") << mapper;

  SlamSystemOptions opt;
  opt.mode = SystemMode::kSlam;
  opt.deterministic = true;
  const mapper::GaussianMapperOptions mo = mapper::parseGaussianMapperOptions(mapper, "mapper.yaml", true);
  SequenceOptions sq;
  sq.camera_file = (root / "camera.yaml").string();
  const auto seq = openSequence(DatasetFormat::kTum, (root / "seq").string(), sq);
  const fs::path out = root / "api";
  fs::create_directories(out);
  {
    SlamSystem system(opt, parseCameraFile(camera, "camera.yaml"), mo);
    for (size_t i = 0; i < seq->size(); ++i) system.processFrame(seq->frame(i), seq->intrinsics());
    system.finish(false);
    EXPECT_TRUE(system.save(out.string(), seq->intrinsics()).empty());
    const SystemCounters c = system.counters();
    EXPECT_EQ(c.frames, so.frames);
    EXPECT_EQ(c.frames_lost, 0);
    EXPECT_GE(c.keyframes, 2);
    EXPECT_GT(c.gaussians, 500);
    // Every keyframe the mapper got (the tracker's, plus the closing one when it was sent) trained 15 times.
    EXPECT_EQ(c.mapping_iterations, 15 * (c.keyframes + (c.closing_keyframe ? 1 : 0)));
    // Against the generator's exact poses: measured 1.02 cm at this quarter-Kinect size (the end-to-end test's
    // binary run of the same sequence has the same 2 cm bound).
    const TrajectoryEvalResult ev = evaluateTrajectory(seq->groundTruth(), system.cameraTrajectory());
    EXPECT_EQ(ev.matches.size(), static_cast<size_t>(so.frames));
    EXPECT_LT(ev.ate.rmse, 0.02);
  }

  const geogs::test::ShellResult r =
      geogs::test::shell(std::string(GEOGS_BINARY_DIR) + "/bin/tum_rgbd " + (root / "camera.yaml").string() + " " +
                         (root / "mapper.yaml").string() + " " + (root / "seq").string() + " " +
                         (root / "binary").string() + " --deterministic --quiet");
  ASSERT_EQ(r.rc, 0) << r.output;
  for (const char* f : {"CameraTrajectory_TUM.txt", "KeyFrameTrajectory_TUM.txt", "map.ply", "cameras.json"}) {
    const std::string a = readFile(out / f), b = readFile(root / "binary" / f);
    EXPECT_FALSE(a.empty()) << f;
    EXPECT_TRUE(a == b) << f << ": the in-process run and the binary differ";
  }
  if (std::getenv("GEOGS_KEEP_E2E") == nullptr) fs::remove_all(root);
}

}  // namespace
