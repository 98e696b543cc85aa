#include "gaussian_mapper/mapper_options.h"

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <utility>
#include <vector>

#include "core/error.h"
#include "core/option_table.h"

namespace geogs::mapper {

const char* toString(ScaleInitRule rule) {
  return rule == ScaleInitRule::kKnn ? "knn" : "camera_aware";
}
const char* toString(EdResidualNorm norm) { return norm == EdResidualNorm::kL1 ? "l1" : "mean_rgb"; }
const char* toString(IterationBudget budget) {
  return budget == IterationBudget::kContinuous ? "continuous" : "fixed_per_keyframe";
}

SeedingOptions effectiveSeedingOptions(const GaussianMapperOptions& options) {
  SeedingOptions seeding = options.seeding;
  if (options.training.budget == IterationBudget::kContinuous && seeding.cs_coverage_continuous > 0)
    seeding.cs_coverage = seeding.cs_coverage_continuous;
  return seeding;
}

double effectiveEdMaxFocalPx(const GaussianMapperOptions& options) {
  const ErrorGuidedDensificationOptions& ed = options.error_guided;
  if (options.training.budget == IterationBudget::kContinuous && ed.max_focal_px_continuous > 0)
    return ed.max_focal_px_continuous;
  return ed.max_focal_px;
}

// ------------------------------------------------------------------------------------------------
// Check()
// ------------------------------------------------------------------------------------------------
void KeyframeScheduleOptions::Check() const {
  const char* s = "KeyframeScheduleOptions";
  GEOGS_CHECK_OPTION(s, *this, min_num_initial_map_kfs, min_num_initial_map_kfs >= 1, ">= 1");
  GEOGS_CHECK_OPTION(s, *this, training_start_kfs,
                     training_start_kfs >= 0 && training_start_kfs <= min_num_initial_map_kfs,
                     "0 (off) or in [1, min_num_initial_map_kfs]");
  GEOGS_CHECK_OPTION(s, *this, new_keyframe_times_of_use, new_keyframe_times_of_use >= 1, ">= 1");
  GEOGS_CHECK_OPTION(s, *this, local_ba_increased_times_of_use, local_ba_increased_times_of_use >= 0, ">= 0");
  GEOGS_CHECK_OPTION(s, *this, loop_closure_increased_times_of_use, loop_closure_increased_times_of_use >= 0,
                     ">= 0");
  // Level 0 has factor 0.5^num_sub_levels; beyond 4 levels a 640x480 frame would be below 40x30 px.
  GEOGS_CHECK_OPTION(s, *this, pyramid_num_sub_levels, pyramid_num_sub_levels >= 0 && pyramid_num_sub_levels <= 4,
                     "in [0, 4]");
  GEOGS_CHECK_OPTION(s, *this, pyramid_sub_level_times_of_use, pyramid_sub_level_times_of_use >= 0, ">= 0");
}

void MapperOptimizationOptions::Check() const {
  const char* s = "MapperOptimizationOptions";
  auto pos_finite = [](double v) { return std::isfinite(v) && v > 0; };
  GEOGS_CHECK_OPTION(s, *this, position_lr_init, pos_finite(position_lr_init), "finite and > 0");
  // The schedule decays from init to final (GaussianLearningRates::Check has the same rule).
  GEOGS_CHECK_OPTION(s, *this, position_lr_final,
                     pos_finite(position_lr_final) && position_lr_final <= position_lr_init,
                     "finite and in (0, position_lr_init]");
  GEOGS_CHECK_OPTION(s, *this, position_lr_delay_mult,
                     std::isfinite(position_lr_delay_mult) && position_lr_delay_mult > 0 &&
                         position_lr_delay_mult <= 1,
                     "in (0, 1]");
  GEOGS_CHECK_OPTION(s, *this, position_lr_delay_steps, position_lr_delay_steps >= 0, ">= 0");
  GEOGS_CHECK_OPTION(s, *this, position_lr_max_steps, position_lr_max_steps >= 1, ">= 1");
  GEOGS_CHECK_OPTION(s, *this, feature_lr, pos_finite(feature_lr), "finite and > 0");
  GEOGS_CHECK_OPTION(s, *this, opacity_lr, pos_finite(opacity_lr), "finite and > 0");
  GEOGS_CHECK_OPTION(s, *this, scaling_lr, pos_finite(scaling_lr), "finite and > 0");
  GEOGS_CHECK_OPTION(s, *this, rotation_lr, pos_finite(rotation_lr), "finite and > 0");
  GEOGS_CHECK_OPTION(s, *this, pose_rotation_lr, pos_finite(pose_rotation_lr), "finite and > 0");
  GEOGS_CHECK_OPTION(s, *this, pose_translation_lr, pos_finite(pose_translation_lr), "finite and > 0");
  GEOGS_CHECK_OPTION(s, *this, pose_refinement_after_uses, pose_refinement_after_uses >= 0, ">= 0");
  GEOGS_CHECK_OPTION(s, *this, lambda_dssim, std::isfinite(lambda_dssim) && lambda_dssim >= 0 && lambda_dssim <= 1,
                     "in [0, 1]");
  GEOGS_CHECK_OPTION(s, *this, depth_l1_weight, std::isfinite(depth_l1_weight) && depth_l1_weight >= 0,
                     "finite and >= 0");
  GEOGS_CHECK_OPTION(s, *this, sh_degree, sh_degree >= 0 && sh_degree <= 3, "in [0, 3]");
  GEOGS_CHECK_OPTION(s, *this, sh_increase_interval, sh_increase_interval >= 1, ">= 1");
}

void MapperDensificationOptions::Check() const {
  const char* s = "MapperDensificationOptions";
  GEOGS_CHECK_OPTION(s, *this, densification_interval, densification_interval >= 1, ">= 1");
  GEOGS_CHECK_OPTION(s, *this, densify_from_iter, densify_from_iter >= 0, ">= 0");
  GEOGS_CHECK_OPTION(s, *this, densify_until_iter, densify_until_iter >= densify_from_iter,
                     ">= densify_from_iter");
  GEOGS_CHECK_OPTION(s, *this, densify_grad_threshold,
                     std::isfinite(densify_grad_threshold) && densify_grad_threshold > 0, "finite and > 0");
  GEOGS_CHECK_OPTION(s, *this, densify_min_opacity,
                     std::isfinite(densify_min_opacity) && densify_min_opacity >= 0 && densify_min_opacity < 1,
                     "in [0, 1)");
  // A fraction of the scene extent (DensityControlOptions::Check has the same rule).
  GEOGS_CHECK_OPTION(s, *this, percent_dense, std::isfinite(percent_dense) && percent_dense > 0 && percent_dense <= 1,
                     "in (0, 1]");
  GEOGS_CHECK_OPTION(s, *this, prune_big_point_after_iter, prune_big_point_after_iter >= 0, ">= 0");
  GEOGS_CHECK_OPTION(s, *this, max_screen_size, max_screen_size >= 0, ">= 0 (0 = off)");
  GEOGS_CHECK_OPTION(s, *this, big_point_world_size_factor,
                     std::isfinite(big_point_world_size_factor) && big_point_world_size_factor > 0, "finite and > 0");
  GEOGS_CHECK_OPTION(s, *this, opacity_reset_interval, opacity_reset_interval >= 0, ">= 0 (0 = never)");
}

void SeedingOptions::Check() const {
  const char* s = "SeedingOptions";
  GEOGS_CHECK_OPTION(s, *this, min_depth, std::isfinite(min_depth) && min_depth >= 0, "finite and >= 0");
  GEOGS_CHECK_OPTION(s, *this, max_depth, std::isfinite(max_depth) && max_depth > min_depth,
                     "finite and > min_depth");
  GEOGS_CHECK_OPTION(s, *this, min_map_points_per_batch, min_map_points_per_batch >= 0, ">= 0");
  GEOGS_CHECK_OPTION(s, *this, depth_cache_keyframes, depth_cache_keyframes >= 1, ">= 1");
  GEOGS_CHECK_OPTION(s, *this, depth_grid_stride, depth_grid_stride >= 0, ">= 0 (0 = off)");
  GEOGS_CHECK_OPTION(s, *this, initial_opacity, std::isfinite(initial_opacity) && initial_opacity > 0 &&
                                                    initial_opacity < 1,
                     "in (0, 1)");
  GEOGS_CHECK_OPTION(s, *this, knn_k, knn_k >= 1 && knn_k <= 32, "in [1, 32]");
  GEOGS_CHECK_OPTION(s, *this, cs_lambda, std::isfinite(cs_lambda) && cs_lambda > 0, "finite and > 0");
  GEOGS_CHECK_OPTION(s, *this, cs_coverage, std::isfinite(cs_coverage) && cs_coverage > 0 && cs_coverage < 1,
                     "in (0, 1)");
  GEOGS_CHECK_OPTION(s, *this, cs_coverage_continuous,
                     std::isfinite(cs_coverage_continuous) && cs_coverage_continuous >= 0 &&
                         cs_coverage_continuous < 1,
                     "0 (= cs_coverage) or in (0, 1)");
}

void ErrorGuidedDensificationOptions::Check() const {
  const char* s = "ErrorGuidedDensificationOptions";
  GEOGS_CHECK_OPTION(s, *this, period, period >= 1, ">= 1");
  // e is in [0, 3] (L1 over three channels) or [0, 1] (mean): a tau at or above the top selects nothing.
  const double e_max = residual_norm == EdResidualNorm::kL1 ? 3.0 : 1.0;
  if (!(std::isfinite(residual_threshold) && residual_threshold >= 0 && residual_threshold < e_max))
    throwInputError(s, "residual_threshold", residual_threshold,
                    residual_norm == EdResidualNorm::kL1 ? "must be in [0, 3) (residual_norm l1)"
                                                         : "must be in [0, 1) (residual_norm mean_rgb)");
  GEOGS_CHECK_OPTION(s, *this, depth_edge_threshold,
                     std::isfinite(depth_edge_threshold) && depth_edge_threshold > 0, "finite and > 0");
  GEOGS_CHECK_OPTION(s, *this, sample_fraction,
                     std::isfinite(sample_fraction) && sample_fraction > 0 && sample_fraction <= 1, "in (0, 1]");
  GEOGS_CHECK_OPTION(s, *this, max_spawn_per_step, max_spawn_per_step >= 0, ">= 0 (0 = no cap, the paper)");
  GEOGS_CHECK_OPTION(s, *this, max_total_gaussians, max_total_gaussians >= 0, ">= 0 (0 = no guard)");
  GEOGS_CHECK_OPTION(s, *this, initial_opacity,
                     std::isfinite(initial_opacity) && initial_opacity > 0 && initial_opacity < 1, "in (0, 1)");
  GEOGS_CHECK_OPTION(s, *this, max_focal_px, max_focal_px == 0 || (std::isfinite(max_focal_px) && max_focal_px >= 1),
                     "0 (the training resolution) or finite and >= 1 px");
  GEOGS_CHECK_OPTION(s, *this, max_focal_px_continuous,
                     max_focal_px_continuous == 0 || (std::isfinite(max_focal_px_continuous) && max_focal_px_continuous >= 1),
                     "0 (max_focal_px) or finite and >= 1 px");
}

void MapperTrainingOptions::Check() const {
  const char* s = "MapperTrainingOptions";
  GEOGS_CHECK_OPTION(s, *this, max_num_iterations, max_num_iterations >= 1, ">= 1");
  GEOGS_CHECK_OPTION(s, *this, iterations_per_keyframe, iterations_per_keyframe >= 1, ">= 1");
  GEOGS_CHECK_OPTION(s, *this, resolution_scale,
                     resolution_scale == 1.0 || resolution_scale == 0.5 || resolution_scale == 0.25,
                     "one of 1, 0.5, 0.25");
  GEOGS_CHECK_OPTION(s, *this, z_near, std::isfinite(z_near) && z_near > 0, "finite and > 0");
  GEOGS_CHECK_OPTION(s, *this, z_far, std::isfinite(z_far) && z_far > z_near, "finite and > z_near");
  GEOGS_CHECK_OPTION(s, *this, min_scene_extent, std::isfinite(min_scene_extent) && min_scene_extent >= 0,
                     "finite and >= 0 (0 = no floor, Photo-SLAM)");
  GEOGS_CHECK_OPTION(s, *this, smoothing_filter_variance,
                     std::isfinite(smoothing_filter_variance) && smoothing_filter_variance > 0, "finite and > 0 (px^2)");
  GEOGS_CHECK_OPTION(s, *this, smoothing_filter_interval, smoothing_filter_interval >= 1, ">= 1");
  GEOGS_CHECK_OPTION(s, *this, max_iterations_per_second,
                     std::isfinite(max_iterations_per_second) && max_iterations_per_second >= 0.0, ">= 0 and finite (0 = no cap)");
  if (deterministic && budget != IterationBudget::kFixedPerKeyframe)
    throwInputError(s, "budget", toString(budget), "must be fixed_per_keyframe when deterministic is true");
}

void MapperOutputOptions::Check() const {
  GEOGS_CHECK_OPTION("MapperOutputOptions", *this, log_interval, log_interval >= 1, ">= 1");
}

void GaussianMapperOptions::Check() const {
  keyframes.Check();
  optimization.Check();
  densification.Check();
  seeding.Check();
  error_guided.Check();
  training.Check();
  output.Check();
}

// ------------------------------------------------------------------------------------------------
// The file's keys
// ------------------------------------------------------------------------------------------------
void bindGaussianMapperOptions(OptionTable& table, GaussianMapperOptions& o) {
  auto& k = o.keyframes;
  table.addInt("keyframes.min_num_initial_map_kfs", k.min_num_initial_map_kfs);
  table.addInt("keyframes.training_start_kfs", k.training_start_kfs);
  table.addInt("keyframes.new_keyframe_times_of_use", k.new_keyframe_times_of_use);
  table.addInt("keyframes.local_ba_increased_times_of_use", k.local_ba_increased_times_of_use);
  table.addInt("keyframes.loop_closure_increased_times_of_use", k.loop_closure_increased_times_of_use);
  table.addBool("keyframes.pyramid_enabled", k.pyramid_enabled);
  table.addInt("keyframes.pyramid_num_sub_levels", k.pyramid_num_sub_levels);
  table.addInt("keyframes.pyramid_sub_level_times_of_use", k.pyramid_sub_level_times_of_use);
  auto& p = o.optimization;
  table.addDouble("optimization.position_lr_init", p.position_lr_init);
  table.addDouble("optimization.position_lr_final", p.position_lr_final);
  table.addDouble("optimization.position_lr_delay_mult", p.position_lr_delay_mult);
  table.addInt("optimization.position_lr_delay_steps", p.position_lr_delay_steps);
  table.addInt("optimization.position_lr_max_steps", p.position_lr_max_steps);
  table.addDouble("optimization.feature_lr", p.feature_lr);
  table.addDouble("optimization.opacity_lr", p.opacity_lr);
  table.addDouble("optimization.scaling_lr", p.scaling_lr);
  table.addDouble("optimization.rotation_lr", p.rotation_lr);
  table.addDouble("optimization.lambda_dssim", p.lambda_dssim);
  table.addDouble("optimization.depth_l1_weight", p.depth_l1_weight);
  table.addBool("optimization.pose_refinement", p.pose_refinement);
  table.addBool("optimization.pose_init_from_previous", p.pose_init_from_previous);
  table.addInt("optimization.pose_refinement_after_uses", p.pose_refinement_after_uses);
  table.addDouble("optimization.pose_rotation_lr", p.pose_rotation_lr);
  table.addDouble("optimization.pose_translation_lr", p.pose_translation_lr);
  table.addInt("optimization.sh_degree", p.sh_degree);
  table.addInt("optimization.sh_increase_interval", p.sh_increase_interval);
  auto& d = o.densification;
  table.addInt("densification.densification_interval", d.densification_interval);
  table.addInt("densification.densify_from_iter", d.densify_from_iter);
  table.addInt("densification.densify_until_iter", d.densify_until_iter);
  table.addDouble("densification.densify_grad_threshold", d.densify_grad_threshold);
  table.addDouble("densification.densify_min_opacity", d.densify_min_opacity);
  table.addDouble("densification.percent_dense", d.percent_dense);
  table.addInt("densification.prune_big_point_after_iter", d.prune_big_point_after_iter);
  table.addInt("densification.max_screen_size", d.max_screen_size);
  table.addBool("densification.keep_stats_on_insertion", d.keep_stats_on_insertion);
  table.addBool("densification.step_on_densify_iteration", d.step_on_densify_iteration);
  table.addBool("densification.abs_gradient", d.abs_gradient);
  table.addDouble("densification.big_point_world_size_factor", d.big_point_world_size_factor);
  table.addInt("densification.opacity_reset_interval", d.opacity_reset_interval);
  table.addBool("densification.transmittance_preserving", d.transmittance_preserving);
  auto& e = o.seeding;
  table.addDouble("seeding.min_depth", e.min_depth);
  table.addDouble("seeding.max_depth", e.max_depth);
  table.addBool("seeding.from_map_points", e.from_map_points);
  table.addInt("seeding.min_map_points_per_batch", e.min_map_points_per_batch);
  table.addBool("seeding.from_depth_at_keypoints", e.from_depth_at_keypoints);
  table.addInt("seeding.depth_cache_keyframes", e.depth_cache_keyframes);
  table.addBool("seeding.depth_at_map_point_projections", e.depth_at_map_point_projections);
  table.addBool("seeding.depth_seeds_before_initial_mapping", e.depth_seeds_before_initial_mapping);
  table.addInt("seeding.depth_grid_stride", e.depth_grid_stride);
  table.addDouble("seeding.initial_opacity", e.initial_opacity);
  table.addEnum("seeding.scale_rule", e.scale_rule,
                {{"knn", ScaleInitRule::kKnn}, {"camera_aware", ScaleInitRule::kCameraAware}});
  table.addInt("seeding.knn_k", e.knn_k);
  table.addDouble("seeding.cs_lambda", e.cs_lambda);
  table.addEnum("seeding.cs_lambda_rule", e.cs_lambda_rule,
                {{"fixed", CsLambdaRule::kFixed}, {"coverage", CsLambdaRule::kCoverage}});
  table.addDouble("seeding.cs_coverage", e.cs_coverage);
  table.addDouble("seeding.cs_coverage_continuous", e.cs_coverage_continuous);
  auto& g = o.error_guided;
  table.addBool("error_guided.enabled", g.enabled);
  table.addInt("error_guided.period", g.period);
  table.addDouble("error_guided.residual_threshold", g.residual_threshold);
  table.addEnum("error_guided.residual_norm", g.residual_norm,
                {{"l1", EdResidualNorm::kL1}, {"mean_rgb", EdResidualNorm::kMeanRgb}});
  table.addDouble("error_guided.depth_edge_threshold", g.depth_edge_threshold);
  table.addDouble("error_guided.sample_fraction", g.sample_fraction);
  table.addInt("error_guided.max_spawn_per_step", g.max_spawn_per_step);
  table.addInt64("error_guided.max_total_gaussians", g.max_total_gaussians);
  table.addDouble("error_guided.initial_opacity", g.initial_opacity);
  table.addDouble("error_guided.max_focal_px", g.max_focal_px);
  table.addDouble("error_guided.max_focal_px_continuous", g.max_focal_px_continuous);
  auto& t = o.training;
  table.addEnum("training.budget", t.budget,
                {{"continuous", IterationBudget::kContinuous}, {"fixed_per_keyframe", IterationBudget::kFixedPerKeyframe}});
  table.addInt("training.max_num_iterations", t.max_num_iterations);
  table.addInt("training.iterations_per_keyframe", t.iterations_per_keyframe);
  table.addDouble("training.resolution_scale", t.resolution_scale);
  table.addBool("training.deterministic", t.deterministic);
  table.addUint64("training.seed", t.seed);
  table.addDouble("training.z_near", t.z_near);
  table.addDouble("training.z_far", t.z_far);
  table.addBool("training.white_background", t.white_background);
  table.addDouble("training.min_scene_extent", t.min_scene_extent);
  table.addBool("training.smoothing_filter_3d", t.smoothing_filter_3d);
  table.addDouble("training.smoothing_filter_variance", t.smoothing_filter_variance);
  table.addInt("training.smoothing_filter_interval", t.smoothing_filter_interval);
  table.addDouble("training.max_iterations_per_second", t.max_iterations_per_second);
  table.addBool("training.cuda_warm_up", t.cuda_warm_up);
  auto& u = o.output;
  table.addInt("output.log_interval", u.log_interval);
  table.addBool("output.save_keyframe_renders", u.save_keyframe_renders);
  table.addBool("output.profile_stages", u.profile_stages);
}

bool isGaussianMapperKey(const std::string& name) {
  GaussianMapperOptions o;
  OptionTable table;
  bindGaussianMapperOptions(table, o);
  return table.find(name) != nullptr;
}

namespace {
/// Check() once all sources are in, its message prefixed with where they came from.
void checkFrom(const GaussianMapperOptions& o, const std::string& where) {
  try {
    o.Check();
  } catch (const InputError& e) {
    throw InputError(where + ": " + e.what());
  }
}
}  // namespace

GaussianMapperOptions parseGaussianMapperOptions(const std::string& yaml_text, const std::string& where,
                                                 bool require_all_sections, const std::vector<std::string>& overrides) {
  GaussianMapperOptions o;
  OptionTable table;
  bindGaussianMapperOptions(table, o);
  readNestedYaml(table, yaml_text, where, require_all_sections);
  table.assign(overrides, "command line");
  checkFrom(o, overrides.empty() ? where : where + " (after --set)");
  return o;
}

GaussianMapperOptions loadGaussianMapperOptions(const std::string& yaml_path,
                                                const std::vector<std::string>& overrides) {
  std::error_code ec;
  if (std::filesystem::is_directory(yaml_path, ec))
    throwInputError(yaml_path, "is a directory, not a mapper options file");
  std::ifstream in(yaml_path);
  if (!in) throwInputError(yaml_path, "cannot open mapper options file");
  std::stringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throwInputError(yaml_path, "read error");
  return parseGaussianMapperOptions(ss.str(), yaml_path, /*require_all_sections=*/true, overrides);
}

void applyGaussianMapperOverrides(GaussianMapperOptions& options, const std::vector<std::string>& assignments,
                                  const std::string& where) {
  OptionTable table;
  bindGaussianMapperOptions(table, options);
  table.assign(assignments, where);
  checkFrom(options, where + " (after --set)");
}

std::string gaussianMapperOptionsToYaml(const GaussianMapperOptions& options, const std::string& comment) {
  GaussianMapperOptions copy = options;
  OptionTable table;
  bindGaussianMapperOptions(table, copy);
  return comment + writeNestedYaml(table);
}

}  // namespace geogs::mapper
