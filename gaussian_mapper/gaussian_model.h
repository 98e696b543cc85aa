// The Gaussian map: 3D Gaussian Splatting parameters (Kerbl et al. 2023) as libtorch tensors on
// one device, with their activations, per-Gaussian bookkeeping (creating keyframe, densification
// statistics) and structural edits that keep a geogs::mapper::Adam aligned row for row.
//
// Raw (optimised) parameters and their activations:
//   means          (N,3)    world frame, metres                       identity
//   features_dc    (N,1,3)  SH degree-0 coefficient per RGB channel   colour = C0 * dc + 0.5 (degree 0)
//   features_rest  (N,15,3) SH degrees 1..3 (max degree 3)            -
//   log_scales     (N,3)                                              scales = exp(log_scales)
//   rotations      (N,4)    quaternion w x y z                        normalised q / |q|
//   opacity_logits (N,1)                                              opacity = sigmoid(logit)
// Every per-Gaussian tensor has dim 0 = Gaussian index; all edits are torch ops on the model's
// device (no host loops over Gaussians).
#pragma once

#include <torch/torch.h>

#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <string>

#include "cuda_rasterizer/rasterizer.h"
#include "gaussian_mapper/adam.h"
#include "gaussian_mapper/rasterize_function.h"

namespace geogs::mapper {

/// Zeroth-order real SH basis constant 1 / (2 sqrt(pi)); colour = C0 * f_dc + 0.5.
constexpr double kShC0 = 0.28209479177387814;
/// RGB in [0,1] -> SH DC coefficient (inverse of colour = C0 * dc + 0.5).
torch::Tensor rgbToSh(const torch::Tensor& rgb);
/// SH DC coefficient -> RGB (degree-0 colour, unclamped).
torch::Tensor shToRgb(const torch::Tensor& dc);
/// log(p / (1 - p)), the inverse of sigmoid.
torch::Tensor inverseSigmoid(const torch::Tensor& p);

/// Parameter groups, in the order they are registered with the optimizer (3DGS names).
enum ParamGroup : int { kMeans = 0, kFeaturesDc, kFeaturesRest, kLogScales, kRotations, kOpacityLogits, kNumParamGroups };
/// "xyz", "f_dc", "f_rest", "scaling", "rotation", "opacity".
const char* paramGroupName(ParamGroup g);

/// A batch of Gaussians as raw parameters (same layout as the model's tensors) plus keyframe ids.
/// Used to append clones / split children and to read rows out.
struct GaussianTensors {
  torch::Tensor means;           ///< (M,3)
  torch::Tensor features_dc;     ///< (M,1,3)
  torch::Tensor features_rest;   ///< (M,15,3)
  torch::Tensor log_scales;      ///< (M,3)
  torch::Tensor rotations;       ///< (M,4) wxyz (need not be normalised)
  torch::Tensor opacity_logits;  ///< (M,1)
  torch::Tensor keyframe_ids;    ///< (M) int64
  int64_t size() const { return means.defined() ? means.size(0) : 0; }
};

/// 3DGS learning rates (Kerbl et al. 2023, arguments.py; Photo-SLAM uses the same defaults).
struct GaussianLearningRates {
  double position_lr_init = 1.6e-4;       ///< x scene extent; >= 0
  double position_lr_final = 1.6e-6;      ///< x scene extent; > 0, <= init (log-linear decay target)
  double position_lr_delay_mult = 0.01;   ///< (0, 1]: warm-up multiplier at step 0 (only if delay_steps > 0)
  int64_t position_lr_delay_steps = 0;    ///< >= 0: length of the cosine warm-up (3DGS default 0 = none)
  int64_t position_lr_max_steps = 30000;  ///< > 0: iterations over which position lr decays init -> final
  double feature_lr = 2.5e-3;             ///< f_dc lr; >= 0
  double feature_rest_divisor = 20.0;     ///< f_rest lr = feature_lr / divisor (3DGS); > 0
  double opacity_lr = 0.05;               ///< >= 0
  double scaling_lr = 5e-3;               ///< >= 0
  double rotation_lr = 1e-3;              ///< >= 0
  void Check() const;
};

/// Position learning rate at `iteration` (3DGS get_expon_lr_func): log-linear interpolation
/// exp((1-t) ln(init) + t ln(final)), t = clamp(iteration / max_steps, 0, 1), times the optional
/// warm-up delay_mult + (1 - delay_mult) sin(pi/2 clamp(iteration/delay_steps, 0, 1)), times
/// `scene_extent` (3DGS's spatial_lr_scale).
double positionLearningRate(const GaussianLearningRates& rates, int64_t iteration, double scene_extent);

class GaussianModel {
 public:
  /// An empty map. dtype float32 (training) or float64 (CPU gradient checks).
  explicit GaussianModel(int max_sh_degree = raster::kMaxShDegree, torch::Device device = torch::kCPU,
                         torch::Dtype dtype = torch::kFloat32);

  int64_t size() const { return params_[kMeans].size(0); }
  torch::Device device() const { return device_; }
  torch::Dtype dtype() const { return dtype_; }
  int maxShDegree() const { return max_sh_degree_; }
  int activeShDegree() const { return active_sh_degree_; }
  /// Raises the active SH degree by one, up to maxShDegree() (3DGS oneupSHdegree).
  void oneUpShDegree();
  /// Sets the active SH degree; throws InputError outside [0, maxShDegree()].
  void setActiveShDegree(int degree);
  /// Number of SH coefficient rows stored per Gaussian: (maxShDegree()+1)^2 (16 for degree 3).
  int shCoeffs() const { return (max_sh_degree_ + 1) * (max_sh_degree_ + 1); }

  // ---- raw parameters (leaf tensors with requires_grad) -----------------------------------------
  const torch::Tensor& param(ParamGroup g) const { return params_[g]; }
  const torch::Tensor& means() const { return params_[kMeans]; }
  const torch::Tensor& featuresDc() const { return params_[kFeaturesDc]; }
  const torch::Tensor& featuresRest() const { return params_[kFeaturesRest]; }
  const torch::Tensor& logScales() const { return params_[kLogScales]; }
  const torch::Tensor& rawRotations() const { return params_[kRotations]; }
  const torch::Tensor& opacityLogits() const { return params_[kOpacityLogits]; }
  /// (N) int64: id of the keyframe that created each Gaussian.
  const torch::Tensor& keyframeIds() const { return keyframe_ids_; }

  // ---- activations (differentiable w.r.t. the raw parameters) -----------------------------------
  torch::Tensor scales() const;      ///< exp(log_scales), (N,3)
  torch::Tensor rotations() const;   ///< q / |q|, (N,4)
  torch::Tensor opacities() const;   ///< sigmoid(logits), (N,1)
  torch::Tensor shs() const;         ///< cat(dc, rest) along dim 1, (N, shCoeffs(), 3)

  // ---- optimizer -------------------------------------------------------------------------------
  /// A fresh Adam with one group per ParamGroup (in enum order, 3DGS names) at the learning rates
  /// of `rates` at iteration 0; position lr scaled by `scene_extent` (> 0).
  Adam makeOptimizer(const GaussianLearningRates& rates, double scene_extent, const AdamOptions& options = {}) const;
  /// Sets the position group's lr for `iteration` (positionLearningRate).
  static void updateLearningRate(Adam& adam, const GaussianLearningRates& rates, int64_t iteration, double scene_extent);

  // ---- structural edits (adam may be null: then only the model changes) --------------------------
  /// Adds M Gaussians from activated values: means (M,3), rgb (M,3) in [0,1] (-> SH DC, rest 0),
  /// scales (M,3) > 0 (-> log), opacities (M) or (M,1) in (0,1) (-> logit), keyframe ids (M) int64
  /// or a single id. Rotations start at identity. Tensors are moved to the model's device/dtype.
  /// Throws InputError naming the argument on bad shapes, non-finite or out-of-range values. The value
  /// checks cost one host read; `InsertCheck::kShapesOnly` skips them for rows the caller built finite
  /// and in range by construction (the mapper's ED seeds), where it would be one more read than the step's
  /// own count.
  enum class InsertCheck { kValues, kShapesOnly };
  void add(const torch::Tensor& means, const torch::Tensor& rgb, const torch::Tensor& scales,
           const torch::Tensor& opacities, const torch::Tensor& keyframe_ids, Adam* adam = nullptr,
           InsertCheck check = InsertCheck::kValues);
  void add(const torch::Tensor& means, const torch::Tensor& rgb, const torch::Tensor& scales,
           const torch::Tensor& opacities, int64_t keyframe_id, Adam* adam = nullptr);
  /// Appends raw rows; their optimizer moments start at zero, densification stats at zero.
  void append(const GaussianTensors& rows, Adam* adam = nullptr);
  /// Keeps rows where keep_mask (N, bool) is true; moments and stats of survivors are preserved.
  void keep(const torch::Tensor& keep_mask, Adam* adam = nullptr);
  /// Replaces the rows by rows `indices` (int64 (K), any order) of the current ones followed by `extra`
  /// (may be null), in one pass over every tensor: gathered rows keep their optimizer moments and
  /// densification statistics, the extra rows start at zero. No host synchronisation.
  void gatherAndAppend(const torch::Tensor& indices, const GaussianTensors* extra, Adam* adam = nullptr);
  /// Removes rows where remove_mask (N, bool) is true (keep(!remove_mask)).
  void remove(const torch::Tensor& remove_mask, Adam* adam = nullptr);
  /// Detached copies of the rows `indices` (int64 (M)) or `mask` (bool (N)).
  GaussianTensors rows(const torch::Tensor& indices_or_mask) const;
  /// Every row, detached but NOT copied: the live tensors, valid until the model next changes (a reader
  /// holding the owner's lock copies them, e.g. by append() onto an empty model).
  GaussianTensors allRows() const;
  /// Overwrites the raw values of group `g` at rows `indices` (int64 (M)) in place (no grad); the
  /// optimizer moments are kept (the rows are the same Gaussians).
  void assignRows(ParamGroup g, const torch::Tensor& indices, const torch::Tensor& values);
  /// Replaces the whole of group `g` by `values` (same shape) and zeroes its moments in `adam`
  /// (3DGS replace_tensor_to_optimizer, used by opacity reset).
  void replaceParam(ParamGroup g, const torch::Tensor& values, Adam* adam = nullptr);
  /// Applies the rigid motion T (point_new = T * point_old) to the Gaussians in `mask` (N, bool):
  /// means rotate and translate, rotations are left-multiplied by T's rotation. Used to move
  /// Gaussians with their keyframe after loop closure. Moments are kept.
  void transformGaussians(const torch::Tensor& mask, const Eigen::Isometry3d& T_new_old);
  /// Removes every Gaussian (and resets the optimizer state if adam != null).
  void clear(Adam* adam = nullptr);

  // ---- densification statistics (3DGS add_densification_stats) -------------------------------
  /// (N,1) running sum of |dL/dmeans2d| (NDC units) over the views where the Gaussian was visible.
  const torch::Tensor& gradAccum() const { return grad_accum_; }
  /// (N,1) number of views accumulated into gradAccum.
  const torch::Tensor& gradDenom() const { return grad_denom_; }
  /// (N) maximum screen radius (pixels) seen since the last densification.
  const torch::Tensor& maxRadii2D() const { return max_radii2d_; }
  /// After backward of a render: accumulates |means2d.grad()[:, :2]| for visible Gaussians,
  /// increments their denominator and updates maxRadii2D with radii. Throws InputError if
  /// means2d has no grad or sizes differ from size().
  void addDensificationStats(const RenderResult& render);
  /// The same from the parts: dL/dmeans2d (N,2), radii (N) int32, visibility (N) bool.
  void addDensificationStats(const torch::Tensor& means2d_grad, const torch::Tensor& radii, const torch::Tensor& visibility);

  // ---- Training without the autograd engine (CUDA) -------------------------------------------------
  /// True on CUDA float32 without the smoothing filter in a build with the CUDA kernels: the mapper then
  /// trains through renderPass() + setGradients() instead of render() + backward().
  bool trainsWithoutAutograd() const;
  /// RawRenderPass over this model's raw tensors at the active SH degree (throws unless trainsWithoutAutograd()).
  /// abs_means2d_grad: its backward's dL/dmeans2d is the per-pixel absolute sum (raster rule 12).
  RawRenderPass renderPass(const raster::CameraParams& camera, const std::array<float, 3>& background,
                           bool abs_means2d_grad = false) const;
  /// Sets the parameter gradients from RawRenderPass::backward's result (its first six entries).
  void setGradients(const std::array<torch::Tensor, 7>& grads);
  void resetDensificationStats();

  // ---- 3D smoothing filter (Mip-Splatting eq. 9; MapperTrainingOptions::smoothing_filter_3d) --------
  /// (N,1) variance added to every Gaussian's covariance at render time; undefined = no filter. It is
  /// not resized by density control: set it again after the Gaussian count changes (render throws on
  /// a size mismatch).
  void setSmoothingVariance(const torch::Tensor& variance);
  const torch::Tensor& smoothingVariance() const { return smoothing_var_; }
  /// Scales and opacities as rendered: sqrt(s^2 + var) per axis (the covariance R S^2 R^T + var I has
  /// eigenvalues s_i^2 + var), opacity x prod_i s_i / sqrt(s_i^2 + var) = sqrt(det S / det(S + var I)).
  /// Without a filter: scales() and opacities().
  torch::Tensor renderScales() const;
  torch::Tensor renderOpacities() const;
  /// A copy with the filter folded into log-scales and opacity logits (no filter left): renders the
  /// same, and is what a plain 3DGS PLY can store.
  GaussianModel withSmoothingBaked() const;

  // ---- rendering ---------------------------------------------------------------------------------
  /// Renders the map with settings.sh_degree (<= maxShDegree) and settings.background;
  /// settings.sh_coeffs is set to shCoeffs(). The result's means2d collects dL/dmeans2d.
  RenderResult render(const raster::CameraParams& camera, const raster::RasterSettings& settings) const;
  /// Same with the active SH degree and the given background.
  RenderResult render(const raster::CameraParams& camera, const std::array<float, 3>& background = {0, 0, 0}) const;
  /// The settings render() and renderPass() use: the active SH degree, `background`, and with abs_means2d_grad the
  /// backward's dL/dmeans2d as the per-pixel absolute sum (raster rule 12). shCoeffs() is filled in at render time.
  raster::RasterSettings renderSettings(const std::array<float, 3>& background, bool abs_means2d_grad = false) const;

 private:
  void setParam(ParamGroup g, torch::Tensor value);  // detaches, sets requires_grad
  void checkAdam(const Adam* adam, const char* where) const;
  /// Throws InputError naming the field unless `r`'s tensors are rows of this model's shapes.
  void checkRows(const GaussianTensors& r, const std::string& where) const;

  int max_sh_degree_;
  int active_sh_degree_ = 0;
  torch::Device device_;
  torch::Dtype dtype_;
  std::array<torch::Tensor, kNumParamGroups> params_;
  torch::Tensor keyframe_ids_;
  torch::Tensor grad_accum_, grad_denom_, max_radii2d_;
  torch::Tensor smoothing_var_;
};

/// Renders a model (free-function form of GaussianModel::render).
RenderResult render(const GaussianModel& model, const raster::CameraParams& camera,
                    const raster::RasterSettings& settings);

}  // namespace geogs::mapper
