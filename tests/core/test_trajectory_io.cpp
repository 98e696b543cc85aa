#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>

#include <unistd.h>
#include <random>

#include "core/error.h"
#include "core/text_parse.h"
#include "core/trajectory_io.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;
using namespace geogs;

namespace {

std::string writeTemp(const std::string& name, const std::string& text) {
  return test::writeTempFile("traj_io", name, text);
}

std::string errorOf(const std::string& path) {
  try {
    readTumTrajectory(path);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(TrajectoryIO, ToleratesCommentsCommasTabsAndExtraSpaces) {
  const std::string p = writeTemp("mixed.txt",
                                  "# ground truth trajectory\n"
                                  "\n"
                                  "  # indented comment\n"
                                  "1305031098.6659 1.3563 0.6305 1.6380 0.6132 0.5962 -0.3311 -0.3986\n"
                                  "1305031098.6758,1.3543,0.6306,1.6360,0.6129,0.5966,-0.3316,-0.3980\n"
                                  "1305031098.6859\t1.3524   0.6308\t\t1.6338 0.6126 0.5969 -0.3319 -0.3976   \r\n");
  const Trajectory t = readTumTrajectory(p);
  ASSERT_EQ(t.size(), 3u);
  EXPECT_DOUBLE_EQ(t[0].timestamp, 1305031098.6659);
  EXPECT_DOUBLE_EQ(t[1].T_world_cam.translation().x(), 1.3543);
  EXPECT_DOUBLE_EQ(t[2].T_world_cam.translation().z(), 1.6338);
  // Quaternion (qx qy qz qw) -> rotation: compare with Eigen's own conversion of the normalised q.
  const Eigen::Quaterniond q(-0.3986, 0.6132, 0.5962, -0.3311);
  EXPECT_LT((t[0].T_world_cam.linear() - q.normalized().toRotationMatrix()).norm(), 1e-12);
}

TEST(TrajectoryIO, WriteReadRoundTrip) {
  std::mt19937 rng(3);
  std::normal_distribution<double> N(0, 1);
  Trajectory traj;
  for (int i = 0; i < 50; ++i) {
    StampedPose p;
    p.timestamp = 1000.0 + i / 30.0;
    p.T_world_cam.linear() = Eigen::Quaterniond(N(rng), N(rng), N(rng), N(rng)).normalized().toRotationMatrix();
    p.T_world_cam.translation() = Eigen::Vector3d(N(rng), N(rng), N(rng));
    traj.push_back(p);
  }
  const std::string p = writeTemp("rt.txt", "");
  writeTumTrajectory(p, traj);
  const Trajectory back = readTumTrajectory(p);
  ASSERT_EQ(back.size(), traj.size());
  for (size_t i = 0; i < traj.size(); ++i) {
    EXPECT_NEAR(back[i].timestamp, traj[i].timestamp, 1e-6);  // 6 decimals
    EXPECT_LT((back[i].T_world_cam.matrix() - traj[i].T_world_cam.matrix()).cwiseAbs().maxCoeff(), 1e-8);
  }
}

TEST(TrajectoryIOErrors, MalformedLinesNameFileLineAndText) {
  const std::string bad_count = writeTemp("count.txt", "# c\n1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n");
  std::string e = errorOf(bad_count);
  EXPECT_NE(e.find(bad_count + ":3"), std::string::npos) << e;
  EXPECT_NE(e.find("'2 0 0 0 0 0 1'"), std::string::npos) << e;
  EXPECT_NE(e.find("got 7"), std::string::npos) << e;

  const std::string bad_num = writeTemp("num.txt", "1 0 0 0 0 0 0 1\n2 0 0.5x 0 0 0 0 1\n");
  e = errorOf(bad_num);
  EXPECT_NE(e.find(bad_num + ":2"), std::string::npos) << e;
  EXPECT_NE(e.find("'0.5x'"), std::string::npos) << e;

  const std::string nan = writeTemp("nan.txt", "1 0 0 0 0 0 0 1\n2 nan 0 0 0 0 0 1\n");
  e = errorOf(nan);
  EXPECT_NE(e.find(nan + ":2"), std::string::npos) << e;
  EXPECT_NE(e.find("not finite"), std::string::npos) << e;

  const std::string inf = writeTemp("inf.txt", "1 0 0 inf 0 0 0 1\n");
  EXPECT_NE(errorOf(inf).find(inf + ":1"), std::string::npos);

  const std::string zero_q = writeTemp("zq.txt", "1 0 0 0 0 0 0 0\n");
  e = errorOf(zero_q);
  EXPECT_NE(e.find("quaternion norm"), std::string::npos) << e;

  const std::string unsorted = writeTemp("unsorted.txt", "2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n");
  e = errorOf(unsorted);
  EXPECT_NE(e.find(unsorted + ":2"), std::string::npos) << e;
  EXPECT_NE(e.find("timestamps must increase"), std::string::npos) << e;
  // Unsorted is accepted (and sorted) when asked.
  TrajectoryReadOptions lax;
  lax.require_sorted = false;
  const Trajectory sorted = readTumTrajectory(unsorted, lax);
  EXPECT_EQ(sorted.front().timestamp, 1.0);
  // A repeated timestamp keeps its last line (TUM's associate.py reads files into a dictionary), sorted or not;
  // an error when keep_last_of_duplicates is off.
  const std::string dup = writeTemp("dup.txt", "1 0 0 0 0 0 0 1\n2 5 0 0 0 0 0 1\n2 7 0 0 0 0 0 1\n3 0 0 0 0 0 0 1\n");
  const std::string dup_unsorted = writeTemp("dup_u.txt", "2 5 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n2 7 0 0 0 0 0 1\n");
  for (const auto& [file, opt] : {std::pair{dup, TrajectoryReadOptions{}}, std::pair{dup_unsorted, lax}}) {
    const Trajectory t = readTumTrajectory(file, opt);
    ASSERT_EQ(t.size(), file == dup ? 3u : 2u) << file;
    EXPECT_EQ(t[1].timestamp, 2.0);
    EXPECT_EQ(t[1].T_world_cam.translation().x(), 7.0) << file;
    TrajectoryReadOptions strict = opt;
    strict.keep_last_of_duplicates = false;
    EXPECT_THROW(readTumTrajectory(file, strict), InputError) << file;
  }

  const std::string empty = writeTemp("empty.txt", "# only a comment\n\n");
  EXPECT_NE(errorOf(empty).find("no poses"), std::string::npos);
  EXPECT_NE(errorOf("/nonexistent/x.txt").find("/nonexistent/x.txt"), std::string::npos);
}

// The official freiburg2_xyz ground truth repeats 8 timestamps; it must load as TUM's tools read it.
TEST(TrajectoryIO, OfficialFreiburg2XyzGroundTruthWithRepeatedTimestampsLoads) {
  const std::string path = std::string(GEOGS_SHARED_DATA) + "/trajectories/freiburg2_xyz-groundtruth.txt";
  if (!fs::exists(path)) GTEST_SKIP() << "no shared data";
  // Independent count: distinct first fields of the data lines, and the last line of each.
  std::ifstream in(path);
  std::string line;
  std::map<std::string, std::string> last_line_of;
  size_t data_lines = 0;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    ++data_lines;
    last_line_of[line.substr(0, line.find(' '))] = line;
  }
  ASSERT_GT(data_lines, last_line_of.size());  // the file does repeat timestamps
  const Trajectory t = readTumTrajectory(path);
  ASSERT_EQ(t.size(), last_line_of.size());
  for (const StampedPose& p : t) {
    if (std::abs(p.timestamp - 1311867185.4255) > 1e-6) continue;
    EXPECT_NEAR(p.T_world_cam.translation().x(), 0.0689, 1e-9);  // the later of the two lines
  }
  TrajectoryReadOptions strict;
  strict.keep_last_of_duplicates = false;
  EXPECT_THROW(readTumTrajectory(path, strict), InputError);
}

TEST(TrajectoryIO, RowMajorMatrixMustBeRigid) {
  const double ok[16] = {0, -1, 0, 1, 1, 0, 0, 2, 0, 0, 1, 3, 0, 0, 0, 1};
  const Eigen::Isometry3d T = isometryFromRowMajor(ok, "here");
  EXPECT_DOUBLE_EQ(T.translation().y(), 2.0);
  EXPECT_NEAR(T.linear()(0, 1), -1.0, 1e-15);
  const double scaled[16] = {2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 1};
  EXPECT_THROW(isometryFromRowMajor(scaled, "here"), InputError);
  const double mirror[16] = {-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  EXPECT_THROW(isometryFromRowMajor(mirror, "here"), InputError);
  const double bad_row[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 1, 1};
  EXPECT_THROW(isometryFromRowMajor(bad_row, "here"), InputError);
  double nan[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  nan[3] = std::nan("");
  EXPECT_THROW(isometryFromRowMajor(nan, "here"), InputError);
}

TEST(TextParse, SplitDataLineMatchesTumRules) {
  std::vector<std::string> f;
  EXPECT_FALSE(splitDataLine("", &f));
  EXPECT_FALSE(splitDataLine("   ", &f));
  EXPECT_FALSE(splitDataLine("# a b", &f));
  EXPECT_FALSE(splitDataLine("  # a b", &f));
  ASSERT_TRUE(splitDataLine(" 1,2\t3  4 ", &f));
  EXPECT_EQ(f, (std::vector<std::string>{"1", "2", "3", "4"}));
}
