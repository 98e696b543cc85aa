#include "gaussian_mapper/training_schedule.h"

#include <algorithm>

namespace geogs::mapper {

TrainingSchedule::TrainingSchedule(const GaussianMapperOptions& options) : o_(options) { o_.Check(); }

int TrainingSchedule::shDegree(int64_t iteration) const {
  const int64_t steps = std::max<int64_t>(0, iteration) / o_.optimization.sh_increase_interval;
  return static_cast<int>(std::min<int64_t>(o_.optimization.sh_degree, steps));
}

bool TrainingSchedule::gatherDensificationStats(int64_t iteration) const {
  return iteration < o_.densification.densify_until_iter;
}

bool TrainingSchedule::densify(int64_t iteration) const {
  const auto& d = o_.densification;
  return iteration > d.densify_from_iter && iteration < d.densify_until_iter &&
         iteration % d.densification_interval == 0;
}

bool TrainingSchedule::pruneBigPoints(int64_t iteration) const {
  return iteration > o_.densification.prune_big_point_after_iter;
}

bool TrainingSchedule::resetOpacity(int64_t iteration) const {
  const auto& d = o_.densification;
  return d.opacity_reset_interval > 0 && iteration < d.densify_until_iter && iteration % d.opacity_reset_interval == 0;
}

bool TrainingSchedule::errorGuided(int64_t iteration) const {
  return o_.error_guided.enabled && iteration > 0 && iteration % o_.error_guided.period == 0;
}

int64_t TrainingSchedule::positionLrStep(int keyframe_times_used) const {
  return std::min<int64_t>(keyframe_times_used, o_.optimization.position_lr_max_steps);
}

GaussianLearningRates TrainingSchedule::learningRates() const {
  const auto& p = o_.optimization;
  GaussianLearningRates r;
  r.position_lr_init = p.position_lr_init;
  r.position_lr_final = p.position_lr_final;
  r.position_lr_delay_mult = p.position_lr_delay_mult;
  r.position_lr_delay_steps = p.position_lr_delay_steps;
  r.position_lr_max_steps = p.position_lr_max_steps;
  r.feature_lr = p.feature_lr;
  r.opacity_lr = p.opacity_lr;
  r.scaling_lr = p.scaling_lr;
  r.rotation_lr = p.rotation_lr;
  return r;
}

DensityControlOptions TrainingSchedule::densityControl(int64_t iteration) const {
  const auto& d = o_.densification;
  DensityControlOptions c;
  c.grad_threshold = d.densify_grad_threshold;
  c.percent_dense = d.percent_dense;
  c.min_opacity = d.densify_min_opacity;
  const bool big = pruneBigPoints(iteration);
  c.max_screen_size = big ? d.max_screen_size : 0.0;
  c.max_world_size_factor = big ? d.big_point_world_size_factor : 0.0;
  c.tpd = d.transmittance_preserving;
  return c;
}

int64_t TrainingSchedule::budget(size_t num_keyframes) const {
  if (o_.training.budget == IterationBudget::kFixedPerKeyframe)
    return static_cast<int64_t>(num_keyframes) * o_.training.iterations_per_keyframe;
  return o_.training.max_num_iterations;
}

bool TrainingSchedule::continueTail(int64_t iteration, int64_t stop_iteration) const {
  // Photo-SLAM: while (iter - stop <= n_delay || iter % interval <= n_delay), n_delay = 0.8 * interval.
  const int64_t interval = o_.densification.densification_interval;
  const int64_t n_delay = (interval * 8) / 10;
  if (iteration >= o_.training.max_num_iterations) return false;
  return iteration - stop_iteration <= n_delay || iteration % interval <= n_delay;
}

}  // namespace geogs::mapper
