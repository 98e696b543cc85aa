#include "gaussian_mapper/mapper_options.h"

#include <yaml-cpp/yaml.h>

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
#include "core/text_parse.h"

namespace geogs::mapper {

const char* toString(ScaleInitRule rule) {
  return rule == ScaleInitRule::kKnn ? "knn" : "camera_aware";
}
const char* toString(EdResidualNorm norm) { return norm == EdResidualNorm::kL1 ? "l1" : "mean_rgb"; }
const char* toString(IterationBudget budget) {
  return budget == IterationBudget::kContinuous ? "continuous" : "fixed_per_keyframe";
}

// ------------------------------------------------------------------------------------------------
// Check()
// ------------------------------------------------------------------------------------------------
void KeyframeScheduleOptions::Check() const {
  const char* s = "KeyframeScheduleOptions";
  GEOGS_CHECK_OPTION(s, *this, min_num_initial_map_kfs, min_num_initial_map_kfs >= 1, ">= 1");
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
  GEOGS_CHECK_OPTION(s, *this, lambda_dssim, std::isfinite(lambda_dssim) && lambda_dssim >= 0 && lambda_dssim <= 1,
                     "in [0, 1]");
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
// YAML
// ------------------------------------------------------------------------------------------------
namespace {

std::string at(const std::string& where, const YAML::Node& node) {
  const YAML::Mark m = node.Mark();
  if (m.line < 0) return where;
  return where + ":" + std::to_string(m.line + 1);
}

std::string scalarText(const YAML::Node& node) {
  if (node.IsScalar()) return node.Scalar();
  std::ostringstream os;
  os << node;
  return os.str();
}

using Setter = std::function<void(const YAML::Node&, const std::string& where, const std::string& key)>;
/// One key of the schema: how a YAML scalar sets the field, and how the field is written back (the text
/// read back by `set` gives the same value: doubles in the shortest form that round-trips).
struct Field {
  Setter set;
  std::function<std::string()> get;
};

template <typename T>
T convert(const YAML::Node& node, const std::string& where, const std::string& key, const char* type_name) {
  if (!node.IsScalar()) throwInputError(at(where, node), key, scalarText(node), std::string("must be a ") + type_name);
  try {
    return node.as<T>();
  } catch (const YAML::Exception&) {
    throwInputError(at(where, node), key, scalarText(node), std::string("must be a ") + type_name);
  }
}

/// A decimal integer; `negative` receives the sign. Parsed from the text, not with yaml-cpp's as<int>(), which
/// reads a leading 0 as octal ("010" -> 8) and rejects "08000": a config value is decimal whatever its zeros.
unsigned long long decimalMagnitude(const YAML::Node& n, const std::string& where, const std::string& key,
                                    const char* type_name, bool* negative) {
  if (!n.IsScalar()) throwInputError(at(where, n), key, scalarText(n), std::string("must be a ") + type_name);
  const std::string& t = n.Scalar();
  *negative = !t.empty() && t[0] == '-';
  const size_t first = (!t.empty() && (t[0] == '+' || t[0] == '-')) ? 1 : 0;
  bool digits = first < t.size();
  for (size_t j = first; j < t.size(); ++j) digits = digits && std::isdigit(static_cast<unsigned char>(t[j]));
  if (!digits) throwInputError(at(where, n), key, t, std::string("must be a ") + type_name);
  errno = 0;
  const unsigned long long v = std::strtoull(t.c_str() + first, nullptr, 10);
  if (errno == ERANGE) throwInputError(at(where, n), key, t, std::string("must be a ") + type_name + " (out of range)");
  return v;
}

Field intField(int& field) {
  return {[&field](const YAML::Node& n, const std::string& where, const std::string& key) {
    bool neg = false;
    const unsigned long long m = decimalMagnitude(n, where, key, "integer", &neg);
    const unsigned long long limit = neg ? 1ull + static_cast<unsigned long long>(std::numeric_limits<int>::max())
                                         : static_cast<unsigned long long>(std::numeric_limits<int>::max());
    if (m > limit) throwInputError(at(where, n), key, n.Scalar(), "must be a 32-bit integer (out of range)");
    field = neg ? static_cast<int>(-static_cast<long long>(m)) : static_cast<int>(m);
  }, [&field] { return std::to_string(field); }};
}
Field i64Field(int64_t& field) {
  return {[&field](const YAML::Node& n, const std::string& where, const std::string& key) {
    bool neg = false;
    const unsigned long long m = decimalMagnitude(n, where, key, "integer", &neg);
    const unsigned long long limit = neg ? 1ull + static_cast<unsigned long long>(std::numeric_limits<int64_t>::max())
                                         : static_cast<unsigned long long>(std::numeric_limits<int64_t>::max());
    if (m > limit) throwInputError(at(where, n), key, n.Scalar(), "must be a 64-bit integer (out of range)");
    field = neg ? -static_cast<int64_t>(m - 1) - 1 : static_cast<int64_t>(m);
  }, [&field] { return std::to_string(field); }};
}
Field u64Field(uint64_t& field) {
  return {[&field](const YAML::Node& n, const std::string& where, const std::string& key) {
    bool neg = false;
    const unsigned long long m = decimalMagnitude(n, where, key, "non-negative integer", &neg);
    if (neg && m != 0) throwInputError(at(where, n), key, n.Scalar(), "must be a non-negative integer");
    field = static_cast<uint64_t>(m);
  }, [&field] { return std::to_string(field); }};
}
Field doubleField(double& field) {
  return {[&field](const YAML::Node& n, const std::string& where, const std::string& key) {
    const double v = convert<double>(n, where, key, "number");
    if (!std::isfinite(v)) throwInputError(at(where, n), key, scalarText(n), "must be a finite number");
    field = v;
  }, [&field] { return exactDoubleText(field); }};
}
Field boolField(bool& field) {
  return {[&field](const YAML::Node& n, const std::string& where, const std::string& key) {
    field = convert<bool>(n, where, key, "boolean (true/false)");
  }, [&field] { return std::string(field ? "true" : "false"); }};
}
/// A string naming one of `names` (the first of each pair), stored as its enum value.
template <typename E>
Field enumField(E& field, std::vector<std::pair<std::string, E>> names) {
  auto get = [&field, names] {
    for (const auto& [name, value] : names)
      if (field == value) return name;
    return std::string("?");
  };
  return {[&field, names = std::move(names)](const YAML::Node& n, const std::string& where, const std::string& key) {
    const std::string v = convert<std::string>(n, where, key, "string");
    std::string allowed;
    for (const auto& [name, value] : names) {
      if (v == name) {
        field = value;
        return;
      }
      allowed += (allowed.empty() ? "" : " or ") + name;
    }
    throwInputError(at(where, n), key, v, "must be " + allowed);
  }, get};
}

using Section = std::map<std::string, Field>;

std::map<std::string, Section> schema(GaussianMapperOptions& o) {
  std::map<std::string, Section> s;
  auto& k = o.keyframes;
  s["keyframes"] = {
      {"min_num_initial_map_kfs", intField(k.min_num_initial_map_kfs)},
      {"new_keyframe_times_of_use", intField(k.new_keyframe_times_of_use)},
      {"local_ba_increased_times_of_use", intField(k.local_ba_increased_times_of_use)},
      {"loop_closure_increased_times_of_use", intField(k.loop_closure_increased_times_of_use)},
      {"pyramid_enabled", boolField(k.pyramid_enabled)},
      {"pyramid_num_sub_levels", intField(k.pyramid_num_sub_levels)},
      {"pyramid_sub_level_times_of_use", intField(k.pyramid_sub_level_times_of_use)},
  };
  auto& p = o.optimization;
  s["optimization"] = {
      {"position_lr_init", doubleField(p.position_lr_init)},
      {"position_lr_final", doubleField(p.position_lr_final)},
      {"position_lr_delay_mult", doubleField(p.position_lr_delay_mult)},
      {"position_lr_delay_steps", intField(p.position_lr_delay_steps)},
      {"position_lr_max_steps", intField(p.position_lr_max_steps)},
      {"feature_lr", doubleField(p.feature_lr)},
      {"opacity_lr", doubleField(p.opacity_lr)},
      {"scaling_lr", doubleField(p.scaling_lr)},
      {"rotation_lr", doubleField(p.rotation_lr)},
      {"lambda_dssim", doubleField(p.lambda_dssim)},
      {"sh_degree", intField(p.sh_degree)},
      {"sh_increase_interval", intField(p.sh_increase_interval)},
  };
  auto& d = o.densification;
  s["densification"] = {
      {"densification_interval", intField(d.densification_interval)},
      {"densify_from_iter", intField(d.densify_from_iter)},
      {"densify_until_iter", intField(d.densify_until_iter)},
      {"densify_grad_threshold", doubleField(d.densify_grad_threshold)},
      {"densify_min_opacity", doubleField(d.densify_min_opacity)},
      {"percent_dense", doubleField(d.percent_dense)},
      {"prune_big_point_after_iter", intField(d.prune_big_point_after_iter)},
      {"max_screen_size", intField(d.max_screen_size)},
      {"keep_stats_on_insertion", boolField(d.keep_stats_on_insertion)},
      {"step_on_densify_iteration", boolField(d.step_on_densify_iteration)},
      {"big_point_world_size_factor", doubleField(d.big_point_world_size_factor)},
      {"opacity_reset_interval", intField(d.opacity_reset_interval)},
      {"transmittance_preserving", boolField(d.transmittance_preserving)},
  };
  auto& e = o.seeding;
  s["seeding"] = {
      {"min_depth", doubleField(e.min_depth)},
      {"max_depth", doubleField(e.max_depth)},
      {"from_map_points", boolField(e.from_map_points)},
      {"min_map_points_per_batch", intField(e.min_map_points_per_batch)},
      {"from_depth_at_keypoints", boolField(e.from_depth_at_keypoints)},
      {"depth_cache_keyframes", intField(e.depth_cache_keyframes)},
      {"depth_at_map_point_projections", boolField(e.depth_at_map_point_projections)},
      {"depth_seeds_before_initial_mapping", boolField(e.depth_seeds_before_initial_mapping)},
      {"depth_grid_stride", intField(e.depth_grid_stride)},
      {"initial_opacity", doubleField(e.initial_opacity)},
      {"scale_rule", enumField(e.scale_rule, {{"knn", ScaleInitRule::kKnn}, {"camera_aware", ScaleInitRule::kCameraAware}})},
      {"knn_k", intField(e.knn_k)},
      {"cs_lambda", doubleField(e.cs_lambda)},
      {"cs_lambda_rule", enumField(e.cs_lambda_rule, {{"fixed", CsLambdaRule::kFixed}, {"coverage", CsLambdaRule::kCoverage}})},
      {"cs_coverage", doubleField(e.cs_coverage)},
  };
  auto& g = o.error_guided;
  s["error_guided"] = {
      {"enabled", boolField(g.enabled)},
      {"period", intField(g.period)},
      {"residual_threshold", doubleField(g.residual_threshold)},
      {"residual_norm", enumField(g.residual_norm, {{"l1", EdResidualNorm::kL1}, {"mean_rgb", EdResidualNorm::kMeanRgb}})},
      {"depth_edge_threshold", doubleField(g.depth_edge_threshold)},
      {"sample_fraction", doubleField(g.sample_fraction)},
      {"max_spawn_per_step", intField(g.max_spawn_per_step)},
      {"max_total_gaussians", i64Field(g.max_total_gaussians)},
      {"initial_opacity", doubleField(g.initial_opacity)},
  };
  auto& t = o.training;
  s["training"] = {
      {"budget", enumField(t.budget, {{"continuous", IterationBudget::kContinuous}, {"fixed_per_keyframe", IterationBudget::kFixedPerKeyframe}})},
      {"max_num_iterations", intField(t.max_num_iterations)},
      {"iterations_per_keyframe", intField(t.iterations_per_keyframe)},
      {"resolution_scale", doubleField(t.resolution_scale)},
      {"deterministic", boolField(t.deterministic)},
      {"seed", u64Field(t.seed)},
      {"z_near", doubleField(t.z_near)},
      {"z_far", doubleField(t.z_far)},
      {"white_background", boolField(t.white_background)},
      {"min_scene_extent", doubleField(t.min_scene_extent)},
      {"smoothing_filter_3d", boolField(t.smoothing_filter_3d)},
      {"smoothing_filter_variance", doubleField(t.smoothing_filter_variance)},
      {"smoothing_filter_interval", intField(t.smoothing_filter_interval)},
      {"max_iterations_per_second", doubleField(t.max_iterations_per_second)},
  };
  auto& u = o.output;
  s["output"] = {
      {"log_interval", intField(u.log_interval)},
      {"save_keyframe_renders", boolField(u.save_keyframe_renders)},
      {"profile_stages", boolField(u.profile_stages)},
  };
  return s;
}

GaussianMapperOptions fromNode(const YAML::Node& root, const std::string& where, bool require_all_sections) {
  GaussianMapperOptions o;
  if (root.IsNull()) {
    if (require_all_sections)
      throwInputError(where, "the file is empty (a mapper file names every section: see cfg/gaussian_mapper/)");
    o.Check();  // a text fragment: all defaults
    return o;
  }
  if (!root.IsMap()) throwInputError(at(where, root), "top level must be a map of sections");
  auto sections = schema(o);
  std::set<std::string> seen_sections;
  for (const auto& sec : root) {
    if (!sec.first.IsScalar()) throwInputError(at(where, sec.first), "section", scalarText(sec.first), "must be a name");
    const std::string name = sec.first.Scalar();
    // yaml-cpp keeps the last of two equal keys without a word: a second section would silently win.
    if (!seen_sections.insert(name).second)
      throwInputError(at(where, sec.first), "section", name, "appears twice (merge the two blocks)");
    auto it = sections.find(name);
    if (it == sections.end()) {
      std::string known;
      for (const auto& kv : sections) known += (known.empty() ? "" : ", ") + kv.first;
      throwInputError(at(where, sec.first), "section", name, "is unknown (known: " + known + ")");
    }
    if (sec.second.IsNull()) continue;
    if (!sec.second.IsMap()) throwInputError(at(where, sec.second), name, scalarText(sec.second), "must be a map");
    std::set<std::string> seen_keys;
    for (const auto& kv : sec.second) {
      if (!kv.first.IsScalar()) throwInputError(at(where, kv.first), name, scalarText(kv.first), "keys must be names");
      const std::string key = kv.first.Scalar();
      if (!seen_keys.insert(key).second)
        throwInputError(at(where, kv.first), name + "." + key, scalarText(kv.second), "is given twice");
      auto f = it->second.find(key);
      if (f == it->second.end())
        throwInputError(at(where, kv.first), name + "." + key, scalarText(kv.second), "unknown key");
      f->second.set(kv.second, where, name + "." + key);
    }
  }
  if (require_all_sections) {
    std::string missing;
    for (const auto& kv : sections)
      if (!seen_sections.count(kv.first)) missing += (missing.empty() ? "" : ", ") + kv.first;
    if (!missing.empty())
      throwInputError(where, "sections", "missing: " + missing,
                      "a mapper file must name every section (`name: {}` keeps its defaults)");
  }
  // Cross-field rules, reported with the file name (Check() names the struct and field).
  try {
    o.Check();
  } catch (const InputError& e) {
    throw InputError(where + ": " + e.what());
  }
  return o;
}

}  // namespace

GaussianMapperOptions parseGaussianMapperOptions(const std::string& yaml_text, const std::string& where,
                                                 bool require_all_sections) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::ParserException& e) {
    throwInputError(where + ":" + std::to_string(e.mark.line + 1), std::string("YAML syntax error: ") + e.msg);
  }
  try {
    return fromNode(root, where, require_all_sections);
  } catch (const YAML::Exception& e) {  // anything the checks above did not foresee still names the file
    throwInputError(where + ":" + std::to_string(e.mark.line + 1), std::string("YAML error: ") + e.msg);
  }
}

GaussianMapperOptions loadGaussianMapperOptions(const std::string& yaml_path) {
  std::error_code ec;
  if (std::filesystem::is_directory(yaml_path, ec))
    throwInputError(yaml_path, "is a directory, not a mapper options file");
  std::ifstream in(yaml_path);
  if (!in) throwInputError(yaml_path, "cannot open mapper options file");
  std::stringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throwInputError(yaml_path, "read error");
  return parseGaussianMapperOptions(ss.str(), yaml_path, /*require_all_sections=*/true);
}

void applyGaussianMapperOverrides(GaussianMapperOptions& options, const std::vector<std::string>& assignments,
                                  const std::string& where) {
  auto sections = schema(options);
  for (const std::string& a : assignments) {
    const size_t eq = a.find('=');
    const size_t dot = a.find('.');
    if (eq == std::string::npos || dot == std::string::npos || dot > eq || dot == 0 || dot + 1 == eq)
      throwInputError(where, "--set", a, "must be section.key=value, e.g. training.iterations_per_keyframe=200");
    const std::string name = a.substr(0, dot), key = a.substr(dot + 1, eq - dot - 1), value = a.substr(eq + 1);
    auto sec = sections.find(name);
    if (sec == sections.end()) {
      std::string known;
      for (const auto& kv : sections) known += (known.empty() ? "" : ", ") + kv.first;
      throwInputError(where, "--set " + a, name, "is not a mapper section (known: " + known + ")");
    }
    auto f = sec->second.find(key);
    if (f == sec->second.end()) throwInputError(where, "--set " + a, name + "." + key, "unknown key");
    // The value is read as the file's YAML scalar would be: the same types, the same decimal rule.
    YAML::Node node;
    try {
      node = YAML::Load(value);
    } catch (const YAML::Exception& e) {
      throwInputError(where, name + "." + key, value, std::string("is not a YAML scalar (") + e.msg + ")");
    }
    if (value.empty() || !node.IsScalar()) throwInputError(where, name + "." + key, value, "must be one scalar value");
    f->second.set(node, where, name + "." + key);
  }
  try {
    options.Check();
  } catch (const InputError& e) {
    throw InputError(where + " (after --set): " + e.what());
  }
}

std::string gaussianMapperOptionsToYaml(const GaussianMapperOptions& options, const std::string& comment) {
  GaussianMapperOptions copy = options;
  std::ostringstream os;
  os << comment;
  for (const auto& [name, fields] : schema(copy)) {
    os << name << ":\n";
    for (const auto& [key, field] : fields) os << "  " << key << ": " << field.get() << "\n";
  }
  return os.str();
}

}  // namespace geogs::mapper
