// Keyframe store: Photo-SLAM's times-of-use schedule, the coarse-to-fine pyramid, resizing rules, and
// input validation; training schedule switches.
#include <gtest/gtest.h>

#include <map>
#include <string>

#include "core/error.h"
#include "gaussian_mapper/keyframe_store.h"
#include "gaussian_mapper/torch_utils.h"
#include "gaussian_mapper/training_schedule.h"

using namespace geogs;
using namespace geogs::mapper;

namespace {

KeyframeMessage makeKeyframe(uint64_t id, int w = 32, int h = 24) {
  KeyframeMessage m;
  m.id = id;
  m.timestamp = 0.1 * static_cast<double>(id);
  m.intrinsics.width = w;
  m.intrinsics.height = h;
  m.intrinsics.fx = m.intrinsics.fy = 30.0;
  m.intrinsics.cx = (w - 1) / 2.0;
  m.intrinsics.cy = (h - 1) / 2.0;
  m.rgb = ImageRGB8(w, h, 3, 100);
  m.depth = ImageF(w, h, 1, 1.5f);
  return m;
}

}  // namespace

TEST(KeyframeSchedule, NewKeyframesGetTheirUsesBeforeAnyRefill) {
  KeyframeScheduleOptions o;
  o.new_keyframe_times_of_use = 3;
  o.pyramid_enabled = false;
  KeyframeStore store(o, 1.0, torch::kCPU, 5);
  for (uint64_t id = 0; id < 4; ++id) store.add(makeKeyframe(id), 0);
  // 4 keyframes x 3 uses: the first 12 picks use each exactly 3 times (no refill happens while any is left).
  std::map<uint64_t, int> used;
  for (int i = 0; i < 12; ++i) ++used[store.useNextKeyframe()->id];
  for (uint64_t id = 0; id < 4; ++id) EXPECT_EQ(used[id], 3) << id;
  for (const auto& kv : store.keyframes()) EXPECT_EQ(kv.second.remaining_times_of_use, 0);
  // Now all are exhausted: the next pick refills every keyframe with one use (Photo-SLAM), so the next 4
  // picks visit each keyframe once.
  std::map<uint64_t, int> next;
  for (int i = 0; i < 4; ++i) ++next[store.useNextKeyframe()->id];
  for (uint64_t id = 0; id < 4; ++id) EXPECT_EQ(next[id], 1) << id;
  // A new keyframe is preferred: it is the only one with uses left.
  store.add(makeKeyframe(9), 0);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(store.useNextKeyframe()->id, 9u);
  EXPECT_EQ(store.at(9).times_used, 3);
}

TEST(KeyframeSchedule, OrderIsRandomisedButSeeded) {
  KeyframeScheduleOptions o;
  o.new_keyframe_times_of_use = 1;
  o.pyramid_enabled = false;
  auto sequence = [&](uint64_t seed) {
    KeyframeStore store(o, 1.0, torch::kCPU, seed);
    for (uint64_t id = 0; id < 8; ++id) store.add(makeKeyframe(id), 0);
    std::string s;
    for (int i = 0; i < 8; ++i) s += std::to_string(store.useNextKeyframe()->id);
    return s;
  };
  EXPECT_EQ(sequence(1), sequence(1));
  EXPECT_NE(sequence(1), sequence(2));
  EXPECT_NE(sequence(1), "01234567");
}

TEST(KeyframeSchedule, PyramidCoarseToFine) {
  KeyframeScheduleOptions o;
  o.pyramid_num_sub_levels = 2;
  o.pyramid_sub_level_times_of_use = 2;
  KeyframeStore store(o, 1.0, torch::kCPU, 0);
  MapperKeyframe& kf = store.add(makeKeyframe(0, 32, 24), 0);
  std::vector<int> levels, widths;
  for (int i = 0; i < 6; ++i) {
    const TrainingView v = store.takeTrainingView(kf);
    levels.push_back(v.level);
    widths.push_back(static_cast<int>(v.image.size(2)));
    EXPECT_EQ(v.intrinsics.width, v.image.size(2));
    EXPECT_EQ(v.intrinsics.height, v.image.size(1));
  }
  EXPECT_EQ(levels, (std::vector<int>{0, 0, 1, 1, 2, 2}));
  EXPECT_EQ(widths, (std::vector<int>{8, 8, 16, 16, 32, 32}));  // 1/4, 1/2, full (Photo-SLAM 0.5^(L-l))
  // Intrinsics follow the pixel-centre convention: c' = (c + 0.5) / 4 - 0.5.
  EXPECT_NEAR(kf.pyramid_intrinsics[0].cx, (15.5 + 0.5) / 4 - 0.5, 1e-12);
  EXPECT_NEAR(kf.pyramid_intrinsics[0].fx, 30.0 / 4, 1e-12);
}

TEST(KeyframeStore, RgbImageBecomesAContiguousChannelsFirstTensorOverTwoFiftyFive) {
  // Interleaved 8-bit RGB (x fastest, then y) -> (3, H, W) float, value / 255, for a non-square image whose
  // every byte differs from its neighbours (a transposed or channel-swapped layout would be caught).
  const int W = 7, H = 5;
  ImageRGB8 im(W, H, 3);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x)
      for (int c = 0; c < 3; ++c) im.at(x, y, c) = static_cast<uint8_t>((37 * x + 11 * y + 101 * c) % 256);
  const torch::Tensor t = rgbToTensor(im, torch::kCPU);
  ASSERT_EQ(t.sizes(), (std::vector<int64_t>{3, H, W}));
  EXPECT_EQ(t.scalar_type(), torch::kFloat32);
  EXPECT_TRUE(t.is_contiguous());
  for (int c = 0; c < 3; ++c)
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x)
        ASSERT_EQ(t[c][y][x].item<float>(), static_cast<float>(im.at(x, y, c)) / 255.0f) << c << " " << y << " " << x;
}

TEST(KeyframeStore, HostUploadCopiesTheCallersBuffer) {
  // toDeviceAsync (the keyframe images', map points' and poses' way to the device) must not alias its input,
  // which is often a view of a message's buffer: on the CPU it copies, as the staging copy does on CUDA.
  std::vector<float> buf{1.f, 2.f, 3.f, 4.f, 5.f, 6.f};
  const torch::Tensor view = torch::from_blob(buf.data(), {2, 3}, torch::kFloat32);
  const torch::Tensor t = toDeviceAsync(view, torch::kCPU);
  ASSERT_TRUE(torch::equal(t, view));
  EXPECT_NE(t.data_ptr(), view.data_ptr());
  buf[4] = -1.f;
  EXPECT_EQ(t[1][1].item<float>(), 5.f);
}

TEST(KeyframeStore, TrainingResolutionAndDepthDownsamplingIgnoreInvalid) {
  KeyframeScheduleOptions o;
  o.pyramid_enabled = false;
  KeyframeStore store(o, 0.5, torch::kCPU, 0);
  KeyframeMessage m = makeKeyframe(0, 32, 24);
  // Block (0,0) of the 2x2 downsampling: depths 1, 0 (invalid), 3, 0 -> mean of the valid ones = 2.
  m.depth.at(0, 0) = 1.0f;
  m.depth.at(1, 0) = 0.0f;
  m.depth.at(0, 1) = 3.0f;
  m.depth.at(1, 1) = 0.0f;
  // Block (1,0) fully invalid -> 0.
  for (int y = 0; y < 2; ++y)
    for (int x = 2; x < 4; ++x) m.depth.at(x, y) = 0.0f;
  m.rgb.at(0, 0, 0) = 255;  // red channel of block (0,0): (255 + 3 * 100) / 4
  const MapperKeyframe& kf = store.add(m, 0);
  EXPECT_EQ(kf.intrinsics.width, 16);
  EXPECT_EQ(kf.intrinsics.height, 12);
  EXPECT_NEAR(kf.intrinsics.fx, 15.0, 1e-12);
  EXPECT_FLOAT_EQ(kf.depth[0][0].item<float>(), 2.0f);
  EXPECT_FLOAT_EQ(kf.depth[0][1].item<float>(), 0.0f);
  EXPECT_FLOAT_EQ(kf.depth[5][5].item<float>(), 1.5f);
  EXPECT_NEAR(kf.image[0][0][0].item<float>(), (255.0 + 300.0) / 4.0 / 255.0, 1e-6);
}

TEST(KeyframeStore, RejectsBadKeyframesNamingIdAndField) {
  KeyframeStore store(KeyframeScheduleOptions{}, 1.0, torch::kCPU, 0);
  auto expectError = [&](KeyframeMessage m, const std::string& field) {
    try {
      store.add(m, 0);
      ADD_FAILURE() << "accepted a bad keyframe (" << field << ")";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("keyframe 7"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  KeyframeMessage m = makeKeyframe(7);
  m.depth = ImageF(10, 10, 1, 1.0f);
  expectError(m, "depth size");
  m = makeKeyframe(7);
  m.rgb = ImageRGB8(32, 24, 1);
  expectError(m, "rgb.channels");
  m = makeKeyframe(7);
  m.intrinsics.fx = std::numeric_limits<double>::quiet_NaN();
  expectError(m, "fx");
  m = makeKeyframe(7);
  m.T_cam_world.translation().x() = std::numeric_limits<double>::infinity();
  expectError(m, "T_cam_world");
  store.add(makeKeyframe(7), 0);
  expectError(makeKeyframe(7), "already");
}

TEST(TrainingSchedule, SwitchesFollowTheIterationCounter) {
  GaussianMapperOptions o;
  o.densification.densify_from_iter = 500;
  o.densification.densify_until_iter = 15000;
  o.densification.prune_big_point_after_iter = 3000;
  o.densification.opacity_reset_interval = 3000;
  o.error_guided.enabled = true;
  o.training.budget = IterationBudget::kFixedPerKeyframe;
  o.training.iterations_per_keyframe = 100;
  const TrainingSchedule s(o);
  EXPECT_EQ(s.shDegree(1), 0);
  EXPECT_EQ(s.shDegree(999), 0);
  EXPECT_EQ(s.shDegree(1000), 1);
  EXPECT_EQ(s.shDegree(2500), 2);
  EXPECT_EQ(s.shDegree(99999), 3);
  EXPECT_FALSE(s.densify(500));   // strictly after densify_from_iter
  EXPECT_TRUE(s.densify(600));
  EXPECT_FALSE(s.densify(650));
  EXPECT_FALSE(s.densify(15000));
  // With prune_big_point_after_iter inside the densification window (3DGS's 3000; Photo-SLAM's 30000 never
  // is), big-point pruning runs after it: both the world-size and the screen-size rule, gated the same way;
  // max_screen_size 0 turns the screen-size rule off.
  EXPECT_FALSE(s.densityControl(3000).max_world_size_factor > 0);
  EXPECT_TRUE(s.densityControl(3100).max_world_size_factor > 0);
  EXPECT_FALSE(s.densityControl(3000).max_screen_size > 0);
  EXPECT_DOUBLE_EQ(s.densityControl(3100).max_screen_size, 20.0);  // the default, Photo-SLAM's size_threshold
  GaussianMapperOptions o_off = o;
  o_off.densification.max_screen_size = 0;
  const TrainingSchedule s_off(o_off);
  EXPECT_FALSE(s_off.densityControl(3100).max_screen_size > 0);
  EXPECT_TRUE(s_off.densityControl(3100).max_world_size_factor > 0);
  EXPECT_TRUE(s.resetOpacity(3000));
  EXPECT_FALSE(s.resetOpacity(3001));
  EXPECT_TRUE(s.errorGuided(200));
  EXPECT_FALSE(s.errorGuided(250));
  EXPECT_EQ(s.budget(7), 700);
  EXPECT_EQ(s.positionLrStep(5), 5);
  EXPECT_EQ(s.positionLrStep(500), 24);
  o.densification.transmittance_preserving = true;
  EXPECT_TRUE(TrainingSchedule(o).densityControl(1).tpd);
}

TEST(KeyframeStore, UndistortionMaskFollowsTheTrainingResolutionAndPyramid) {
  KeyframeScheduleOptions o;
  o.pyramid_enabled = true;
  o.pyramid_num_sub_levels = 2;
  KeyframeStore store(o, 0.5, torch::kCPU, 1);
  KeyframeMessage m;
  m.id = 3;
  m.intrinsics.width = 64;
  m.intrinsics.height = 48;
  m.intrinsics.fx = m.intrinsics.fy = 50;
  m.intrinsics.cx = 31.5;
  m.intrinsics.cy = 23.5;
  m.rgb = ImageRGB8(64, 48, 3, 100);
  m.depth = ImageF(64, 48, 1, 1.0f);
  m.undistortion_mask = Image<uint8_t>(64, 48, 1, 255);
  for (int v = 0; v < 48; ++v) m.undistortion_mask.at(0, v) = m.undistortion_mask.at(1, v) = 0;  // 2-px border
  const MapperKeyframe& kf = store.add(m, 0);
  ASSERT_TRUE(kf.mask.defined());
  EXPECT_EQ(kf.mask.size(0), 1);
  EXPECT_EQ(kf.mask.size(1), 24);
  EXPECT_EQ(kf.mask.size(2), 32);
  // At half resolution the 2-px border is training column 0 (fully masked); column 1 is fully inside.
  EXPECT_FLOAT_EQ(kf.mask[0][5][0].item<float>(), 0.0f);
  EXPECT_FLOAT_EQ(kf.mask[0][5][1].item<float>(), 1.0f);
  ASSERT_EQ(kf.pyramid_masks.size(), 2u);
  for (size_t l = 0; l < 2; ++l) {
    EXPECT_EQ(kf.pyramid_masks[l].size(0), 1);
    EXPECT_EQ(kf.pyramid_masks[l].size(1), kf.pyramid_images[l].size(1));
    EXPECT_EQ(kf.pyramid_masks[l].size(2), kf.pyramid_images[l].size(2));
  }
  EXPECT_TRUE(KeyframeStore::fullView(kf).mask.defined());
  // Without a mask (no distortion) the views carry none.
  m.id = 4;
  m.undistortion_mask = Image<uint8_t>();
  EXPECT_FALSE(KeyframeStore::fullView(store.add(m, 0)).mask.defined());
}
