#include "gaussian_mapper/density_control.h"

#include <ATen/CPUGeneratorImpl.h>

#include <cmath>
#include <string>

#include "core/error.h"
#include "gaussian_mapper/torch_utils.h"

namespace geogs::mapper {

void DensityControlOptions::Check() const {
  const char* s = "DensityControlOptions";
  GEOGS_CHECK_OPTION(s, *this, grad_threshold, std::isfinite(grad_threshold) && grad_threshold > 0.0, "> 0 and finite");
  GEOGS_CHECK_OPTION(s, *this, percent_dense, percent_dense > 0.0 && percent_dense <= 1.0, "in (0, 1]");
  GEOGS_CHECK_OPTION(s, *this, min_opacity, min_opacity >= 0.0 && min_opacity < 1.0, "in [0, 1)");
  GEOGS_CHECK_OPTION(s, *this, max_screen_size, std::isfinite(max_screen_size) && max_screen_size >= 0.0, ">= 0 and finite (0 = off)");
  GEOGS_CHECK_OPTION(s, *this, max_world_size_factor, std::isfinite(max_world_size_factor) && max_world_size_factor >= 0.0,
                     ">= 0 and finite (0 = off)");
  GEOGS_CHECK_OPTION(s, *this, split_count, split_count >= 2, ">= 2");
}

torch::Tensor transmittancePreservingLogit(const torch::Tensor& logit) {
  // alpha = sigmoid(l), 1 - alpha = sigmoid(-l). With h = log sqrt(1 - alpha) = 0.5 logsigmoid(-l):
  //   alpha_hat = 1 - e^h = -expm1(h),  logit(alpha_hat) = log(-expm1(h)) - h.
  // Finite for every finite l: large l gives ~ l/2 - log 1 = l/2; very negative l underflows
  // -expm1(h) to 0, so it is floored at the smallest normal float (logit ~ -87, alpha ~ 1e-38).
  const torch::Tensor h = 0.5 * torch::log_sigmoid(-logit);
  return torch::log(torch::clamp_min(-torch::expm1(h), 1.17549435e-38)) - h;
}

torch::Tensor transmittancePreservingOpacity(const torch::Tensor& alpha) {
  // Paper Eq. (opacity_correction): (1 - a_hat)^2 = 1 - a  =>  a_hat = 1 - sqrt(1 - a).
  return 1.0 - torch::sqrt(1.0 - alpha);
}

namespace {

void checkExtent(double scene_extent, const char* where) {
  if (!std::isfinite(scene_extent) || scene_extent <= 0.0)
    throwInputError(where, "scene_extent", scene_extent, "must be > 0 and finite");
}

// Rotation matrices (M,3,3) of quaternions (M,4) w x y z (normalised here), standard formula.
torch::Tensor quaternionToRotation(const torch::Tensor& q_in) {
  const torch::Tensor q = q_in / q_in.norm(2, {1}, true);
  const torch::Tensor w = q.select(1, 0), x = q.select(1, 1), y = q.select(1, 2), z = q.select(1, 3);
  const torch::Tensor r0 = torch::stack({1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)}, 1);
  const torch::Tensor r1 = torch::stack({2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)}, 1);
  const torch::Tensor r2 = torch::stack({2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}, 1);
  return torch::stack({r0, r1, r2}, 1);
}

// The prune test of 3DGS on given values: opacity (M) < min_opacity, or (when on) max screen radius (M) >
// max_screen_size, or max world scale (M) > factor * extent. An undefined `max_radii` skips the screen test
// (rows that have not been rendered since they were made: their radii are 0).
torch::Tensor pruneTest(const torch::Tensor& opacity, const torch::Tensor& max_radii, const torch::Tensor& max_scale,
                        const DensityControlOptions& o, double scene_extent) {
  torch::Tensor mask = opacity < o.min_opacity;
  if (o.max_screen_size > 0.0 && max_radii.defined()) mask = torch::logical_or(mask, max_radii > o.max_screen_size);
  if (o.max_world_size_factor > 0.0) mask = torch::logical_or(mask, max_scale > o.max_world_size_factor * scene_extent);
  return mask;
}

// Row indices of the `count` true entries of a bool vector, ascending, without reading anything back: the
// i-th true entry is where the running count of trues first reaches i + 1.
torch::Tensor indicesOfTrue(const torch::Tensor& mask, int64_t count) {
  const torch::Tensor running = torch::cumsum(mask.to(torch::kInt64), 0);
  return torch::searchsorted(running, torch::arange(1, count + 1, running.options()));
}

GaussianTensors concatRows(const GaussianTensors& a, const GaussianTensors& b) {
  GaussianTensors r;
  r.means = torch::cat({a.means, b.means}, 0);
  r.features_dc = torch::cat({a.features_dc, b.features_dc}, 0);
  r.features_rest = torch::cat({a.features_rest, b.features_rest}, 0);
  r.log_scales = torch::cat({a.log_scales, b.log_scales}, 0);
  r.rotations = torch::cat({a.rotations, b.rotations}, 0);
  r.opacity_logits = torch::cat({a.opacity_logits, b.opacity_logits}, 0);
  r.keyframe_ids = torch::cat({a.keyframe_ids, b.keyframe_ids}, 0);
  return r;
}

}  // namespace

int64_t prune(GaussianModel& model, Adam* adam, const DensityControlOptions& options, double scene_extent) {
  options.Check();
  checkExtent(scene_extent, "prune");
  const int64_t n = model.size();
  if (n == 0) return 0;
  torch::Tensor keep;
  {
    torch::NoGradGuard no_grad;
    keep = torch::logical_not(pruneTest(model.opacities().view({-1}), model.maxRadii2D(),
                                        std::get<0>(model.scales().max(1)), options, scene_extent));
  }
  const torch::Tensor kept = maskToIndices(keep);  // the one host read
  const int64_t removed = n - kept.size(0);
  if (removed > 0) model.gatherAndAppend(kept, nullptr, adam);
  return removed;
}

DensifySummary densifyAndPrune(GaussianModel& model, Adam* adam, const DensityControlOptions& o, double scene_extent,
                               int64_t generator_seed, StageTimer* timer) {
  o.Check();
  checkExtent(scene_extent, "densifyAndPrune");
  DensifySummary sum;
  const int64_t n = sum.before = model.size();
  if (n == 0) return sum;
  const int64_t k = o.split_count;
  torch::NoGradGuard no_grad;

  // ---- which rows clone, split, and which of the rows that exist afterwards the prune removes ----------
  // Mean view-space gradient norm over the views that saw the Gaussian (0 when never seen).
  torch::Tensor grads = (model.gradAccum() / model.gradDenom()).view({-1});
  grads = torch::where(torch::isnan(grads), torch::zeros_like(grads), grads);
  const torch::Tensor max_scale = std::get<0>(model.scales().max(1));
  const double size_limit = o.percent_dense * scene_extent;
  const torch::Tensor high_grad = grads >= o.grad_threshold;
  const torch::Tensor clone_mask = torch::logical_and(high_grad, max_scale <= size_limit);
  const torch::Tensor split_mask = torch::logical_and(high_grad, max_scale > size_limit);
  // The prune runs on the densified set: originals (clone parents with their TPD opacity, split parents
  // gone), clones (the parent's values, no radii yet) and children (the parent's opacity, scales / 0.8 k,
  // no radii yet). Its test is evaluated here on the parents' rows, so that every count is known at once.
  const torch::Tensor logits = model.opacityLogits();
  const torch::Tensor clone_logits = o.tpd ? transmittancePreservingLogit(logits) : logits;
  const torch::Tensor opacity = torch::sigmoid(logits).view({-1});
  const torch::Tensor clone_opacity = o.tpd ? torch::sigmoid(clone_logits).view({-1}) : opacity;
  const torch::Tensor original_opacity = torch::where(clone_mask, clone_opacity, opacity);
  const torch::Tensor child_max_scale =
      std::get<0>(torch::exp(torch::log(model.scales() / (0.8 * static_cast<double>(k)))).max(1));
  const torch::Tensor keep_original = torch::logical_and(
      torch::logical_not(split_mask),
      torch::logical_not(pruneTest(original_opacity, model.maxRadii2D(), max_scale, o, scene_extent)));
  const torch::Tensor keep_clone =
      torch::logical_and(clone_mask, torch::logical_not(pruneTest(clone_opacity, {}, max_scale, o, scene_extent)));
  const torch::Tensor keep_children =
      torch::logical_and(split_mask, torch::logical_not(pruneTest(opacity, {}, child_max_scale, o, scene_extent)));
  // The one host read of the step: five counts in one copy.
  const torch::Tensor counts = torch::stack({clone_mask.sum(), split_mask.sum(), keep_original.sum(), keep_clone.sum(),
                                             keep_children.sum()})
                                   .to(torch::kCPU);
  const int64_t* c = counts.data_ptr<int64_t>();
  sum.cloned = c[0];
  sum.split = c[1];
  if (timer) timer->lap(MapperStage::kDensifyDecide);

  // ---- clone: duplicate in place (3DGS densify_and_clone) --------------------------------------
  const torch::Tensor clone_idx = indicesOfTrue(clone_mask, sum.cloned);
  if (o.tpd && sum.cloned > 0) {
    // TPD (paper Eq. 11): parent and clone both get alpha_hat = 1 - sqrt(1 - alpha), evaluated in logit space
    // above (clone_logits): sigmoid(l) rounds to exactly 1 in float for l > ~17, and logit(1 - sqrt(1 - 1)) =
    // +inf would poison the map (seen on GPU at full resolution).
    model.assignRows(kOpacityLogits, clone_idx, clone_logits.index_select(0, clone_idx));
  }
  // Only the kept clones are built: one gather of their parents' rows (with TPD, the parent's new opacity).
  const GaussianTensors clones =
      model.rows(clone_idx.index_select(0, indicesOfTrue(keep_clone.index_select(0, clone_idx), c[3])));

  // ---- split: split_count samples from N(mean, Sigma), scales / (0.8 N) (3DGS densify_and_split)
  const torch::Tensor split_idx = indicesOfTrue(split_mask, sum.split);
  GaussianTensors children;
  {
    // Children in blocks of one sample per parent (position j M + i: sample j of parent i); all children of
    // a parent share its prune test. Only the kept ones are built: one gather of their parents' rows.
    const int64_t m = split_idx.size(0);
    const torch::Tensor kept_child = indicesOfTrue(keep_children.index_select(0, split_idx).repeat({k}), k * c[4]);
    children = model.rows(split_idx.repeat({k}).index_select(0, kept_child));  // the parent's values
    const torch::Tensor stds = torch::exp(children.log_scales);                 // (K, 3)
    torch::Tensor unit;  // (k M, 3): drawn for every child, kept or not, so the draw does not depend on the prune
    if (generator_seed >= 0) {
      // Seeded CPU generator, then moved (page-locked, no host sync): identical samples on every device.
      at::Generator gen = at::detail::createCPUGenerator(static_cast<uint64_t>(generator_seed));
      unit = toDeviceAsync(torch::randn({k * m, 3}, gen, torch::TensorOptions().dtype(torch::kFloat64)),
                           stds.device())
                 .to(stds.scalar_type());
    } else {
      unit = torch::randn({k * m, 3}, stds.options());
    }
    const torch::Tensor samples = unit.index_select(0, kept_child) * stds;  // z ~ N(0, diag(s^2)), parent's frame
    const torch::Tensor rots = quaternionToRotation(children.rotations);
    // x = R z + mu ~ N(mu, R S S^T R^T) = N(mu, Sigma)
    children.means = torch::bmm(rots, samples.unsqueeze(-1)).squeeze(-1) + children.means;
    // 0.8 * N: 3DGS's empirical shrink so that N children roughly cover the parent's extent.
    children.log_scales = torch::log(stds / (0.8 * static_cast<double>(k)));
  }

  if (timer) timer->lap(MapperStage::kDensifyBuild);

  // ---- one rebuild: surviving originals (split parents removed), then kept clones, then kept children -----
  const GaussianTensors extra = concatRows(clones, children);
  model.gatherAndAppend(indicesOfTrue(keep_original, c[2]), &extra, adam);
  model.resetDensificationStats();
  sum.after = model.size();
  sum.pruned = (n - sum.split + sum.cloned + k * sum.split) - sum.after;
  return sum;
}

void resetOpacity(GaussianModel& model, Adam* adam, double max_opacity) {
  if (!(max_opacity > 0.0 && max_opacity < 1.0)) throwInputError("resetOpacity", "max_opacity", max_opacity, "must be in (0, 1)");
  torch::NoGradGuard no_grad;
  const torch::Tensor clamped = torch::clamp_max(model.opacities(), max_opacity);
  model.replaceParam(kOpacityLogits, inverseSigmoid(clamped), adam);
}

}  // namespace geogs::mapper
