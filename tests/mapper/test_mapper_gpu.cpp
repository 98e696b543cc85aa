// GPU (ctest label gpu): the mapper loop on CUDA. There the loss values are not read back every iteration
// (a read would wait for the whole iteration): the moving average stays on the device and a log row's
// values arrive through an asynchronous copy. Checked here against the host recurrence over the log.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <vector>

#include "datasets/synthetic_dataset.h"
#include "datasets/synthetic_motion.h"
#include "datasets/synthetic_scene.h"
#include "gaussian_mapper/gaussian_mapper.h"

using namespace geogs;
using namespace geogs::mapper;

namespace {

std::vector<KeyframeMessage> syntheticKeyframes(int frames, int step) {
  SyntheticOptions so;
  so.width = 160;
  so.height = 120;
  so.frames = frames;
  SyntheticRoom room(so.room, so.seed);
  const PinholeIntrinsics K = syntheticIntrinsics(so);
  const std::vector<Eigen::Isometry3d> T_world_cam = generateMotion(so.motion, frames, so.room.size, so.seed);
  std::vector<Eigen::Vector3d> centres;
  for (const auto& T : T_world_cam) centres.push_back(T.translation());
  room.clearAround(centres, so.clearance);
  std::vector<KeyframeMessage> out;
  for (int i = 0; i < frames; i += step) {
    KeyframeMessage m;
    m.id = static_cast<uint64_t>(i);
    m.timestamp = i / 30.0;
    m.T_cam_world = T_world_cam[static_cast<size_t>(i)].inverse();
    m.intrinsics = K;
    ImageF cosi;
    renderView(room, K, T_world_cam[static_cast<size_t>(i)], 1, &m.rgb, &m.depth, &cosi);
    out.push_back(std::move(m));
  }
  return out;
}

}  // namespace

TEST(GaussianMapperGpu, DeferredLossReadsMatchTheHostRecurrence) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device";
  GaussianMapperOptions o;
  o.keyframes.min_num_initial_map_kfs = 1;
  o.training.budget = IterationBudget::kFixedPerKeyframe;
  o.training.iterations_per_keyframe = 40;
  o.training.deterministic = true;
  o.seeding.depth_grid_stride = 4;
  o.output.log_interval = 1;  // every iteration logged: the whole loss sequence is on the host afterwards
  o.output.profile_stages = true;
  GaussianMapper mapper(o, torch::Device(torch::kCUDA, 0));
  for (KeyframeMessage& kf : syntheticKeyframes(30, 10)) {
    mapper.pushKeyframe(std::move(kf));
    mapper.processQueuedMessages();
    mapper.runRemainingBudget();
  }
  const MapperStats s = mapper.stats();
  const std::vector<TrainingLogRow> log = mapper.trainingLog();
  ASSERT_EQ(static_cast<int64_t>(log.size()), s.iterations);
  ASSERT_GT(s.iterations, 100);
  double ema = 0;
  for (size_t i = 0; i < log.size(); ++i) {
    ASSERT_TRUE(std::isfinite(log[i].loss) && log[i].loss > 0) << i;
    ASSERT_TRUE(std::isfinite(log[i].l1) && log[i].l1 > 0) << i;
    ema = i == 0 ? log[i].loss : 0.4 * log[i].loss + 0.6 * ema;  // Photo-SLAM's moving average
  }
  EXPECT_EQ(log.back().loss, s.last_loss);  // the same double, read by two paths
  // The device keeps the average as a float32 lerp (one launch per iteration): the recurrence is contractive
  // (factor 0.6), so its rounding stays at a few float ulps of the value.
  EXPECT_NEAR(s.ema_loss, ema, 1e-6 * ema);
  EXPECT_LT(log.back().loss, log.front().loss);  // it trained
  EXPECT_EQ(s.profile.calls[static_cast<size_t>(MapperStage::kForward)], s.iterations);
  std::printf("CUDA profile (%lld iterations): %s\n", static_cast<long long>(s.iterations), s.profile.toJson().c_str());
}
