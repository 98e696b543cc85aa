#include "gaussian_mapper/losses.h"

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "core/error.h"
#include "gaussian_mapper/torch_utils.h"

#if defined(GEOGS_MAPPER_CUDA) && defined(GEOGS_HAVE_CUDA_KERNELS)
#include <c10/cuda/CUDAGuard.h>

#include "cuda_rasterizer/cuda_ops.h"
#define GEOGS_FUSED_LOSS 1
#endif

namespace geogs::mapper {

void SsimOptions::Check() const {
  GEOGS_CHECK_OPTION("SsimOptions", *this, window_size, window_size >= 1 && window_size % 2 == 1, "odd and >= 1");
  GEOGS_CHECK_OPTION("SsimOptions", *this, sigma, std::isfinite(sigma) && sigma > 0.0, "> 0 and finite");
  GEOGS_CHECK_OPTION("SsimOptions", *this, c1, std::isfinite(c1) && c1 > 0.0, "> 0 and finite");
  GEOGS_CHECK_OPTION("SsimOptions", *this, c2, std::isfinite(c2) && c2 > 0.0, "> 0 and finite");
}

void PhotometricLossOptions::Check() const {
  GEOGS_CHECK_OPTION("PhotometricLossOptions", *this, lambda_dssim, lambda_dssim >= 0.0 && lambda_dssim <= 1.0, "in [0, 1]");
  ssim.Check();
}

namespace {
void checkPair(const torch::Tensor& a, const torch::Tensor& b, const std::string& where) {
  if (!a.defined() || !b.defined()) throwInputError(where, "images", "<undefined>", "must be defined");
  if (a.sizes() != b.sizes()) throwInputError(where, "shapes", shapeString(a) + " vs " + shapeString(b), "must match");
  if (a.device() != b.device()) throwInputError(where, "devices", a.device(), "must match");
}
#ifdef GEOGS_FUSED_LOSS
using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

// {loss, dL/dimage} of the fused kernel for float32 CUDA (C,H,W) images, in one pass.
std::pair<torch::Tensor, torch::Tensor> fusedLossAndGradient(torch::Tensor image, torch::Tensor target, double lambda_dssim,
                                                             double c1, double c2) {
  const c10::cuda::CUDAGuard guard(image.device());
  image = image.contiguous();
  target = target.contiguous();
  const int c = static_cast<int>(image.size(0)), h = static_cast<int>(image.size(1)), w = static_cast<int>(image.size(2));
  raster::L1DssimOptions o;
  o.lambda_dssim = static_cast<float>(lambda_dssim);
  o.c1 = static_cast<float>(c1);
  o.c2 = static_cast<float>(c2);
  o.Check();
  torch::Tensor workspace = torch::empty({static_cast<int64_t>(raster::l1DssimWorkspaceBytes(c, h, w))},
                                         image.options().dtype(torch::kUInt8));
  torch::Tensor loss = torch::empty({}, image.options());
  torch::Tensor grad = torch::empty_like(image);
  raster::l1DssimLossCuda(image.data_ptr<float>(), target.data_ptr<float>(), c, h, w, o, loss.data_ptr<float>(),
                          grad.data_ptr<float>(), workspace.numel() ? workspace.data_ptr() : nullptr,
                          currentCudaStream(image.device()));
  return {loss, grad};
}

// Autograd around the fused kernel: backward scales the gradient the forward pass already computed.
class FusedL1DssimFunction : public torch::autograd::Function<FusedL1DssimFunction> {
 public:
  static variable_list forward(AutogradContext* ctx, torch::Tensor image, torch::Tensor target, double lambda_dssim,
                               double c1, double c2) {
    auto [loss, grad] = fusedLossAndGradient(image, target, lambda_dssim, c1, c2);
    ctx->save_for_backward({grad});
    return {loss};
  }
  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const torch::Tensor grad = ctx->get_saved_variables()[0];
    return {grad * grad_outputs[0], torch::Tensor(), torch::Tensor(), torch::Tensor(), torch::Tensor()};
  }
};
#endif

}  // namespace

torch::Tensor gaussianWindow1d(int size, double sigma, const torch::TensorOptions& options) {
  // g_i = exp(-(i - size/2)^2 / (2 sigma^2)), normalised to sum 1 (3DGS gaussian()).
  const torch::Tensor x = torch::arange(size, torch::TensorOptions().dtype(torch::kFloat64)) - static_cast<double>(size / 2);
  torch::Tensor g = torch::exp(-(x * x) / (2.0 * sigma * sigma));
  g = g / g.sum();
  return g.to(options);
}

torch::Tensor l1Loss(const torch::Tensor& a, const torch::Tensor& b) {
  checkPair(a, b, "l1Loss");
  return (a - b).abs().mean();
}

torch::Tensor ssimMap(const torch::Tensor& a_in, const torch::Tensor& b_in, const SsimOptions& o) {
  o.Check();
  checkPair(a_in, b_in, "ssim");
  if (a_in.dim() != 3 && a_in.dim() != 4)
    throwInputError("ssim", "image shape", shapeString(a_in), "must be (C,H,W) or (B,C,H,W)");
  const bool batched = a_in.dim() == 4;
  const torch::Tensor a = batched ? a_in : a_in.unsqueeze(0);
  const torch::Tensor b = batched ? b_in : b_in.unsqueeze(0);
  const int64_t c = a.size(1);
  // The 2D window w w^T is separable, and zero padding commutes with the split (a pixel outside the
  // image is 0 in both passes), so a vertical then a horizontal 1D depthwise conv equals the 11x11
  // conv exactly at 22 instead of 121 taps per pixel. The five local moments are filtered in one
  // call by stacking them as 5C channels.
  const torch::Tensor g = gaussianWindow1d(o.window_size, o.sigma, a.options().requires_grad(false));
  const int64_t ch = 5 * c;
  const torch::Tensor wv = g.view({1, 1, o.window_size, 1}).expand({ch, 1, o.window_size, 1}).contiguous();
  const torch::Tensor wh = g.view({1, 1, 1, o.window_size}).expand({ch, 1, 1, o.window_size}).contiguous();
  const int64_t r = o.window_size / 2;
  const torch::Tensor stacked = torch::cat({a, b, a * a, b * b, a * b}, 1);
  // at::conv2d(input, weight, bias, stride, padding, dilation, groups): same overload in 1.13 and 2.x.
  const std::vector<int64_t> unit = {1, 1}, pad_v = {r, 0}, pad_h = {0, r};
  const torch::IntArrayRef one(unit);
  const torch::Tensor filtered =
      torch::conv2d(torch::conv2d(stacked, wv, torch::Tensor(), one, torch::IntArrayRef(pad_v), one, ch), wh,
                    torch::Tensor(), one, torch::IntArrayRef(pad_h), one, ch);
  const std::vector<torch::Tensor> m = filtered.chunk(5, 1);
  // Wang et al. 2004 Eq. 13 with local Gaussian-weighted statistics:
  // SSIM = (2 mu_a mu_b + C1)(2 sigma_ab + C2) / ((mu_a^2 + mu_b^2 + C1)(sigma_a^2 + sigma_b^2 + C2))
  const torch::Tensor &mu_a = m[0], &mu_b = m[1];
  const torch::Tensor mu_a2 = mu_a * mu_a, mu_b2 = mu_b * mu_b, mu_ab = mu_a * mu_b;
  const torch::Tensor s_a = m[2] - mu_a2;
  const torch::Tensor s_b = m[3] - mu_b2;
  const torch::Tensor s_ab = m[4] - mu_ab;
  const torch::Tensor map = ((2.0 * mu_ab + o.c1) * (2.0 * s_ab + o.c2)) / ((mu_a2 + mu_b2 + o.c1) * (s_a + s_b + o.c2));
  return batched ? map : map.squeeze(0);
}

torch::Tensor ssim(const torch::Tensor& a, const torch::Tensor& b, const SsimOptions& options) {
  return ssimMap(a, b, options).mean();
}

namespace {
bool fusedLossApplies(const torch::Tensor& rendered, const torch::Tensor& target, const PhotometricLossOptions& o) {
#ifdef GEOGS_FUSED_LOSS
  // The kernel hard-codes the 11x11 window with sigma 1.5 (raster::kSsimWindow / kSsimSigma).
  return o.fused_cuda && rendered.is_cuda() && rendered.scalar_type() == torch::kFloat32 && rendered.dim() == 3 &&
         o.ssim.window_size == raster::kSsimWindow && o.ssim.sigma == static_cast<double>(raster::kSsimSigma) &&
         !target.requires_grad();
#else
  (void)rendered, (void)target, (void)o;
  return false;
#endif
}
}  // namespace

std::pair<torch::Tensor, torch::Tensor> photometricLossAndGradient(const torch::Tensor& rendered, const torch::Tensor& target,
                                                                   const PhotometricLossOptions& o) {
  o.Check();
  if (!fusedLossApplies(rendered, target, o)) return {};
#ifdef GEOGS_FUSED_LOSS
  checkPair(rendered, target, "photometricLossAndGradient");
  torch::NoGradGuard no_grad;
  return fusedLossAndGradient(rendered.detach(), target.to(torch::kFloat32), o.lambda_dssim, o.ssim.c1, o.ssim.c2);
#else
  return {};
#endif
}

torch::Tensor photometricLoss(const torch::Tensor& rendered, const torch::Tensor& target, const PhotometricLossOptions& o) {
  o.Check();
#ifdef GEOGS_FUSED_LOSS
  if (fusedLossApplies(rendered, target, o)) {
    checkPair(rendered, target, "photometricLoss");
    return FusedL1DssimFunction::apply(rendered, target.to(torch::kFloat32), o.lambda_dssim, o.ssim.c1, o.ssim.c2)[0];
  }
#endif
  const torch::Tensor l1 = l1Loss(rendered, target);
  if (o.lambda_dssim == 0.0) return l1;
  return (1.0 - o.lambda_dssim) * l1 + o.lambda_dssim * (1.0 - ssim(rendered, target, o.ssim));
}

namespace {
// The depth term's pieces in `rendered`'s shape and type: the weights w, the difference rendered - sensor, and
// sum w (at least 1e-12: with no valid pixel the loss is 0).
struct DepthTerm {
  torch::Tensor w, diff, total;
};
DepthTerm depthTerm(const torch::Tensor& rendered, const torch::Tensor& sensor, const torch::Tensor& mask) {
  if (rendered.numel() != sensor.numel() || sensor.dim() != 2)
    throwInputError("depthL1Loss", "shapes", std::to_string(rendered.numel()) + " vs " + std::to_string(sensor.numel()),
                    "must be a rendered (1,H,W) and a sensor (H,W) depth of one size");
  const torch::Tensor s = sensor.to(rendered.scalar_type()).reshape(rendered.sizes());
  torch::Tensor w = (s > 0).to(rendered.scalar_type());
  if (mask.defined()) w = w * mask.to(rendered.scalar_type()).reshape(rendered.sizes());
  return {w, rendered - s, w.sum().clamp_min(1e-12)};
}
}  // namespace

torch::Tensor depthL1Loss(const torch::Tensor& rendered, const torch::Tensor& sensor, const torch::Tensor& mask) {
  const DepthTerm t = depthTerm(rendered, sensor, mask);
  return (t.w * t.diff.abs()).sum() / t.total;
}

std::pair<torch::Tensor, torch::Tensor> depthL1LossAndGradient(const torch::Tensor& rendered, const torch::Tensor& sensor,
                                                               const torch::Tensor& mask) {
  torch::NoGradGuard no_grad;
  const DepthTerm t = depthTerm(rendered, sensor, mask);
  return {(t.w * t.diff.abs()).sum() / t.total, t.w * t.diff.sign() / t.total};
}

double psnr(const torch::Tensor& a, const torch::Tensor& b, double max_value) {
  checkPair(a, b, "psnr");
  if (!(max_value > 0.0)) throwInputError("psnr", "max_value", max_value, "must be > 0");
  const double mse = (a.detach().to(torch::kFloat64) - b.detach().to(torch::kFloat64)).pow(2).mean().item<double>();
  if (mse == 0.0) return std::numeric_limits<double>::infinity();
  return 10.0 * std::log10(max_value * max_value / mse);
}

}  // namespace geogs::mapper
