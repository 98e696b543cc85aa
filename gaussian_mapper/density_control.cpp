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

torch::Tensor pruneMask(const GaussianModel& model, const DensityControlOptions& o, double scene_extent) {
  torch::NoGradGuard no_grad;
  torch::Tensor mask = (model.opacities() < o.min_opacity).view({-1});
  if (o.max_screen_size > 0.0) mask = torch::logical_or(mask, model.maxRadii2D() > o.max_screen_size);
  if (o.max_world_size_factor > 0.0) {
    const torch::Tensor max_scale = std::get<0>(model.scales().max(1));
    mask = torch::logical_or(mask, max_scale > o.max_world_size_factor * scene_extent);
  }
  return mask;
}

}  // namespace

int64_t prune(GaussianModel& model, Adam* adam, const DensityControlOptions& options, double scene_extent) {
  options.Check();
  checkExtent(scene_extent, "prune");
  if (model.size() == 0) return 0;
  const torch::Tensor mask = pruneMask(model, options, scene_extent);
  const int64_t n = mask.sum().item<int64_t>();
  if (n > 0) model.remove(mask, adam);
  return n;
}

DensifySummary densifyAndPrune(GaussianModel& model, Adam* adam, const DensityControlOptions& o, double scene_extent,
                               int64_t generator_seed) {
  o.Check();
  checkExtent(scene_extent, "densifyAndPrune");
  DensifySummary sum;
  sum.before = model.size();
  if (model.size() == 0) return sum;

  torch::Tensor grads, max_scale;
  {
    torch::NoGradGuard no_grad;
    // Mean view-space gradient norm over the views that saw the Gaussian (0 when never seen).
    grads = (model.gradAccum() / model.gradDenom()).view({-1});
    grads = torch::where(torch::isnan(grads), torch::zeros_like(grads), grads);
    max_scale = std::get<0>(model.scales().max(1));
  }
  const double size_limit = o.percent_dense * scene_extent;
  const torch::Tensor high_grad = grads >= o.grad_threshold;
  const torch::Tensor clone_mask = torch::logical_and(high_grad, max_scale <= size_limit);
  const torch::Tensor split_mask = torch::logical_and(high_grad, max_scale > size_limit);

  // ---- clone: duplicate in place (3DGS densify_and_clone) --------------------------------------
  const torch::Tensor clone_idx = maskToIndices(clone_mask);
  sum.cloned = clone_idx.size(0);
  if (sum.cloned > 0) {
    GaussianTensors clones = model.rows(clone_idx);
    if (o.tpd) {
      torch::NoGradGuard no_grad;
      // TPD (paper Eq. 11): parent and clone both get alpha_hat = 1 - sqrt(1 - alpha).
      // Evaluated in logit space: sigmoid(l) rounds to exactly 1 in float for l > ~17, and
      // logit(1 - sqrt(1 - 1)) = +inf would poison the map (seen on GPU at full resolution).
      clones.opacity_logits = transmittancePreservingLogit(clones.opacity_logits);
      model.assignRows(kOpacityLogits, clone_idx, clones.opacity_logits);
    }
    model.append(clones, adam);
  }

  // ---- split: split_count samples from N(mean, Sigma), scales / (0.8 N) (3DGS densify_and_split)
  const torch::Tensor split_idx = maskToIndices(split_mask);
  sum.split = split_idx.size(0);
  if (sum.split > 0) {
    const int64_t k = o.split_count;
    GaussianTensors parents = model.rows(split_idx);
    torch::NoGradGuard no_grad;
    const torch::Tensor stds = torch::exp(parents.log_scales).repeat({k, 1});  // (k M, 3)
    torch::Tensor unit;
    if (generator_seed >= 0) {
      // Seeded CPU generator, then moved: identical samples on every device.
      at::Generator gen = at::detail::createCPUGenerator(static_cast<uint64_t>(generator_seed));
      unit = torch::randn({stds.size(0), 3}, gen, torch::TensorOptions().dtype(torch::kFloat64)).to(stds.options());
    } else {
      unit = torch::randn({stds.size(0), 3}, stds.options());
    }
    const torch::Tensor samples = unit * stds;  // z ~ N(0, diag(s^2)) in the Gaussian's frame
    const torch::Tensor rots = quaternionToRotation(parents.rotations).repeat({k, 1, 1});
    GaussianTensors children;
    // x = R z + mu ~ N(mu, R S S^T R^T) = N(mu, Sigma)
    children.means = torch::bmm(rots, samples.unsqueeze(-1)).squeeze(-1) + parents.means.repeat({k, 1});
    // 0.8 * N: 3DGS's empirical shrink so that N children roughly cover the parent's extent.
    children.log_scales = torch::log(stds / (0.8 * static_cast<double>(k)));
    children.rotations = parents.rotations.repeat({k, 1});
    children.features_dc = parents.features_dc.repeat({k, 1, 1});
    children.features_rest = parents.features_rest.repeat({k, 1, 1});
    children.opacity_logits = parents.opacity_logits.repeat({k, 1});
    children.keyframe_ids = parents.keyframe_ids.repeat({k});
    model.append(children, adam);
    // Remove the parents (their indices are unchanged by the appends, which add rows at the end).
    torch::Tensor remove = torch::zeros({model.size()}, torch::TensorOptions().dtype(torch::kBool).device(model.device()));
    remove.index_fill_(0, split_idx, true);
    model.remove(remove, adam);
  }

  // ---- prune (uses the radii recorded before densification, see density_control.h) ------------
  sum.pruned = prune(model, adam, o, scene_extent);
  model.resetDensificationStats();
  sum.after = model.size();
  return sum;
}

void resetOpacity(GaussianModel& model, Adam* adam, double max_opacity) {
  if (!(max_opacity > 0.0 && max_opacity < 1.0)) throwInputError("resetOpacity", "max_opacity", max_opacity, "must be in (0, 1)");
  torch::NoGradGuard no_grad;
  const torch::Tensor clamped = torch::clamp_max(model.opacities(), max_opacity);
  model.replaceParam(kOpacityLogits, inverseSigmoid(clamped), adam);
}

}  // namespace geogs::mapper
