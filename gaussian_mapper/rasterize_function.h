// The differentiable rasterizer as one torch::autograd::Function. It wraps the plain C++
// contract of cuda_rasterizer/rasterizer.h and dispatches on the tensors' device:
//   CPU  -> raster::forwardCpu / backwardCpu (float and double: gradchecks run in double),
//   CUDA -> raster::forwardCuda / backwardCuda (compiled only with GEOGS_MAPPER_CUDA; the three
//           forward state buffers are uint8 CUDA tensors allocated through BufferAlloc and saved
//           for backward; the current CUDA stream is passed as void*).
#pragma once

#include <torch/torch.h>

#include <Eigen/Geometry>
#include <array>

#include "core/camera.h"
#include "cuda_rasterizer/rasterizer.h"

namespace geogs::mapper {

struct RenderResult {
  torch::Tensor color;       ///< (3, H, W), differentiable
  torch::Tensor depth;       ///< (1, H, W), sum_i z_i w_i (not normalised by alpha), differentiable
  torch::Tensor alpha;       ///< (1, H, W), 1 - final transmittance, differentiable
  torch::Tensor radii;       ///< (N) int32 screen radius in pixels, 0 = not rendered
  torch::Tensor visibility;  ///< (N) bool, radii > 0
  /// (N, 2) the means2d placeholder that was passed in; after backward its .grad() holds
  /// dL/dmeans2d in NDC units (density control reads it).
  torch::Tensor means2d;
};

/// Camera for the rasterizer from intrinsics (of the render resolution) and a pose.
raster::CameraParams makeCameraParams(const PinholeIntrinsics& intrinsics, const Eigen::Isometry3d& T_cam_world,
                                      float near_plane = 0.01f, float far_plane = 1000.0f);

/// Differentiable rasterization. Inputs (one device, one floating dtype; double only on CPU):
///   means (N,3), scales (N,3) activated, rotations (N,4) wxyz (normalised inside the rasterizer),
///   opacities (N,1) activated, sh (N,K,3) with K >= (settings.sh_degree+1)^2 and
///   K == settings.sh_coeffs (filled in from sh if settings.sh_coeffs == 0), means2d (N,2) zeros
///   with requires_grad (pass an undefined tensor to have one created).
/// Throws InputError naming the argument on wrong shapes / devices / dtypes / camera.
RenderResult rasterizeGaussians(const torch::Tensor& means, const torch::Tensor& scales,
                                const torch::Tensor& rotations, const torch::Tensor& opacities,
                                const torch::Tensor& sh, const torch::Tensor& means2d,
                                const raster::CameraParams& camera, const raster::RasterSettings& settings);

/// CUDA only: the same render from the model's own parameter tensors, with the activations inside the
/// kernels (raster::GaussianInputs::raw_parameters): means (N,3), log_scales (N,3), rotations (N,4) raw,
/// opacity_logits (N,1), features_dc (N,1,3), features_rest (N,K-1,3), all float32 on one CUDA device.
/// Equals rasterizeGaussians(means, exp(log_scales), rotations, sigmoid(opacity_logits),
/// cat(features_dc, features_rest, 1), ...) up to float rounding, and the gradients land on these leaves
/// without the ~15 torch ops (each a launch, forward and backward) that the activations and the
/// concatenation cost there. settings.sh_coeffs is set from features_rest.
RenderResult rasterizeRawGaussians(const torch::Tensor& means, const torch::Tensor& log_scales,
                                   const torch::Tensor& rotations, const torch::Tensor& opacity_logits,
                                   const torch::Tensor& features_dc, const torch::Tensor& features_rest,
                                   const torch::Tensor& means2d, const raster::CameraParams& camera,
                                   const raster::RasterSettings& settings);

/// CUDA only: one training render of the raw tensors WITHOUT the autograd engine, for the mapper's inner
/// loop, where the graph is always the same (render -> loss): the constructor renders (the forward of
/// rasterizeRawGaussians) and keeps the forward state; backward(dL/dcolor) runs the rasterizer backward
/// once and returns the gradients rasterizeRawGaussians's autograd backward would put on (means, log_scales,
/// rotations, opacity_logits, features_dc, features_rest) and on means2d, in that order (depth and alpha
/// gradients zero). Saves the autograd nodes, the engine's hand-off to its device thread and the per-leaf
/// gradient accumulation of every iteration. `raw` in the order above; the same checks as
/// rasterizeRawGaussians (InputError).
class RawRenderPass {
 public:
  RawRenderPass(const std::array<torch::Tensor, 6>& raw, const raster::CameraParams& camera,
                const raster::RasterSettings& settings);
  /// dL_ddepth (1,H,W) may be undefined (the loss does not read the depth).
  std::array<torch::Tensor, 7> backward(const torch::Tensor& dL_dcolor, const torch::Tensor& dL_ddepth = {}) const;

  torch::Tensor color, depth, alpha;  ///< (3,H,W), (1,H,W), (1,H,W), no grad
  torch::Tensor radii, visibility;    ///< (N) int32 and bool (radii > 0)

 private:
  std::array<torch::Tensor, 6> raw_;
  raster::CameraParams camera_;
  raster::RasterSettings settings_;
  torch::Tensor geometry_, binning_, image_;  ///< the forward state buffers (uint8)
  int64_t num_rendered_ = 0;
};

/// The autograd function itself (exposed for tests). forward returns
/// {color, depth, alpha, radii, visibility}; radii and visibility are non-differentiable.
/// backward returns gradients for (means, scales, rotations, opacities, sh, means2d) and
/// undefined ones for the camera and settings.
class RasterizeGaussiansFunction : public torch::autograd::Function<RasterizeGaussiansFunction> {
 public:
  static torch::autograd::variable_list forward(torch::autograd::AutogradContext* ctx, torch::Tensor means,
                                                torch::Tensor scales, torch::Tensor rotations,
                                                torch::Tensor opacities, torch::Tensor sh, torch::Tensor means2d,
                                                const raster::CameraParams& camera,
                                                const raster::RasterSettings& settings);
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grad_outputs);
};

/// rasterizeRawGaussians's autograd function: gradients for (means, log_scales, rotations, opacity_logits,
/// features_dc, features_rest, means2d), undefined ones for the camera and settings.
class RasterizeRawGaussiansFunction : public torch::autograd::Function<RasterizeRawGaussiansFunction> {
 public:
  static torch::autograd::variable_list forward(torch::autograd::AutogradContext* ctx, torch::Tensor means,
                                                torch::Tensor log_scales, torch::Tensor rotations,
                                                torch::Tensor opacity_logits, torch::Tensor features_dc,
                                                torch::Tensor features_rest, torch::Tensor means2d,
                                                const raster::CameraParams& camera,
                                                const raster::RasterSettings& settings);
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grad_outputs);
};

}  // namespace geogs::mapper
