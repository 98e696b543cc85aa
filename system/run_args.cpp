#include "system/run_args.h"

#include <cerrno>
#include <cstdlib>
#include <limits>
#include <tuple>

#include <CLI/CLI.hpp>

#include "core/camera_file.h"
#include "core/command_line.h"
#include "core/error.h"

namespace geogs::system {
namespace {

int64_t parseInt(const std::string& flag, const std::string& text) {
  errno = 0;
  char* end = nullptr;
  long long v = std::strtoll(text.c_str(), &end, 10);
  if (text.empty() || end == nullptr || *end != '\0' || errno != 0)
    throwInputError("command line", flag, text, "must be an integer");
  return v;
}

}  // namespace

void RunArgs::Check() const {
  const char* where = "RunArgs";
  if (camera_yaml.empty()) throwInputError(where, "camera_yaml", "''", "must be a path");
  if (mapper_yaml.empty()) throwInputError(where, "mapper_yaml", "''", "must be a path");
  if (sequence_dir.empty()) throwInputError(where, "sequence_dir", "''", "must be a path");
  if (output_dir.empty()) throwInputError(where, "output_dir", "''", "must be a path");
  if (device != "cpu" && device != "cuda") throwInputError(where, "device", device, "must be 'cpu' or 'cuda'");
  if (max_frames == 0 || max_frames < -1) throwInputError(where, "max_frames", max_frames, "must be -1 (all) or >= 1");
  if (keyframe_every < 1) throwInputError(where, "keyframe_every", keyframe_every, "must be >= 1");
  if (gt_seeding != "orb" && gt_seeding != "grid") throwInputError(where, "gt_seeding", gt_seeding, "must be orb or grid");
  if (seed_stride < 0) throwInputError(where, "seed_stride", seed_stride, "must be >= 0 (0: the mapper seeds its own depth grid)");
  if (iterations_per_keyframe == 0 || iterations_per_keyframe < -1)
    throwInputError(where, "iterations_per_keyframe", iterations_per_keyframe, "must be -1 (use the YAML) or >= 1");
  if (closing_keyframe_gap < 0)
    throwInputError(where, "closing_keyframe_gap", closing_keyframe_gap, "must be >= 0 (0 = off)");
  if (viewer_width < 64 || viewer_width > 16384 || viewer_height < 64 || viewer_height > 16384)
    throwInputError(where, "viewer_size", std::to_string(viewer_width) + "x" + std::to_string(viewer_height),
                    "must be within 64x64 .. 16384x16384");
  if (viewer_camera != "follow" && viewer_camera != "orbit" && viewer_camera != "fly")
    throwInputError(where, "viewer_camera", viewer_camera, "must be follow, orbit or fly");
  if (viewer_screenshot_frame < -1) throwInputError(where, "viewer_screenshot_frame", viewer_screenshot_frame, "must be >= 0");
  if (gt_poses && no_mapping)
    throwInputError(where, "gt_poses", "true", "must not be combined with --no-mapping (nothing would run)");
  if (!poses_file.empty() && !gt_poses)
    throwInputError(where, "poses", poses_file, "needs --gt-poses (the poses of mapping only; a SLAM run estimates its own)");
  if (!replay_keyframes.empty() && (gt_poses || no_mapping))
    throwInputError(where, "replay_keyframes", replay_keyframes,
                    "must not be combined with --gt-poses or --no-mapping (a replay maps the recorded run's keyframes)");
  if (replay_poses != "recorded" && replay_poses != "ground-truth" && replay_poses != "final")
    throwInputError(where, "replay_poses", replay_poses, "must be recorded, ground-truth or final");
  if (replay_seeds != "recorded" && replay_seeds != "mapping-only")
    throwInputError(where, "replay_seeds", replay_seeds, "must be recorded or mapping-only");
  if ((replay_poses != "recorded" || replay_seeds != "recorded") && replay_keyframes.empty())
    throwInputError(where, replay_poses != "recorded" ? "replay_poses" : "replay_seeds",
                    replay_poses != "recorded" ? replay_poses : replay_seeds, "needs --replay-keyframes");
  if (record_keyframes && no_mapping)
    throwInputError(where, "record_keyframes", "true", "needs the mapper (the record is what the mapper receives)");
}

namespace {

/// The command line's options, bound to `r`. The help text is CLI11's, generated from these declarations.
/// `positional`: the four paths; `screenshot`: --viewer-screenshot's FRAME FILE; `viewer_size`: --viewer-size.
struct RunCli {
  CLI::App app{"RGB-D SLAM (or mapping only from ground-truth poses, or tracking only) over a dataset sequence; "
               "Ctrl-C stops and saves everything computed so far"};
  std::string association;
  std::vector<std::string> screenshot;
  std::string viewer_size;
  std::vector<std::string> sets;
  CLI::Option *set = nullptr, *iterations = nullptr, *profile = nullptr;

  explicit RunCli(RunArgs& r) {
    app.add_option("CAMERA_YAML", r.camera_yaml, "tracker settings: ORB-SLAM3 camera file")->required();
    app.add_option("MAPPER_YAML", r.mapper_yaml, "Gaussian mapper options")->required();
    app.add_option("SEQUENCE_DIR", r.sequence_dir, "the dataset sequence")->required();
    app.add_option("OUTPUT_DIR", r.output_dir, "created if missing")->required();
    app.add_option("--association", association, "TUM rgb/depth association file (default: the sequence's own / by "
                                                 "timestamp)");
    app.add_flag("--realtime", r.realtime, "feed frames at their recorded rate");
    app.add_flag("--deterministic", r.deterministic, "single-threaded tracking, fixed mapping budget, seeded sampling");
    app.add_flag("--no-mapping", r.no_mapping, "tracking only");
    app.add_flag("--gt-poses", r.gt_poses, "mapping only from ground-truth poses (every K-th frame a keyframe)");
    app.add_option("--poses", r.poses_file,
                   "--gt-poses: the frames' poses from this TUM trajectory (timestamp tx ty tz qx qy qz qw, e.g. a SLAM "
                   "run's CameraTrajectory_TUM.txt) instead of the ground truth; frames without a pose within 1 ms of "
                   "their timestamp are skipped");
    app.add_option("--replay-keyframes", r.replay_keyframes,
                   "mapping only from a run recorded with --record-keyframes (its OUTPUT_DIR/keyframes.log): the same "
                   "keyframes, seeds and pose updates, each during its frame, images from SEQUENCE_DIR")
        ->check(CLI::ExistingFile);
    app.add_option("--replay-poses", r.replay_poses,
                   "--replay-keyframes: recorded, ground-truth (each keyframe at its frame's ground truth, its map "
                   "points moved with it; the trajectories become the ground truth's) or final (each keyframe at the "
                   "pose the recorded run ended with, from its arrival on)")
        ->capture_default_str();
    app.add_option("--replay-seeds", r.replay_seeds,
                   "--replay-keyframes: recorded map points, or mapping-only (the --gt-poses rule over each keyframe's "
                   "recorded keypoints)")
        ->capture_default_str();
    app.add_flag("--record-keyframes", r.record_keyframes,
                 "write OUTPUT_DIR/keyframes.log, every message the mapper receives (for --replay-keyframes)");
    app.add_flag("--no-frame-pipeline{false}", r.frame_pipeline,
                 "read and extract each frame only when it is tracked (default: the next one is prepared meanwhile)");
    app.add_option("--device", r.device, "Gaussian mapper device: cpu or cuda")->capture_default_str();
    app.add_option("--max-frames", r.max_frames, "stop after N frames (-1: all)")->capture_default_str();
    app.add_option("--keyframe-every", r.keyframe_every, "--gt-poses keyframe spacing in frames")->capture_default_str();
    app.add_option("--gt-seeding", r.gt_seeding,
                   "--gt-poses seeding: orb (the SLAM mode's: the tracker's ORB keypoints, map points by ORB-SLAM3's "
                   "RGB-D rule, depth at every keypoint) or grid (depth on a pixel grid)")
        ->capture_default_str();
    app.add_option("--seed-stride", r.seed_stride,
                   "--gt-seeding grid: seed-point pixel stride (0: the mapper's own depth grid)")
        ->capture_default_str();
    iterations = app.add_option("--iterations-per-keyframe", r.iterations_per_keyframe,
                                "mapper: fixed budget of N iterations per keyframe (the same as --set "
                                "training.budget=fixed_per_keyframe --set training.iterations_per_keyframe=N)");
    set = app.add_option("--set", sets,
                         "KEY=V: set a key of MAPPER_YAML (section.key, e.g. training.seed=3) or of CAMERA_YAML "
                         "(e.g. ORBextractor.nFeatures=2000) to V (repeatable; a later one wins; read with that file's "
                         "rules). The run writes the effective files to OUTPUT_DIR/mapper.yaml and camera.yaml: given "
                         "back as the two configs they reproduce it")
              ->allow_extra_args(false);
    app.add_flag("--help-mapper", r.help_mapper, "every mapper key (section.key, as --set takes it) with its default");
    app.add_flag("--help-camera", r.help_camera, "every camera-file key with its default, type and meaning");
    app.add_option("--closing-keyframe-gap", r.closing_keyframe_gap,
                   "SLAM: the last frame goes to the mapper as a keyframe when the last keyframe is at least N frames "
                   "before it (0: off; the tracker's map is unchanged)")
        ->capture_default_str();
    profile = app.add_flag("--profile", r.profile, "mapper: per-stage wall times in mapper_stats.json (synchronises the "
                                                  "device)");
    app.add_flag("--overwrite", r.overwrite, "replace an earlier run's outputs in OUTPUT_DIR (only the files a run "
                                             "writes)");
    app.add_flag("--quiet", r.quiet, "no progress line");
    app.add_flag("--viewer", r.viewer,
                 "live viewer window (map render, input frame, overlays, panel); without a display the run says so "
                 "and goes on headless. Closing the window stops the run as Ctrl-C does");
    app.add_option("--viewer-size", viewer_size, "window size WxH (default 1280x720; the map pane is W-380 x H)");
    app.add_option("--viewer-camera", r.viewer_camera, "follow (the tracked camera), orbit or fly")->capture_default_str();
    app.add_flag("--viewer-no-overlays{false}", r.viewer_overlays,
                 "start without trajectory / keyframe / camera overlays");
    app.add_flag("--viewer-close-on-finish", r.viewer_close_on_finish,
                 "close the window when the run ends (default: it stays open on the final map)");
    app.add_option("--viewer-screenshot", screenshot,
                   "FRAME FILE: a screenshot when the run reaches FRAME, the map pane and its Gaussians beside")
        ->expected(2);
  }
};

}  // namespace

std::string runUsage(const std::string& program) {
  RunArgs r;
  RunCli cli(r);
  cli.app.name(program);
  return cli.app.help();
}

RunArgs parseRunArgs(const std::vector<std::string>& args, bool* help) {
  RunArgs r;
  if (help) *help = false;
  // --help and --help-mapper answer without the four paths.
  for (const std::string& a : args) {
    if (a == "--help" || a == "-h" || a == "--help-mapper" || a == "--help-camera") {
      r.help_mapper = a == "--help-mapper";
      r.help_camera = a == "--help-camera";
      if (help) *help = true;
      return r;
    }
  }
  RunCli cli(r);
  try {
    std::vector<std::string> reversed(args.rbegin(), args.rend());  // CLI11 takes the arguments back to front
    cli.app.parse(reversed);
  } catch (const CLI::ParseError& e) {
    throwInputError("command line", e.what());
  }
  if (!cli.association.empty()) r.association = cli.association;
  if (!cli.viewer_size.empty())
    std::tie(r.viewer_width, r.viewer_height) = parseWxH("--viewer-size", cli.viewer_size);
  if (cli.screenshot.size() == 2) {
    r.viewer_screenshot_frame = parseInt("--viewer-screenshot", cli.screenshot[0]);
    r.viewer_screenshot_path = cli.screenshot[1];
  }
  // The mapper overrides in command-line order: every --set, and the assignments --iterations-per-keyframe and
  // --profile stand for, at their place (CLI11's parse order lists each option once per occurrence).
  // A --set goes to the file whose key it names (the mapper's keys are lower-case "section.key", the camera
  // file's are ORB-SLAM3's names: no name is both).
  size_t next_set = 0;
  for (const CLI::Option* o : cli.app.parse_order()) {
    if (o == cli.set && next_set < cli.sets.size()) {
      const std::string& a = cli.sets[next_set++];
      const std::string key = a.substr(0, a.find('='));
      // (An unknown key goes to the mapper's list: its reader names it with the closest mapper key.)
      (isCameraFileKey(key) ? r.camera_overrides : r.mapper_overrides).push_back(a);
    } else if (o == cli.iterations && r.iterations_per_keyframe >= 1) {  // (other values fail Check() below)
      r.mapper_overrides.push_back("training.budget=fixed_per_keyframe");
      r.mapper_overrides.push_back("training.iterations_per_keyframe=" + std::to_string(r.iterations_per_keyframe));
    } else if (o == cli.profile) {
      r.mapper_overrides.push_back("output.profile_stages=true");
    }
  }
  r.Check();
  return r;
}

RunArgs parseRunArgs(int argc, char** argv, bool* help) {
  std::vector<std::string> args;
  for (int i = 1; i < argc; ++i) args.emplace_back(argv[i]);
  return parseRunArgs(args, help);
}

}  // namespace geogs::system
