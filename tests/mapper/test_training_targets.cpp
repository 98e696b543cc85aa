// evaluate_rendering --resolution-scale scores a map against the frames box-downsampled on the CPU
// (system/image_metrics); the claim is that these ARE the mapper's training targets at that
// training.resolution_scale (keyframe_store's libtorch pooling). Checked here against the mapper's own code.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "gaussian_mapper/keyframe_store.h"
#include "system/image_metrics.h"

using namespace geogs;

TEST(TrainingTargets, EvaluationDownsampleEqualsTheMappersTargets) {
  // Odd sizes so that both sides must drop the same trailing rows and columns.
  const int W = 43, H = 29;
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> byte(0, 255);
  std::uniform_real_distribution<float> metres(0.4f, 4.0f), u(0, 1);
  ImageRGB8 rgb(W, H, 3);
  for (size_t i = 0; i < rgb.size(); ++i) rgb.data()[i] = static_cast<uint8_t>(byte(rng));
  ImageF depth(W, H, 1);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) depth.at(x, y) = u(rng) < 0.3f ? 0.0f : metres(rng);  // Kinect-like holes
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 4; ++x) depth.at(x, y) = 0.0f;  // a block without depth at every factor
  for (int factor : {1, 2, 4}) {
    const ImageF ours = system::boxDownsample(system::toFloat01(rgb), factor);
    const torch::Tensor theirs = mapper::downsampleImage(mapper::rgbToTensor(rgb, torch::kCPU), factor);  // (3, h, w)
    ASSERT_EQ(theirs.size(1), ours.height()) << factor;
    ASSERT_EQ(theirs.size(2), ours.width()) << factor;
    const auto t = theirs.accessor<float, 3>();
    double worst = 0;
    for (int y = 0; y < ours.height(); ++y)
      for (int x = 0; x < ours.width(); ++x)
        for (int c = 0; c < 3; ++c) worst = std::max(worst, std::abs(double(ours.at(x, y, c)) - double(t[c][y][x])));
    EXPECT_LT(worst, 1e-6) << "colour, factor " << factor;

    const ImageF d_ours = system::boxDownsampleDepth(depth, factor);
    const torch::Tensor d_theirs = mapper::downsampleDepth(mapper::depthToTensor(depth, torch::kCPU), factor);  // (h, w)
    ASSERT_EQ(d_theirs.size(0), d_ours.height());
    ASSERT_EQ(d_theirs.size(1), d_ours.width());
    const auto d = d_theirs.accessor<float, 2>();
    double worst_d = 0;
    for (int y = 0; y < d_ours.height(); ++y)
      for (int x = 0; x < d_ours.width(); ++x) worst_d = std::max(worst_d, std::abs(double(d_ours.at(x, y)) - double(d[y][x])));
    EXPECT_LT(worst_d, 1e-5) << "depth, factor " << factor;  // metres; float sums of up to 16 values near 4 m
    if (factor > 1) {
      EXPECT_EQ(d_ours.at(0, 0), 0.0f);
    }
  }
}
