// GPU (ctest label gpu): the mapper loop on CUDA. There the loss values are not read back every iteration
// (a read would wait for the whole iteration): the moving average stays on the device and a log row's
// values arrive through an asynchronous copy. Checked here against the host recurrence over the log.
// Also ED's step (working view, residual, candidates, the residual-weighted draw, back-projection) on CUDA
// against the CPU.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <vector>

#include "datasets/synthetic_dataset.h"
#include "datasets/synthetic_motion.h"
#include "datasets/synthetic_scene.h"
#include "gaussian_mapper/error_guided_densification.h"
#include "gaussian_mapper/gaussian_mapper.h"
#include "gaussian_mapper/keyframe_store.h"
#include "gaussian_mapper/warm_up.h"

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

// The profile's per-stage host-sync counts are the code's own: a training iteration syncs once, in the
// forward (the rasterizer reads its pair count), the other training stages never, and a density-control step
// once (its new count). The timer's boundary synchronisations must not leak into any stage.
TEST(GaussianMapperGpu, ProfileCountsOneHostSyncPerTrainingIteration) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device";
  GaussianMapperOptions o;
  o.keyframes.min_num_initial_map_kfs = 1;
  o.training.budget = IterationBudget::kFixedPerKeyframe;
  o.training.iterations_per_keyframe = 60;
  o.training.deterministic = false;  // the real runs' path (deterministic splits draw on the host: one upload)
  o.seeding.depth_grid_stride = 4;
  o.densification.densify_from_iter = 20;
  o.densification.densification_interval = 50;
  o.output.profile_stages = true;
  GaussianMapper mapper(o, torch::Device(torch::kCUDA, 0));
  for (KeyframeMessage& kf : syntheticKeyframes(60, 8)) {
    mapper.pushKeyframe(std::move(kf));
    mapper.processQueuedMessages();
    mapper.runRemainingBudget();
  }
  const MapperStats s = mapper.stats();
  std::printf("CUDA profile (%lld iterations): %s\n", static_cast<long long>(s.iterations), s.profile.toJson().c_str());
  if (!s.profile.host_syncs_counted) GTEST_SKIP() << "this libtorch build has no sync accounting";
  auto syncs = [&](MapperStage st) { return s.profile.host_syncs[static_cast<size_t>(st)]; };
  auto calls = [&](MapperStage st) { return s.profile.calls[static_cast<size_t>(st)]; };
  ASSERT_GE(s.iterations, 400);  // 8 keyframes x 60
  EXPECT_EQ(calls(MapperStage::kForward), s.iterations);
  EXPECT_EQ(syncs(MapperStage::kForward), s.iterations);
  for (MapperStage st : {MapperStage::kPick, MapperStage::kSchedule, MapperStage::kLoss, MapperStage::kBackward,
                         MapperStage::kDensityStats, MapperStage::kOptimizer})
    EXPECT_EQ(syncs(st), 0) << toString(st);
  ASSERT_GT(calls(MapperStage::kDensifyDecide), 0);
  EXPECT_EQ(syncs(MapperStage::kDensifyDecide), calls(MapperStage::kDensifyDecide));
  EXPECT_EQ(syncs(MapperStage::kDensifyBuild), 0);
  EXPECT_EQ(syncs(MapperStage::kDensifyRebuild), 0);
}

// On CUDA the threaded mapper warms up before its first message (training.cuda_warm_up), through every
// structural path, and says how long it took; switched off, it does not.
TEST(GaussianMapperGpu, ThreadedMapperWarmsUpThroughEveryStructuralPath) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device";
  GaussianMapperOptions o;
  o.error_guided.enabled = true;
  o.densification.transmittance_preserving = true;
  o.seeding.scale_rule = ScaleInitRule::kCameraAware;
  const WarmUpSummary w = warmUpMapperKernels(o, torch::Device(torch::kCUDA, 0));
  ASSERT_EQ(w.passes.size(), 2u);
  for (const MapperStats& p : w.passes) {
    EXPECT_EQ(p.iterations, 18);
    EXPECT_EQ(p.densify_steps, 3);
    EXPECT_GT(p.ed_steps, 0);
  }
  EXPECT_GT(w.passes[0].cloned, 0);
  EXPECT_GT(w.passes[1].split, 0);
  std::printf("warm-up on CUDA: %.3f s, %lld + %lld Gaussians\n", w.seconds,
              static_cast<long long>(w.passes[0].gaussians), static_cast<long long>(w.passes[1].gaussians));
  for (bool on : {true, false}) {
    GaussianMapperOptions t;
    t.training.cuda_warm_up = on;
    GaussianMapper mapper(t, torch::Device(torch::kCUDA, 0));
    mapper.start();
    mapper.finish();
    if (on) {
      EXPECT_GT(mapper.stats().warm_up_seconds, 0.0);
    } else {
      EXPECT_EQ(mapper.stats().warm_up_seconds, 0.0);
    }
  }
}

TEST(GaussianMapperGpu, ErrorGuidedStepOnCudaMatchesCpu) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device";
  // A generated room view (160x120, exact depth) and a "render" of it that is washed out everywhere and
  // black in one block (a hole in the map): ED on the view box-downsampled by 2 (max_focal_px = f / 2).
  const KeyframeMessage kf = std::move(syntheticKeyframes(1, 1).front());
  const torch::Tensor target = rgbToTensor(kf.rgb, torch::kCPU), depth = depthToTensor(kf.depth, torch::kCPU);
  torch::Tensor rendered = 0.6 * target + 0.2;
  rendered.narrow(1, 30, 40).narrow(2, 50, 60).zero_();
  ErrorGuidedDensificationOptions o;
  o.enabled = true;
  o.max_focal_px = 0.25 * (kf.intrinsics.fx + kf.intrinsics.fy);
  const SeedingOptions seeding;
  const torch::Device cuda(torch::kCUDA, 0);
  const EdView vc = edWorkingView(target, depth, torch::Tensor(), kf.intrinsics, o.max_focal_px);
  const EdView vg = edWorkingView(target.to(cuda), depth.to(cuda), torch::Tensor(), kf.intrinsics, o.max_focal_px);
  ASSERT_EQ(vc.factor, 2);
  ASSERT_EQ(vg.factor, 2);
  EXPECT_TRUE(torch::allclose(vc.image, vg.image.cpu(), 0, 1e-6));
  EXPECT_TRUE(torch::allclose(vc.depth, vg.depth.cpu(), 0, 1e-6));
  const torch::Tensor rc = edWorkingView(rendered, depth, torch::Tensor(), kf.intrinsics, o.max_focal_px).image;
  const torch::Tensor rg = edWorkingView(rendered.to(cuda), depth.to(cuda), torch::Tensor(), kf.intrinsics, o.max_focal_px).image;
  // Residual and candidate set: the same float operations on both devices.
  const torch::Tensor ec = edResidualMap(rc, vc.image, o.residual_norm), eg = edResidualMap(rg, vg.image, o.residual_norm);
  EXPECT_TRUE(torch::allclose(ec, eg.cpu(), 0, 1e-6));
  const torch::Tensor cc = edCandidateMask(ec, vc.depth, o, seeding.min_depth, seeding.max_depth);
  const torch::Tensor cg = edCandidateMask(eg, vg.depth, o, seeding.min_depth, seeding.max_depth);
  const int64_t candidates = cc.sum().item<int64_t>();
  EXPECT_GT(candidates, 1000);  // most of the washed-out view, all of the hole
  EXPECT_EQ((cc != cg.cpu()).sum().item<int64_t>(), 0);
  // The draw: each device's generator draws its own pixels, so compare what they must share: N distinct
  // candidate pixels, and a residual-weighted sample (their mean residual, within 5 standard errors).
  const torch::Tensor uc = edSamplePixels(ec, cc, o, 7), ug = edSamplePixels(eg, cg, o, 7);
  ASSERT_TRUE(ug.is_cuda());
  const int64_t n = edSampleCount(candidates, o);
  ASSERT_EQ(uc.size(0), n);
  ASSERT_EQ(ug.size(0), n);
  const torch::Tensor ugc = ug.cpu();
  const int64_t w = ec.size(1);
  const torch::Tensor flat = ugc.select(1, 1) * w + ugc.select(1, 0);
  const torch::Tensor sorted = std::get<0>(torch::sort(flat));
  EXPECT_TRUE((sorted.slice(0, 1) != sorted.slice(0, 0, n - 1)).all().item<bool>());  // distinct
  EXPECT_TRUE(cc.reshape({-1}).index_select(0, flat).all().item<bool>());
  auto meanResidual = [&](const torch::Tensor& uv) {
    return ec.index({uv.select(1, 1), uv.select(1, 0)}).to(torch::kFloat64);
  };
  const torch::Tensor mc = meanResidual(uc), mg = meanResidual(ugc);
  const double se = std::sqrt((mc.var().item<double>() + mg.var().item<double>()) / static_cast<double>(n));
  EXPECT_LT(std::abs(mc.mean().item<double>() - mg.mean().item<double>()), 5 * se);
  // ... and weighted: the drawn pixels' mean residual is above the candidates' plain mean.
  EXPECT_GT(mg.mean().item<double>(), ec.index({cc}).to(torch::kFloat64).mean().item<double>());
  // Back-projection at the same pixels: the same seeds to float rounding.
  const Eigen::Isometry3d T_world_cam = kf.T_cam_world.inverse();
  const GaussianSeeds sc = seedsFromDepthAtPixels(vc.depth, vc.image, uc, vc.intrinsics, T_world_cam, 3, seeding);
  const GaussianSeeds sg = seedsFromDepthAtPixels(vg.depth, vg.image, uc.to(cuda), vg.intrinsics, T_world_cam, 3, seeding);
  ASSERT_EQ(sc.size(), n);
  ASSERT_EQ(sg.size(), n);
  EXPECT_TRUE(torch::allclose(sc.points_in_world, sg.points_in_world.cpu(), 1e-5, 1e-5));
  EXPECT_TRUE(torch::allclose(sc.colors, sg.colors.cpu(), 0, 1e-6));
  EXPECT_TRUE(torch::allclose(sc.depths, sg.depths.cpu(), 0, 1e-6));
}
