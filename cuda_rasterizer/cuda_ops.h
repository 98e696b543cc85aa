// Fused CUDA operations for the mapping step, beside the rasterizer (cuda/cuda_ops.cu):
//   * l1DssimLossCuda: the photometric loss (1 - lambda) L1 + lambda (1 - SSIM) of 3DGS /
//     Photo-SLAM and its gradient w.r.t. the rendered image, in two kernels and one workspace;
//   * adamStepCuda: one Adam step (torch.optim.Adam semantics) fused with the chain rule through
//     the parameter's activation and the re-activation of the updated parameter;
//   * adamStepGroupsCuda: every parameter group's Adam step in one launch (the mapper's optimiser);
//   * densificationStatsCuda: the density-control statistics of one iteration in one launch;
//   * meanSquaredKnnDistancesCuda: the seeding / ED-footprint k-NN, exact (the host searches' doubles).
// Plain C++ declarations (no CUDA or libtorch headers); all pointers are device pointers and
// `stream` is a cudaStream_t. Defined only in CUDA builds of geogs_raster_cuda: call them under
// `#if GEOGS_HAVE_CUDA_KERNELS` (the target's public compile definition).
#pragma once

#include <cstddef>
#include <cstdint>

#include "core/error.h"

namespace geogs::raster {

constexpr int kSsimWindow = 11;       // 11x11 Gaussian window (Wang et al. 2004; 3DGS ssim())
constexpr float kSsimSigma = 1.5f;    // its standard deviation in pixels

struct L1DssimOptions {
  /// loss = (1 - lambda_dssim) * mean|image - target| + lambda_dssim * (1 - mean SSIM).
  /// 0.2: the weight of 3DGS (Kerbl et al. 2023, Sec. 7.1) and Photo-SLAM.
  float lambda_dssim = 0.2f;
  /// SSIM stabilisers (K1 L)^2 and (K2 L)^2 with K1 = 0.01, K2 = 0.03 and dynamic range L = 1
  /// (Wang et al. 2004), as 3DGS uses for images in [0, 1].
  float c1 = 0.0001f;
  float c2 = 0.0009f;

  /// Throws geogs::InputError "L1DssimOptions: <field> = <value>: must be <rule>".
  void Check() const {
    GEOGS_CHECK_OPTION("L1DssimOptions", *this, lambda_dssim, lambda_dssim >= 0.f && lambda_dssim <= 1.f,
                       "in [0, 1]");
    GEOGS_CHECK_OPTION("L1DssimOptions", *this, c1, c1 > 0.f && c1 < 1.f, "in (0, 1)");
    GEOGS_CHECK_OPTION("L1DssimOptions", *this, c2, c2 > 0.f && c2 < 1.f, "in (0, 1)");
  }
};

/// Device workspace the loss needs for a (channels, height, width) image, in bytes.
size_t l1DssimWorkspaceBytes(int channels, int height, int width);

/// SSIM is computed per channel with the normalised 11x11 Gaussian window and zero padding outside
/// the image (torch conv2d with padding 5, as in 3DGS's ssim()), averaged over all C*H*W values.
/// image, target: (C, H, W) planar. Writes the scalar loss to `loss` (device float) and, when
/// dL_dimage is non-null, the gradient of that scalar w.r.t. `image` ((C, H, W), overwritten).
/// No host synchronisation.
void l1DssimLossCuda(const float* image, const float* target, int channels, int height, int width,
                     const L1DssimOptions& options, float* loss, float* dL_dimage, void* workspace,
                     void* stream);

struct AdamOptions {
  float beta1 = 0.9f;    // first-moment decay (Kingma & Ba 2015; torch default)
  float beta2 = 0.999f;  // second-moment decay (torch default)
  /// Denominator guard. 1e-15: the value 3DGS and Photo-SLAM use (their gradients are tiny, a
  /// torch-default 1e-8 would damp the updates of barely visible Gaussians).
  float eps = 1e-15f;

  void Check() const {
    GEOGS_CHECK_OPTION("AdamOptions", *this, beta1, beta1 >= 0.f && beta1 < 1.f, "in [0, 1)");
    GEOGS_CHECK_OPTION("AdamOptions", *this, beta2, beta2 >= 0.f && beta2 < 1.f, "in [0, 1)");
    GEOGS_CHECK_OPTION("AdamOptions", *this, eps, eps > 0.f, "> 0");
  }
};

/// How the optimised (raw) parameter maps to the value the rasterizer consumes.
enum class Activation : int {
  kIdentity = 0,  // means, SH, quaternions
  kExp = 1,       // log-scales -> scales
  kSigmoid = 2,   // opacity logits -> opacities
};

/// One Adam step on n raw parameters `param`, given `grad` = dL/d act(param) (what backwardCuda
/// returns); the chain rule d act / d param is applied inside. torch.optim.Adam update, bias
/// corrected with `step` (>= 1, the count including this step):
///   g = grad * act'(param); m = b1 m + (1 - b1) g; v = b2 v + (1 - b2) g^2;
///   param -= lr / (1 - b1^step) * m / (sqrt(v) / sqrt(1 - b2^step) + eps).
/// When `activated` is non-null, act(param) of the updated parameter is written there (the next
/// forward's input), saving a separate activation pass.
void adamStepCuda(float* param, const float* grad, float* exp_avg, float* exp_avg_sq, size_t n, float lr,
                  int step, Activation activation, float* activated, const AdamOptions& options, void* stream);

/// One parameter group of adamStepGroupsCuda (device pointers; n values in rows of row_width).
struct AdamGroupArgs {
  float* param = nullptr;          // (n) raw parameter, updated in place
  const float* grad = nullptr;     // (n) dL/dparam (no activation: the chain rule already applied)
  float* exp_avg = nullptr;        // (n) first moment m
  float* exp_avg_sq = nullptr;     // (n) second moment v
  size_t n = 0;                    // values, = rows * row_width
  int row_width = 1;               // values per Gaussian row: row of value i is i / row_width
  float lr = 0.f;                  // learning rate of this group
  int step = 1;                    // this group's step count, including this step (>= 1)
};
constexpr int kMaxAdamGroups = 8;

/// One launch for up to kMaxAdamGroups groups: the Adam update of adamStepCuda with the identity
/// activation, bias corrected per group with its own `step`. `visible` ((rows) bytes, 0 / 1; may be
/// null): when given, values of a row with visible == 0 keep param, m and v unchanged (sparse Adam);
/// every group must then have n / row_width == visible rows (the caller checks). No host sync.
void adamStepGroupsCuda(const AdamGroupArgs* groups, int num_groups, const uint8_t* visible,
                        const AdamOptions& options, void* stream);

/// 3DGS add_densification_stats in one launch, for n Gaussians (device pointers):
///   visible = radii > 0;  accum += visible ? |grad2d| : 0;  denom += visible;
///   max_radii = max(max_radii, radii)
/// grad2d (n, 2) dL/dmeans2d; radii (n) int32; accum, denom, max_radii (n) float, updated in place.
void densificationStatsCuda(const float* grad2d, const int32_t* radii, float* accum, float* denom, float* max_radii,
                            size_t n, void* stream);

constexpr int kMaxKnn = 32;  // neighbours per query at most (the mapper's seeding.knn_k range)

/// For each of the n points (dim = 2 or 3 floats per row, device memory, finite): the mean squared Euclidean
/// distance to its min(k, n - 1) nearest OTHER points (duplicates count, at distance 0), or -1 when n == 1.
/// Computed as the host searches compute it (gaussian_mapper/initialization.cpp): float squared distances
/// with every operation rounded on its own, the kept ones summed ascending in double, so the results equal
/// them bit for bit. Brute force (n^2 distance tests, no workspace, no host sync): meant for the
/// 10^3 - 10^5 points of one seeding or ED step. points (n, dim) float; out (n) double. k in [1, kMaxKnn].
void meanSquaredKnnDistancesCuda(const float* points, int64_t n, int dim, int k, double* out, void* stream);

}  // namespace geogs::raster
