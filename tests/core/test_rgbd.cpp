// core/rgbd.h: the undistortion both the tracker and the mapping-only feeder hand to the mapper, and the
// mask of the border it leaves.
#include <gtest/gtest.h>

#include "core/rgbd.h"
#include "tests/support/intrinsics.h"

using namespace geogs;

TEST(UndistortRgbdMask, MarksExactlyThePixelsWithASource) {
  PinholeIntrinsics k = geogs::test::pinhole(160, 120, 120, 121, 80, 60);
  k.dist = {0.25, 0.05, 0.002, -0.001, 0.0};  // pincushion: the undistorted corners have no source
  // An all-white input: an undistorted pixel is white exactly where it sampled the image, black elsewhere.
  ImageRGB8 rgb(k.width, k.height, 3, 255);
  ImageF depth(k.width, k.height, 1, 2.0f);
  Image<uint8_t> valid;
  undistortRgbd(k, rgb, depth, &valid);
  ASSERT_EQ(valid.width(), k.width);
  ASSERT_EQ(valid.height(), k.height);
  int inside = 0, border = 0;
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width; ++u) {
      const bool has_source = rgb.at(u, v, 0) == 255;
      ASSERT_EQ(valid.at(u, v) == 255, has_source) << u << "," << v;
      ASSERT_TRUE(valid.at(u, v) == 0 || valid.at(u, v) == 255);
      ASSERT_EQ(depth.at(u, v) > 0, has_source) << u << "," << v;
      (has_source ? inside : border) += 1;
    }
  EXPECT_EQ(valid.at(0, 0), 0);       // a corner falls outside
  EXPECT_EQ(valid.at(80, 60), 255);   // the centre does not
  EXPECT_GT(border, 100);
  EXPECT_GT(inside, border);

  // No distortion: nothing to mask, the mask stays empty (every pixel valid).
  PinholeIntrinsics pin = k;
  pin.dist = {0, 0, 0, 0, 0};
  ImageRGB8 rgb2(k.width, k.height, 3, 7);
  ImageF depth2(k.width, k.height, 1, 1.0f);
  undistortRgbd(pin, rgb2, depth2, &valid);
  EXPECT_TRUE(valid.empty());
  EXPECT_EQ(rgb2.at(0, 0, 0), 7);
}
