// Photometric losses of 3DGS / Photo-SLAM mapping: L1, SSIM (Wang et al. 2004) with an 11x11
// Gaussian window (sigma 1.5) evaluated by depthwise conv2d with zero padding (as 3DGS's
// utils/loss_utils.py), and (1 - lambda) L1 + lambda (1 - SSIM). Torch ops only: CPU and CUDA,
// differentiable, float or double.
#pragma once

#include <torch/torch.h>

#include <utility>

namespace geogs::mapper {

struct SsimOptions {
  int window_size = 11;   ///< odd, >= 1 (Wang et al. 2004)
  double sigma = 1.5;     ///< > 0, Gaussian window std in pixels
  double c1 = 0.01 * 0.01;  ///< (K1 L)^2 with K1 = 0.01, dynamic range L = 1; > 0
  double c2 = 0.03 * 0.03;  ///< (K2 L)^2 with K2 = 0.03; > 0
  void Check() const;
};

struct PhotometricLossOptions {
  double lambda_dssim = 0.2;  ///< in [0, 1]: weight of (1 - SSIM) (3DGS / Photo-SLAM)
  SsimOptions ssim;
  /// On CUDA float32 (C,H,W) images with the standard 11x11 / sigma 1.5 window and a target that
  /// needs no gradient, use the fused L1 + D-SSIM kernel of cuda_rasterizer/cuda_ops.h (same
  /// math, one pass, no intermediate tensors) instead of the conv2d formulation. CPU: ignored.
  bool fused_cuda = true;
  void Check() const;
};

/// Normalised 1D Gaussian of `size` taps, (size), on dtype/device.
torch::Tensor gaussianWindow1d(int size, double sigma, const torch::TensorOptions& options);

/// Mean absolute difference over all elements. Shapes must match (InputError otherwise).
torch::Tensor l1Loss(const torch::Tensor& a, const torch::Tensor& b);

/// Per-pixel SSIM map, images (C,H,W) or (B,C,H,W) -> same shape.
torch::Tensor ssimMap(const torch::Tensor& a, const torch::Tensor& b, const SsimOptions& options = {});
/// Mean SSIM (scalar tensor).
torch::Tensor ssim(const torch::Tensor& a, const torch::Tensor& b, const SsimOptions& options = {});

/// (1 - lambda) L1(rendered, target) + lambda (1 - SSIM(rendered, target)), scalar.
torch::Tensor photometricLoss(const torch::Tensor& rendered, const torch::Tensor& target,
                              const PhotometricLossOptions& options = {});

/// The fused CUDA kernel's loss and its gradient w.r.t. `rendered` in one call, without autograd:
/// {loss (scalar), dL/drendered (C,H,W)}, the same values photometricLoss + backward give. Both undefined
/// when the fused kernel does not apply (CPU, other dtype or window, fused_cuda off): then use photometricLoss.
std::pair<torch::Tensor, torch::Tensor> photometricLossAndGradient(const torch::Tensor& rendered, const torch::Tensor& target,
                                                                   const PhotometricLossOptions& options = {});

/// The depth term of MapperOptimizationOptions::depth_l1_weight: sum_p w_p |rendered_p - sensor_p| / sum_p w_p,
/// w_p = [sensor_p > 0] (times mask_p when `mask` is defined). rendered (1,H,W) or (H,W), sensor (H,W) metres
/// (0 = invalid), mask (1,H,W) in [0, 1] or undefined. Differentiable in `rendered`; 0 when no pixel is valid.
torch::Tensor depthL1Loss(const torch::Tensor& rendered, const torch::Tensor& sensor, const torch::Tensor& mask);
/// depthL1Loss's value and its gradient w.r.t. `rendered` (same shape) without autograd: w_p sign(r_p - s_p) / sum w.
std::pair<torch::Tensor, torch::Tensor> depthL1LossAndGradient(const torch::Tensor& rendered, const torch::Tensor& sensor,
                                                               const torch::Tensor& mask);

/// 10 log10(max_value^2 / MSE) in dB (as a double; +inf for identical images).
double psnr(const torch::Tensor& a, const torch::Tensor& b, double max_value = 1.0);

}  // namespace geogs::mapper
