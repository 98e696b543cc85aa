#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <random>

#include "orb_slam3/map.h"
#include "orb_slam3/vocabulary.h"
#include "synthetic_room.h"

namespace geogs::orb {
namespace {

TEST(Vocabulary, KMajorityRecoversClusterCentres) {
  // Three random centres; members flip 10 of 256 bits each: the bitwise majority is the centre.
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> byte(0, 255), bit(0, 255);
  cv::Mat centres(3, 32, CV_8U);
  for (int r = 0; r < 3; ++r)
    for (int b = 0; b < 32; ++b) centres.at<uchar>(r, b) = static_cast<uchar>(byte(rng));
  cv::Mat desc(300, 32, CV_8U);
  std::vector<int> img(300);
  for (int i = 0; i < 300; ++i) {
    centres.row(i % 3).copyTo(desc.row(i));
    for (int f = 0; f < 10; ++f) {
      const int k = bit(rng);
      desc.at<uchar>(i, k / 8) ^= static_cast<uchar>(1u << (k % 8));
    }
    img[i] = i / 30;
  }
  Vocabulary v;
  VocabularyOptions o;
  o.num_words = 3;
  v.train(desc, img, o);
  for (int r = 0; r < 3; ++r) {
    const int w = v.wordOf(centres.ptr(r));
    // Every member of cluster r maps to the same word as its centre.
    for (int i = r; i < 300; i += 3) EXPECT_EQ(v.wordOf(desc.ptr(i)), w);
  }
  EXPECT_NE(v.wordOf(centres.ptr(0)), v.wordOf(centres.ptr(1)));
  EXPECT_NE(v.wordOf(centres.ptr(1)), v.wordOf(centres.ptr(2)));
}

TEST(Vocabulary, ScoreRanksSimilarViewsHigher) {
  OrbExtractor ex(OrbExtractorOptions{});
  auto describe = [&](const Eigen::Isometry3d& T) {
    ImageRGB8 rgb;
    ImageF depth;
    test::renderRoom(test::Room{}, test::testIntrinsics(), T, &rgb, &depth);
    cv::Mat m(rgb.height(), rgb.width(), CV_8UC3, rgb.data()), gray;
    cv::cvtColor(m, gray, cv::COLOR_RGB2GRAY);
    std::vector<cv::KeyPoint> k;
    cv::Mat d;
    ex.extract(gray, &k, &d);
    return d;
  };
  const cv::Mat a = describe(test::cameraPose({0, 0, 0}, 0.0));
  const cv::Mat a2 = describe(test::cameraPose({0.05, 0, 0.03}, 0.06));  // nearly the same view
  const cv::Mat b = describe(test::cameraPose({0, 0, 0}, M_PI));        // facing the other wall
  cv::Mat train;
  cv::vconcat(std::vector<cv::Mat>{a, b}, train);
  std::vector<int> img(static_cast<size_t>(train.rows), 0);
  std::fill(img.begin() + a.rows, img.end(), 1);
  Vocabulary v;
  VocabularyOptions o;
  o.num_words = 200;
  v.train(train, img, o);
  const BowVector va = v.transform(a), va2 = v.transform(a2), vb = v.transform(b);
  EXPECT_NEAR(Vocabulary::score(va, va), 1.0, 1e-6);
  const double s_same = Vocabulary::score(va, va2), s_other = Vocabulary::score(va, vb);
  EXPECT_GT(s_same, 2 * s_other) << s_same << " vs " << s_other;
  double sum = 0;
  for (auto& [w, x] : va) sum += static_cast<double>(x);
  EXPECT_NEAR(sum, 1.0, 1e-5);  // L1-normalised
}

TEST(DescriptorDistance, MatchesOpenCvHamming) {
  std::mt19937 rng(6);
  std::uniform_int_distribution<int> byte(0, 255);
  cv::Mat d(20, 32, CV_8U);
  for (int r = 0; r < 20; ++r)
    for (int b = 0; b < 32; ++b) d.at<uchar>(r, b) = static_cast<uchar>(byte(rng));
  for (int i = 0; i < 20; ++i)
    for (int j = 0; j < 20; ++j)
      EXPECT_EQ(descriptorDistance(d.ptr(i), d.ptr(j)), static_cast<int>(cv::norm(d.row(i), d.row(j), cv::NORM_HAMMING)));
}

}  // namespace
}  // namespace geogs::orb
