// Mapper options: defaults are valid, YAML errors name file, line, key and value, shipped configs load.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "tests/support/input_error.h"
#include "core/error.h"
#include "gaussian_mapper/mapper_options.h"

using namespace geogs;
using namespace geogs::mapper;

namespace {

using geogs::test::inputErrorOf;

/// The setting lines of a mapper YAML: comments, trailing blanks and empty lines dropped; the values of the
/// three ablation switches (TPD, CS, ED) replaced by "<switch>".
std::vector<std::string> settingLines(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::vector<std::string> out;
  std::string line;
  while (std::getline(in, line)) {
    line = line.substr(0, line.find('#'));
    while (!line.empty() && (line.back() == ' ' || line.back() == '\r')) line.pop_back();
    if (line.empty()) continue;
    for (const char* sw : {"  transmittance_preserving:", "  scale_rule:", "  enabled:"})
      if (line.rfind(sw, 0) == 0) line = std::string(sw) + " <switch>";
    out.push_back(line);
  }
  return out;
}

/// "section.key" -> value of a mapper file's settings (comments dropped).
std::map<std::string, std::string> settingMap(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::map<std::string, std::string> out;
  std::string line, section;
  while (std::getline(in, line)) {
    line = line.substr(0, line.find('#'));
    while (!line.empty() && (line.back() == ' ' || line.back() == '\r')) line.pop_back();
    if (line.empty()) continue;
    const size_t colon = line.find(':');
    if (colon == std::string::npos) continue;
    std::string value = line.substr(colon + 1);
    value.erase(0, value.find_first_not_of(' '));
    if (line[0] != ' ') {
      section = line.substr(0, colon);
      continue;
    }
    out[section + "." + line.substr(line.find_first_not_of(' '), colon - line.find_first_not_of(' '))] = value;
  }
  return out;
}

}  // namespace

TEST(MapperOptions, DefaultsArePhotoSlamAndPaperValues) {
  GaussianMapperOptions o;
  EXPECT_NO_THROW(o.Check());
  EXPECT_EQ(o.densification.densification_interval, 100);
  EXPECT_DOUBLE_EQ(o.optimization.lambda_dssim, 0.2);
  EXPECT_EQ(o.optimization.sh_increase_interval, 1000);
  EXPECT_DOUBLE_EQ(o.seeding.initial_opacity, 0.1);
  EXPECT_EQ(o.seeding.knn_k, 3);
  EXPECT_DOUBLE_EQ(o.seeding.cs_lambda, 1.0);
  EXPECT_EQ(o.error_guided.period, 100);
  EXPECT_DOUBLE_EQ(o.error_guided.residual_threshold, 0.02);
  EXPECT_DOUBLE_EQ(o.error_guided.depth_edge_threshold, 0.5);
  EXPECT_DOUBLE_EQ(o.error_guided.sample_fraction, 0.5);
  EXPECT_FALSE(o.training.smoothing_filter_3d);  // ours, off: Photo-SLAM's mapping
  EXPECT_DOUBLE_EQ(o.training.smoothing_filter_variance, 0.2);  // Mip-Splatting's value
  // What Photo-SLAM's code effectively runs (its source, not its config's intent).
  EXPECT_EQ(o.densification.densify_from_iter, 0);               // misspelt key read as 0
  EXPECT_EQ(o.densification.prune_big_point_after_iter, 30000);  // == densify_until_iter: never
  EXPECT_EQ(o.densification.max_screen_size, 20);
  EXPECT_DOUBLE_EQ(o.training.min_scene_extent, 0.0);            // no floor
  EXPECT_FALSE(o.densification.keep_stats_on_insertion);
  EXPECT_FALSE(o.densification.step_on_densify_iteration);
  EXPECT_FALSE(o.densification.abs_gradient);  // 3DGS / Photo-SLAM: the mean gradient
  EXPECT_FALSE(o.seeding.depth_at_map_point_projections);
  EXPECT_FALSE(o.seeding.depth_seeds_before_initial_mapping);
}

TEST(MapperOptions, ParsesEverySection) {
  const std::string y =
      "keyframes: {min_num_initial_map_kfs: 3, new_keyframe_times_of_use: 8}\n"
      "optimization: {lambda_dssim: 0.3, sh_degree: 2}\n"
      "densification: {transmittance_preserving: true, densify_from_iter: 500, abs_gradient: true}\n"
      "seeding: {scale_rule: camera_aware, cs_lambda: 1.5}\n"
      "error_guided: {enabled: true, max_spawn_per_step: 77}\n"
      "training: {budget: fixed_per_keyframe, iterations_per_keyframe: 50, resolution_scale: 0.25, seed: 9,\n"
      "           smoothing_filter_3d: true, smoothing_filter_variance: 0.3, smoothing_filter_interval: 50,\n"
      "           max_iterations_per_second: 250}\n"
      "output: {log_interval: 5}\n";
  const GaussianMapperOptions o = parseGaussianMapperOptions(y, "test.yaml");
  EXPECT_EQ(o.keyframes.min_num_initial_map_kfs, 3);
  EXPECT_EQ(o.keyframes.new_keyframe_times_of_use, 8);
  EXPECT_DOUBLE_EQ(o.optimization.lambda_dssim, 0.3);
  EXPECT_EQ(o.optimization.sh_degree, 2);
  EXPECT_TRUE(o.densification.transmittance_preserving);
  EXPECT_TRUE(o.densification.abs_gradient);
  EXPECT_EQ(o.densification.densify_from_iter, 500);
  EXPECT_EQ(o.seeding.scale_rule, ScaleInitRule::kCameraAware);
  EXPECT_DOUBLE_EQ(o.seeding.cs_lambda, 1.5);
  EXPECT_TRUE(o.error_guided.enabled);
  EXPECT_EQ(o.error_guided.max_spawn_per_step, 77);
  EXPECT_EQ(o.training.budget, IterationBudget::kFixedPerKeyframe);
  EXPECT_EQ(o.training.iterations_per_keyframe, 50);
  EXPECT_DOUBLE_EQ(o.training.resolution_scale, 0.25);
  EXPECT_EQ(o.training.seed, 9u);
  EXPECT_TRUE(o.training.smoothing_filter_3d);
  EXPECT_DOUBLE_EQ(o.training.smoothing_filter_variance, 0.3);
  EXPECT_EQ(o.training.smoothing_filter_interval, 50);
  EXPECT_DOUBLE_EQ(o.training.max_iterations_per_second, 250.0);
  EXPECT_EQ(o.output.log_interval, 5);
}

TEST(MapperOptions, UnknownKeyNamesFileLineAndKey) {
  // Photo-SLAM's silent defect: a misspelt key. Here it fails and says where.
  const std::string msg = inputErrorOf([] {
    parseGaussianMapperOptions("densification:\n  densification_interval: 100\n  densify_from_iter_: 1000\n", "m.yaml");
  });
  EXPECT_NE(msg.find("m.yaml:3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("densification.densify_from_iter_"), std::string::npos) << msg;
  EXPECT_NE(msg.find("unknown key"), std::string::npos) << msg;
}

TEST(MapperOptions, UnknownSectionIsAnError) {
  const std::string msg = inputErrorOf([] { parseGaussianMapperOptions("optimisation: {feature_lr: 0.1}\n", "m.yaml"); });
  EXPECT_NE(msg.find("optimisation"), std::string::npos) << msg;
  EXPECT_NE(msg.find("m.yaml:1"), std::string::npos) << msg;
}

TEST(MapperOptions, WrongTypeNamesKeyAndValue) {
  const std::string msg =
      inputErrorOf([] { parseGaussianMapperOptions("training:\n  iterations_per_keyframe: lots\n", "m.yaml"); });
  EXPECT_NE(msg.find("training.iterations_per_keyframe"), std::string::npos) << msg;
  EXPECT_NE(msg.find("lots"), std::string::npos) << msg;
  EXPECT_NE(msg.find("m.yaml:2"), std::string::npos) << msg;
  const std::string msg2 = inputErrorOf([] { parseGaussianMapperOptions("seeding: {scale_rule: big}\n", "m.yaml"); });
  EXPECT_NE(msg2.find("seeding.scale_rule"), std::string::npos) << msg2;
  EXPECT_NE(msg2.find("big"), std::string::npos) << msg2;
  const std::string msg3 = inputErrorOf([] { parseGaussianMapperOptions("error_guided: {enabled: maybe}\n", "m.yaml"); });
  EXPECT_NE(msg3.find("maybe"), std::string::npos) << msg3;
  const std::string msg4 = inputErrorOf([] { parseGaussianMapperOptions("training: {z_far: .nan}\n", "m.yaml"); });
  EXPECT_NE(msg4.find("training.z_far"), std::string::npos) << msg4;
}

TEST(MapperOptions, OutOfRangeValueNamesFieldValueAndRule) {
  const std::string msg = inputErrorOf([] { parseGaussianMapperOptions("training: {resolution_scale: 0.3}\n", "m.yaml"); });
  EXPECT_NE(msg.find("m.yaml"), std::string::npos) << msg;
  EXPECT_NE(msg.find("resolution_scale"), std::string::npos) << msg;
  EXPECT_NE(msg.find("0.3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("0.25"), std::string::npos) << msg;  // the rule lists the allowed values
  const std::string msg2 =
      inputErrorOf([] { parseGaussianMapperOptions("error_guided: {sample_fraction: 1.5}\n", "m.yaml"); });
  EXPECT_NE(msg2.find("sample_fraction = 1.5"), std::string::npos) << msg2;
  const std::string msg3 =
      inputErrorOf([] { parseGaussianMapperOptions("densification: {densify_from_iter: 10, densify_until_iter: 5}\n", "m"); });
  EXPECT_NE(msg3.find("densify_until_iter = 5"), std::string::npos) << msg3;
  const std::string msg4 =
      inputErrorOf([] { parseGaussianMapperOptions("training: {deterministic: true, budget: continuous}\n", "m"); });
  EXPECT_NE(msg4.find("deterministic"), std::string::npos) << msg4;
  const std::string msg5 =
      inputErrorOf([] { parseGaussianMapperOptions("training: {smoothing_filter_variance: -0.2}\n", "m"); });
  EXPECT_NE(msg5.find("smoothing_filter_variance = -0.2"), std::string::npos) << msg5;
  const std::string msg6 =
      inputErrorOf([] { parseGaussianMapperOptions("training: {max_iterations_per_second: -5}\n", "m"); });
  EXPECT_NE(msg6.find("max_iterations_per_second = -5"), std::string::npos) << msg6;
}

TEST(MapperOptions, RulesOfTheDerivedOptionsAreCheckedAtLoad) {
  // Both used to pass the loader and fail only mid-run (first densification / first keyframe).
  const std::string m1 = inputErrorOf([] { parseGaussianMapperOptions("densification: {percent_dense: 1.5}\n", "m.yaml"); });
  EXPECT_NE(m1.find("m.yaml"), std::string::npos) << m1;
  EXPECT_NE(m1.find("percent_dense = 1.5"), std::string::npos) << m1;
  const std::string m2 = inputErrorOf([] {
    parseGaussianMapperOptions("optimization: {position_lr_init: 0.0001, position_lr_final: 0.001}\n", "m.yaml");
  });
  EXPECT_NE(m2.find("position_lr_final"), std::string::npos) << m2;
  EXPECT_NE(m2.find("position_lr_init"), std::string::npos) << m2;  // the rule names the other field
}

TEST(MapperOptions, IntegersAreDecimalAndKeysUnique) {
  // yaml-cpp's as<int>() reads "010" as octal 8 and rejects "08000".
  EXPECT_EQ(parseGaussianMapperOptions("error_guided: {period: 010}\n", "m").error_guided.period, 10);
  EXPECT_EQ(parseGaussianMapperOptions("densification: {densify_until_iter: 08000}\n", "m")
                .densification.densify_until_iter,
            8000);
  EXPECT_EQ(parseGaussianMapperOptions("training: {seed: 18446744073709551615}\n", "m").training.seed,
            18446744073709551615ull);
  const std::string big = inputErrorOf([] { parseGaussianMapperOptions("error_guided: {period: 4294967297}\n", "m"); });
  EXPECT_NE(big.find("4294967297"), std::string::npos) << big;
  const std::string hex = inputErrorOf([] { parseGaussianMapperOptions("error_guided: {period: 0x10}\n", "m"); });
  EXPECT_NE(hex.find("0x10"), std::string::npos) << hex;
  const std::string neg = inputErrorOf([] { parseGaussianMapperOptions("training: {seed: -3}\n", "m"); });
  EXPECT_NE(neg.find("seed"), std::string::npos) << neg;
  const std::string dup_key =
      inputErrorOf([] { parseGaussianMapperOptions("error_guided:\n  period: 100\n  period: 50\n", "d.yaml"); });
  EXPECT_NE(dup_key.find("d.yaml:3"), std::string::npos) << dup_key;
  EXPECT_NE(dup_key.find("error_guided.period"), std::string::npos) << dup_key;
  const std::string dup_sec = inputErrorOf([] {
    parseGaussianMapperOptions("error_guided:\n  period: 100\nerror_guided:\n  enabled: true\n", "d.yaml");
  });
  EXPECT_NE(dup_sec.find("d.yaml:3"), std::string::npos) << dup_sec;
  EXPECT_NE(dup_sec.find("twice"), std::string::npos) << dup_sec;
  const std::string seq_key = inputErrorOf([] { parseGaussianMapperOptions("[a, b]: 1\n", "k.yaml"); });
  EXPECT_NE(seq_key.find("k.yaml"), std::string::npos) << seq_key;
}

TEST(MapperOptions, SyntaxErrorAndMissingFile) {
  const std::string msg = inputErrorOf([] { parseGaussianMapperOptions("training: {seed: 1\nfoo: [\n", "bad.yaml"); });
  EXPECT_NE(msg.find("bad.yaml:"), std::string::npos) << msg;
  const std::string msg2 = inputErrorOf([] { loadGaussianMapperOptions("/nonexistent/mapper.yaml"); });
  EXPECT_NE(msg2.find("/nonexistent/mapper.yaml"), std::string::npos) << msg2;
}

TEST(MapperOptions, ShippedConfigsLoadAndDifferOnlyInTheSwitches) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(GEOGS_SOURCE_DIR) / "cfg" / "gaussian_mapper";
  if (!fs::exists(dir)) GTEST_SKIP() << dir << " not present";
  int loaded = 0;
  for (const char* ds : {"tum", "replica", "sevenscenes", "synthetic"}) {
    const fs::path base = dir / (std::string(ds) + "_baseline.yaml");
    if (!fs::exists(base)) continue;
    const auto b = loadGaussianMapperOptions(base.string());
    const auto t = loadGaussianMapperOptions((dir / (std::string(ds) + "_tpd_cs.yaml")).string());
    const auto e = loadGaussianMapperOptions((dir / (std::string(ds) + "_tpd_cs_ed.yaml")).string());
    loaded += 3;
    EXPECT_FALSE(b.densification.transmittance_preserving) << ds;
    EXPECT_EQ(b.seeding.scale_rule, ScaleInitRule::kKnn) << ds;
    EXPECT_FALSE(b.error_guided.enabled) << ds;
    EXPECT_TRUE(t.densification.transmittance_preserving) << ds;
    EXPECT_EQ(t.seeding.scale_rule, ScaleInitRule::kCameraAware) << ds;
    EXPECT_FALSE(t.error_guided.enabled) << ds;
    EXPECT_TRUE(e.densification.transmittance_preserving) << ds;
    EXPECT_EQ(e.seeding.scale_rule, ScaleInitRule::kCameraAware) << ds;
    EXPECT_TRUE(e.error_guided.enabled) << ds;
    // Everything else identical: the ablation changes only the paper's switches. Compared on the files'
    // settings (comments and blank lines dropped, the three switch lines masked), so every key counts.
    const auto b_lines = settingLines(base);
    EXPECT_GT(b_lines.size(), 40u) << ds;
    EXPECT_EQ(b_lines, settingLines(dir / (std::string(ds) + "_tpd_cs.yaml"))) << ds;
    EXPECT_EQ(b_lines, settingLines(dir / (std::string(ds) + "_tpd_cs_ed.yaml"))) << ds;
  }
  EXPECT_GE(loaded, 9);
}

TEST(MapperOptions, CoverageRuleKeys) {
  const auto o = parseGaussianMapperOptions("seeding: {cs_lambda_rule: coverage, cs_coverage: 0.8}\n", "c.yaml");
  EXPECT_EQ(o.seeding.cs_lambda_rule, CsLambdaRule::kCoverage);
  EXPECT_DOUBLE_EQ(o.seeding.cs_coverage, 0.8);
  EXPECT_EQ(GaussianMapperOptions().seeding.cs_lambda_rule, CsLambdaRule::kFixed);  // the paper by default
  const std::string bad = inputErrorOf([] { parseGaussianMapperOptions("seeding: {cs_coverage: 1.0}\n", "c.yaml"); });
  EXPECT_NE(bad.find("cs_coverage"), std::string::npos) << bad;
  EXPECT_NE(bad.find("(0, 1)"), std::string::npos) << bad;
  const std::string cont =
      inputErrorOf([] { parseGaussianMapperOptions("seeding: {cs_coverage_continuous: -0.5}\n", "c.yaml"); });
  EXPECT_NE(cont.find("cs_coverage_continuous"), std::string::npos) << cont;
  EXPECT_NE(cont.find("-0.5"), std::string::npos) << cont;
  // Under the continuous budget cs_coverage_continuous (when > 0) is the coverage every seed uses.
  GaussianMapperOptions m = parseGaussianMapperOptions(
      "training: {budget: continuous}\nseeding: {cs_coverage: 0.9, cs_coverage_continuous: 0.3}\n", "c.yaml");
  EXPECT_DOUBLE_EQ(effectiveSeedingOptions(m).cs_coverage, 0.3);
  m.training.budget = IterationBudget::kFixedPerKeyframe;
  EXPECT_DOUBLE_EQ(effectiveSeedingOptions(m).cs_coverage, 0.9);
  m.training.budget = IterationBudget::kContinuous;
  m.seeding.cs_coverage_continuous = 0;
  EXPECT_DOUBLE_EQ(effectiveSeedingOptions(m).cs_coverage, 0.9);
  // The same for ED's focal bound: error_guided.max_focal_px_continuous (when > 0) under the continuous budget.
  GaussianMapperOptions e = parseGaussianMapperOptions(
      "training: {budget: continuous}\nerror_guided: {max_focal_px: 320, max_focal_px_continuous: 160}\n", "c.yaml");
  EXPECT_DOUBLE_EQ(effectiveEdMaxFocalPx(e), 160.0);
  e.training.budget = IterationBudget::kFixedPerKeyframe;
  EXPECT_DOUBLE_EQ(effectiveEdMaxFocalPx(e), 320.0);
  e.training.budget = IterationBudget::kContinuous;
  e.error_guided.max_focal_px_continuous = 0;
  EXPECT_DOUBLE_EQ(effectiveEdMaxFocalPx(e), 320.0);
  const std::string focal = inputErrorOf(
      [] { parseGaussianMapperOptions("error_guided: {max_focal_px_continuous: 0.5}\n", "c.yaml"); });
  EXPECT_NE(focal.find("max_focal_px_continuous"), std::string::npos) << focal;
  EXPECT_NE(focal.find("0.5"), std::string::npos) << focal;
  const std::string rule = inputErrorOf([] { parseGaussianMapperOptions("seeding: {cs_lambda_rule: knn}\n", "c.yaml"); });
  EXPECT_NE(rule.find("cs_lambda_rule"), std::string::npos) << rule;
  EXPECT_NE(rule.find("knn"), std::string::npos) << rule;
}

TEST(MapperOptions, GeoFilesAreThePaperVariantPlusOneSetOfOurKeys) {
  // <dataset>_geo.yaml = <dataset>_tpd_cs_ed.yaml with exactly the keys its header lists changed, and
  // those keys hold the same values for every dataset (one hyperparameter set, not one per dataset).
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(GEOGS_SOURCE_DIR) / "cfg" / "gaussian_mapper";
  if (!fs::exists(dir)) GTEST_SKIP() << dir << " not present";
  const std::set<std::string> geo_keys = {"seeding.cs_lambda_rule", "seeding.cs_coverage", "seeding.cs_coverage_continuous",
                                          "error_guided.max_focal_px", "error_guided.max_focal_px_continuous",
                                          "optimization.pose_refinement",
                                          "optimization.pose_refinement_after_uses"};
  std::map<std::string, std::string> first;
  int loaded = 0;
  for (const char* ds : {"tum", "replica", "sevenscenes", "synthetic"}) {
    const fs::path geo = dir / (std::string(ds) + "_geo.yaml");
    ASSERT_TRUE(fs::exists(geo)) << geo;
    const auto o = loadGaussianMapperOptions(geo.string());
    ++loaded;
    EXPECT_EQ(o.seeding.cs_lambda_rule, CsLambdaRule::kCoverage) << ds;
    EXPECT_TRUE(o.densification.transmittance_preserving) << ds;
    EXPECT_EQ(o.seeding.scale_rule, ScaleInitRule::kCameraAware) << ds;
    EXPECT_TRUE(o.error_guided.enabled) << ds;
    const auto g = settingMap(geo);
    const auto p = settingMap(dir / (std::string(ds) + "_tpd_cs_ed.yaml"));
    EXPECT_GT(g.size(), 40u) << ds;
    std::set<std::string> differing;
    for (const auto& [k, v] : g)
      if (!p.count(k) || p.at(k) != v) differing.insert(k);
    for (const auto& [k, v] : p)
      if (!g.count(k)) differing.insert(k);
    EXPECT_EQ(differing, geo_keys) << ds;
    std::ifstream in(geo);
    std::ostringstream buffer;
    buffer << in.rdbuf();
    const std::string text = buffer.str();
    for (const std::string& k : geo_keys) {
      EXPECT_NE(text.find(k), std::string::npos) << ds << ": the header must name " << k;
      if (first.count(k)) EXPECT_EQ(g.at(k), first.at(k)) << ds << " " << k;
      else first[k] = g.at(k);
    }
  }
  EXPECT_EQ(loaded, 4);
}

TEST(MapperOptions, AFileMustNameEverySection) {
  // A wrong path to an empty file, a directory, or a file whose sections lost their indentation would
  // otherwise run silently on the built-in defaults.
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("geogs_mapper_sections_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string empty = (dir / "empty.yaml").string();
  std::ofstream(empty) << "# nothing but a comment\n";
  std::string e = inputErrorOf([&] { loadGaussianMapperOptions(empty); });
  EXPECT_NE(e.find(empty), std::string::npos) << e;
  EXPECT_NE(e.find("empty"), std::string::npos) << e;

  e = inputErrorOf([&] { loadGaussianMapperOptions(dir.string()); });
  EXPECT_NE(e.find("is a directory"), std::string::npos) << e;

  const std::string partial = (dir / "partial.yaml").string();
  std::ofstream(partial) << "training:\n  iterations_per_keyframe: 50\noutput: {}\n";
  e = inputErrorOf([&] { loadGaussianMapperOptions(partial); });
  EXPECT_NE(e.find(partial), std::string::npos) << e;
  EXPECT_NE(e.find("missing: densification, error_guided, keyframes, optimization, seeding"), std::string::npos) << e;

  // Naming a section with no keys keeps its defaults explicitly.
  const std::string explicit_defaults = (dir / "explicit.yaml").string();
  std::ofstream(explicit_defaults) << "keyframes: {}\noptimization: {}\ndensification: {}\nseeding: {}\n"
                                      "error_guided: {}\ntraining: {iterations_per_keyframe: 50}\noutput: {}\n";
  EXPECT_EQ(loadGaussianMapperOptions(explicit_defaults).training.iterations_per_keyframe, 50);
  // Text fragments (tests, tools) may still leave sections out.
  EXPECT_EQ(parseGaussianMapperOptions("training: {iterations_per_keyframe: 7}\n", "fragment").training.iterations_per_keyframe, 7);
  fs::remove_all(dir);
}

// The effective file a run writes (<out>/mapper.yaml): every key, values that read back exactly.
TEST(MapperOptions, EffectiveFileReadsBackToTheSameOptions) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(GEOGS_SOURCE_DIR) / "cfg" / "gaussian_mapper";
  if (!fs::exists(dir)) GTEST_SKIP() << dir << " not present";
  int files = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() != ".yaml") continue;
    ++files;
    const GaussianMapperOptions o = loadGaussianMapperOptions(entry.path().string());
    const std::string text = gaussianMapperOptionsToYaml(o);
    const GaussianMapperOptions back = parseGaussianMapperOptions(text, "effective", /*require_all_sections=*/true);
    EXPECT_EQ(gaussianMapperOptionsToYaml(back), text) << entry.path();
    // Independently of the writer: each setting of the shipped file, applied again to what was read back,
    // changes nothing (so the effective file kept every value), and the effective file names every key.
    const auto shipped = settingMap(entry.path());
    const fs::path tmp = fs::temp_directory_path() / ("geogs_effective_" + std::to_string(::getpid()) + ".yaml");
    std::ofstream(tmp) << text;
    const auto written = settingMap(tmp);
    fs::remove(tmp);
    for (const auto& [key, value] : shipped) {
      EXPECT_TRUE(written.count(key)) << entry.path() << ": " << key << " not written";
      GaussianMapperOptions again = back;
      applyGaussianMapperOverrides(again, {key + "=" + value});
      EXPECT_EQ(gaussianMapperOptionsToYaml(again), text) << entry.path() << ": " << key << " = " << value;
    }
  }
  EXPECT_GE(files, 12);
}

TEST(MapperOptions, EffectiveFileKeepsDoublesExactly) {
  GaussianMapperOptions o;
  o.optimization.position_lr_init = 0.1 + 0.2;  // 0.30000000000000004: needs all 17 digits
  o.optimization.position_lr_final = 1e-300;
  o.densification.densify_grad_threshold = 1.0 / 3.0;
  o.training.max_iterations_per_second = 420;
  o.error_guided.max_total_gaussians = 9000000000;  // beyond 32 bits
  o.training.seed = 18446744073709551615ull;
  const GaussianMapperOptions back =
      parseGaussianMapperOptions(gaussianMapperOptionsToYaml(o), "effective", /*require_all_sections=*/true);
  EXPECT_EQ(back.optimization.position_lr_init, 0.1 + 0.2);
  EXPECT_EQ(back.optimization.position_lr_final, 1e-300);
  EXPECT_EQ(back.densification.densify_grad_threshold, 1.0 / 3.0);
  EXPECT_EQ(back.training.max_iterations_per_second, 420.0);
  EXPECT_EQ(back.error_guided.max_total_gaussians, 9000000000);
  EXPECT_EQ(back.training.seed, 18446744073709551615ull);
  // Short values stay short (a file people read): 0.00032, not 0.00032000000000000003.
  EXPECT_NE(gaussianMapperOptionsToYaml(GaussianMapperOptions{}).find("  position_lr_init: 0.00032\n"), std::string::npos);
}

TEST(MapperOptions, CommandLineOverridesUseTheFileRules) {
  GaussianMapperOptions o;
  applyGaussianMapperOverrides(o, {"training.iterations_per_keyframe=250", "training.budget=fixed_per_keyframe",
                                   "error_guided.enabled=true", "training.iterations_per_keyframe=300",
                                   "seeding.scale_rule=camera_aware", "optimization.lambda_dssim=0.25"});
  EXPECT_EQ(o.training.iterations_per_keyframe, 300);  // a later assignment wins
  EXPECT_EQ(o.training.budget, IterationBudget::kFixedPerKeyframe);
  EXPECT_TRUE(o.error_guided.enabled);
  EXPECT_EQ(o.seeding.scale_rule, ScaleInitRule::kCameraAware);
  EXPECT_EQ(o.optimization.lambda_dssim, 0.25);
  auto err = [](const std::string& a) {
    return inputErrorOf([&] {
      GaussianMapperOptions x;
      applyGaussianMapperOverrides(x, {a});
    });
  };
  // Malformed, unknown section, unknown key: the assignment is named.
  EXPECT_NE(err("training.iterations_per_keyframe").find("must be name=value"), std::string::npos);
  EXPECT_NE(err("iterations_per_keyframe=3").find("iterations_per_keyframe = 3"), std::string::npos);
  EXPECT_NE(err("iterations_per_keyframe=3").find("is not a known key"), std::string::npos);
  EXPECT_NE(err("trainig.seed=1").find("trainig.seed = 1"), std::string::npos);
  EXPECT_NE(err("trainig.seed=1").find("(did you mean training.seed?)"), std::string::npos);
  EXPECT_NE(err("training.iterations_per_kf=3").find("training.iterations_per_kf"), std::string::npos);
  EXPECT_NE(err("training.iterations_per_kf=3").find("is not a known key"), std::string::npos);
  // The file's value rules: types, decimal integers, enum names, one scalar; then Check().
  EXPECT_NE(err("training.iterations_per_keyframe=abc").find("must be a 32-bit integer"), std::string::npos);
  EXPECT_EQ(([] {
              GaussianMapperOptions x;
              applyGaussianMapperOverrides(x, {"training.iterations_per_keyframe=010"});
              return x.training.iterations_per_keyframe;
            }()),
            10);  // decimal, as in a file
  EXPECT_NE(err("training.budget=sometimes").find("must be continuous or fixed_per_keyframe"), std::string::npos);
  EXPECT_NE(err("training.seed=[1, 2]").find("one scalar"), std::string::npos);
  EXPECT_NE(err("training.seed=").find("one scalar"), std::string::npos);
  const std::string range = err("training.resolution_scale=0.3");
  EXPECT_NE(range.find("resolution_scale"), std::string::npos) << range;
  EXPECT_NE(range.find("one of 1, 0.5, 0.25"), std::string::npos) << range;
  EXPECT_NE(range.find("after --set"), std::string::npos) << range;
}

TEST(MapperOptions, ExperimentVariantSuffixesChangeExactlyTheirKeys) {
  // scripts/mapper_variants.sh derives the experiment files BENCHMARKS.md names (geo-noed, geo-c0.7, ...) from a
  // shipped file; each suffix must change exactly the settings its comment lists, to the value it names, and give a
  // file the mapper loads.
  namespace fs = std::filesystem;
  const fs::path src(GEOGS_SOURCE_DIR);
  const fs::path script = src / "scripts" / "mapper_variants.sh";
  if (!fs::exists(script) || std::system("bash -c true") != 0) GTEST_SKIP() << "no bash or no " << script;
  const fs::path dir = fs::temp_directory_path() / ("geogs_variants_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  auto derive = [&](const std::string& variant, const fs::path& out) {
    const std::string cmd = "bash -c 'source \"" + script.string() + "\" && derived_mapper_file " + variant + " \"" +
                            out.string() + "\"' 2>/dev/null";
    const int status = std::system(cmd.c_str());
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  };
  struct Case {
    std::string variant, base;
    std::map<std::string, std::string> changed;  // key -> new value
  };
  const std::vector<Case> cases = {
      {"geo-noed", "geo", {{"error_guided.enabled", "false"}}},
      {"geo-edfull", "geo", {{"error_guided.max_focal_px", "0"}, {"error_guided.max_focal_px_continuous", "0"}}},
      {"geo-c0.7", "geo", {{"seeding.cs_coverage", "0.7"}, {"seeding.cs_coverage_continuous", "0"}}},
      {"geo-f160", "geo", {{"error_guided.max_focal_px", "160"}, {"error_guided.max_focal_px_continuous", "0"}}},
      {"geo-abs", "geo", {{"densification.abs_gradient", "true"}, {"densification.densify_grad_threshold", "0.004"}}},
      {"geo-knn", "geo", {{"seeding.scale_rule", "knn"}}},
      {"geo-notpd", "geo", {{"densification.transmittance_preserving", "false"}}},
      {"geo-nopr", "geo", {{"optimization.pose_refinement", "false"}}},
      {"baseline-pr", "baseline", {{"optimization.pose_refinement", "true"}}},
      {"geo-d0.1", "geo", {{"optimization.depth_l1_weight", "0.1"}}},
      {"geo-s2", "geo", {{"keyframes.min_num_initial_map_kfs", "2"}}},
      {"geo-knn-noed", "geo", {{"seeding.scale_rule", "knn"}, {"error_guided.enabled", "false"}}},
  };
  for (const Case& c : cases) {
    const fs::path out = dir / (c.variant + ".yaml");
    ASSERT_EQ(derive(c.variant, out), 0) << c.variant;
    const auto base = settingMap(src / "cfg" / "gaussian_mapper" / ("sevenscenes_" + c.base + ".yaml"));
    const auto derived = settingMap(out);
    std::map<std::string, std::string> differing;
    for (const auto& [k, v] : derived)
      if (!base.count(k) || base.at(k) != v) differing[k] = v;
    for (const auto& [k, v] : base)
      if (!derived.count(k)) differing[k] = "<removed>";
    EXPECT_EQ(differing, c.changed) << c.variant;
    EXPECT_NO_THROW(loadGaussianMapperOptions(out.string())) << c.variant;
  }
  EXPECT_EQ(derive("geo-nosuchsuffix", dir / "bad.yaml"), 2);
  std::error_code ec;
  fs::remove_all(dir, ec);
}
