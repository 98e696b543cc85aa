// The camera file's keys, checked strictly by its one reader (core/camera_file.h) for every use.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "core/camera_file.h"
#include "core/error.h"

using namespace geogs;

namespace {

const std::string kGood = R"(%YAML:1.0
File.version: "1.0"
Camera.type: "PinHole"
Camera1.fx: 517.3
Camera1.fy: 516.5
Camera1.cx: 318.6
Camera1.cy: 255.3
Camera.width: 640
Camera.height: 480
Camera.fps: 30
Stereo.ThDepth: 40.0
Stereo.b: 0.07732
RGBD.DepthMapFactor: 5000.0
Tracking.DenseDepthWeight: 0.5
Camera1.RollingShutterReadout: 0.02
Viewer.PointSize:2
Viewer.ViewpointF: 500 # a comment
)";

std::string errorOf(const std::string& text) {
  try {
    parseCameraFile(text, "cam.yaml", CameraFileUse::kIntrinsics);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

std::string with(const std::string& line) { return kGood + line + "\n"; }

}  // namespace

TEST(CameraFileKeys, AcceptsOurKeysOrbSlam2NamesAndTheViewer) {
  EXPECT_EQ(errorOf(kGood), "");
  EXPECT_EQ(errorOf("Camera.fx: 520.9\nCamera.fy: 521.0\nCamera.cx: 325.1\nCamera.cy: 249.7\nCamera.bf: 40.0\n"
                    "ThDepth: 35\nDepthMapFactor:5208\n"), "");
  // Every shipped camera file passes.
  for (const auto& e : std::filesystem::directory_iterator(std::string(GEOGS_SOURCE_DIR) + "/cfg/orb_slam3")) {
    std::ifstream in(e.path());
    std::stringstream ss;
    ss << in.rdbuf();
    const std::string text = ss.str();
    EXPECT_EQ(errorOf(text), "") << e.path();
  }
}

TEST(CameraFileKeys, MisspeltKeysAreErrorsWithTheLineAndASuggestion) {
  const std::string e = errorOf(with("Tracking.DenseDepthWeigth: 0.5"));
  EXPECT_NE(e.find("cam.yaml:18"), std::string::npos) << e;
  EXPECT_NE(e.find("Tracking.DenseDepthWeigth = 0.5"), std::string::npos) << e;
  EXPECT_NE(e.find("did you mean Tracking.DenseDepthWeight?"), std::string::npos) << e;
  const std::string r = errorOf(with("Camera1.RollingShutterReadut: 0.02"));
  EXPECT_NE(r.find("did you mean Camera1.RollingShutterReadout?"), std::string::npos) << r;
  // Outside every namespace we read, too.
  EXPECT_NE(errorOf(with("Mapper.inactive_geo_densify: 1")).find("is not a known key"), std::string::npos);
}

TEST(CameraFileKeys, UnsupportedOrbSlam3KeysDuplicatesAndOctalAreErrors) {
  EXPECT_NE(errorOf(with("Camera.newWidth: 600")).find("not supported here"), std::string::npos);
  EXPECT_NE(errorOf(with("System.thFarPoints: 20.0")).find("not supported here"), std::string::npos);
  EXPECT_NE(errorOf(with("Camera2.fx: 500")).find("not supported here"), std::string::npos);
  const std::string d = errorOf(with("Camera1.fx: 520.0"));
  EXPECT_NE(d.find("cam.yaml:18"), std::string::npos) << d;
  EXPECT_NE(d.find("appears twice (also on line 4)"), std::string::npos) << d;
  std::string octal = kGood;
  octal.replace(octal.find("Camera.width: 640"), 17, "Camera.width: 0640");
  const std::string o = errorOf(octal);
  EXPECT_NE(o.find("Camera.width = 0640"), std::string::npos) << o;
  EXPECT_NE(o.find("decimal"), std::string::npos) << o;
  EXPECT_EQ(errorOf(with("Camera.RGB: 0")), "");  // a single 0 is decimal
}

TEST(CameraFileKeys, TheSequenceLoadersReaderChecksToo) {
  const std::filesystem::path p = std::filesystem::temp_directory_path() / "geogs_camera_keys_test.yaml";
  std::ofstream(p) << with("Tracking.DenseDepthWeigth: 0.5");
  try {
    readCameraYaml(p.string());
    FAIL() << "a misspelt key was read";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(p.string() + ":18"), std::string::npos) << e.what();
  }
  std::filesystem::remove(p);
}

TEST(CameraFileKeys, YamlExplicitKeysAreErrors) {
  // "? [a]" then ": 1" has no key line for the checks above and gave the tracker's reader a non-scalar key,
  // which escaped as yaml-cpp's conversion error (tests/fuzz/regressions/camera_file/complex_key.yaml).
  const std::string e = errorOf(with("? [a]\n: 1"));
  EXPECT_NE(e.find("cam.yaml:18"), std::string::npos) << e;
  EXPECT_NE(e.find("key = ? [a]"), std::string::npos) << e;
  EXPECT_NE(e.find("YAML '?' keys are not keys here"), std::string::npos) << e;
  EXPECT_EQ(errorOf(kGood), "");  // the check itself refuses nothing else of a valid file
}
