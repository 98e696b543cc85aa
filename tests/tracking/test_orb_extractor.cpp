#include <gtest/gtest.h>

#include <cmath>
#include <numeric>
#include <set>
#include <opencv2/core/utility.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "orb_slam3/orb_extractor.h"
#include "synthetic_room.h"

namespace geogs::orb {
namespace {

cv::Mat roomImage() {
  ImageRGB8 rgb;
  ImageF depth;
  test::renderRoom(test::Room{}, test::testIntrinsics(), test::cameraPose({0.3, 0, 0.2}, 0.5), &rgb, &depth);
  cv::Mat m(rgb.height(), rgb.width(), CV_8UC3, rgb.data()), gray;
  cv::cvtColor(m, gray, cv::COLOR_RGB2GRAY);
  return gray;
}

TEST(OrbExtractor, FeaturesPerLevelAreGeometric) {
  OrbExtractor ex(OrbExtractorOptions{});
  const auto& n = ex.featuresPerLevel();
  ASSERT_EQ(n.size(), 8u);
  EXPECT_EQ(std::accumulate(n.begin(), n.end(), 0), 1000);
  // N0 = N (1 - 1/s) / (1 - (1/s)^L) = 1000 * (1 - 1/1.2) / (1 - 1.2^-8) = 217.4
  EXPECT_EQ(n[0], 217);
  for (size_t i = 1; i + 1 < n.size(); ++i) EXPECT_NEAR(static_cast<double>(n[i - 1]) / n[i], 1.2, 0.02);
  EXPECT_NEAR(ex.scaleFactors()[7], std::pow(1.2, 7), 1e-4);
  EXPECT_NEAR(ex.invLevelSigma2()[3], 1.0 / std::pow(1.2, 6), 1e-6);
}

TEST(OrbExtractor, ExtractsRequestedCountOnEveryLevel) {
  OrbExtractor ex(OrbExtractorOptions{});
  cv::Mat gray = roomImage();
  std::vector<cv::KeyPoint> kps;
  cv::Mat desc;
  ex.extract(gray, &kps, &desc);
  ASSERT_EQ(desc.rows, static_cast<int>(kps.size()));
  EXPECT_EQ(desc.cols, 32);
  EXPECT_GT(kps.size(), 900u);
  // The last quadtree split may overshoot each level's target by up to 3 nodes.
  EXPECT_LE(kps.size(), 1000u + 3u * 8u);
  std::vector<int> per_level(8, 0);
  for (const auto& kp : kps) {
    ASSERT_GE(kp.octave, 0);
    ASSERT_LT(kp.octave, 8);
    per_level[kp.octave]++;
    EXPECT_NEAR(kp.size, 31 * ex.scaleFactors()[kp.octave], 1e-3);
    EXPECT_GE(kp.angle, 0);
    EXPECT_LT(kp.angle, 360);
    EXPECT_GE(kp.pt.x, 0);
    EXPECT_LT(kp.pt.x, gray.cols);
  }
  for (int l = 0; l < 8; ++l) {
    // The quadtree stops at about the requested number: within 25% (or a few keypoints at the top).
    EXPECT_NEAR(per_level[l], ex.featuresPerLevel()[l], std::max(0.25 * ex.featuresPerLevel()[l], 8.0)) << "level " << l;
  }
}

TEST(OrbExtractor, QuadtreeSpreadsKeypointsOverTheImage) {
  OrbExtractor ex(OrbExtractorOptions{});
  cv::Mat gray = roomImage();
  // Add a highly textured patch in one corner: plain "strongest N" selection piles keypoints there.
  cv::RNG rng(3);
  cv::Mat noise(160, 200, CV_8U);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 255);
  noise.copyTo(gray(cv::Rect(0, 0, 200, 160)));
  std::vector<cv::KeyPoint> kps;
  cv::Mat desc;
  ex.extract(gray, &kps, &desc);
  auto coverage = [&](const std::vector<cv::KeyPoint>& k) {
    // Fraction of an 8 x 6 grid of 80 px cells holding at least one level-0 keypoint.
    std::vector<int> cells(48, 0);
    for (const auto& kp : k)
      if (kp.octave == 0) cells[std::min(5, static_cast<int>(kp.pt.y / 80)) * 8 + std::min(7, static_cast<int>(kp.pt.x / 80))]++;
    return std::count_if(cells.begin(), cells.end(), [](int c) { return c > 0; }) / 48.0;
  };
  std::vector<cv::KeyPoint> level0;
  for (const auto& kp : kps) level0.push_back(kp);
  const double ours = coverage(level0);
  // Reference: the same number of level-0 FAST corners taken by response only.
  std::vector<cv::KeyPoint> fast;
  cv::FAST(gray, fast, 20, true);
  std::sort(fast.begin(), fast.end(), [](const auto& a, const auto& b) { return a.response > b.response; });
  fast.resize(std::min<size_t>(fast.size(), static_cast<size_t>(ex.featuresPerLevel()[0])));
  for (auto& kp : fast) kp.octave = 0;
  const double strongest = coverage(fast);
  EXPECT_GT(ours, 0.9) << "quadtree coverage";
  EXPECT_GT(ours, strongest + 0.2) << "strongest-only coverage " << strongest;
  // No more than ~1/4 of level-0 keypoints inside the noise patch (it covers 10% of the image).
  int in_patch = 0, n0 = 0;
  for (const auto& kp : kps)
    if (kp.octave == 0) {
      ++n0;
      in_patch += kp.pt.x < 200 && kp.pt.y < 160;
    }
  EXPECT_LT(in_patch, n0 / 4);
}

TEST(OrbExtractor, IntensityCentroidAngleMatchesGradientDirection) {
  // For I(x, y) = c + g (x cos(theta) + y sin(theta)), the first moments of the disc are proportional
  // to (cos(theta), sin(theta)), so the centroid angle is theta exactly (up to rounding of I).
  OrbExtractor ex(OrbExtractorOptions{});
  for (double theta_deg : {0.0, 37.0, 90.0, 145.0, 200.0, 300.0}) {
    const double th = theta_deg * M_PI / 180;
    cv::Mat img(64, 64, CV_8U);
    for (int y = 0; y < 64; ++y)
      for (int x = 0; x < 64; ++x)
        img.at<uchar>(y, x) = cv::saturate_cast<uchar>(128 + 3.5 * ((x - 32) * std::cos(th) + (y - 32) * std::sin(th)));
    const float a = ex.intensityCentroidAngle(img, {32, 32});
    double diff = std::fabs(static_cast<double>(a) - theta_deg);
    diff = std::min(diff, 360 - diff);
    EXPECT_LT(diff, 1.0) << "theta " << theta_deg << " got " << a;
  }
}

TEST(OrbExtractor, DescriptorsAreRotationInvariant) {
  // Rotating the image by 90 degrees must rotate the keypoint angles by 90 degrees and keep the
  // descriptors close (steered BRIEF).
  OrbExtractor ex(OrbExtractorOptions{});
  cv::Mat gray = roomImage()(cv::Rect(80, 0, 480, 480)).clone();
  cv::Mat rot;
  cv::rotate(gray, rot, cv::ROTATE_90_CLOCKWISE);  // (x, y) -> (H - 1 - y, x)
  std::vector<cv::KeyPoint> k1, k2;
  cv::Mat d1, d2;
  ex.extract(gray, &k1, &d1);
  ex.extract(rot, &k2, &d2);
  int compared = 0, close = 0, angle_ok = 0;
  for (size_t i = 0; i < k1.size(); ++i) {
    if (k1[i].octave != 0) continue;
    const cv::Point2f expect(gray.rows - 1 - k1[i].pt.y, k1[i].pt.x);
    for (size_t j = 0; j < k2.size(); ++j) {
      if (k2[j].octave != 0 || cv::norm(k2[j].pt - expect) > 0.5) continue;
      ++compared;
      close += cv::norm(d1.row(static_cast<int>(i)), d2.row(static_cast<int>(j)), cv::NORM_HAMMING) < 50;
      double da = std::fmod(k2[j].angle - k1[i].angle - 90 + 720, 360.0);
      angle_ok += std::min(da, 360 - da) < 5;
      break;
    }
  }
  ASSERT_GT(compared, 50);
  EXPECT_GT(angle_ok, 0.9 * compared);
  EXPECT_GT(close, 0.8 * compared);
}

TEST(OrbExtractor, ResultDoesNotDependOnTheThreadCount) {
  // The cell rows and levels run on OpenCV's thread pool, and from 8 threads on the descriptors are computed in
  // 2-4 concurrent chunks: one thread, four and sixteen give the same keypoints (position, angle, octave,
  // response, in the same order) and the same descriptors, bit for bit.
  OrbExtractor ex(OrbExtractorOptions{});
  const cv::Mat gray = roomImage();
  const int threads_before = cv::getNumThreads();
  auto run = [&](int threads, std::vector<cv::KeyPoint>* kps, cv::Mat* desc) {
    cv::setNumThreads(threads);
    ex.extract(gray, kps, desc);
  };
  std::vector<cv::KeyPoint> k1;
  cv::Mat d1;
  run(1, &k1, &d1);
  ASSERT_GT(k1.size(), 500u);
  for (int threads : {4, 16}) {
    std::vector<cv::KeyPoint> kn;
    cv::Mat dn;
    run(threads, &kn, &dn);
    ASSERT_EQ(k1.size(), kn.size()) << threads;
    for (size_t i = 0; i < k1.size(); ++i) {
      EXPECT_EQ(k1[i].pt, kn[i].pt) << threads << " threads, keypoint " << i;
      EXPECT_EQ(k1[i].angle, kn[i].angle) << threads << " threads, keypoint " << i;
      EXPECT_EQ(k1[i].octave, kn[i].octave) << threads << " threads, keypoint " << i;
      EXPECT_EQ(k1[i].response, kn[i].response) << threads << " threads, keypoint " << i;
    }
    ASSERT_EQ(d1.size(), dn.size()) << threads;
    EXPECT_EQ(cv::norm(d1, dn, cv::NORM_HAMMING), 0.0) << threads;
  }
  cv::setNumThreads(threads_before);
  std::set<int> octaves;
  for (const auto& kp : k1) octaves.insert(kp.octave);
  EXPECT_EQ(octaves.size(), 8u);  // every level contributed to the compared set
}

TEST(OrbExtractor, OptionsAreChecked) {
  OrbExtractorOptions o;
  o.scale_factor = 1.0;
  EXPECT_THROW(o.Check(), InputError);
  o = {};
  o.min_th_fast = 30;  // > ini_th_fast
  try {
    o.Check();
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("min_th_fast = 30"), std::string::npos) << e.what();
  }
  OrbExtractor ex(OrbExtractorOptions{});
  std::vector<cv::KeyPoint> k;
  cv::Mat d;
  EXPECT_THROW(ex.extract(cv::Mat(10, 10, CV_8UC3), &k, &d), InputError);
}

}  // namespace
}  // namespace geogs::orb
