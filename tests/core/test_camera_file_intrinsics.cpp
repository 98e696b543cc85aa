#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include <unistd.h>

#include "core/camera_file.h"
#include "core/error.h"
#include "tests/support/temp_dir.h"
#include "tests/support/intrinsics.h"

namespace fs = std::filesystem;
using namespace geogs;

namespace {
std::string writeTemp(const std::string& name, const std::string& text) {
  return test::writeTempFile("camera_yaml", name, text);
}
std::string errorOf(const std::string& path) {
  try {
    readCameraYaml(path);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(CameraYaml, ReadsOrbSlam3StyleFileWithOpenCvDirective) {
  const std::string p = writeTemp("tum1.yaml",
                                  "%YAML:1.0\n"
                                  "Camera.type: \"PinHole\"\n"
                                  "Camera.fx: 517.306408\nCamera.fy: 516.469215\n"
                                  "Camera.cx: 318.643040\nCamera.cy: 255.313989\n"
                                  "Camera.k1: 0.262383\nCamera.k2: -0.953104\nCamera.p1: -0.005358\n"
                                  "Camera.p2: 0.002628\nCamera.k3: 1.163314\n"
                                  "Camera.width: 640\nCamera.height: 480\n"
                                  "DepthMapFactor: 5208.0\n");
  const CameraFile cf = readCameraYaml(p);
  EXPECT_DOUBLE_EQ(cf.intrinsics.fx, 517.306408);
  EXPECT_DOUBLE_EQ(cf.intrinsics.cy, 255.313989);
  EXPECT_DOUBLE_EQ(cf.intrinsics.dist[4], 1.163314);
  EXPECT_EQ(cf.intrinsics.width, 640);
  ASSERT_TRUE(cf.depth_factor.has_value());
  EXPECT_DOUBLE_EQ(*cf.depth_factor, 5208.0);
}

TEST(CameraYaml, WriteReadRoundTrip) {
  PinholeIntrinsics k = geogs::test::pinhole(320, 240, 262.5, 263.25, 159.5, 119.5);
  k.dist = {0.1, -0.2, 0.001, -0.002, 0.3};
  const std::string p = writeTemp("rt.yaml", "");
  writeCameraYaml(p, k, 6553.5);
  const CameraFile cf = readCameraYaml(p);
  EXPECT_EQ(cf.intrinsics.width, 320);
  EXPECT_EQ(cf.intrinsics.height, 240);
  EXPECT_DOUBLE_EQ(cf.intrinsics.fx, 262.5);
  EXPECT_DOUBLE_EQ(cf.intrinsics.fy, 263.25);
  EXPECT_DOUBLE_EQ(cf.intrinsics.cx, 159.5);
  for (int i = 0; i < 5; ++i) EXPECT_DOUBLE_EQ(cf.intrinsics.dist[static_cast<size_t>(i)], k.dist[static_cast<size_t>(i)]);
  EXPECT_DOUBLE_EQ(*cf.depth_factor, 6553.5);
}

TEST(CameraYamlErrors, NamesFileKeyLineAndValue) {
  const std::string missing = writeTemp("missing.yaml", "Camera1.fy: 500\nCamera1.cx: 1\nCamera1.cy: 1\n");
  EXPECT_NE(errorOf(missing).find("Camera1.fx"), std::string::npos) << errorOf(missing);
  const std::string text = writeTemp("text.yaml", "Camera1.fx: 500\nCamera1.fy: abc\nCamera1.cx: 1\nCamera1.cy: 1\n");
  const std::string e = errorOf(text);
  EXPECT_NE(e.find(text + ":2"), std::string::npos) << e;
  EXPECT_NE(e.find("abc"), std::string::npos) << e;
  const std::string neg = writeTemp("neg.yaml", "Camera1.fx: -5\nCamera1.fy: 5\nCamera1.cx: 1\nCamera1.cy: 1\n");
  EXPECT_NE(errorOf(neg).find("fx"), std::string::npos);
  const std::string broken = writeTemp("broken.yaml", "Camera1.fx: [1, 2\nCamera1.fy: 5\n");
  EXPECT_NE(errorOf(broken).find("invalid YAML"), std::string::npos) << errorOf(broken);
  const std::string nan = writeTemp("nan.yaml", "Camera1.fx: .nan\nCamera1.fy: 5\nCamera1.cx: 1\nCamera1.cy: 1\n");
  EXPECT_NE(errorOf(nan).find("finite"), std::string::npos) << errorOf(nan);
  EXPECT_NE(errorOf("/nonexistent/cam.yaml").find("/nonexistent/cam.yaml"), std::string::npos);
}

TEST(CameraYaml, OpenCvKeyValueWithoutSpaceAndDepthFactorZero) {
  // cv::FileStorage reads "key:value"; ORB-SLAM2's files use it ("Viewer.PointSize:2").
  const std::string p = writeTemp("nospace.yaml",
                                  "%YAML:1.0\nCamera.fx:517.5\nCamera.fy: 516.5\nCamera.cx: 318.5\n"
                                  "Camera.cy: 255.5\nViewer.PointSize:2\nDepthMapFactor:5000\n");
  const CameraFile cf = readCameraYaml(p);
  EXPECT_DOUBLE_EQ(cf.intrinsics.fx, 517.5);
  ASSERT_TRUE(cf.depth_factor.has_value());
  EXPECT_DOUBLE_EQ(*cf.depth_factor, 5000.0);
  // An explicit 0 is an error, not "not given".
  const std::string zero = writeTemp("df0.yaml", "Camera.fx: 5\nCamera.fy: 5\nCamera.cx: 1\nCamera.cy: 1\n"
                                                 "RGBD.DepthMapFactor: 0\n");
  EXPECT_NE(errorOf(zero).find("DepthMapFactor"), std::string::npos) << errorOf(zero);
  const std::string huge = writeTemp("huge.yaml", "Camera.fx: 5\nCamera.fy: 5\nCamera.cx: 1\nCamera.cy: 1\n"
                                                  "Camera.width: 1e12\n");
  EXPECT_NE(errorOf(huge).find("Camera.width"), std::string::npos) << errorOf(huge);
  const std::string fisheye = writeTemp("kb8.yaml", "Camera.type: \"KannalaBrandt8\"\nCamera.fx: 5\nCamera.fy: 5\n"
                                                    "Camera.cx: 1\nCamera.cy: 1\n");
  EXPECT_NE(errorOf(fisheye).find("KannalaBrandt8"), std::string::npos) << errorOf(fisheye);
  EXPECT_NE(errorOf(fisheye).find(fisheye + ":1"), std::string::npos) << errorOf(fisheye);
}
