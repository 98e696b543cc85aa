# GeoGS-SLAM Gaussian mapper, TUM RGB-D (fr1/desk, fr2/xyz, fr3/office; 640x480) -- variant: Photo-SLAM baseline (no TPD, k-NN scale, no ED)
# Every number is a key (gaussian_mapper/mapper_options.h documents each). Defaults are Photo-SLAM's
# RGB-D configuration (cfg/gaussian_mapper/RGB-D/TUM/tum_rgbd.yaml) and the paper's hyperparameter table, as Photo-SLAM's
# code effectively runs them: where its code departs from its config (misspelt keys, rules that never fire, the
# order of its steps), the code's behaviour is used, the comment says so, and our alternative is a key left off
# here. Unknown keys are an error.
# The three variants of a dataset differ ONLY in: densification.transmittance_preserving (TPD),
# seeding.scale_rule (CS) and error_guided.enabled (ED).

keyframes:
  min_num_initial_map_kfs: 10        # training starts after this many keyframes (Mapper.min_num_initial_map_kfs)
  training_start_kfs: 0             # ours: training starts at this many keyframes, the extent following them up to min_num_initial_map_kfs (0 = Photo-SLAM: at min_num_initial_map_kfs)
  new_keyframe_times_of_use: 2      # uses granted to a new keyframe (Mapper.new_keyframe_times_of_use)
  local_ba_increased_times_of_use: 0  # extra uses after a local-BA pose change (Photo-SLAM 0)
  loop_closure_increased_times_of_use: 2  # extra uses after a loop correction (Photo-SLAM 2)
  pyramid_enabled: true               # coarse-to-fine training on a keyframe's first uses (GausPyramid.do)
  pyramid_num_sub_levels: 2           # levels 1/4 and 1/2 of the training resolution, then full
  pyramid_sub_level_times_of_use: 8   # uses per coarse level (GausPyramid.sub_level_times_of_use)

optimization:
  position_lr_init: 0.00032   # x scene extent (Photo-SLAM RGB-D; 3DGS uses 0.00016)
  position_lr_final: 0.00032  # Photo-SLAM keeps the position lr constant
  position_lr_delay_mult: 0.01  # 3DGS warm-up multiplier (inactive: no delay steps, as in Photo-SLAM)
  position_lr_delay_steps: 0
  position_lr_max_steps: 24   # decay steps, counted in uses of the trained keyframe (Photo-SLAM)
  feature_lr: 0.0025          # SH DC; higher bands / 20 (3DGS)
  opacity_lr: 0.05
  scaling_lr: 0.005
  rotation_lr: 0.001
  lambda_dssim: 0.2           # loss = 0.8 L1 + 0.2 (1 - SSIM 11x11, sigma 1.5)
  depth_l1_weight: 0.0        # + w mean |D_render - D_sensor| (m) over valid-depth pixels (ours; 0 = Photo-SLAM's photometric loss)
  sh_degree: 3                # maximum SH degree
  sh_increase_interval: 1000  # active SH degree +1 every 1000 iterations

densification:
  densification_interval: 100   # clone/split/prune every 100 iterations
  densify_from_iter: 0          # Photo-SLAM reads the misspelt key "densify_from_iter_" and so runs with 0 (first density step at iteration 100); its config meant 1000 (Replica 600)
  densify_until_iter: 30000
  densify_grad_threshold: 0.001 # mean view-space (NDC) positional gradient (Photo-SLAM; paper Sec. setup)
  densify_min_opacity: 0.1       # prune below this opacity
  percent_dense: 0.01           # clone if max scale <= 1% of the scene extent, else split (3DGS)
  prune_big_point_after_iter: 30000  # Photo-SLAM: never reached inside the densification window, so big points are never pruned (3DGS: 3000)
  max_screen_size: 20           # px, Photo-SLAM's size_threshold past prune_big_point_after_iter (never reached; 0 = off)
  big_point_world_size_factor: 0.1  # big-point world-scale limit, fraction of the scene extent (3DGS)
  opacity_reset_interval: 0     # 0 = never (Photo-SLAM RGB-D configs)
  transmittance_preserving: false  # TPD: on clone, parent and clone opacity -> 1 - sqrt(1 - alpha)
  keep_stats_on_insertion: false  # false = Photo-SLAM: a seed insertion zeroes every Gaussian's gradient statistics (ours: keep them)
  step_on_densify_iteration: false  # false = Photo-SLAM: a density-control iteration takes no Adam step (ours: take it)
  abs_gradient: false           # false = 3DGS / Photo-SLAM: densify on the mean gradient; true (ours): on the per-pixel absolute sum (AbsGS), with a higher densify_grad_threshold

seeding:
  min_depth: 0.0000000001     # RGBD.min_depth (m)
  max_depth: 40.0              # RGBD.max_depth (m)
  from_map_points: true       # SLAM map points become Gaussians
  min_map_points_per_batch: 30  # Photo-SLAM ignores batches of fewer points
  from_depth_at_keypoints: true # RGB-D: back-project depth at the keyframe's keypoints (Mapper.inactive_geo_densify)
  depth_cache_keyframes: 10     # depth seeds are inserted every this many keyframes (Mapper.depth_cache)
  depth_at_map_point_projections: false  # false = Photo-SLAM: depth at ALL ORB keypoints of the keyframe (ours: where its new map points project)
  depth_seeds_before_initial_mapping: false  # false = Photo-SLAM: the initial map is the first keyframes' map points only
  depth_grid_stride: 8         # mapping-only mode (no map points): depth on a pixel grid, this stride at training resolution
  initial_opacity: 0.1        # new Gaussians (Photo-SLAM / 3DGS)
  scale_rule: knn          # knn = 3-NN distance (baseline) | camera_aware = lambda d / f (CS, paper Eq. cone)
  knn_k: 3
  cs_lambda: 1.0              # CS coverage factor lambda (paper Tab. hyperparameters)
  cs_lambda_rule: fixed       # fixed = the paper's one lambda | coverage (ours): lambda from each seed set's spacing, initialization.h
  cs_coverage: 0.4665          # coverage rule: fraction of each pixel a keyframe's new seeds alone cover (0.4665: the paper's lambda = 1 on per-pixel seeds)
  cs_coverage_continuous: 0      # c under the continuous budget (0: cs_coverage)

error_guided:
  enabled: false              # ED: spawn Gaussians at high-residual pixels every K_ED iterations
  period: 100                 # K_ED
  residual_threshold: 0.02    # tau, on e with colours in [0, 1]
  residual_norm: l1           # e = sum over R, G, B of |I_hat - I| (paper's L1 norm; mean_rgb divides by 3)
  depth_edge_threshold: 0.5   # delta (m), g = max forward depth difference
  sample_fraction: 0.5        # N = 50% of the candidates, drawn with probability proportional to e
  max_spawn_per_step: 0         # cap on Gaussians per ED step; 0 = none (the paper: N = 50% of the candidates)
  max_total_gaussians: 3000000  # memory guard: ED stops growing the map past this many Gaussians (counted as ed_guard_steps when it binds)
  initial_opacity: 0.1        # alpha_0
  max_focal_px: 0             # finest focal length ED works at (px); 0 = the training resolution (the paper)
  max_focal_px_continuous: 0  # the same under the continuous budget; 0 = max_focal_px

training:
  budget: continuous    # continuous (Photo-SLAM) | fixed_per_keyframe (paper's iteration ablation)
  max_num_iterations: 30100   # continuous budget (Optimization.max_num_iterations)
  iterations_per_keyframe: 100  # fixed budget (ablation: 50, 100, 200, 300)
  resolution_scale: 1.0       # training resolution: 1, 0.5 or 0.25 of the input
  deterministic: false        # true: fixed budget + seeded sampling + synchronous processing (--deterministic)
  seed: 0
  z_near: 0.01                # Camera.z_near (m)
  z_far: 100.0                # Camera.z_far (m)
  white_background: false
  min_scene_extent: 0.0       # floor of the 3DGS scene extent (m); Photo-SLAM has none (ours: 1.0 when the first keyframes barely move)
  smoothing_filter_3d: false  # Mip-Splatting 3D filter (ours; helps low-resolution training rendered at full size)
  smoothing_filter_variance: 0.2  # filter variance in squared training pixels (Mip-Splatting)
  smoothing_filter_interval: 100  # recompute every N iterations and on every size change
  max_iterations_per_second: 0  # cap on training it/s (0 = none; emulates a slower mapper in experiments)
  cuda_warm_up: true  # CUDA, threaded: run the loop once on a generated scene before the first keyframe (one-time costs)

output:
  log_interval: 10            # training_log.csv row every 10 iterations
  save_keyframe_renders: true
  profile_stages: false       # per-stage wall times in mapper_stats.json (synchronises the device: slower; --profile)
