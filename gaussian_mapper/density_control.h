// Adaptive density control of 3DGS (Kerbl et al. 2023, Sec. 5.2) as Photo-SLAM runs it, with the
// paper's Transmittance-Preserving Densification (TPD, geometry-aware-online-mapping.tex Eq.
// opacity_correction):
//   * clone  : Gaussians with mean view-space gradient >= grad_threshold and max scale
//              <= percent_dense * scene_extent are duplicated in place. With tpd, parent AND clone
//              get opacity 1 - sqrt(1 - alpha), so that at the centre pixel the pair transmits
//              (1 - alpha_hat)^2 = 1 - alpha, exactly what the parent alone did.
//   * split  : Gaussians above the gradient threshold with max scale > percent_dense * extent are
//              replaced by split_count children sampled from N(mean, Sigma) with scales divided by
//              0.8 * split_count (3DGS), same rotation, SH and opacity (tpd does not apply).
//   * prune  : opacity < min_opacity, or (max_screen_size > 0) max 2D radius > max_screen_size, or
//              (max_world_size_factor > 0) max world scale > factor * scene_extent.
// All as torch ops on the model's device with one host read per call (the five row counts, read together:
// the prune test of the densified set is evaluated on the parents' rows before it exists); the model is
// rebuilt in one gather + append per tensor, optimizer moments of survivors kept, new rows at zero
// (GaussianModel::gatherAndAppend). The seeded split sampling (generator_seed >= 0) adds a host-to-device
// copy of the normals (a stream synchronisation on CUDA); the default unseeded one draws on the device.
#pragma once

#include <cstdint>

#include "gaussian_mapper/adam.h"
#include "gaussian_mapper/gaussian_model.h"
#include "gaussian_mapper/stage_profile.h"

namespace geogs::mapper {

struct DensityControlOptions {
  double grad_threshold = 2e-4;        ///< > 0: mean |dL/dmeans2d| (NDC) that triggers densification (Photo-SLAM/3DGS)
  double percent_dense = 0.01;         ///< (0, 1]: clone/split boundary as a fraction of the scene extent (3DGS)
  double min_opacity = 0.005;          ///< [0, 1): prune below (3DGS uses 0.005)
  /// px, >= 0; 0 = off. Prune Gaussians whose max screen radius since the last densification
  /// exceeds this (3DGS uses 20 after the first opacity reset).
  double max_screen_size = 0.0;
  /// >= 0; 0 = off. Prune Gaussians whose largest scale exceeds factor * scene_extent (3DGS 0.1).
  double max_world_size_factor = 0.1;
  // Photo-SLAM / 3DGS defect, fixed here: their densification postfix (run by clone and split
  // BEFORE the prune test) resets max_radii2D to zeros, so "max_radii2D > max_screen_size" is
  // never true, and the world-size test is only OR-ed in inside the same `if (max_screen_size)`
  // branch. Here the screen-size test uses the radii recorded before densification (survivors keep
  // theirs, new children start at 0), and the world-size test runs whenever its factor is > 0.
  int split_count = 2;                 ///< >= 2: children per split Gaussian (3DGS N = 2)
  bool tpd = false;                    ///< Transmittance-Preserving Densification for clones (paper Eq. 11)
  void Check() const;
};

struct DensifySummary {
  int64_t cloned = 0;  ///< Gaussians cloned (each adds one)
  int64_t split = 0;   ///< parents split (each replaced by split_count children)
  int64_t pruned = 0;  ///< Gaussians removed by the prune step (after clone/split)
  int64_t before = 0;  ///< model size on entry
  int64_t after = 0;   ///< model size on exit
};

/// Clone, split then prune (3DGS densify_and_prune order: the split test uses the gradient
/// statistics of the pre-clone set; clones are not split in the same call). Resets the
/// densification statistics afterwards. `generator_seed` >= 0 makes the split sampling
/// deterministic (torch generator seeded per call); < 0 uses the global torch RNG.
/// Throws InputError on invalid options or scene_extent <= 0 / non-finite. A `timer` (the mapper's profile)
/// gets the decision and the building of new rows as kDensifyDecide and kDensifyBuild; the caller laps the rest.
DensifySummary densifyAndPrune(GaussianModel& model, Adam* adam, const DensityControlOptions& options,
                               double scene_extent, int64_t generator_seed = -1, StageTimer* timer = nullptr);

/// Only the pruning part (same masks as densifyAndPrune); returns the number removed.
int64_t prune(GaussianModel& model, Adam* adam, const DensityControlOptions& options, double scene_extent);

/// 3DGS reset_opacity: opacity <- min(opacity, max_opacity) (0.01), moments of the opacity group
/// zeroed (3DGS replaces the optimizer tensor).
void resetOpacity(GaussianModel& model, Adam* adam, double max_opacity = 0.01);

/// TPD closed form: 1 - sqrt(1 - alpha) (paper Eq. opacity_correction).
torch::Tensor transmittancePreservingOpacity(const torch::Tensor& alpha);
/// The same map on opacity logits, numerically stable (finite for every finite logit, also where
/// sigmoid(logit) rounds to 1): returns logit(1 - sqrt(1 - sigmoid(logit))).
torch::Tensor transmittancePreservingLogit(const torch::Tensor& logit);

}  // namespace geogs::mapper
