#include "gaussian_mapper/gaussian_model.h"

#include <cmath>
#include <string>

#include "core/error.h"
#include "gaussian_mapper/torch_utils.h"

#if defined(GEOGS_MAPPER_CUDA) && defined(GEOGS_HAVE_CUDA_KERNELS)
#include <c10/cuda/CUDAGuard.h>

#include "cuda_rasterizer/cuda_ops.h"
#define GEOGS_FUSED_STATS 1
#endif

namespace geogs::mapper {

namespace {
// The raw tensors in the order of rasterizeRawGaussians / RawRenderPass (and of RawRenderPass::backward's
// first six gradients).
constexpr std::array<ParamGroup, 6> kRawOrder = {kMeans, kLogScales, kRotations, kOpacityLogits, kFeaturesDc, kFeaturesRest};
constexpr double kPi = 3.14159265358979323846;
}  // namespace

torch::Tensor rgbToSh(const torch::Tensor& rgb) { return (rgb - 0.5) / kShC0; }
torch::Tensor shToRgb(const torch::Tensor& dc) { return dc * kShC0 + 0.5; }
torch::Tensor inverseSigmoid(const torch::Tensor& p) { return torch::log(p / (1.0 - p)); }

const char* paramGroupName(ParamGroup g) {
  switch (g) {
    case kMeans: return "xyz";
    case kFeaturesDc: return "f_dc";
    case kFeaturesRest: return "f_rest";
    case kLogScales: return "scaling";
    case kRotations: return "rotation";
    case kOpacityLogits: return "opacity";
    default: return "?";
  }
}

void GaussianLearningRates::Check() const {
  const char* s = "GaussianLearningRates";
  GEOGS_CHECK_OPTION(s, *this, position_lr_init, std::isfinite(position_lr_init) && position_lr_init > 0.0, "> 0 and finite");
  GEOGS_CHECK_OPTION(s, *this, position_lr_final,
                     std::isfinite(position_lr_final) && position_lr_final > 0.0 && position_lr_final <= position_lr_init,
                     "in (0, position_lr_init]");
  GEOGS_CHECK_OPTION(s, *this, position_lr_delay_mult, position_lr_delay_mult > 0.0 && position_lr_delay_mult <= 1.0, "in (0, 1]");
  GEOGS_CHECK_OPTION(s, *this, position_lr_delay_steps, position_lr_delay_steps >= 0, ">= 0");
  GEOGS_CHECK_OPTION(s, *this, position_lr_max_steps, position_lr_max_steps > 0, "> 0");
  GEOGS_CHECK_OPTION(s, *this, feature_lr, std::isfinite(feature_lr) && feature_lr >= 0.0, ">= 0 and finite");
  GEOGS_CHECK_OPTION(s, *this, feature_rest_divisor, std::isfinite(feature_rest_divisor) && feature_rest_divisor > 0.0, "> 0 and finite");
  GEOGS_CHECK_OPTION(s, *this, opacity_lr, std::isfinite(opacity_lr) && opacity_lr >= 0.0, ">= 0 and finite");
  GEOGS_CHECK_OPTION(s, *this, scaling_lr, std::isfinite(scaling_lr) && scaling_lr >= 0.0, ">= 0 and finite");
  GEOGS_CHECK_OPTION(s, *this, rotation_lr, std::isfinite(rotation_lr) && rotation_lr >= 0.0, ">= 0 and finite");
}

double positionLearningRate(const GaussianLearningRates& rates, int64_t iteration, double scene_extent) {
  const double it = static_cast<double>(std::max<int64_t>(iteration, 0));
  double delay = 1.0;
  if (rates.position_lr_delay_steps > 0) {
    const double u = std::min(1.0, it / static_cast<double>(rates.position_lr_delay_steps));
    delay = rates.position_lr_delay_mult + (1.0 - rates.position_lr_delay_mult) * std::sin(0.5 * kPi * u);
  }
  const double t = std::min(1.0, it / static_cast<double>(rates.position_lr_max_steps));
  const double log_lerp = std::exp(std::log(rates.position_lr_init) * (1.0 - t) + std::log(rates.position_lr_final) * t);
  return delay * log_lerp * scene_extent;
}

GaussianModel::GaussianModel(int max_sh_degree, torch::Device device, torch::Dtype dtype)
    : max_sh_degree_(max_sh_degree), device_(device), dtype_(dtype) {
  if (max_sh_degree < 0 || max_sh_degree > raster::kMaxShDegree)
    throwInputError("GaussianModel", "max_sh_degree", max_sh_degree, "must be in [0, 3]");
  if (dtype != torch::kFloat32 && dtype != torch::kFloat64)
    throwInputError("GaussianModel", "dtype", c10::toString(dtype), "must be float32 or float64");
  clear(nullptr);
}

void GaussianModel::oneUpShDegree() {
  if (active_sh_degree_ < max_sh_degree_) ++active_sh_degree_;
}

void GaussianModel::setActiveShDegree(int degree) {
  if (degree < 0 || degree > max_sh_degree_)
    throwInputError("GaussianModel::setActiveShDegree", "degree", degree,
                    "must be in [0, maxShDegree() = " + std::to_string(max_sh_degree_) + "]");
  active_sh_degree_ = degree;
}

void GaussianModel::setParam(ParamGroup g, torch::Tensor value) {
  params_[g] = value.detach().contiguous().requires_grad_(true);
}

torch::Tensor GaussianModel::scales() const { return torch::exp(params_[kLogScales]); }
torch::Tensor GaussianModel::rotations() const {
  // q / max(|q|, 1e-12): torch F.normalize's guard, so a degenerate zero quaternion gives 0, not NaN.
  return params_[kRotations] / params_[kRotations].norm(2, {1}, true).clamp_min(1e-12);
}
torch::Tensor GaussianModel::opacities() const { return torch::sigmoid(params_[kOpacityLogits]); }
torch::Tensor GaussianModel::shs() const { return torch::cat({params_[kFeaturesDc], params_[kFeaturesRest]}, 1); }

Adam GaussianModel::makeOptimizer(const GaussianLearningRates& rates, double scene_extent, const AdamOptions& options) const {
  rates.Check();
  if (!std::isfinite(scene_extent) || scene_extent <= 0.0)
    throwInputError("GaussianModel::makeOptimizer", "scene_extent", scene_extent, "must be > 0 and finite");
  Adam adam(options);
  const double lrs[kNumParamGroups] = {positionLearningRate(rates, 0, scene_extent), rates.feature_lr,
                                       rates.feature_lr / rates.feature_rest_divisor, rates.scaling_lr,
                                       rates.rotation_lr, rates.opacity_lr};
  for (int g = 0; g < kNumParamGroups; ++g)
    adam.addGroup(paramGroupName(static_cast<ParamGroup>(g)), params_[static_cast<size_t>(g)], lrs[g]);
  return adam;
}

void GaussianModel::updateLearningRate(Adam& adam, const GaussianLearningRates& rates, int64_t iteration,
                                       double scene_extent) {
  adam.setLearningRate(kMeans, positionLearningRate(rates, iteration, scene_extent));
}

void GaussianModel::checkAdam(const Adam* adam, const char* where) const {
  if (!adam) return;
  if (adam->numGroups() != kNumParamGroups)
    throwInputError(where, "adam.numGroups()", adam->numGroups(), "must be 6 (made by GaussianModel::makeOptimizer)");
  for (int g = 0; g < kNumParamGroups; ++g) {
    if (adam->group(g).exp_avg.sizes() != params_[static_cast<size_t>(g)].sizes())
      throwInputError(where, std::string("adam group ") + paramGroupName(static_cast<ParamGroup>(g)) + " shape",
                      shapeString(adam->group(g).exp_avg), "must match the model's " + shapeString(params_[static_cast<size_t>(g)]));
  }
}

void GaussianModel::add(const torch::Tensor& means, const torch::Tensor& rgb, const torch::Tensor& scales_in,
                        const torch::Tensor& opacities_in, const torch::Tensor& keyframe_ids, Adam* adam,
                        InsertCheck check) {
  const std::string where = "GaussianModel::add";
  if (!means.defined()) throwInputError(where, "means", "<undefined>", "must be a (M,3) tensor");
  const int64_t m = means.size(0);
  checkShape(means, {m, 3}, where, "means");
  checkShape(rgb, {m, 3}, where, "rgb");
  checkShape(scales_in, {m, 3}, where, "scales");
  const torch::Tensor op = opacities_in.defined() ? opacities_in.reshape({-1, 1}) : opacities_in;
  checkShape(op, {m, 1}, where, "opacities");
  torch::Tensor kf = keyframe_ids.defined() ? keyframe_ids.reshape({-1}) : keyframe_ids;
  if (kf.defined() && kf.numel() == 1 && m != 1) kf = kf.expand({m});
  checkShape(kf, {m}, where, "keyframe_ids");
  if (m == 0) return;
  const auto opt = torch::TensorOptions().dtype(dtype_).device(device_);
  const torch::Tensor mu = means.detach().to(opt);
  const torch::Tensor col = rgb.detach().to(opt);
  const torch::Tensor sc = scales_in.detach().to(opt);
  const torch::Tensor a = op.detach().to(opt);
  if (check == InsertCheck::kValues) {
    // Every check in one host read (seeding and ED call this once per step): non-finite counts of the four
    // inputs, then the scales <= 0 and the opacities outside (0, 1).
    auto nonFinite = [](const torch::Tensor& t) { return torch::logical_not(torch::isfinite(t)).sum(); };
    const torch::Tensor bad = torch::stack({nonFinite(mu), nonFinite(col), nonFinite(sc), nonFinite(a), (sc <= 0).sum(),
                                            torch::logical_or(a <= 0, a >= 1).sum()})
                                  .to(torch::kCPU);
    const int64_t* b = bad.data_ptr<int64_t>();
    const char* names[] = {"means", "rgb", "scales", "opacities"};
    for (int i = 0; i < 4; ++i)
      if (b[i] > 0)
        throwInputError(where, names[i], std::to_string(b[i]) + " non-finite values", "must contain only finite numbers");
    if (b[4] > 0) throwInputError(where, "scales", "a value <= 0", "must all be > 0 (stored as log)");
    if (b[5] > 0) throwInputError(where, "opacities", "a value outside (0,1)", "must all be in (0, 1) (stored as logit)");
  }
  GaussianTensors rows_in;
  rows_in.means = mu;
  rows_in.features_dc = rgbToSh(col).view({m, 1, 3});
  rows_in.features_rest = torch::zeros({m, shCoeffs() - 1, 3}, opt);
  rows_in.log_scales = torch::log(sc);
  rows_in.rotations = torch::zeros({m, 4}, opt);
  rows_in.rotations.select(1, 0).fill_(1.0);  // identity quaternion (w = 1)
  rows_in.opacity_logits = inverseSigmoid(a);
  rows_in.keyframe_ids = kf.to(torch::TensorOptions().dtype(torch::kInt64).device(device_));
  append(rows_in, adam);
}

void GaussianModel::add(const torch::Tensor& means, const torch::Tensor& rgb, const torch::Tensor& scales_in,
                        const torch::Tensor& opacities_in, int64_t keyframe_id, Adam* adam) {
  const int64_t m = means.defined() ? means.size(0) : 0;
  add(means, rgb, scales_in, opacities_in,
      torch::full({m}, keyframe_id, torch::TensorOptions().dtype(torch::kInt64).device(device_)), adam);
}

void GaussianModel::checkRows(const GaussianTensors& r, const std::string& where) const {
  const int64_t m = r.size();
  const int64_t k = shCoeffs() - 1;
  checkShape(r.means, {m, 3}, where, "means");
  checkShape(r.features_dc, {m, 1, 3}, where, "features_dc");
  checkShape(r.features_rest, {m, k, 3}, where, "features_rest");
  checkShape(r.log_scales, {m, 3}, where, "log_scales");
  checkShape(r.rotations, {m, 4}, where, "rotations");
  checkShape(r.opacity_logits, {m, 1}, where, "opacity_logits");
  checkShape(r.keyframe_ids, {m}, where, "keyframe_ids");
}

void GaussianModel::append(const GaussianTensors& r, Adam* adam) {
  const std::string where = "GaussianModel::append";
  checkAdam(adam, where.c_str());
  const int64_t m = r.size();
  checkRows(r, where);
  if (m == 0) return;
  const auto opt = torch::TensorOptions().dtype(dtype_).device(device_);
  const torch::Tensor extra[kNumParamGroups] = {r.means, r.features_dc, r.features_rest,
                                                 r.log_scales, r.rotations, r.opacity_logits};
  for (int g = 0; g < kNumParamGroups; ++g) {
    const size_t gi = static_cast<size_t>(g);
    setParam(static_cast<ParamGroup>(g), torch::cat({params_[gi].detach(), extra[g].detach().to(opt)}, 0));
    if (adam) adam->appendRows(g, params_[gi]);
  }
  keyframe_ids_ = torch::cat({keyframe_ids_, r.keyframe_ids.to(torch::TensorOptions().dtype(torch::kInt64).device(device_))}, 0);
  grad_accum_ = torch::cat({grad_accum_, torch::zeros({m, 1}, opt)}, 0);
  grad_denom_ = torch::cat({grad_denom_, torch::zeros({m, 1}, opt)}, 0);
  max_radii2d_ = torch::cat({max_radii2d_, torch::zeros({m}, opt)}, 0);
}

void GaussianModel::keep(const torch::Tensor& keep_mask, Adam* adam) {
  const std::string where = "GaussianModel::keep";
  checkShape(keep_mask, {size()}, where, "keep_mask");
  if (keep_mask.scalar_type() != torch::kBool) throwInputError(where, "keep_mask dtype", keep_mask.dtype(), "must be bool");
  // One mask -> index conversion (the one host read) for all tensors, instead of one per masked index.
  gatherAndAppend(maskToIndices(keep_mask.to(device_)), nullptr, adam);
}

void GaussianModel::gatherAndAppend(const torch::Tensor& indices, const GaussianTensors* extra, Adam* adam) {
  const std::string where = "GaussianModel::gatherAndAppend";
  checkAdam(adam, where.c_str());
  if (!indices.defined() || indices.dim() != 1 || indices.scalar_type() != torch::kInt64)
    throwInputError(where, "indices", shapeString(indices), "must be 1-D int64");
  const int64_t m = extra ? extra->size() : 0;
  if (extra) checkRows(*extra, where);
  const torch::Tensor idx = indices.to(device_);
  const auto opt = torch::TensorOptions().dtype(dtype_).device(device_);
  torch::NoGradGuard no_grad;
  auto withExtra = [&](torch::Tensor gathered, const torch::Tensor& rows) {
    return m > 0 ? torch::cat({gathered, rows.detach().to(gathered.options())}, 0) : gathered;
  };
  for (int g = 0; g < kNumParamGroups; ++g) {
    const size_t gi = static_cast<size_t>(g);
    const torch::Tensor* rows = nullptr;
    if (extra) {
      const torch::Tensor* all[kNumParamGroups] = {&extra->means, &extra->features_dc, &extra->features_rest,
                                                   &extra->log_scales, &extra->rotations, &extra->opacity_logits};
      rows = all[g];
    }
    setParam(static_cast<ParamGroup>(g), withExtra(params_[gi].detach().index_select(0, idx), rows ? *rows : torch::Tensor()));
    if (adam) adam->gatherRows(g, idx, params_[gi]);
  }
  keyframe_ids_ = withExtra(keyframe_ids_.index_select(0, idx), extra ? extra->keyframe_ids : torch::Tensor());
  grad_accum_ = withExtra(grad_accum_.index_select(0, idx), torch::zeros({m, 1}, opt));
  grad_denom_ = withExtra(grad_denom_.index_select(0, idx), torch::zeros({m, 1}, opt));
  max_radii2d_ = withExtra(max_radii2d_.index_select(0, idx), torch::zeros({m}, opt));
}

void GaussianModel::remove(const torch::Tensor& remove_mask, Adam* adam) {
  checkShape(remove_mask, {size()}, "GaussianModel::remove", "remove_mask");
  keep(torch::logical_not(remove_mask.to(torch::kBool)), adam);
}

GaussianTensors GaussianModel::rows(const torch::Tensor& sel) const {
  if (!sel.defined() || sel.dim() != 1) throwInputError("GaussianModel::rows", "indices_or_mask shape", shapeString(sel), "must be 1-D");
  if (sel.scalar_type() == torch::kBool) checkShape(sel, {size()}, "GaussianModel::rows", "mask");
  const torch::Tensor idx = sel.scalar_type() == torch::kBool ? maskToIndices(sel.to(device_)) : sel.to(device_).to(torch::kInt64);
  torch::NoGradGuard no_grad;
  // index_select always writes new storage: the rows never alias the model's parameters.
  GaussianTensors r;
  r.means = params_[kMeans].index_select(0, idx);
  r.features_dc = params_[kFeaturesDc].index_select(0, idx);
  r.features_rest = params_[kFeaturesRest].index_select(0, idx);
  r.log_scales = params_[kLogScales].index_select(0, idx);
  r.rotations = params_[kRotations].index_select(0, idx);
  r.opacity_logits = params_[kOpacityLogits].index_select(0, idx);
  r.keyframe_ids = keyframe_ids_.index_select(0, idx);
  return r;
}

GaussianTensors GaussianModel::allRows() const {
  GaussianTensors r;
  r.means = params_[kMeans].detach();
  r.features_dc = params_[kFeaturesDc].detach();
  r.features_rest = params_[kFeaturesRest].detach();
  r.log_scales = params_[kLogScales].detach();
  r.rotations = params_[kRotations].detach();
  r.opacity_logits = params_[kOpacityLogits].detach();
  r.keyframe_ids = keyframe_ids_;
  return r;
}

void GaussianModel::assignRows(ParamGroup g, const torch::Tensor& indices, const torch::Tensor& values) {
  const std::string where = std::string("GaussianModel::assignRows(") + paramGroupName(g) + ")";
  if (!indices.defined() || indices.dim() != 1) throwInputError(where, "indices shape", shapeString(indices), "must be 1-D int64");
  std::vector<int64_t> want = params_[g].sizes().vec();
  want[0] = indices.size(0);
  checkShape(values, want, where, "values");
  torch::NoGradGuard no_grad;
  params_[g].index_copy_(0, indices.to(device_).to(torch::kInt64), values.to(params_[g].options()));
}

void GaussianModel::replaceParam(ParamGroup g, const torch::Tensor& values, Adam* adam) {
  const std::string where = std::string("GaussianModel::replaceParam(") + paramGroupName(g) + ")";
  checkAdam(adam, where.c_str());
  checkShape(values, params_[g].sizes().vec(), where, "values");
  setParam(g, values.to(params_[g].options()));
  if (adam) adam->resetRows(g, torch::ones({size()}, torch::TensorOptions().dtype(torch::kBool).device(device_)), params_[g]);
}

void GaussianModel::transformGaussians(const torch::Tensor& mask, const Eigen::Isometry3d& T_new_old) {
  checkShape(mask, {size()}, "GaussianModel::transformGaussians", "mask");
  torch::NoGradGuard no_grad;
  const auto opt = torch::TensorOptions().dtype(dtype_).device(device_);
  const Eigen::Matrix3d R = T_new_old.rotation();
  const Eigen::Vector3d t = T_new_old.translation();
  torch::Tensor R_t = torch::empty({3, 3}, torch::kFloat64);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) R_t[i][j] = R(i, j);
  const torch::Tensor t_t = torch::tensor({t.x(), t.y(), t.z()}, torch::kFloat64).to(opt);
  R_t = R_t.to(opt);
  const Eigen::Quaterniond q(R);
  const double qw = q.w(), qx = q.x(), qy = q.y(), qz = q.z();
  const torch::Tensor sel = maskToIndices(mask.to(device_).to(torch::kBool));
  // point_new = R point_old + t  (row vectors: p R^T + t)
  const torch::Tensor mu = params_[kMeans].index_select(0, sel);
  params_[kMeans].index_copy_(0, sel, torch::matmul(mu, R_t.t()) + t_t);
  // q_new = q_R * q_old (Hamilton product, w x y z): the Gaussian's frame rotates with the points.
  const torch::Tensor qo = params_[kRotations].index_select(0, sel);
  const torch::Tensor w = qo.select(1, 0), x = qo.select(1, 1), y = qo.select(1, 2), z = qo.select(1, 3);
  const torch::Tensor qn = torch::stack({qw * w - qx * x - qy * y - qz * z, qw * x + qx * w + qy * z - qz * y,
                                         qw * y - qx * z + qy * w + qz * x, qw * z + qx * y - qy * x + qz * w}, 1);
  params_[kRotations].index_copy_(0, sel, qn);
}

void GaussianModel::clear(Adam* adam) {
  const auto opt = torch::TensorOptions().dtype(dtype_).device(device_);
  setParam(kMeans, torch::zeros({0, 3}, opt));
  setParam(kFeaturesDc, torch::zeros({0, 1, 3}, opt));
  setParam(kFeaturesRest, torch::zeros({0, shCoeffs() - 1, 3}, opt));
  setParam(kLogScales, torch::zeros({0, 3}, opt));
  setParam(kRotations, torch::zeros({0, 4}, opt));
  setParam(kOpacityLogits, torch::zeros({0, 1}, opt));
  keyframe_ids_ = torch::zeros({0}, torch::TensorOptions().dtype(torch::kInt64).device(device_));
  resetDensificationStats();
  if (adam) {
    if (adam->numGroups() != kNumParamGroups)
      throwInputError("GaussianModel::clear", "adam.numGroups()", adam->numGroups(), "must be 6");
    for (int g = 0; g < kNumParamGroups; ++g) {
      const size_t gi = static_cast<size_t>(g);
      adam->keepRows(g, torch::zeros({adam->group(g).exp_avg.size(0)}, torch::TensorOptions().dtype(torch::kBool).device(device_)),
                     params_[gi]);
    }
  }
}

void GaussianModel::resetDensificationStats() {
  const auto opt = torch::TensorOptions().dtype(dtype_).device(device_);
  grad_accum_ = torch::zeros({size(), 1}, opt);
  grad_denom_ = torch::zeros({size(), 1}, opt);
  max_radii2d_ = torch::zeros({size()}, opt);
}

void GaussianModel::addDensificationStats(const RenderResult& r) {
  if (!r.means2d.defined() || !r.means2d.grad().defined())
    throwInputError("GaussianModel::addDensificationStats", "render.means2d.grad()", "<undefined>",
                    "must be set: call backward on a loss of this render first");
  addDensificationStats(r.means2d.grad(), r.radii, r.visibility);
}

void GaussianModel::addDensificationStats(const torch::Tensor& g2, const torch::Tensor& radii, const torch::Tensor& visibility) {
  const std::string where = "GaussianModel::addDensificationStats";
  checkShape(g2, {size(), 2}, where, "means2d.grad()");
  checkShape(visibility, {size()}, where, "visibility");
  checkShape(radii, {size()}, where, "radii");
  torch::NoGradGuard no_grad;
#ifdef GEOGS_FUSED_STATS
  // The same update in one launch (instead of ~10 small torch ops, each a launch).
  if (device_.is_cuda() && dtype_ == torch::kFloat32 && g2.is_cuda() && g2.scalar_type() == torch::kFloat32 &&
      g2.is_contiguous() && radii.is_cuda() && radii.scalar_type() == torch::kInt32 && radii.is_contiguous() &&
      grad_accum_.is_contiguous() && grad_denom_.is_contiguous() && max_radii2d_.is_contiguous()) {
    const c10::cuda::CUDAGuard guard(device_);
    raster::densificationStatsCuda(g2.data_ptr<float>(), radii.data_ptr<int32_t>(), grad_accum_.data_ptr<float>(),
                                   grad_denom_.data_ptr<float>(), max_radii2d_.data_ptr<float>(),
                                   static_cast<size_t>(size()), currentCudaStream(device_));
    return;
  }
#endif
  // 3DGS add_densification_stats: accum += |grad_2d| of the visible; denom += 1.
  const torch::Tensor vis = visibility.to(device_).to(dtype_).view({-1, 1});
  const torch::Tensor gnorm = g2.to(dtype_).norm(2, {1}, true);
  grad_accum_.add_(gnorm * vis);
  grad_denom_.add_(vis);
  // max_radii2D[vis] = max(max_radii2D[vis], radii[vis]); radii are 0 for invisible Gaussians.
  max_radii2d_ = torch::maximum(max_radii2d_, radii.to(device_).to(dtype_));
}

bool GaussianModel::trainsWithoutAutograd() const {
#if defined(GEOGS_MAPPER_CUDA) && defined(GEOGS_FUSED_STATS)
  return device_.is_cuda() && dtype_ == torch::kFloat32 && !smoothing_var_.defined();
#else
  return false;
#endif
}

RawRenderPass GaussianModel::renderPass(const raster::CameraParams& camera, const std::array<float, 3>& background,
                                        bool abs_means2d_grad) const {
  if (!trainsWithoutAutograd())
    throwInputError("GaussianModel::renderPass", "model", device_, "must be float32 on CUDA without the smoothing filter");
  const raster::RasterSettings s = renderSettings(background, abs_means2d_grad);
  std::array<torch::Tensor, 6> raw;
  for (size_t i = 0; i < raw.size(); ++i) raw[i] = params_[kRawOrder[i]];
  return RawRenderPass(raw, camera, s);
}

void GaussianModel::setGradients(const std::array<torch::Tensor, 7>& g) {
  for (size_t i = 0; i < kRawOrder.size(); ++i) {
    torch::Tensor p = params_[kRawOrder[i]];
    checkShape(g[i], std::vector<int64_t>(p.sizes().begin(), p.sizes().end()), "GaussianModel::setGradients",
               "gradient " + std::to_string(i));
    p.mutable_grad() = g[i];
  }
}

void GaussianModel::setSmoothingVariance(const torch::Tensor& variance) {
  if (!variance.defined()) {
    smoothing_var_ = torch::Tensor();
    return;
  }
  checkShape(variance, {size(), 1}, "GaussianModel::setSmoothingVariance", "variance");
  smoothing_var_ = variance.detach().to(device_).to(dtype_).clamp_min(0.0);
}

torch::Tensor GaussianModel::renderScales() const {
  if (!smoothing_var_.defined()) return scales();
  const torch::Tensor s = scales();
  return torch::sqrt(s * s + smoothing_var_);
}

torch::Tensor GaussianModel::renderOpacities() const {
  if (!smoothing_var_.defined()) return opacities();
  const torch::Tensor s2 = scales().pow(2);
  // sqrt(prod s^2 / prod (s^2 + var)), as a sum of logs (no underflow for tiny scales).
  const torch::Tensor log_ratio = 0.5 * (torch::log(s2) - torch::log(s2 + smoothing_var_)).sum(1, true);
  return opacities() * torch::exp(log_ratio);
}

GaussianModel GaussianModel::withSmoothingBaked() const {
  GaussianModel out = *this;
  if (!smoothing_var_.defined()) return out;
  torch::NoGradGuard no_grad;
  out.setParam(kLogScales, torch::log(renderScales()));
  // logit(a) = log(a) - log(1 - a); a < sigmoid(logit) < 1, so 1 - a > 0 unless a rounds to 1.
  const torch::Tensor a = renderOpacities().clamp(1e-12, 1.0 - 1e-7);
  out.setParam(kOpacityLogits, torch::log(a) - torch::log1p(-a));
  out.smoothing_var_ = torch::Tensor();
  return out;
}

RenderResult GaussianModel::render(const raster::CameraParams& camera, const raster::RasterSettings& settings) const {
  if (settings.sh_degree < 0 || settings.sh_degree > max_sh_degree_)
    throwInputError("GaussianModel::render", "settings.sh_degree", settings.sh_degree,
                    "must be in [0, maxShDegree() = " + std::to_string(max_sh_degree_) + "]");
  if (smoothing_var_.defined() && smoothing_var_.size(0) != size())
    throwInputError("GaussianModel::render", "smoothingVariance() rows", smoothing_var_.size(0),
                    "must equal size() = " + std::to_string(size()) + " (set it again after densification)");
  raster::RasterSettings s = settings;
  s.sh_coeffs = shCoeffs();
#ifdef GEOGS_MAPPER_CUDA
  // CUDA: the kernels activate the raw parameters themselves (one autograd node instead of ~8, and
  // their backward ops); the 3D smoothing filter changes scales and opacities, so it keeps the torch path.
  if (device_.is_cuda() && dtype_ == torch::kFloat32 && !smoothing_var_.defined())
    return rasterizeRawGaussians(params_[kMeans], params_[kLogScales], params_[kRotations], params_[kOpacityLogits],
                                 params_[kFeaturesDc], params_[kFeaturesRest], torch::Tensor(), camera, s);
#endif
  return rasterizeGaussians(means(), renderScales(), rotations(), renderOpacities(), shs(), torch::Tensor(), camera, s);
}

raster::RasterSettings GaussianModel::renderSettings(const std::array<float, 3>& background, bool abs_means2d_grad) const {
  raster::RasterSettings s;
  s.sh_degree = active_sh_degree_;
  for (int c = 0; c < 3; ++c) s.background[c] = background[static_cast<size_t>(c)];
  s.abs_means2d_grad = abs_means2d_grad;
  return s;
}

RenderResult GaussianModel::render(const raster::CameraParams& camera, const std::array<float, 3>& background) const {
  return render(camera, renderSettings(background));
}

RenderResult render(const GaussianModel& model, const raster::CameraParams& camera, const raster::RasterSettings& settings) {
  return model.render(camera, settings);
}

}  // namespace geogs::mapper
