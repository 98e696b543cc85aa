// Atomic outputs: a failed write (injected full disk, missing directory) leaves the previous file as it
// was and no temporary behind; a successful one replaces it whole. Every image and text writer of core/
// goes through this path.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "core/atomic_file.h"
#include "core/image_io.h"
#include "core/trajectory_io.h"

namespace fs = std::filesystem;
using namespace geogs;

namespace {

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

size_t entries(const fs::path& dir) {
  size_t n = 0;
  for (const auto& e : fs::directory_iterator(dir)) n += e.is_regular_file() ? 1 : 0;
  return n;
}

class AtomicFile : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("geogs_atomic_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    setOutputFaultsForTesting({});
    fs::remove_all(dir_);
  }
  fs::path dir_;
};

TEST_F(AtomicFile, ReplacesWholeOrNotAtAll) {
  const fs::path p = dir_ / "out.txt";
  writeFileAtomically(p.string(), [](std::ostream& o) { o << "first\n"; });
  EXPECT_EQ(slurp(p), "first\n");
  writeFileAtomically(p.string(), [](std::ostream& o) { o << "second, longer\n"; });
  EXPECT_EQ(slurp(p), "second, longer\n");

  setOutputFaultsForTesting({"out.txt"});
  try {
    writeFileAtomically(p.string(), [](std::ostream& o) { o << "third\n"; });
    FAIL() << "the injected fault did not fire";
  } catch (const OutputError& e) {
    EXPECT_EQ(e.path(), p.string());
    EXPECT_NE(std::string(e.what()).find(p.string()), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("No space left"), std::string::npos) << e.what();
  }
  EXPECT_EQ(slurp(p), "second, longer\n");  // the old content survives
  EXPECT_EQ(entries(dir_), 1u);             // and no temporary is left
}

TEST_F(AtomicFile, MissingDirectoryNamesTheFile) {
  const fs::path p = dir_ / "no" / "such" / "dir" / "x.json";
  try {
    writeFileAtomically(p.string(), [](std::ostream& o) { o << "{}"; });
    FAIL() << "wrote into a missing directory";
  } catch (const OutputError& e) {
    EXPECT_EQ(e.path(), p.string());
    EXPECT_NE(std::string(e.what()).find("x.json"), std::string::npos) << e.what();
  }
}

TEST_F(AtomicFile, ImageAndTrajectoryWritersGoThroughTheSeam) {
  Image<uint8_t> img(4, 3, 3, 7);
  const fs::path png = dir_ / "a.png", jpg = dir_ / "a.jpg", traj = dir_ / "t.txt";
  writePNG(png.string(), img);
  writeJPEG(jpg.string(), img, 90);
  writeTumTrajectory(traj.string(), {{1.0, Eigen::Isometry3d::Identity()}});
  const std::string png0 = slurp(png), jpg0 = slurp(jpg), traj0 = slurp(traj);
  setOutputFaultsForTesting({"a.png", "a.jpg", traj.string()});  // by name and by full path
  Image<uint8_t> other(5, 5, 3, 200);
  EXPECT_THROW(writePNG(png.string(), other), OutputError);
  EXPECT_THROW(writeJPEG(jpg.string(), other, 90), OutputError);
  EXPECT_THROW(writeTumTrajectory(traj.string(), {{2.0, Eigen::Isometry3d::Identity()}}), OutputError);
  EXPECT_EQ(slurp(png), png0);
  EXPECT_EQ(slurp(jpg), jpg0);
  EXPECT_EQ(slurp(traj), traj0);
  EXPECT_EQ(entries(dir_), 3u);
  setOutputFaultsForTesting({});
  writePNG(png.string(), other);
  EXPECT_EQ(readImageRGB8(png.string()).width(), 5);
}

TEST_F(AtomicFile, FailuresAreCollectedAndTheRestGoesOn) {
  setOutputFaultsForTesting({"b.txt"});
  OutputFailures f;
  for (const char* name : {"a.txt", "b.txt", "c.txt"}) {
    const std::string p = (dir_ / name).string();
    f.attempt(p, [&] { writeFileAtomically(p, [](std::ostream& o) { o << "x"; }); });
  }
  ASSERT_EQ(f.list().size(), 1u);
  EXPECT_EQ(f.list()[0].path, (dir_ / "b.txt").string());
  EXPECT_TRUE(fs::exists(dir_ / "a.txt"));
  EXPECT_TRUE(fs::exists(dir_ / "c.txt"));
  EXPECT_FALSE(fs::exists(dir_ / "b.txt"));
  EXPECT_THROW(f.throwIfAny(), OutputError);
  EXPECT_NE(f.describe().find("1 output failed"), std::string::npos) << f.describe();
}

}  // namespace
