// When things happen during mapping, as pure functions of the (1-based) iteration counter, so that the
// mapper thread, the synchronous step API and tests agree. Iteration k is the k-th optimisation step
// (Photo-SLAM increments its counter before training, so its first iteration is 1 as well).
#pragma once

#include <cstddef>
#include <cstdint>

#include "gaussian_mapper/density_control.h"
#include "gaussian_mapper/gaussian_model.h"
#include "gaussian_mapper/mapper_options.h"

namespace geogs::mapper {

class TrainingSchedule {
 public:
  explicit TrainingSchedule(const GaussianMapperOptions& options);

  /// Active SH degree: +1 every sh_increase_interval iterations up to sh_degree (3DGS oneupSHdegree at
  /// iteration % 1000 == 0, i.e. min(max, iteration / 1000)).
  int shDegree(int64_t iteration) const;
  /// Densification statistics are gathered while iteration < densify_until_iter.
  bool gatherDensificationStats(int64_t iteration) const;
  /// Clone/split/prune at iteration % interval == 0 with densify_from_iter < iteration < densify_until_iter.
  bool densify(int64_t iteration) const;
  /// Big-point pruning (screen and world size) is active after prune_big_point_after_iter.
  bool pruneBigPoints(int64_t iteration) const;
  /// Opacity reset every opacity_reset_interval iterations inside the densification window (3DGS);
  /// never when the interval is 0.
  bool resetOpacity(int64_t iteration) const;
  /// ED every K_ED iterations when enabled.
  bool errorGuided(int64_t iteration) const;
  /// Step fed to the position-lr decay: Photo-SLAM uses the chosen keyframe's use count, capped at
  /// position_lr_max_steps.
  int64_t positionLrStep(int keyframe_times_used) const;
  /// The 3DGS learning rates from the options.
  GaussianLearningRates learningRates() const;
  /// Density-control options for an iteration (big-point pruning only when pruneBigPoints(iteration)).
  DensityControlOptions densityControl(int64_t iteration) const;

  /// Iterations the budget allows for `num_keyframes` keyframes: fixed = per-keyframe * count;
  /// continuous = max_num_iterations.
  int64_t budget(size_t num_keyframes) const;
  /// Continuous-budget tail after the producer finished at `stop_iteration` (Photo-SLAM's third loop):
  /// keep training while fewer than 0.8 * densification_interval iterations have passed since the stop,
  /// or since the last densification (so the last densified Gaussians get optimised before saving).
  bool continueTail(int64_t iteration, int64_t stop_iteration) const;

 private:
  GaussianMapperOptions o_;
};

}  // namespace geogs::mapper
