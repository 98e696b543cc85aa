#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>

#include "core/camera_file.h"
#include "core/error.h"
#include "tests/support/input_error.h"
#include "tests/support/temp_dir.h"

namespace geogs {
namespace {

const char* kValid = R"(%YAML:1.0
File.version: "1.0"
Camera.type: "PinHole"
Camera1.fx: 517.306408
Camera1.fy: 516.469215
Camera1.cx: 318.643040
Camera1.cy: 255.313989
Camera1.k1: 0.262383
Camera1.k2: -0.953104
Camera1.p1: -0.005358
Camera1.p2: 0.002628
Camera1.k3: 1.163314
Camera.width: 640
Camera.height: 480
Camera.fps: 30
Camera.RGB: 1
Stereo.ThDepth: 40.0
Stereo.b: 0.07732
RGBD.DepthMapFactor: 5000.0
ORBextractor.nFeatures: 1000
ORBextractor.scaleFactor: 1.2
ORBextractor.nLevels: 8
ORBextractor.iniThFAST: 20
ORBextractor.minThFAST: 7
)";

TEST(CameraFileOptions, ParsesOpenCvStyleFile) {
  CameraFileOptions s = parseCameraFile(kValid, "tum_fr1.yaml");
  EXPECT_DOUBLE_EQ(s.camera.fx, 517.306408);
  EXPECT_DOUBLE_EQ(s.camera.cy, 255.313989);
  EXPECT_DOUBLE_EQ(s.camera.dist[0], 0.262383);
  EXPECT_DOUBLE_EQ(s.camera.dist[4], 1.163314);
  EXPECT_EQ(s.camera.width, 640);
  EXPECT_EQ(s.n_levels, 8);
  EXPECT_DOUBLE_EQ(s.depth_map_factor, 5000.0);
  // ORB-SLAM3: bf = b * fx and ThDepth is in baselines.
  EXPECT_NEAR(s.bf(), 0.07732 * 517.306408, 1e-9);
  EXPECT_NEAR(s.thDepthMetres(), 40.0 * 0.07732, 1e-12);
}

TEST(CameraFileOptions, PlainYamlWithoutDirectiveAndWithoutOptionalKeys) {
  std::string text = kValid;
  text = text.substr(text.find('\n') + 1);  // drop %YAML:1.0
  for (const char* k : {"Camera1.k3: 1.163314\n", "Camera.fps: 30\n"}) text.erase(text.find(k), std::string(k).size());
  CameraFileOptions s = parseCameraFile(text, "plain.yaml");
  EXPECT_EQ(s.camera.dist[4], 0.0);
  EXPECT_EQ(s.fps, 30.0);
}

TEST(CameraFileOptions, MissingKeyIsNamed) {
  std::string text = kValid;
  text.erase(text.find("Camera1.fy"), std::string("Camera1.fy: 516.469215\n").size());
  try {
    parseCameraFile(text, "cam.yaml");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cam.yaml"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("Camera1.fy"), std::string::npos) << e.what();
  }
}

TEST(CameraFileOptions, BadValueNamesLineKeyAndValue) {
  std::string text = kValid;
  const std::string key = "ORBextractor.nLevels: 8";
  text.replace(text.find(key), key.size(), "ORBextractor.nLevels: eight");
  try {
    parseCameraFile(text, "cam.yaml");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("cam.yaml:22"), std::string::npos) << w;
    EXPECT_NE(w.find("ORBextractor.nLevels"), std::string::npos) << w;
    EXPECT_NE(w.find("eight"), std::string::npos) << w;
  }
}

TEST(CameraFileOptions, OutOfRangeValueNamesRule) {
  std::string text = kValid;
  const std::string key = "ORBextractor.scaleFactor: 1.2";
  text.replace(text.find(key), key.size(), "ORBextractor.scaleFactor: 0.9");
  EXPECT_THROW(parseCameraFile(text, "cam.yaml"), InputError);
  try {
    parseCameraFile(text, "cam.yaml");
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("ORBextractor.scaleFactor = 0.9"), std::string::npos) << e.what();
  }
}

TEST(CameraFileOptions, DenseDepthWeightKey) {
  EXPECT_EQ(parseCameraFile(kValid, "cam.yaml").dense_depth_weight, 0.0);  // absent: off
  const std::string on = std::string(kValid) + "Tracking.DenseDepthWeight: 1.5\n";
  EXPECT_DOUBLE_EQ(parseCameraFile(on, "cam.yaml").dense_depth_weight, 1.5);
  const std::string bad = std::string(kValid) + "Tracking.DenseDepthWeight: -1\n";
  try {
    parseCameraFile(bad, "cam.yaml");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("Tracking.DenseDepthWeight"), std::string::npos) << m;
    EXPECT_NE(m.find(">= 0"), std::string::npos) << m;
  }
}

TEST(CameraFileOptions, RollingShutterReadoutKey) {
  EXPECT_EQ(parseCameraFile(kValid, "cam.yaml").rolling_shutter_readout, 0.0);  // absent: global shutter
  const std::string on = std::string(kValid) + "Camera1.RollingShutterReadout: 0.02\n";
  EXPECT_DOUBLE_EQ(parseCameraFile(on, "cam.yaml").rolling_shutter_readout, 0.02);
  for (const char* bad : {"-0.01", "0.05"}) {  // negative; longer than one frame at Camera.fps 30
    SCOPED_TRACE(bad);
    try {
      parseCameraFile(std::string(kValid) + "Camera1.RollingShutterReadout: " + bad + "\n", "cam.yaml");
      FAIL() << "expected InputError";
    } catch (const InputError& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("Camera1.RollingShutterReadout"), std::string::npos) << m;
      EXPECT_NE(m.find(bad), std::string::npos) << m;
      EXPECT_NE(m.find("1 / Camera.fps"), std::string::npos) << m;
    }
  }
}

TEST(CameraFileOptions, BrokenYamlAndMissingFile) {
  EXPECT_THROW(parseCameraFile("Camera1.fx: [1, 2\n", "broken.yaml"), InputError);
  EXPECT_THROW(loadCameraFile("/nonexistent/cam.yaml"), InputError);
}

TEST(CameraFileOptions, ShippedCameraFilesLoad) {
  for (const char* name : {"tum_fr1.yaml", "tum_fr2.yaml", "tum_fr3.yaml", "replica.yaml", "sevenscenes.yaml",
                           "synthetic.yaml"}) {
    SCOPED_TRACE(name);
    const CameraFileOptions s = loadCameraFile(std::string(GEOGS_SOURCE_DIR) + "/cfg/orb_slam3/" + name);
    EXPECT_GT(s.camera.fx, 0);
    EXPECT_EQ(s.n_levels, 8);
  }
}

// The sequence loaders (readCameraYaml) and the tracker (loadCameraFile) read the camera file through
// one reader: the same intrinsics from every shipped file, and the same message for the same bad value.
TEST(CameraFileOptions, TheLoaderAndTheTrackerReadTheCameraFileTheSameWay) {
  for (const char* name : {"tum_fr1.yaml", "tum_fr2.yaml", "tum_fr3.yaml", "replica.yaml", "sevenscenes.yaml",
                           "synthetic.yaml"}) {
    SCOPED_TRACE(name);
    const std::string path = std::string(GEOGS_SOURCE_DIR) + "/cfg/orb_slam3/" + name;
    const PinholeIntrinsics a = readCameraYaml(path).intrinsics, b = loadCameraFile(path).camera;
    EXPECT_EQ(a.fx, b.fx);
    EXPECT_EQ(a.fy, b.fy);
    EXPECT_EQ(a.cx, b.cx);
    EXPECT_EQ(a.cy, b.cy);
    for (int k = 0; k < 5; ++k) EXPECT_EQ(a.dist[k], b.dist[k]) << k;
    EXPECT_EQ(a.width, b.width);
    EXPECT_EQ(a.height, b.height);
  }
  const std::string tmp = (std::filesystem::temp_directory_path() / ("geogs_cam_" + std::to_string(::getpid()) + ".yaml")).string();
  auto errors = [&](const std::string& from, const std::string& to) {
    std::string text = kValid;
    text.replace(text.find(from), from.size(), to);
    std::ofstream(tmp) << text;
    std::string loader, tracker;
    try {
      readCameraYaml(tmp);
    } catch (const InputError& e) {
      loader = e.what();
    }
    try {
      loadCameraFile(tmp);
    } catch (const InputError& e) {
      tracker = e.what();
    }
    std::filesystem::remove(tmp);
    return std::make_pair(loader, tracker);
  };
  for (const auto& [from, to, rule] :
       {std::tuple<std::string, std::string, std::string>{"Camera1.fx: 517.306408", "Camera1.fx: abc", "must be a number"},
        {"Camera1.cy: 255.313989", "Camera1.cy: .nan", "must be a finite number"},
        {"Camera.width: 640", "Camera.width: 640.5", "must be a 32-bit integer"},
        {"Camera.height: 480", "Camera.height: 70000", "must be an integer in [0, 65536]"},
        {"Camera.type: \"PinHole\"", "Camera.type: \"KannalaBrandt8\"", "KannalaBrandt8"}}) {
    SCOPED_TRACE(to);
    const auto [loader, tracker] = errors(from, to);
    EXPECT_NE(loader.find(rule), std::string::npos) << loader;
    EXPECT_EQ(loader, tracker);
    EXPECT_NE(loader.find(tmp + ":"), std::string::npos) << loader;  // file and line
  }
}

// An ORB-SLAM2-era RGB-D file: no File.version, "Camera.*" names, Camera.bf = b * fx, top-level ThDepth and
// DepthMapFactor, OpenCV's "key:value" without a space (legal for cv::FileStorage) and Viewer keys.
const char* kOrbSlam2Style = R"(%YAML:1.0
Camera.fx: 520.908620
Camera.fy: 521.007327
Camera.cx: 325.141442
Camera.cy: 249.701764
Camera.k1: 0.231222
Camera.k2: -0.784899
Camera.p1: -0.003257
Camera.p2: -0.000105
Camera.k3: 0.917205
Camera.width: 640
Camera.height: 480
Camera.fps: 25.0
Camera.bf: 40.0
Camera.RGB: 1
ThDepth: 35.0
DepthMapFactor: 5208.0
ORBextractor.nFeatures: 1000
ORBextractor.scaleFactor: 1.2
ORBextractor.nLevels: 8
ORBextractor.iniThFAST: 20
ORBextractor.minThFAST: 7
Viewer.KeyFrameSize: 0.05
Viewer.PointSize:2
Viewer.ViewpointF: 500
)";

TEST(CameraFileOptions, ReadsOrbSlam2StyleFile) {
  CameraFileOptions s = parseCameraFile(kOrbSlam2Style, "TUM2.yaml");
  EXPECT_DOUBLE_EQ(s.camera.fx, 520.908620);
  EXPECT_DOUBLE_EQ(s.camera.dist[4], 0.917205);
  EXPECT_DOUBLE_EQ(s.fps, 25.0);  // not the default 30
  EXPECT_DOUBLE_EQ(s.depth_map_factor, 5208.0);
  EXPECT_DOUBLE_EQ(s.th_depth_factor, 35.0);
  EXPECT_NEAR(s.baseline_m, 40.0 / 520.908620, 1e-12);  // bf / fx
  EXPECT_NEAR(s.bf(), 40.0, 1e-9);
  EXPECT_NEAR(s.thDepthMetres(), 35.0 * 40.0 / 520.908620, 1e-12);
}

// The effective camera file a run writes: every key, defaults filled in, numbers exact. Read back it gives the
// same settings to the last bit (shipped files, an ORB-SLAM2 file whose baseline is bf / fx, odd values).
TEST(CameraFileOptions, TheWrittenFileReadsBackToTheSameSettings) {
  std::vector<CameraFileOptions> all;
  for (const char* name : {"tum_fr1.yaml", "tum_fr2.yaml", "tum_fr3.yaml", "replica.yaml", "sevenscenes.yaml",
                           "synthetic.yaml"})
    all.push_back(loadCameraFile(std::string(GEOGS_SOURCE_DIR) + "/cfg/orb_slam3/" + name));
  all.push_back(parseCameraFile(kOrbSlam2Style, "TUM2.yaml"));
  CameraFileOptions odd = all.front();
  odd.camera.fx = 1.0 / 3.0 * 1000;
  odd.camera.dist = {1e-300, -0.1 + 0.2, 5e-324, -2.5e-7, 0.1 + 0.2};
  odd.rolling_shutter_readout = 0.0123456789012345;
  odd.rgb = false;
  all.push_back(odd);
  for (const CameraFileOptions& a : all) {
    SCOPED_TRACE(a.source);
    const std::string text = cameraFileToYaml(a, "# a comment line\n");
    const CameraFileOptions b = parseCameraFile(text, "effective.yaml");
    auto same = [](double x, double y) { return std::memcmp(&x, &y, sizeof x) == 0; };
    EXPECT_EQ(a.camera.width, b.camera.width);
    EXPECT_EQ(a.camera.height, b.camera.height);
    for (auto [x, y] : {std::pair{a.camera.fx, b.camera.fx}, {a.camera.fy, b.camera.fy}, {a.camera.cx, b.camera.cx},
                        {a.camera.cy, b.camera.cy}, {a.fps, b.fps}, {a.baseline_m, b.baseline_m},
                        {a.th_depth_factor, b.th_depth_factor}, {a.depth_map_factor, b.depth_map_factor},
                        {a.depth_noise_coeff, b.depth_noise_coeff}, {a.dense_depth_weight, b.dense_depth_weight},
                        {a.rolling_shutter_readout, b.rolling_shutter_readout}, {a.scale_factor, b.scale_factor}})
      EXPECT_TRUE(same(x, y)) << x << " vs " << y << "\n" << text;
    for (size_t i = 0; i < 5; ++i) EXPECT_TRUE(same(a.camera.dist[i], b.camera.dist[i])) << i << "\n" << text;
    EXPECT_EQ(a.rgb, b.rgb);
    EXPECT_EQ(a.n_features, b.n_features);
    EXPECT_EQ(a.n_levels, b.n_levels);
    EXPECT_EQ(a.ini_th_fast, b.ini_th_fast);
    EXPECT_EQ(a.min_th_fast, b.min_th_fast);
    // ... and names every key, so that nothing is left to a default that could change.
    for (const char* key : {"Camera1.fx:", "Camera1.k3:", "Camera.width:", "Camera.fps:", "Camera.RGB:", "Stereo.b:",
                            "Stereo.ThDepth:", "RGBD.DepthMapFactor:", "RGBD.DepthNoiseCoeff:",
                            "Tracking.DenseDepthWeight:", "Camera1.RollingShutterReadout:", "ORBextractor.minThFAST:"})
      EXPECT_NE(text.find(key), std::string::npos) << key;
  }
}

TEST(CameraFileOptions, NoSpaceAfterColonKeepsLineNumbers) {
  std::string text = kValid;
  text.replace(text.find("Camera.fps: 30"), std::string("Camera.fps: 30").size(), "Camera.fps:20");
  EXPECT_DOUBLE_EQ(parseCameraFile(text, "nospace.yaml").fps, 20.0);
  text.replace(text.find("ORBextractor.nLevels: 8"), std::string("ORBextractor.nLevels: 8").size(),
               "ORBextractor.nLevels:eight");
  try {
    parseCameraFile(text, "nospace.yaml");
    FAIL() << "non-numeric nLevels accepted";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("nospace.yaml:22"), std::string::npos) << msg;  // the directive line still counts
    EXPECT_NE(msg.find("nLevels"), std::string::npos) << msg;
    EXPECT_NE(msg.find("eight"), std::string::npos) << msg;
  }
}

TEST(CameraFileOptions, FisheyeCameraTypeIsRejected) {
  std::string text = kValid;
  text.replace(text.find("\"PinHole\""), std::string("\"PinHole\"").size(), "\"KannalaBrandt8\"");
  try {
    parseCameraFile(text, "fisheye.yaml");
    FAIL() << "KannalaBrandt8 accepted";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("fisheye.yaml:3"), std::string::npos) << msg;
    EXPECT_NE(msg.find("Camera.type"), std::string::npos) << msg;
    EXPECT_NE(msg.find("KannalaBrandt8"), std::string::npos) << msg;
  }
}

}  // namespace
}  // namespace geogs

namespace geogs {
namespace {

// --set overrides are read with the file's rules, by the loader and the tracker alike, before Check().
TEST(CameraFileOptions, OverridesApplyToEveryReaderWithTheFilesRules) {
  const std::string path = test::writeTempFile("camera_file_set", "cam.yaml", kValid);
  const std::vector<std::string> sets = {"Camera.fx=500", "Camera1.fx=510.5", "ORBextractor.nFeatures=2000"};
  const CameraFileOptions t = loadCameraFile(path, CameraFileUse::kTracking, sets);
  EXPECT_EQ(t.camera.fx, 510.5);  // a later one wins; Camera.fx is Camera1.fx's ORB-SLAM2 name
  EXPECT_EQ(t.n_features, 2000);
  EXPECT_EQ(readCameraYaml(path, sets).intrinsics.fx, 510.5);
  const std::string bad = test::inputErrorOf([&] { loadCameraFile(path, CameraFileUse::kTracking, {"Camera.fps=abc"}); });
  EXPECT_NE(bad.find("command line (--set): Camera.fps = abc: must be a number"), std::string::npos) << bad;
  const std::string range =
      test::inputErrorOf([&] { loadCameraFile(path, CameraFileUse::kTracking, {"ORBextractor.nLevels=0"}); });
  EXPECT_NE(range.find("ORBextractor.nLevels = 0: must be in [1, 16]"), std::string::npos) << range;
  const std::string zero =
      test::inputErrorOf([&] { loadCameraFile(path, CameraFileUse::kIntrinsics, {"RGBD.DepthMapFactor=0"}); });
  EXPECT_NE(zero.find("RGBD.DepthMapFactor = 0: must be > 0"), std::string::npos) << zero;
}

// ORB-SLAM2's Camera.bf is b * fx; where a file also gives Stereo.b, that wins (ORB-SLAM3's name).
TEST(CameraFileOptions, StereoBaselineWinsOverCameraBf) {
  std::string both = kValid;
  both += "Camera.bf: 40.0\n";
  EXPECT_EQ(parseCameraFile(both, "both.yaml").baseline_m, 0.07732);
  std::string bf_only = kValid;
  bf_only.replace(bf_only.find("Stereo.b: 0.07732\n"), std::string("Stereo.b: 0.07732\n").size(), "Camera.bf: 40.0\n");
  EXPECT_DOUBLE_EQ(parseCameraFile(bf_only, "bf.yaml").baseline_m, 40.0 / 517.306408);
  // Not written back: the effective file says Stereo.b.
  const std::string written = cameraFileToYaml(parseCameraFile(bf_only, "bf.yaml"));
  EXPECT_EQ(written.find("Camera.bf"), std::string::npos) << written;
  EXPECT_EQ(parseCameraFile(written, "effective.yaml").baseline_m, parseCameraFile(bf_only, "bf.yaml").baseline_m);
}

TEST(CameraFileOptions, HelpListsEveryKeyWithItsDefault) {
  const std::string help = describeCameraFileKeys();
  for (const char* line : {"Camera1.fx = 0", "ORBextractor.nFeatures = 1000", "Stereo.b = 0.08", "[also: Camera.fx]",
                           "[also: ThDepth]", "Tracking.DenseDepthWeight = 0"})
    EXPECT_NE(help.find(line), std::string::npos) << line << " not in\n" << help;
}

}  // namespace
}  // namespace geogs
