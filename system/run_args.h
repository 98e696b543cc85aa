// Command line of the RGB-D example binaries (tum_rgbd, replica_rgbd, sevenscenes_rgbd), on CLI11: `--help`
// is generated from the option declarations in run_args.cpp.
//   <camera.yaml> <mapper.yaml> <sequence_dir> <output_dir> [--association FILE] [--realtime]
//   [--deterministic] [--no-mapping] [--gt-poses [--poses FILE]] [--replay-keyframes LOG] [--record-keyframes]
//   [--device cpu|cuda] [--max-frames N]
//   [--keyframe-every K] [--seed-stride S] [--iterations-per-keyframe N] [--set key=value]... [--closing-keyframe-gap N] [--profile]
//   [--overwrite] [--quiet]
//   [--viewer [--viewer-size WxH] [--viewer-camera follow|orbit|fly] [--viewer-no-overlays]
//    [--viewer-close-on-finish] [--viewer-screenshot FRAME FILE]]
#pragma once

#include <optional>
#include <string>
#include <vector>

namespace geogs::system {

/// --poses: a frame takes the pose whose timestamp is within this many seconds of its own (trajectory files store
/// 6 decimals; 1 ms is far below any sensor's frame interval).
constexpr double kPosesFileMaxDt = 1e-3;

struct RunArgs {
  std::string camera_yaml;   ///< tracker settings (ORB-SLAM3 style camera + ORB parameters)
  std::string mapper_yaml;   ///< Gaussian mapper options
  std::string sequence_dir;  ///< dataset sequence folder
  std::string output_dir;    ///< created if missing
  std::optional<std::string> association;  ///< TUM associations file (rgb <-> depth), optional
  bool realtime = false;       ///< pace frames by their timestamps
  bool deterministic = false;  ///< tracker without threads + mapper fixed budget and seeded sampling
  bool no_mapping = false;     ///< tracking only (no Gaussian mapper)
  bool gt_poses = false;       ///< mapping only, keyframes from the ground-truth poses (no tracking)
  /// --gt-poses: the frames' poses from this TUM trajectory (e.g. a SLAM run's CameraTrajectory_TUM.txt, or
  /// poses from COLMAP; in any line order) instead of the dataset's ground truth, each frame's at its timestamp
  /// (within kPosesFileMaxDt); a frame it has no pose for is skipped, as a frame without ground truth is. Empty: the
  /// ground truth. The ATE in summary.json is then this trajectory's against the ground truth, where there is one.
  std::string poses_file;
  /// Mapping only from a recorded run: the keyframes.log a run with --record-keyframes wrote (its keyframes, seeds
  /// and pose updates, each during the frame it arrived in; the images are read again from SEQUENCE_DIR). The
  /// trajectories and ATE are the recorded run's. Empty: not a replay.
  std::string replay_keyframes;
  /// --replay-keyframes, one factor at a time from mapping only (system/keyframe_replay.h, ReplayOptions):
  /// "recorded" (default), "ground-truth" or "final" (the recorded run's end poses from the start) poses; "recorded" or "mapping-only" map points (the --gt-poses rule
  /// over each keyframe's recorded keypoints).
  std::string replay_poses = "recorded";
  std::string replay_seeds = "recorded";
  /// Write keyframes.log: every message the mapper receives, for a later --replay-keyframes run.
  bool record_keyframes = false;
  /// Read the next frame and extract its ORB features on a worker while this one is tracked (ignored with
  /// --realtime and --deterministic); --no-frame-pipeline clears it.
  bool frame_pipeline = true;
  std::string device = "cpu";  ///< mapper device: "cpu" or "cuda"
  int64_t max_frames = -1;     ///< stop after this many frames (-1: the whole sequence)
  /// --gt-poses: every k-th frame becomes a keyframe. 10 = 3 keyframes per second at 30 Hz, the
  /// rate at which ORB-SLAM3 typically inserts keyframes on hand-held RGB-D sequences.
  int keyframe_every = 10;
  /// --gt-poses seeding: "orb" (default: the SLAM mode's, ORB keypoints and ORB-SLAM3's RGB-D map-point rule)
  /// or "grid" (depth back-projected on a pixel grid of --seed-stride).
  std::string gt_seeding = "orb";
  /// --gt-seeding grid: seed points are back-projected on a grid of this pixel stride (see GtFeederOptions;
  /// 0 leaves seeding to the mapper's depth grid).
  int seed_stride = 8;
  bool quiet = false;          ///< no progress line
  bool profile = false;        ///< mapper: per-stage profile in mapper_stats.json (output.profile_stages)
  bool overwrite = false;      ///< replace an earlier run's outputs in output_dir (else that is an error)
  /// SlamSystemOptions::final_keyframe_min_gap (the closing keyframe for the mapper; 0 = off).
  int closing_keyframe_gap = 10;
  /// Overrides the mapper YAML: fixed budget of this many iterations per keyframe (the paper's
  /// iteration ablation, 50/100/200/300). -1 keeps the YAML's budget.
  int iterations_per_keyframe = -1;
  /// Mapper-file overrides in command-line order (a later one wins): every `--set section.key=value`, and
  /// the assignments the older flags stand for (--iterations-per-keyframe N: training.budget=
  /// fixed_per_keyframe and training.iterations_per_keyframe=N; --profile: output.profile_stages=true).
  /// Read with the mapper file's own schema (mapper::applyGaussianMapperOverrides).
  std::vector<std::string> mapper_overrides;
  /// Camera-file overrides in command-line order: every `--set KEY=value` whose KEY is a camera-file key
  /// (Camera1.fx, ORBextractor.nFeatures, ...; core/camera_file.h), read with the camera file's rules by the
  /// tracker and the sequence loader alike.
  std::vector<std::string> camera_overrides;
  /// --help-mapper: print every mapper key with its built-in default (the names --set takes) and exit.
  bool help_mapper = false;
  /// --help-camera: print every camera-file key with its default, type and meaning and exit.
  bool help_camera = false;

  /// --viewer: open the live viewer (GLFW window; without a display the run says so and goes on headless).
  bool viewer = false;
  int viewer_width = 1280, viewer_height = 720;  ///< --viewer-size WxH (screen pixels)
  bool viewer_close_on_finish = false;          ///< --viewer-close-on-finish (else it stays open on the final map)
  int64_t viewer_screenshot_frame = -1;         ///< --viewer-screenshot FRAME FILE (scripts, tests)
  std::string viewer_screenshot_path;
  std::string viewer_camera = "follow";          ///< --viewer-camera follow|orbit|fly
  bool viewer_overlays = true;                   ///< --viewer-no-overlays clears it

  /// Throws InputError naming the field, its value and the rule.
  void Check() const;
};

/// Usage text for `program` (argv[0]'s file name), generated from the options.
std::string runUsage(const std::string& program);

/// Parses argv. Throws InputError (CLI11's message: it names the option and the value) for unknown flags,
/// missing or unconvertible values, a missing path, or values that fail RunArgs::Check(). "--help"/"-h" and
/// "--help-mapper" / "--help-camera" set *help (if given) and return defaults.
RunArgs parseRunArgs(const std::vector<std::string>& args, bool* help = nullptr);
RunArgs parseRunArgs(int argc, char** argv, bool* help = nullptr);

}  // namespace geogs::system
