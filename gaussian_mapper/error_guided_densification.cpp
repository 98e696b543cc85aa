#include "gaussian_mapper/error_guided_densification.h"

#include <ATen/CPUGeneratorImpl.h>

#include <cmath>
#include <limits>

#include "core/error.h"
#include "gaussian_mapper/keyframe_store.h"
#include "gaussian_mapper/torch_utils.h"

#ifdef GEOGS_MAPPER_CUDA
#include <ATen/cuda/CUDAGeneratorImpl.h>
#endif

namespace geogs::mapper {

namespace {
constexpr const char* kWhere = "errorGuidedDensification";
}

at::Generator makeSeededGenerator(const torch::Device& device, uint64_t seed) {
  if (device.is_cpu()) return at::detail::createCPUGenerator(seed);
#ifdef GEOGS_MAPPER_CUDA
  if (device.is_cuda()) {
    at::Generator gen = at::cuda::detail::createCUDAGenerator(device.index() < 0 ? 0 : device.index());
    gen.set_current_seed(seed);
    return gen;
  }
#endif
  throwInputError(kWhere, "device", device.str(), "must be CPU or CUDA (in a CUDA build)");
}

int edDownsampleFactor(const PinholeIntrinsics& intrinsics, double max_focal_px) {
  if (max_focal_px <= 0) return 1;
  const double f = 0.5 * (intrinsics.fx + intrinsics.fy);
  // The smallest k with f / k <= max_focal_px; the tolerance keeps an exact ratio (f = 4 x max) at k = 4.
  return std::max(1, static_cast<int>(std::ceil(f / max_focal_px - 1e-9)));
}

EdView edWorkingView(const torch::Tensor& image, const torch::Tensor& depth, const torch::Tensor& mask,
                     const PinholeIntrinsics& intrinsics, double max_focal_px) {
  checkShape(image, {3, intrinsics.height, intrinsics.width}, kWhere, "image");
  checkShape(depth, {intrinsics.height, intrinsics.width}, kWhere, "depth");
  EdView v;
  v.factor = edDownsampleFactor(intrinsics, max_focal_px);
  if (v.factor >= intrinsics.width || v.factor >= intrinsics.height)
    throwInputError(kWhere, "error_guided.max_focal_px", max_focal_px,
                    "leaves fewer than 2 x 2 pixels for ED at a training size of " + std::to_string(intrinsics.width) +
                        "x" + std::to_string(intrinsics.height));
  if (v.factor == 1) {  // the training view itself (scaled(1) could move cx, cy in the last bit)
    v.image = image;
    v.depth = depth;
    v.mask = mask;
    v.intrinsics = intrinsics;
    return v;
  }
  v.image = downsampleImage(image, v.factor);
  v.depth = downsampleDepth(depth, v.factor);
  if (mask.defined()) v.mask = downsampleImage(mask, v.factor);
  v.intrinsics = downsampleIntrinsics(intrinsics, v.factor);
  return v;
}

torch::Tensor edResidualMap(const torch::Tensor& rendered, const torch::Tensor& target, EdResidualNorm norm) {
  checkShape(rendered, {3, -1, -1}, kWhere, "rendered");
  checkShape(target, {3, rendered.size(1), rendered.size(2)}, kWhere, "target");
  const torch::Tensor abs_diff = (rendered - target).abs();
  // e = ||I_hat - I||_1 over R, G, B (paper), or its mean over the channels.
  return norm == EdResidualNorm::kL1 ? abs_diff.sum(0) : abs_diff.mean(0);
}

torch::Tensor edDepthEdgeScore(const torch::Tensor& depth) {
  using torch::indexing::Slice;
  checkShape(depth, {-1, -1}, kWhere, "depth");
  const torch::Tensor valid = torch::isfinite(depth) & (depth > 0);
  const float inf = std::numeric_limits<float>::infinity();
  torch::Tensor gx = torch::zeros_like(depth);
  torch::Tensor gy = torch::zeros_like(depth);
  if (depth.size(1) > 1) {
    const torch::Tensor right = depth.index({Slice(), Slice(1, torch::indexing::None)});
    const torch::Tensor here = depth.index({Slice(), Slice(0, -1)});
    const torch::Tensor ok = valid.index({Slice(), Slice(1, torch::indexing::None)});
    gx.index_put_({Slice(), Slice(0, -1)}, torch::where(ok, (right - here).abs(), torch::full_like(here, inf)));
  }
  if (depth.size(0) > 1) {
    const torch::Tensor down = depth.index({Slice(1, torch::indexing::None), Slice()});
    const torch::Tensor here = depth.index({Slice(0, -1), Slice()});
    const torch::Tensor ok = valid.index({Slice(1, torch::indexing::None), Slice()});
    gy.index_put_({Slice(0, -1), Slice()}, torch::where(ok, (down - here).abs(), torch::full_like(here, inf)));
  }
  return torch::maximum(gx, gy);
}

torch::Tensor edCandidateMask(const torch::Tensor& residual, const torch::Tensor& depth,
                              const ErrorGuidedDensificationOptions& options, double min_depth, double max_depth) {
  checkShape(depth, {residual.size(0), residual.size(1)}, kWhere, "depth");
  const torch::Tensor valid = torch::isfinite(depth) & (depth > min_depth) & (depth < max_depth);
  const torch::Tensor g = edDepthEdgeScore(depth);
  return (residual > options.residual_threshold) & valid & (g < options.depth_edge_threshold);
}

int64_t edSampleCount(int64_t num_candidates, const ErrorGuidedDensificationOptions& options) {
  if (num_candidates <= 0) return 0;
  const auto n = static_cast<int64_t>(std::ceil(options.sample_fraction * static_cast<double>(num_candidates)));
  const int64_t drawn = std::min(n, num_candidates);
  return options.max_spawn_per_step > 0 ? std::min<int64_t>(drawn, options.max_spawn_per_step) : drawn;
}

torch::Tensor edSamplePixels(const torch::Tensor& residual, const torch::Tensor& candidates,
                             const ErrorGuidedDensificationOptions& options, uint64_t seed) {
  checkShape(candidates, {residual.size(0), residual.size(1)}, kWhere, "candidates");
  return edSamplePixels(residual, candidates, options, seed, candidates.sum().item<int64_t>());  // the host read: sizes N
}


torch::Tensor edSamplePixels(const torch::Tensor& residual, const torch::Tensor& candidates,
                             const ErrorGuidedDensificationOptions& options, uint64_t seed, int64_t count) {
  options.Check();
  checkShape(candidates, {residual.size(0), residual.size(1)}, kWhere, "candidates");
  const int64_t W = residual.size(1);
  const torch::Tensor weights = torch::where(candidates, residual, torch::zeros_like(residual)).reshape({-1});
  const int64_t n = edSampleCount(count, options);
  auto long_opts = torch::TensorOptions().dtype(torch::kInt64).device(residual.device());
  if (n == 0) return torch::empty({0, 2}, long_opts);
  // pi(u,v) ∝ e(u,v) on V (weights are 0 off V, and e > tau >= 0 on V). Without replacement: N distinct pixels,
  // by the exponential race (the N largest w / Exp(1), Efraimidis-Spirakis), which is what torch::multinomial
  // does without replacement, less its validity checks: each reads the device (two syncs on CUDA), and these
  // weights are finite and >= 0 by construction. Same draws as torch::multinomial for the same generator.
  const torch::Tensor w = weights.to(torch::kFloat32);
  const torch::Tensor race = w / torch::empty_like(w).exponential_(1.0, makeSeededGenerator(residual.device(), seed));
  const torch::Tensor idx = std::get<1>(torch::topk(race, n));
  return torch::stack({idx.remainder(W), idx.div(W, "floor")}, 1);
}

EdStepResult errorGuidedSeeds(const torch::Tensor& rendered, const torch::Tensor& target, const torch::Tensor& depth,
                              const PinholeIntrinsics& intrinsics, const Eigen::Isometry3d& T_world_cam,
                              uint64_t keyframe_id, const ErrorGuidedDensificationOptions& options,
                              const SeedingOptions& seeding, uint64_t seed, StageTimer* timer) {
  torch::NoGradGuard no_grad;
  const torch::Tensor e = edResidualMap(rendered.detach(), target, options.residual_norm);
  const torch::Tensor cand = edCandidateMask(e, depth, options, seeding.min_depth, seeding.max_depth);
  EdStepResult out;
  {
    // |V| and the mean residual in one host read.
    const torch::Tensor both = torch::stack({cand.sum().to(torch::kFloat64), e.mean().to(torch::kFloat64)}).to(torch::kCPU);
    out.num_candidates = static_cast<int64_t>(both[0].item<double>());
    out.mean_residual = both[1].item<double>();
  }
  if (timer) timer->lap(MapperStage::kEdCandidates);
  out.pixels_uv = edSamplePixels(e, cand, options, seed, out.num_candidates);
  const torch::Tensor& uv = out.pixels_uv;
  // Back-project with T_wc (paper Eq. backproject), colour I(u, v); the scale is set by the caller from
  // seeds.depths and seeds.mean_focal (camera-aware rule, paper Eq. cone).
  // The drawn pixels are in V, inside the image with depth valid under the seeding range: no selection.
  out.seeds = seedsAtValidDepthPixels(depth, target, uv, intrinsics, T_world_cam, keyframe_id);
  // The drawn pixels sample the candidate region, not the whole image: that is their spacing.
  setSamplingSpacing(out.seeds, static_cast<double>(out.num_candidates));
  return out;
}

}  // namespace geogs::mapper
