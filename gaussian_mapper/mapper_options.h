// Options of the Gaussian mapping thread (Photo-SLAM's mapping baseline plus the paper's TPD, CS and ED)
// and their YAML loading. Every number the mapper uses is a field here with a documented default: the
// defaults are what Photo-SLAM's code effectively does with its RGB-D TUM configuration
// (cfg/gaussian_mapper/RGB-D/TUM/tum_rgbd.yaml of the official implementation; where its code departs from
// its config or from 3DGS, the code's behaviour is the default and ours is a documented key that is off
// in every shipped baseline and paper-variant file) and the paper's hyperparameter table (Tab. "ours_hparams").
//
// YAML layout (see cfg/gaussian_mapper/*.yaml, every key commented there): one map per section,
//   keyframes: {...}  optimization: {...}  densification: {...}  seeding: {...}
//   error_guided: {...}  training: {...}  output: {...}
// Missing keys keep their defaults; unknown keys are an error (a misspelt key is never silently ignored:
// Photo-SLAM reads "Optimization.densify_from_iter_" while its configs set "densify_from_iter", so its
// densification start was always 0. Here a misspelling fails loudly).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace geogs {
class OptionTable;
}

namespace geogs::mapper {

/// Which rule gives a new Gaussian its initial (isotropic) scale.
/// Per-pixel residual of Error-guided Densification.
enum class EdResidualNorm {
  kL1,       ///< paper Eq. (residual_map): e = ||I_hat - I||_1 = sum over R, G, B of |I_hat - I|, in [0, 3]
  kMeanRgb,  ///< e = ||I_hat - I||_1 / 3, in [0, 1] (sessions 1-4 of this project: tau acts 3x higher)
};

enum class ScaleInitRule {
  kKnn,          ///< Photo-SLAM / 3DGS: sqrt of the mean squared distance to the k nearest new points
  kCameraAware,  ///< paper Eq. (cone): s = lambda * d / ((fx + fy) / 2), d the observed depth
};

/// How CS chooses its coverage factor lambda (scale = lambda d / f).
enum class CsLambdaRule {
  kFixed,     ///< the paper: one lambda (seeding.cs_lambda) for every seed
  kCoverage,  ///< ours: lambda from the seed set's own spacing so that its seeds cover cs_coverage of each pixel
};

/// How many optimisation iterations the mapper spends.
enum class IterationBudget {
  kContinuous,        ///< Photo-SLAM: train continuously while keyframes arrive, up to max_num_iterations
  kFixedPerKeyframe,  ///< every keyframe adds `iterations_per_keyframe` iterations (paper's ablation budget)
};

/// Photo-SLAM's keyframe "times of use" schedule and the coarse-to-fine image pyramid.
struct KeyframeScheduleOptions {
  /// Training starts once this many keyframes are in the store (Photo-SLAM Mapper.min_num_initial_map_kfs).
  int min_num_initial_map_kfs = 10;
  /// Ours (0 = Photo-SLAM: training starts at min_num_initial_map_kfs): the initial map is made, and training
  /// starts, at this many keyframes instead. An RGB-D keyframe's map points are metric from the first one, so
  /// waiting for ten leaves the mapper idle for most of a short run, and under the continuous budget idle time is
  /// iterations lost. Until min_num_initial_map_kfs keyframes are in, the scene extent (position learning rate,
  /// clone/split boundary) is recomputed by Photo-SLAM's rule over the keyframes so far at each new one; from
  /// then on it is the value Photo-SLAM's own start would have fixed. 0, or 1..min_num_initial_map_kfs.
  int training_start_kfs = 0;
  /// Times of use granted to a new keyframe (Mapper.new_keyframe_times_of_use: 2 TUM, 8 Replica).
  int new_keyframe_times_of_use = 2;
  /// Extra times of use for keyframes moved by local BA (Mapper.local_BA_increased_times_of_use).
  int local_ba_increased_times_of_use = 0;
  /// Extra times of use for keyframes moved by a loop closure (Mapper.loop_closure_increased_times_of_use_).
  int loop_closure_increased_times_of_use = 2;
  /// Coarse-to-fine training on a keyframe's first uses (GausPyramid.do).
  bool pyramid_enabled = true;
  /// Number of coarse levels below full resolution; level l has factor 0.5^(num_sub_levels - l)
  /// (GausPyramid.num_sub_levels = 2: 1/4 then 1/2 then full).
  int pyramid_num_sub_levels = 2;
  /// Uses spent at each coarse level before moving one level finer (GausPyramid.sub_level_times_of_use).
  int pyramid_sub_level_times_of_use = 8;

  void Check() const;
};

/// Adam learning rates (3DGS / Photo-SLAM) and the photometric loss.
struct MapperOptimizationOptions {
  /// Position learning rate, multiplied by the scene extent (3DGS spatial_lr_scale). Photo-SLAM RGB-D
  /// uses 0.00032 for init and final (3DGS: 0.00016 -> 0.0000016).
  double position_lr_init = 0.00032;
  double position_lr_final = 0.00032;
  /// 3DGS delayed-warm-up multiplier. As in 3DGS's get_expon_lr_func it only acts when
  /// position_lr_delay_steps > 0 (Photo-SLAM passes 0 delay steps, so its 0.01 has no effect).
  double position_lr_delay_mult = 0.01;
  int position_lr_delay_steps = 0;
  /// Steps of the log-linear decay. Photo-SLAM's step is the chosen keyframe's times used, capped here (24).
  int position_lr_max_steps = 24;
  double feature_lr = 0.0025;      ///< SH DC; higher SH bands use feature_lr / 20 (3DGS)
  double opacity_lr = 0.05;
  double scaling_lr = 0.005;
  double rotation_lr = 0.001;
  /// loss = (1 - lambda_dssim) L1 + lambda_dssim (1 - SSIM), SSIM with an 11x11 Gaussian window, sigma 1.5.
  double lambda_dssim = 0.2;
  /// Depth term (ours; 0 = Photo-SLAM, whose loss is photometric only): the loss adds
  /// depth_l1_weight * mean |D_rendered - D_sensor| (metres) over the training pixels with a valid sensor depth
  /// (inside the undistortion mask), D_rendered = sum_i z_i w_i, the rasterizer's depth without division by the
  /// accumulated opacity (as MonoGS and SplaTAM supervise RGB-D maps), so an under-covered pixel also reads short.
  /// The colour alone does not fix where a surface lies between a few keyframes; the sensor's depth does.
  double depth_l1_weight = 0.0;
  int sh_degree = 3;                 ///< maximum SH degree (Model.sh_degree)
  int sh_increase_interval = 1000;   ///< active SH degree +1 every this many iterations (3DGS)
  /// Mapper-side keyframe pose refinement (ours; off = Photo-SLAM, whose mapper trains at the tracker's poses).
  /// Every training render of a keyframe also takes one Adam step on a camera-frame correction of its pose
  /// (pose_refinement.h): the map is trained at T_correction * T_cam_world. Real sensors' poses are not
  /// the colour camera's: 7-Scenes' ground truth is the depth camera's (KinectFusion), TUM's is a motion-capture
  /// body's, and a tracker's keyframe poses carry its own error. The first keyframe is held fixed (the map's
  /// frame); a keyframe's seeds are placed at its refined pose. Trajectories for evaluation carry each frame's
  /// nearest keyframe's correction (MapperTrajectory_TUM.txt).
  bool pose_refinement = false;
  /// A new keyframe starts from its predecessor's correction (as a motion of the world) instead of none: right
  /// for an error shared by neighbouring keyframes (a drifting tracker, a fixed sensor offset), wrong for
  /// independent ones (on a generated room with independent 2 cm / 1 degree errors it leaves them 3x larger).
  bool pose_init_from_previous = false;
  /// A keyframe's pose takes steps only from its this-many-th training use on (0: from the first). Its first
  /// uses fit the map to a view the map has not seen yet; a pose stepped then follows the unfitted map.
  int pose_refinement_after_uses = 0;
  /// Adam learning rates of the correction's rotation (radians) and translation (metres) per step.
  /// MonoGS (Matsuki et al., CVPR 2024) uses 0.003 / 0.001 for its camera deltas.
  double pose_rotation_lr = 0.003;
  double pose_translation_lr = 0.001;

  void Check() const;
};

/// Adaptive density control schedule (the operators themselves live in density_control.h).
struct MapperDensificationOptions {
  int densification_interval = 100;  ///< Optimization.densification_interval
  /// Densify/prune only for iterations in (densify_from_iter, densify_until_iter). Photo-SLAM's TUM config
  /// sets 1000, but its reader looks for the misspelt key "densify_from_iter_" (OpenCV returns 0 for a
  /// missing key), so Photo-SLAM runs with 0: its first density step is at iteration 100 (the test is
  /// iteration > densify_from_iter). 1000 is the value its config meant.
  int densify_from_iter = 0;
  int densify_until_iter = 30000;
  double densify_grad_threshold = 0.001;  ///< mean view-space (NDC) gradient threshold (Photo-SLAM 0.001)
  double densify_min_opacity = 0.1;       ///< prune below this opacity (TUM 0.1, Replica 0.02)
  /// Clone if max scale <= percent_dense * extent, else split (3DGS).
  double percent_dense = 0.01;
  /// Prune Gaussians whose screen radius exceeds `max_screen_size` px (or world scale > 0.1 extent) once
  /// iteration > prune_big_point_after_iter. Photo-SLAM sets 30000 with densify_until_iter 30000 (TUM) or
  /// 15000 (Replica), and its pruning only runs below densify_until_iter: big-point pruning never runs.
  /// 3000 (3DGS) is the rule it meant.
  int prune_big_point_after_iter = 30000;
  /// Screen-radius limit in pixels of the training view (3DGS size_threshold); 0 = off, the default.
  /// 3DGS's reference code zeroes max_radii2D in densification_postfix just before this test, so its
  /// published results never used it (graphdeco-inria/gaussian-splatting issues 123 and 638). Enabled at
  /// 20 px on 640x480 training views it prunes every wall-sized Gaussian at each density-control step after
  /// prune_big_point_after_iter and the map collapses (BENCHMARKS.md, iteration table: ~21.8 -> ~15 dB).
  /// The world-size rule below (which 3DGS does run) stays on. Photo-SLAM's size_threshold is 20 once
  /// past prune_big_point_after_iter (never reached, see there).
  int max_screen_size = 20;
  /// ... or whose largest world scale exceeds this fraction of the scene extent (3DGS 0.1).
  double big_point_world_size_factor = 0.1;
  /// Opacity reset period in iterations; 0 = never (Photo-SLAM RGB-D configs), 3000 in 3DGS.
  int opacity_reset_interval = 0;
  /// Paper's Transmittance-Preserving Densification: on clone, parent and clone opacity become
  /// 1 - sqrt(1 - alpha) (Eq. opacity_correction). Off = Photo-SLAM baseline.
  bool transmittance_preserving = false;
  /// Photo-SLAM (like 3DGS's densification_postfix) zeroes the gradient accumulators and the max screen
  /// radii of ALL Gaussians whenever Gaussians are added, seed insertions included: the statistics of the
  /// next density step start at the last keyframe's insertion. true (ours): existing Gaussians keep theirs,
  /// new ones start at 0.
  bool keep_stats_on_insertion = false;
  /// Photo-SLAM densifies before the optimizer step of the same iteration; the densified parameters are
  /// new tensors without gradient, so that iteration's Adam step does nothing. false reproduces that (the
  /// step of every density-control iteration is skipped). true (ours): the step is taken, then the
  /// density control runs before the next iteration.
  bool step_on_densify_iteration = false;
  /// The densification statistic. false (3DGS, Photo-SLAM): the mean over views of |dL/dmeans2d|, the norm of
  /// the gradient summed over a Gaussian's pixels. true (ours, AbsGS's homodirectional gradient, gsplat's
  /// absgrad): the per-axis sum over its pixels of each pixel's |contribution| (raster rule 12): a large
  /// Gaussian whose pixels pull its mean in opposite directions, blurring detail under it, sums to a small
  /// gradient and is never split; its absolute sum is large. The sums are larger than the gradient, so
  /// densify_grad_threshold must be raised with it (gsplat recommends 4x its default with absgrad).
  bool abs_gradient = false;

  void Check() const;
};

/// Where new Gaussians come from and how they are initialised.
struct SeedingOptions {
  /// Depth range accepted for seeding and for ED (metres; Photo-SLAM RGBD.min_depth/max_depth).
  double min_depth = 1e-10;
  double max_depth = 40.0;
  /// Map points of the SLAM map become Gaussians (Photo-SLAM increasePcd from local-BA operations).
  bool from_map_points = true;
  /// Photo-SLAM adds a batch of map points only if it has at least this many (30).
  int min_map_points_per_batch = 30;
  /// Photo-SLAM RGB-D "inactive geometric densification": back-project the depth at ALL of the keyframe's
  /// ORB keypoints (KeyframeMessage::keypoints). Accumulated over `depth_cache_keyframes` keyframes before
  /// insertion (Mapper.depth_cache = 10), one k-NN over the whole cache.
  bool from_depth_at_keypoints = true;
  int depth_cache_keyframes = 10;
  /// true (ours, earlier behaviour): read the depth only where the keyframe's new map points project,
  /// instead of at all its keypoints. Also used when a keyframe carries no keypoints.
  bool depth_at_map_point_projections = false;
  /// Photo-SLAM's initial map is the map points of the first keyframes only (k-NN over that cloud): depth
  /// seeds start with the keyframes after it. true (ours): the first keyframes' depth seeds join the
  /// initial map too. Keyframes without map points (mapping only from ground truth) always seed from depth.
  bool depth_seeds_before_initial_mapping = false;
  /// Keyframes without any map point (mapping-only mode from ground-truth poses) are seeded from the depth
  /// at a regular pixel grid with this stride (pixels at training resolution); 0 disables the fallback.
  int depth_grid_stride = 8;
  /// Opacity of new Gaussians (Photo-SLAM / 3DGS: inverse_sigmoid(0.1)).
  double initial_opacity = 0.1;
  ScaleInitRule scale_rule = ScaleInitRule::kKnn;
  int knn_k = 3;  ///< neighbours of the k-NN rule (3DGS distCUDA2 uses 3)
  /// Paper's CS coverage factor lambda (Tab. ours_hparams: 1.0).
  double cs_lambda = 1.0;
  /// fixed = the paper (cs_lambda for every seed). coverage (ours): lambda = s sqrt(-ln(1 - c) / (2 pi o0))
  /// with s the seed's sampling footprint in training pixels (image k-NN distance, knn_k, among the seeds
  /// its keyframe placed; ED: among the step's drawn pixels), o0 the initial opacity, c = cs_coverage
  /// (initialization.h, coverageLambda). The paper's lambda = 1 was set for seeds on every pixel; ORB
  /// keypoints are ~4 training px apart at 160x120 and lambda = 1 leaves most of each view uncovered
  /// (BENCHMARKS.md, seeding x lambda). Only read with scale_rule camera_aware.
  CsLambdaRule cs_lambda_rule = CsLambdaRule::kFixed;
  /// c of the coverage rule: the fraction of each pixel the new seeds alone cover, in (0, 1). The
  /// default 1 - exp(-0.2 pi) is what the paper's lambda = 1 gives seeds on every pixel at o0 = 0.1.
  double cs_coverage = 0.4665;
  /// c of the coverage rule under the continuous budget (0 = cs_coverage there too). There the iterations are
  /// wall-clock time: a seed's area grows as lambda^2 ~ -ln(1 - c) (4.7x from c = 0.4665 to 0.95), and so does
  /// the blending work of every pixel it covers, so coverage beyond what the first renders need is paid for in
  /// iterations. Under a fixed budget the iteration count does not depend on that cost.
  /// effectiveSeedingOptions() resolves it.
  double cs_coverage_continuous = 0;

  void Check() const;
};

/// Paper's Error-guided Densification (Sec. "Error-guided Densification").
struct ErrorGuidedDensificationOptions {
  bool enabled = false;
  int period = 100;  ///< K_ED: run every this many mapping iterations
  /// tau: candidate pixels have residual e > tau (colours in [0, 1]; e as residual_norm says). Paper: 0.02.
  double residual_threshold = 0.02;
  /// How e is formed from the three channels. Paper: the L1 norm (sum), so tau = 0.02 is ~5 grey levels
  /// summed over R, G, B.
  EdResidualNorm residual_norm = EdResidualNorm::kL1;
  /// delta: candidates need depth-edge score g < delta, g = max(|D(u+1,v) - D(u,v)|, |D(u,v+1) - D(u,v)|)
  /// in metres (paper's finite differences). A neighbour without valid depth counts as an edge.
  double depth_edge_threshold = 0.5;
  /// N = ceil(sample_fraction * |candidates|) pixels drawn without replacement with probability
  /// proportional to e (paper: 50%).
  double sample_fraction = 0.5;
  /// Upper bound on Gaussians spawned per ED step; 0 = none, the paper's rule (N = 50% of the candidates).
  int max_spawn_per_step = 0;
  /// Guard on the map's size: an ED step that would take the map past this many Gaussians spawns only up
  /// to it (0 = no guard). When it binds it is counted (mapper_stats.json ed_guard_steps) and said once.
  int64_t max_total_gaussians = 3000000;
  double initial_opacity = 0.1;  ///< alpha_0 (paper: 0.1)
  /// Finest angular resolution ED works at, as a mean focal length in pixels; 0 = the training resolution
  /// (the paper). When the training focal length f exceeds it, the step renders, thresholds, draws and
  /// back-projects on the keyframe box-downsampled by k = ceil(f / max_focal_px) (edDownsampleFactor), so
  /// the number of Gaussians a step spawns stops growing with the square of the training resolution.
  double max_focal_px = 0.0;
  /// max_focal_px under the continuous budget (0 = max_focal_px there too). Under a fixed budget a finer ED
  /// view only costs time; under the continuous one the iterations are wall-clock time and ED's extra
  /// Gaussians (~k^2 more per step at factor k) make every iteration dearer. effectiveEdMaxFocalPx()
  /// resolves it.
  double max_focal_px_continuous = 0.0;
  /// ED Gaussians use the camera-aware scale lambda * d / f (paper); lambda follows seeding.cs_lambda_rule
  /// (fixed: seeding.cs_lambda; coverage: from the step's spacing sqrt(candidates / drawn) and alpha_0).

  void Check() const;
};

/// Iteration budget, resolution, determinism.
struct MapperTrainingOptions {
  IterationBudget budget = IterationBudget::kContinuous;
  /// Continuous budget: Photo-SLAM's Optimization.max_num_iterations (30100 for RGB-D TUM/Replica).
  int max_num_iterations = 30100;
  /// Fixed budget: iterations added by each keyframe (paper's ablation: 50, 100, 200, 300).
  int iterations_per_keyframe = 100;
  /// Images are trained at this fraction of the input size: 1, 0.5 or 0.25 (CPU runs use 0.5 or 0.25).
  double resolution_scale = 1.0;
  /// Deterministic mode: fixed budget, seeded sampling; run through the synchronous step API so the same
  /// inputs give the same map on the same device.
  bool deterministic = false;
  uint64_t seed = 0;  ///< seeds keyframe shuffling and ED sampling
  double z_near = 0.01;  ///< Camera.z_near (metres)
  double z_far = 100.0;  ///< Camera.z_far (metres)
  bool white_background = false;  ///< Model.white_background
  /// Floor of the scene extent (metres). The extent (3DGS getNerfppNorm, computed once at the initial
  /// mapping) is 1.1 x the largest distance of a camera centre from their mean; it scales the position
  /// learning rate and the clone/split boundary. Photo-SLAM has no floor: 0. 1 m (ours) is 3DGS's extent
  /// for a unit-sized capture; it matters when the first keyframes barely move (on the first 7-Scenes
  /// keyframes the extent is ~0.3 m, so 1 m triples both).
  double min_scene_extent = 0.0;
  /// 3D smoothing filter (Mip-Splatting, Yu et al. CVPR 2024, Sec. 5.1; our extension, off = Photo-SLAM):
  /// every Gaussian's covariance gets + var I at render time, var = smoothing_filter_variance x
  /// (min over the keyframes that see it of depth / focal)^2, i.e. at least that many squared training
  /// pixels of its best view, and its opacity is scaled by sqrt(det S / det(S + var I)). Keeps Gaussians
  /// from shrinking below the training views' sampling limit, which shows as holes and needles when a map
  /// trained at 1/4 resolution is rendered at full resolution (BENCHMARKS.md, CPU iteration table). The
  /// saved PLY has the filter folded in, so any 3DGS viewer renders the same map.
  bool smoothing_filter_3d = false;
  /// Filter variance in squared training pixels (Mip-Splatting's 0.2: a little over a box pixel's 1/12).
  double smoothing_filter_variance = 0.2;
  /// Recomputed every this many iterations and whenever the Gaussian count changes (means move slowly;
  /// Mip-Splatting recomputes it at every densification step, 100 iterations).
  int smoothing_filter_interval = 100;
  /// Cap on training iterations per wall-clock second, 0 = none (always, in every shipped file). For the
  /// experiment "what does this schedule reach on a slower mapper": iteration i does not start before
  /// (training start) + i / max_iterations_per_second, so a fast GPU can stand in for a slower one under
  /// the same wall-clock schedule. The waits are not training (busy) time.
  double max_iterations_per_second = 0.0;
  /// Threaded runs on CUDA (not deterministic ones): before the first message the mapper thread runs the
  /// whole loop on a small generated scene (warm_up.h: a clone pass and a split pass), so that CUDA's one-time costs (lazy kernel
  /// loading, cuBLAS's handle, first allocations: ~0.2 s of structural steps and ~0.3 s of the first
  /// keyframe on an H200 host) are paid while it waits for keyframes, not as stalls of its first steps.
  /// No effect on the CPU. Our addition (Photo-SLAM pays those costs in its loop).
  bool cuda_warm_up = true;

  void Check() const;
};

/// What the mapper records.
struct MapperOutputOptions {
  int log_interval = 10;           ///< a training-log row every this many iterations (1 = every iteration)
  bool save_keyframe_renders = true;  ///< save() writes a PNG render of every keyframe
  /// Per-stage wall times of the loop in mapper_stats.json ("profile"; stage_profile.h). Synchronises the
  /// device at every stage boundary, so a profiled run is slower: compare stage shares, not its it/s.
  bool profile_stages = false;

  void Check() const;
};

struct GaussianMapperOptions {
  KeyframeScheduleOptions keyframes;
  MapperOptimizationOptions optimization;
  MapperDensificationOptions densification;
  SeedingOptions seeding;
  ErrorGuidedDensificationOptions error_guided;
  MapperTrainingOptions training;
  MapperOutputOptions output;

  /// Checks every section and the cross-section rules; throws geogs::InputError naming the field.
  void Check() const;
};

/// The file's keys ("section.key") bound to `options`' fields (core/option_table.h): one table gives the reader,
/// the `--set` overrides, the writer and --help-mapper.
void bindGaussianMapperOptions(OptionTable& table, GaussianMapperOptions& options);
/// Whether `name` ("section.key") is a mapper key: `--set` sends it to the mapper file.
bool isGaussianMapperKey(const std::string& name);

/// Reads a mapper YAML file. Errors name the file, the line, the key and the offending value. A file must
/// name every section (an empty one, `seeding: {}`, keeps that section's defaults): an empty file, a
/// directory or a file without, say, `training:` is far more often a mistake (wrong path, lost indentation)
/// than a wish for built-in defaults, and would otherwise run silently on them.
/// `overrides`: `--set section.key=value` assignments applied after the file (see applyGaussianMapperOverrides);
/// Check() runs once, on the result.
GaussianMapperOptions loadGaussianMapperOptions(const std::string& yaml_path,
                                                const std::vector<std::string>& overrides = {});
/// From YAML text; `where` names the source in error messages. `require_all_sections` as for files; false
/// (fragments in tests and tools) lets missing sections and an empty text keep the defaults.
GaussianMapperOptions parseGaussianMapperOptions(const std::string& yaml_text, const std::string& where,
                                                 bool require_all_sections = false,
                                                 const std::vector<std::string>& overrides = {});

/// Command-line overrides (`--set section.key=value`, in order; a later one wins) read with the file's own
/// schema and rules (types, decimal integers, enum names), then Check(). Errors name `where`, the assignment,
/// the key and the rule; an unknown section or key is an error.
void applyGaussianMapperOverrides(GaussianMapperOptions& options, const std::vector<std::string>& assignments,
                                  const std::string& where = "command line");
/// Every section and key with its value, as a mapper file: parsing the text gives back `options` exactly
/// (doubles in their shortest round-trip form). Runs write it as <output>/mapper.yaml.
/// `comment` opens the text (comment lines).
std::string gaussianMapperOptionsToYaml(
    const GaussianMapperOptions& options,
    const std::string& comment =
        "# Effective Gaussian mapper options of this run (file, defaults and command-line overrides applied).\n"
        "# Every key is written; this file given back as <mapper.yaml> reproduces the run's mapper settings.\n");

const char* toString(ScaleInitRule rule);
const char* toString(EdResidualNorm norm);
const char* toString(IterationBudget budget);
/// The seeding options a mapper with `options` runs: cs_coverage replaced by cs_coverage_continuous under the
/// continuous budget when that is set (> 0); otherwise options.seeding as it is.
SeedingOptions effectiveSeedingOptions(const GaussianMapperOptions& options);
/// The finest focal length ED works at with `options`: error_guided.max_focal_px_continuous under the continuous
/// budget when that is set (> 0); otherwise error_guided.max_focal_px (0 = the training resolution).
double effectiveEdMaxFocalPx(const GaussianMapperOptions& options);

}  // namespace geogs::mapper
