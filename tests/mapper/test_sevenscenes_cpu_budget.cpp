// CPU practicality check: mapping-only on 150 real 640x480 7-Scenes frames with the shipped
// sevenscenes CPU defaults must finish within 15 minutes on 2 cores. A measurement, not a unit test: it is
// DISABLED (ctest does not run it); run it by hand:
//   build/bin/mapper_sevenscenes_tests --gtest_also_run_disabled_tests [--variant=tpd_cs_ed]
// It prints a table and a final JSON line (frames, keyframes, iterations, Gaussians, seconds, PSNR on all
// 150 frames at the training resolution).
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "datasets/sequence.h"
#include "gaussian_mapper/gaussian_mapper.h"
#include "gaussian_mapper/mapper_outputs.h"
#include "system/gt_feeder.h"

using namespace geogs;
using namespace geogs::mapper;

TEST(SevenScenesCpuBudget, DISABLED_MappingOnly150Frames) {
  namespace fs = std::filesystem;
  const fs::path data = fs::path(GEOGS_SHARED_DATA) / "7scenes-redkitchen-0000-0399";
  if (!fs::exists(data)) GTEST_SKIP() << data << " absent";
  const char* variant_env = std::getenv("GEOGS_VARIANT");
  const std::string variant = variant_env ? variant_env : "tpd_cs_ed";
  const fs::path cfg = fs::path(GEOGS_SOURCE_DIR) / "cfg" / "gaussian_mapper" / ("sevenscenes_" + variant + ".yaml");
  const GaussianMapperOptions options = loadGaussianMapperOptions(cfg.string());
  const auto seq = openSequence("sevenscenes", data.string());
  const size_t frames = std::min<size_t>(150, seq->size());

  const auto t0 = std::chrono::steady_clock::now();
  GaussianMapper mapper(options, torch::kCPU);
  mapper.start();
  geogs::system::GtFeederOptions feeder_options;
  feeder_options.seeding = geogs::system::GtSeeding::kGrid;  // the budget was measured with the grid seeds
  geogs::system::GtKeyframeFeeder feeder{feeder_options};
  for (size_t i = 0; i < frames; ++i) {
    const Frame f = seq->frame(i);
    auto kf = feeder.offer(static_cast<int64_t>(i), f.timestamp, *f.T_world_cam, seq->intrinsics(), f.rgb, f.depth);
    if (kf) mapper.pushKeyframe(std::move(*kf));
  }
  mapper.finish();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  // PSNR on every frame (keyframes and the others) at the training resolution.
  const int factor = mapper.keyframeStore().downsampleFactor();
  const PinholeIntrinsics K = downsampleIntrinsics(seq->intrinsics(), factor);
  double psnr_sum = 0;
  for (size_t i = 0; i < frames; ++i) {
    const Frame f = seq->frame(i);
    const ImageRGB8 gt = tensorToRgb8(downsampleImage(rgbToTensor(f.rgb, torch::kCPU), factor));
    psnr_sum += mapper.psnrAt(f.T_world_cam->inverse(), K, gt);
  }
  const MapperStats s = mapper.stats();
  if (const char* out = std::getenv("GEOGS_MAPPER_TEST_OUT")) mapper.save(out);
  std::printf("| variant | frames | keyframes | iterations | Gaussians | seconds | PSNR (dB) |\n");
  std::printf("| %s | %zu | %zu | %lld | %lld | %.1f | %.2f |\n", variant.c_str(), frames, s.keyframes,
              static_cast<long long>(s.iterations), static_cast<long long>(s.gaussians), seconds, psnr_sum / frames);
  std::printf("{\"variant\": \"%s\", \"frames\": %zu, \"keyframes\": %zu, \"iterations\": %lld, \"gaussians\": %lld, "
              "\"seconds\": %.1f, \"psnr\": %.3f, \"peak_rss_bytes\": %lld}\n",
              variant.c_str(), frames, s.keyframes, static_cast<long long>(s.iterations),
              static_cast<long long>(s.gaussians), seconds, psnr_sum / frames,
              static_cast<long long>(s.peak_rss_bytes));
}
