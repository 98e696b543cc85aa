// The synthetic sequences exist to drive an ORB-SLAM tracker: consecutive frames must give many ORB
// matches, and the matches must be geometrically right (ground-truth depth + pose map a keypoint of
// frame a to where ORB found it in frame b).
#include <gtest/gtest.h>

#include <cstdio>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include "datasets/sequence.h"
#include "datasets/synthetic_dataset.h"
#include "test_helpers.h"

using namespace geogs;

TEST(SyntheticOrb, ConsecutiveFramesGiveManyCorrectMatches) {
  const std::string dir = geogs_test::freshDir("syn_orb");
  SyntheticOptions o;
  o.out_dir = dir;
  o.frames = 31;
  o.width = 320;
  o.height = 240;
  o.seed = 2;
  generateSyntheticSequence(o);
  const auto seq = openSequence("tum", dir);
  const PinholeIntrinsics& K = seq->intrinsics();
  cv::Ptr<cv::ORB> orb = cv::ORB::create(1000);
  cv::BFMatcher matcher(cv::NORM_HAMMING, true);  // cross-checked
  auto gray = [](const ImageRGB8& rgb) {
    cv::Mat g(rgb.height(), rgb.width(), CV_8UC1);
    for (int y = 0; y < rgb.height(); ++y)
      for (int x = 0; x < rgb.width(); ++x)
        g.at<uint8_t>(y, x) = static_cast<uint8_t>((rgb.at(x, y, 0) * 77 + rgb.at(x, y, 1) * 150 + rgb.at(x, y, 2) * 29) >> 8);
    return g;
  };
  // Pairs 1 frame apart (tracking) and 10 frames apart (a third of a second: keyframe matching).
  for (const auto& pr : {std::pair<size_t, size_t>{0, 1}, {15, 16}, {0, 10}, {20, 30}}) {
    const Frame a = seq->frame(pr.first), b = seq->frame(pr.second);
    std::vector<cv::KeyPoint> ka, kb;
    cv::Mat da, db;
    orb->detectAndCompute(gray(a.rgb), cv::noArray(), ka, da);
    orb->detectAndCompute(gray(b.rgb), cv::noArray(), kb, db);
    EXPECT_GT(ka.size(), 400u) << "frame " << pr.first;
    std::vector<cv::DMatch> m;
    matcher.match(da, db, m);
    const Eigen::Isometry3d T_b_a = b.T_world_cam->inverse() * *a.T_world_cam;
    int checked = 0, correct = 0;
    for (const cv::DMatch& d : m) {
      const cv::Point2f qa = ka[static_cast<size_t>(d.queryIdx)].pt, qb = kb[static_cast<size_t>(d.trainIdx)].pt;
      const double ax = qa.x, ay = qa.y, bx = qb.x, by = qb.y;
      const double z = a.depth.at(static_cast<int>(qa.x), static_cast<int>(qa.y));
      if (z <= 0) continue;
      const Eigen::Vector3d p = T_b_a * Eigen::Vector3d((ax - K.cx) / K.fx * z, (ay - K.cy) / K.fy * z, z);
      const double u = K.fx * p.x() / p.z() + K.cx, v = K.fy * p.y() / p.z() + K.cy;
      ++checked;
      // 3 px: ORB keypoints sit on a scale pyramid (level 1 pixels are 1.2 px).
      if (std::hypot(u - bx, v - by) < 3.0) ++correct;
    }
    std::printf("frames %zu-%zu: %zu/%zu keypoints, %zu matches, %d with depth, %d within 3 px of the GT reprojection\n",
                pr.first, pr.second, ka.size(), kb.size(), m.size(), checked, correct);
    EXPECT_GT(correct, 150) << "frames " << pr.first << "-" << pr.second << ": " << correct << "/" << checked;
    EXPECT_GT(correct, 0.85 * checked) << "frames " << pr.first << "-" << pr.second;
  }
}
