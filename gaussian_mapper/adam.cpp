#include "gaussian_mapper/adam.h"

#include <cmath>

#include "core/error.h"
#include "gaussian_mapper/torch_utils.h"

#if defined(GEOGS_MAPPER_CUDA) && defined(GEOGS_HAVE_CUDA_KERNELS)
#include <c10/cuda/CUDAGuard.h>

#include "cuda_rasterizer/cuda_ops.h"
#define GEOGS_FUSED_ADAM 1
#endif

namespace geogs::mapper {

void AdamOptions::Check() const {
  GEOGS_CHECK_OPTION("AdamOptions", *this, beta1, std::isfinite(beta1) && beta1 >= 0.0 && beta1 < 1.0, "in [0, 1)");
  GEOGS_CHECK_OPTION("AdamOptions", *this, beta2, std::isfinite(beta2) && beta2 >= 0.0 && beta2 < 1.0, "in [0, 1)");
  GEOGS_CHECK_OPTION("AdamOptions", *this, eps, std::isfinite(eps) && eps > 0.0, "> 0 and finite");
}

Adam::Adam(AdamOptions options) : options_(options) { options_.Check(); }

int Adam::addGroup(const std::string& name, const torch::Tensor& param, double lr) {
  const std::string where = "Adam::addGroup(" + name + ")";
  if (!param.defined()) throwInputError(where, "param", "<undefined>", "must be a defined tensor");
  if (!param.is_floating_point()) throwInputError(where, "param dtype", param.dtype(), "must be floating point");
  if (!std::isfinite(lr) || lr < 0.0) throwInputError(where, "lr", lr, "must be finite and >= 0");
  for (const Group& g : groups_)
    if (g.name == name) throwInputError(where, "name", name, "must be unique among the groups");
  Group g;
  g.name = name;
  g.param = param;
  g.lr = lr;
  g.exp_avg = torch::zeros_like(param, torch::MemoryFormat::Contiguous).detach();
  g.exp_avg_sq = torch::zeros_like(param, torch::MemoryFormat::Contiguous).detach();
  groups_.push_back(std::move(g));
  return static_cast<int>(groups_.size()) - 1;
}

const Adam::Group& Adam::group(int g) const {
  if (g < 0 || g >= numGroups()) throwInputError("Adam::group", "index", g, "must be in [0, numGroups())");
  return groups_[static_cast<size_t>(g)];
}

Adam::Group& Adam::mutableGroup(int g) { return const_cast<Group&>(static_cast<const Adam*>(this)->group(g)); }

int Adam::groupIndex(const std::string& name) const {
  for (size_t i = 0; i < groups_.size(); ++i)
    if (groups_[i].name == name) return static_cast<int>(i);
  throwInputError("Adam::groupIndex", "name", name, "must name an existing group");
}

void Adam::setLearningRate(int g, double lr) {
  if (!std::isfinite(lr) || lr < 0.0) throwInputError("Adam::setLearningRate", "lr", lr, "must be finite and >= 0");
  mutableGroup(g).lr = lr;
}

bool Adam::stepFusedCuda(const torch::Tensor& visible, bool masked) {
#ifdef GEOGS_FUSED_ADAM
  if (!options_.fused_cuda || groups_.empty() ||
      static_cast<int>(groups_.size()) > raster::kMaxAdamGroups)
    return false;
  std::vector<raster::AdamGroupArgs> args;
  std::vector<Group*> stepped;
  const torch::Device device = groups_.front().param.device();
  if (!device.is_cuda()) return false;
  for (Group& g : groups_) {
    if (!g.param.grad().defined()) continue;
    const torch::Tensor& grad = g.param.grad();
    // The fused kernel reads flat float32 rows; anything else (a strided view, another device or
    // dtype) goes through the torch ops.
    if (g.param.device() != device || g.param.scalar_type() != torch::kFloat32 || !g.param.is_contiguous() ||
        grad.scalar_type() != torch::kFloat32 || grad.device() != device || !grad.is_contiguous() ||
        grad.sizes() != g.param.sizes() || !g.exp_avg.is_contiguous() || !g.exp_avg_sq.is_contiguous())
      return false;
    if (masked && (visible.dim() != 1 || g.param.dim() == 0 || visible.size(0) != g.param.size(0)))
      return false;  // the torch path reports the shape error
    raster::AdamGroupArgs a;
    a.param = g.param.data_ptr<float>();
    a.grad = grad.data_ptr<float>();
    a.exp_avg = g.exp_avg.data_ptr<float>();
    a.exp_avg_sq = g.exp_avg_sq.data_ptr<float>();
    a.n = static_cast<size_t>(g.param.numel());
    const int64_t rows = g.param.dim() ? g.param.size(0) : 1;
    a.row_width = rows > 0 ? static_cast<int>(g.param.numel() / rows) : 1;
    a.lr = static_cast<float>(g.lr);
    a.step = static_cast<int>(g.step + 1);
    args.push_back(a);
    stepped.push_back(&g);
  }
  if (masked && (visible.device() != device || visible.scalar_type() != torch::kBool || !visible.is_contiguous()))
    return false;
  raster::AdamOptions o;
  o.beta1 = static_cast<float>(options_.beta1);
  o.beta2 = static_cast<float>(options_.beta2);
  o.eps = static_cast<float>(options_.eps);
  const c10::cuda::CUDAGuard guard(device);
  raster::adamStepGroupsCuda(args.data(), static_cast<int>(args.size()),
                             masked ? reinterpret_cast<const uint8_t*>(visible.data_ptr<bool>()) : nullptr, o,
                             currentCudaStream(device));
  for (Group* g : stepped) g->step += 1;
  return true;
#else
  (void)visible;
  (void)masked;
  return false;
#endif
}

void Adam::step(const torch::Tensor& visible) {
  torch::NoGradGuard no_grad;
  const bool masked = options_.sparse_visibility && visible.defined();
  if (stepFusedCuda(visible, masked)) return;
  for (Group& g : groups_) {
    if (!g.param.grad().defined()) continue;
    const torch::Tensor grad = g.param.grad();
    g.step += 1;
    // Bias corrections 1 - beta^t (Kingma & Ba 2015, Alg. 1), as doubles on the host: no sync.
    const double bc1 = 1.0 - std::pow(options_.beta1, static_cast<double>(g.step));
    const double bc2 = 1.0 - std::pow(options_.beta2, static_cast<double>(g.step));
    const double step_size = g.lr / bc1;
    const double inv_sqrt_bc2 = 1.0 / std::sqrt(bc2);
    if (!masked) {
      g.exp_avg.mul_(options_.beta1).add_(grad, 1.0 - options_.beta1);
      g.exp_avg_sq.mul_(options_.beta2).addcmul_(grad, grad, 1.0 - options_.beta2);
      const torch::Tensor denom = (g.exp_avg_sq.sqrt() * inv_sqrt_bc2).add_(options_.eps);
      g.param.addcdiv_(g.exp_avg, denom, -step_size);
      continue;
    }
    if (visible.dim() != 1 || g.param.dim() == 0 || visible.size(0) != g.param.size(0)) {
      throwInputError("Adam::step(" + g.name + ")", "visible shape", shapeString(visible),
                      "must be (" + std::to_string(g.param.dim() ? g.param.size(0) : 0) + ") to match the param rows");
    }
    // Rows are selected by a broadcast mask instead of gather/scatter so the update stays a fixed
    // set of elementwise kernels (no nonzero() -> no host sync): invisible rows get factor 1 on the
    // moments' decay, 0 on the new gradient and 0 on the step.
    std::vector<int64_t> bshape{-1};  // (N, 1, ..., 1): broadcasts over the trailing dims
    bshape.resize(static_cast<size_t>(g.param.dim()), 1);
    const torch::Tensor m = visible.to(g.param.scalar_type()).view(bshape);
    const torch::Tensor keep = 1.0 - m;
    // m_t = visible ? beta1 m + (1-beta1) g : m (and v likewise); mask is 0/1 so (g mask)^2 = mask g^2.
    const torch::Tensor masked_grad = grad * m;
    g.exp_avg.mul_(keep + m * options_.beta1).add_(masked_grad, 1.0 - options_.beta1);
    g.exp_avg_sq.mul_(keep + m * options_.beta2).addcmul_(masked_grad, masked_grad, 1.0 - options_.beta2);
    const torch::Tensor denom = (g.exp_avg_sq.sqrt() * inv_sqrt_bc2).add_(options_.eps);
    g.param.addcdiv_(g.exp_avg * m, denom, -step_size);
  }
}

void Adam::zeroGrad() {
  for (Group& g : groups_) clearGrad(g.param);
}

void Adam::appendRows(int gi, const torch::Tensor& new_param) {
  Group& g = mutableGroup(gi);
  const std::string where = "Adam::appendRows(" + g.name + ")";
  const int64_t old_rows = g.exp_avg.size(0);
  bool ok = new_param.defined() && new_param.dim() == g.exp_avg.dim() && new_param.size(0) >= old_rows;
  for (int64_t d = 1; ok && d < new_param.dim(); ++d) ok = new_param.size(d) == g.exp_avg.size(d);
  if (!ok) {
    throwInputError(where, "new_param shape", shapeString(new_param),
                    "must extend " + shapeString(g.exp_avg) + " along dim 0");
  }
  const int64_t k = new_param.size(0) - old_rows;
  std::vector<int64_t> zshape{k};
  const auto trailing = g.exp_avg.sizes();
  zshape.insert(zshape.end(), trailing.begin() + 1, trailing.end());
  const torch::Tensor zeros = torch::zeros(zshape, g.exp_avg.options());
  g.exp_avg = torch::cat({g.exp_avg, zeros}, 0);
  g.exp_avg_sq = torch::cat({g.exp_avg_sq, zeros}, 0);
  g.param = new_param;
}

void Adam::keepRows(int gi, const torch::Tensor& keep_mask, const torch::Tensor& new_param) {
  Group& g = mutableGroup(gi);
  const std::string where = "Adam::keepRows(" + g.name + ")";
  checkShape(keep_mask, {g.exp_avg.size(0)}, where, "keep_mask");
  if (keep_mask.scalar_type() != torch::kBool) throwInputError(where, "keep_mask dtype", keep_mask.dtype(), "must be bool");
  const torch::Tensor idx = maskToIndices(keep_mask.to(g.exp_avg.device()));
  std::vector<int64_t> want = g.exp_avg.sizes().vec();
  want[0] = idx.size(0);
  checkShape(new_param, want, where, "new_param");  // the old rows masked
  gatherRows(gi, idx, new_param);
}

void Adam::gatherRows(int gi, const torch::Tensor& indices, const torch::Tensor& new_param) {
  Group& g = mutableGroup(gi);
  const std::string where = "Adam::gatherRows(" + g.name + ")";
  if (!indices.defined() || indices.dim() != 1 || indices.scalar_type() != torch::kInt64)
    throwInputError(where, "indices", shapeString(indices), "must be 1-D int64");
  bool ok = new_param.defined() && new_param.dim() == g.exp_avg.dim() && new_param.size(0) >= indices.size(0);
  for (int64_t d = 1; ok && d < new_param.dim(); ++d) ok = new_param.size(d) == g.exp_avg.size(d);
  if (!ok)
    throwInputError(where, "new_param shape", shapeString(new_param),
                    "must have >= " + std::to_string(indices.size(0)) + " rows of " + shapeString(g.exp_avg) + "'s trailing shape");
  const torch::Tensor idx = indices.to(g.exp_avg.device());
  torch::Tensor m = g.exp_avg.index_select(0, idx), v = g.exp_avg_sq.index_select(0, idx);
  const int64_t extra = new_param.size(0) - idx.size(0);
  if (extra > 0) {
    std::vector<int64_t> zshape = g.exp_avg.sizes().vec();
    zshape[0] = extra;
    const torch::Tensor zeros = torch::zeros(zshape, g.exp_avg.options());
    m = torch::cat({m, zeros}, 0);
    v = torch::cat({v, zeros}, 0);
  }
  g.exp_avg = std::move(m);
  g.exp_avg_sq = std::move(v);
  g.param = new_param;
}

void Adam::resetRows(int gi, const torch::Tensor& rows_mask, const torch::Tensor& new_param) {
  Group& g = mutableGroup(gi);
  const std::string where = "Adam::resetRows(" + g.name + ")";
  checkShape(rows_mask, {g.exp_avg.size(0)}, where, "rows_mask");
  if (!new_param.defined() || new_param.sizes() != g.exp_avg.sizes())
    throwInputError(where, "new_param shape", shapeString(new_param), "must be " + shapeString(g.exp_avg));
  torch::NoGradGuard no_grad;
  std::vector<int64_t> bshape{-1};
  bshape.resize(static_cast<size_t>(g.exp_avg.dim()), 1);
  const torch::Tensor keep = torch::logical_not(rows_mask.to(torch::kBool)).to(g.exp_avg.scalar_type()).view(bshape);
  g.exp_avg.mul_(keep);
  g.exp_avg_sq.mul_(keep);
  g.param = new_param;
}

void Adam::rebind(int gi, const torch::Tensor& new_param) {
  Group& g = mutableGroup(gi);
  if (!new_param.defined() || new_param.sizes() != g.exp_avg.sizes())
    throwInputError("Adam::rebind(" + g.name + ")", "new_param shape", shapeString(new_param), "must be " + shapeString(g.exp_avg));
  g.param = new_param;
}

}  // namespace geogs::mapper
