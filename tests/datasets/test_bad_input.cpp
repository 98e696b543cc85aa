// Every kind of bad dataset input gets an InputError naming the file (and line / value): missing
// folders and files, unreadable or truncated images, RGB/depth size mismatch, empty or unsorted
// lists, malformed pose lines, NaN.
#include <gtest/gtest.h>

#include <filesystem>

#include "core/image_io.h"
#include "datasets/sequence.h"
#include "test_helpers.h"

namespace fs = std::filesystem;
using namespace geogs;
using geogs_test::freshDir;
using geogs_test::writeText;

namespace {

void writeRgb(const std::string& path, int w, int h) {
  ImageRGB8 img(w, h, 3, 128);
  if (path.size() > 4 && path.substr(path.size() - 4) == ".jpg") writeJPEG(path, img);
  else writePNG(path, img);
}
void writeDepth(const std::string& path, int w, int h) { writePNG16(path, ImageU16(w, h, 1, 5000)); }

// A valid 2-frame TUM folder of 8x6 images.
std::string tumFolder(const std::string& name) {
  const std::string d = freshDir(name);
  fs::create_directories(d + "/rgb");
  fs::create_directories(d + "/depth");
  for (int i = 1; i <= 2; ++i) {
    writeRgb(d + "/rgb/" + std::to_string(i) + ".png", 8, 6);
    writeDepth(d + "/depth/" + std::to_string(i) + ".png", 8, 6);
  }
  writeText(d + "/rgb.txt", "1.0 rgb/1.png\n2.0 rgb/2.png\n");
  writeText(d + "/depth.txt", "1.0 depth/1.png\n2.0 depth/2.png\n");
  return d;
}

std::string replicaFolder(const std::string& name, int frames) {
  const std::string d = freshDir(name);
  fs::create_directories(d + "/results");
  std::string traj;
  for (int i = 0; i < frames; ++i) {
    char b[64];
    std::snprintf(b, sizeof(b), "%06d", i);
    writeRgb(d + "/results/frame" + b + ".jpg", 12, 8);
    writeDepth(d + "/results/depth" + b + ".png", 12, 8);
    traj += "1 0 0 " + std::to_string(i) + " 0 1 0 0 0 0 1 0 0 0 0 1\n";
  }
  writeText(d + "/traj.txt", traj);
  // Replica's default camera is 1200x680: these small images need their own.
  writeText(d + "/camera.yaml", "Camera1.fx: 6\nCamera1.fy: 6\nCamera1.cx: 5.5\nCamera1.cy: 3.5\n");
  return d;
}

std::string sevenScenesFolder(const std::string& name, int frames) {
  const std::string d = freshDir(name);
  for (int i = 0; i < frames; ++i) {
    char b[64];
    std::snprintf(b, sizeof(b), "%06d", i);
    const std::string stem = d + "/frame-" + b;
    writeRgb(stem + ".color.jpg", 12, 8);
    writeDepth(stem + ".depth.png", 12, 8);
    writeText(stem + ".pose.txt", "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  }
  return d;
}

}  // namespace

TEST(BadInput, ValidFixturesLoad) {
  // The fixtures below are only "bad" by the one change each test makes.
  EXPECT_EQ(openSequence("tum", tumFolder("ok_tum"))->size(), 2u);
  const auto r = openSequence("replica", replicaFolder("ok_replica", 3));
  EXPECT_EQ(r->size(), 3u);
  EXPECT_NEAR(r->frame(2).T_world_cam->translation().x(), 2.0, 1e-12);
  EXPECT_NEAR(r->frame(0).depth.at(0, 0), 5000.0 / 6553.5, 1e-6);
  EXPECT_EQ(openSequence("sevenscenes", sevenScenesFolder("ok_7s", 2))->size(), 2u);
}

TEST(BadInput, MissingFolderFormatAndLists) {
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("tum", "/nonexistent/seq"), "/nonexistent/seq");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("kitti", "/tmp"), "kitti");
  const std::string d = tumFolder("missing_list");
  fs::remove(d + "/depth.txt");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("tum", d), d + "/depth.txt");
  SequenceOptions o;
  o.association_file = "nope.txt";
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("tum", tumFolder("missing_assoc"), o), "nope.txt");
  o = SequenceOptions();
  o.camera_file = "nope.yaml";
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("tum", tumFolder("missing_cam"), o), "nope.yaml");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("replica", freshDir("no_results")), "results");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("sevenscenes", freshDir("empty_7s")), "no 7-Scenes frames");
  // Replica images of another size than the dataset's 1200x680 need a camera file.
  const std::string r = replicaFolder("replica_no_camera", 1);
  fs::remove(r + "/camera.yaml");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("replica", r), "must equal the image size 12x8");
}

TEST(BadInput, EmptyUnsortedAndMalformedLists) {
  std::string d = tumFolder("empty_list");
  writeText(d + "/rgb.txt", "# nothing\n");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("tum", d), "rgb.txt: image list is empty");

  d = tumFolder("unsorted_list");
  writeText(d + "/rgb.txt", "2.0 rgb/2.png\n1.0 rgb/1.png\n");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("tum", d), "rgb.txt:2");

  d = tumFolder("malformed_list");
  writeText(d + "/depth.txt", "1.0 depth/1.png\n2.0\n");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("tum", d), "depth.txt:2");

  d = tumFolder("nan_list");
  writeText(d + "/rgb.txt", "nan rgb/1.png\n");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("tum", d), "rgb.txt:1");

  d = tumFolder("listed_missing");
  writeText(d + "/rgb.txt", "1.0 rgb/1.png\n2.0 rgb/7.png\n");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("tum", d), "rgb/7.png");

  d = tumFolder("no_match");
  writeText(d + "/depth.txt", "5.0 depth/1.png\n");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("tum", d), "max_dt");

  d = tumFolder("bad_assoc");
  writeText(d + "/a.txt", "1.0 rgb/1.png 1.0\n");
  SequenceOptions o;
  o.association_file = "a.txt";
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("tum", d, o), "a.txt:1");
  writeText(d + "/a.txt", "2.0 rgb/2.png 2.0 depth/2.png\n1.0 rgb/1.png 1.0 depth/1.png\n");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("tum", d, o), "a.txt:2");
  writeText(d + "/a.txt", "\n# empty\n");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("tum", d, o), "no frames");
}

TEST(BadInput, MalformedPosesAndNaN) {
  std::string d = tumFolder("gt_nan");
  writeText(d + "/groundtruth.txt", "1.0 0 0 0 0 0 0 1\n2.0 0 NaN 0 0 0 0 1\n");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("tum", d), "groundtruth.txt:2");

  d = replicaFolder("replica_short_traj", 3);
  writeText(d + "/traj.txt", "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("replica", d), "pose count");
  writeText(d + "/traj.txt", "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0\n");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("replica", d), "traj.txt:1");
  writeText(d + "/traj.txt", "2 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("replica", d), "not a rigid transform");

  d = sevenScenesFolder("7s_bad_pose", 3);
  writeText(d + "/frame-000001.pose.txt", "1 0 0 0\n0 1 0 0\n0 0 1 x\n0 0 0 1\n");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("sevenscenes", d), "frame-000001.pose.txt:3");
  writeText(d + "/frame-000001.pose.txt", "1 0 0 0\n0 1 0 0\n0 0 1\n");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("sevenscenes", d), "frame-000001.pose.txt");
  fs::remove(d + "/frame-000001.pose.txt");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("sevenscenes", d), "frame-000001.pose.txt");

  d = sevenScenesFolder("7s_bad_k", 1);
  writeText(d + "/camera-intrinsics.txt", "585 0 320\n0 585 240\n0 0\n");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("sevenscenes", d), "camera-intrinsics.txt");
}

TEST(BadInput, UnreadableTruncatedAndMismatchedImages) {
  std::string d = tumFolder("size_mismatch");
  writeDepth(d + "/depth/2.png", 9, 6);  // RGB is 8x6
  auto seq = openSequence("tum", d);
  EXPECT_NO_THROW(seq->frame(0));
  EXPECT_INPUT_ERROR_MENTIONS(seq->frame(1), d + "/depth/2.png");

  d = tumFolder("rgb_size_changes");
  writeRgb(d + "/rgb/2.png", 10, 6);
  seq = openSequence("tum", d);
  EXPECT_INPUT_ERROR_MENTIONS(seq->frame(1), "image size");

  d = tumFolder("truncated");
  fs::resize_file(d + "/rgb/2.png", fs::file_size(d + "/rgb/2.png") / 2);
  seq = openSequence("tum", d);
  EXPECT_INPUT_ERROR_MENTIONS(seq->frame(1), d + "/rgb/2.png");

  d = tumFolder("garbage_depth");
  writeText(d + "/depth/1.png", "garbage");
  seq = openSequence("tum", d);
  EXPECT_INPUT_ERROR_MENTIONS(seq->frame(0), d + "/depth/1.png");

  d = tumFolder("eight_bit_depth");
  writeRgb(d + "/depth/1.png", 8, 6);
  seq = openSequence("tum", d);
  EXPECT_INPUT_ERROR_MENTIONS(seq->frame(0), "bit depth");

  d = replicaFolder("replica_missing_depth", 2);
  fs::remove(d + "/results/depth000001.png");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("replica", d), "depth000001.png");

  d = tumFolder("camera_size");
  writeText(d + "/camera.yaml", "Camera1.fx: 5\nCamera1.fy: 5\nCamera1.cx: 4\nCamera1.cy: 3\nCamera.width: 640\nCamera.height: 480\n");
  EXPECT_INPUT_ERROR_MENTIONS(openSequence("tum", d), "must equal the image size 8x6");
}

TEST(BadInput, OptionChecksNameTheField) {
  SequenceOptions o;
  o.max_dt = -1;
  EXPECT_INPUT_ERROR_MENTIONS(o.Check(), "SequenceOptions: max_dt = -1");
  o = SequenceOptions();
  o.depth_factor = std::nan("");
  EXPECT_INPUT_ERROR_MENTIONS(o.Check(), "depth_factor");
}
