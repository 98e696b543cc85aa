#include "system/run_args.h"

#include <cerrno>
#include <cstdlib>
#include <limits>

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

/// An int-valued flag: out-of-range values are errors, not wrapped (4294967297 must not become 1).
int parseInt32(const std::string& flag, const std::string& text) {
  const int64_t v = parseInt(flag, text);
  if (v < std::numeric_limits<int>::min() || v > std::numeric_limits<int>::max())
    throwInputError("command line", flag, text, "is out of range for a 32-bit integer");
  return static_cast<int>(v);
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
}

std::string runUsage(const std::string& program) {
  return "usage: " + program +
         " <camera.yaml> <mapper.yaml> <sequence_dir> <output_dir>\n"
         "         [--association FILE] [--realtime] [--deterministic] [--no-mapping] [--gt-poses]\n"
         "         [--device cpu|cuda] [--max-frames N] [--keyframe-every K] [--gt-seeding orb|grid] [--seed-stride S]\n"
         "         [--iterations-per-keyframe N] [--set section.key=value]... [--closing-keyframe-gap N] [--profile]\n"
         "         [--overwrite] [--quiet]\n"
         "         [--viewer [--viewer-size WxH] [--viewer-camera follow|orbit|fly] [--viewer-no-overlays]\n"
         "          [--viewer-close-on-finish] [--viewer-screenshot FRAME FILE]]\n"
         "  --association FILE  TUM rgb/depth association file (default: the sequence's own / by timestamp)\n"
         "  --realtime          feed frames at their recorded rate\n"
         "  --deterministic     single-threaded tracking, fixed mapping budget, seeded sampling\n"
         "  --no-mapping        tracking only\n"
         "  --gt-poses          mapping only from ground-truth poses (every K-th frame a keyframe)\n"
         "  --device            Gaussian mapper device (default cpu)\n"
         "  --max-frames N      stop after N frames\n"
         "  --keyframe-every K  --gt-poses keyframe spacing in frames (default 10)\n"
         "  --gt-seeding M      --gt-poses seeding: orb (default; the SLAM mode's: the tracker's ORB keypoints, map\n"
         "                      points by ORB-SLAM3's RGB-D rule, depth at every keypoint) or grid (depth on a pixel grid)\n"
         "  --seed-stride S     --gt-seeding grid: seed-point pixel stride (default 8; 0: the mapper's own depth grid)\n"
         "  --iterations-per-keyframe N  mapper: fixed budget of N iterations per keyframe (overrides YAML; the same as\n"
         "                      --set training.budget=fixed_per_keyframe --set training.iterations_per_keyframe=N)\n"
         "  --set S.K=V         mapper: set key K of section S of <mapper.yaml> to V (repeatable; a later one wins;\n"
         "                      read with the file's rules). The run writes the effective files to <output_dir>/\n"
         "                      mapper.yaml and camera.yaml: given back as the two configs they reproduce it\n"
         "  --help-mapper       every mapper key (section.key, as --set takes it) with its built-in default\n"
         "  --closing-keyframe-gap N  SLAM: the last frame goes to the mapper as a keyframe when the last keyframe is\n"
         "                      at least N frames before it (default 10; 0 = off; the tracker's map is unchanged)\n"
         "  --profile           mapper: per-stage wall times in mapper_stats.json (synchronises the device)\n"
         "  --overwrite         replace an earlier run's outputs in <output_dir> (only the files a run writes)\n"
         "  --quiet             no progress line\n"
         "  --viewer            live viewer window (map render, input frame, overlays, panel); without a display the\n"
         "                      run says so and goes on headless. Closing the window stops the run as Ctrl-C does\n"
         "  --viewer-size WxH   window size (default 1280x720; the map pane is W-380 x H)\n"
         "  --viewer-camera M   follow (default, the tracked camera), orbit or fly\n"
         "  --viewer-no-overlays  start without trajectory / keyframe / camera overlays\n"
         "  --viewer-close-on-finish  close the window when the run ends (default: it stays open on the final map)\n"
         "  --viewer-screenshot FRAME FILE  screenshot when the run reaches FRAME, the map pane and its Gaussians beside\n"
         "Ctrl-C stops and saves everything computed so far.\n";
}

RunArgs parseRunArgs(const std::vector<std::string>& args, bool* help) {
  RunArgs r;
  if (help) *help = false;
  std::vector<std::string> positional;
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    auto needValue = [&](const std::string& flag) -> std::string {
      if (i + 1 >= args.size()) throwInputError("command line", flag, "(missing)", "needs a value");
      return args[++i];
    };
    if (a == "--help" || a == "-h") {
      if (help) *help = true;
      return r;
    } else if (a == "--help-mapper") {
      r.help_mapper = true;
      if (help) *help = true;
      return r;
    } else if (a == "--association") {
      r.association = needValue(a);
    } else if (a == "--realtime") {
      r.realtime = true;
    } else if (a == "--deterministic") {
      r.deterministic = true;
    } else if (a == "--no-mapping") {
      r.no_mapping = true;
    } else if (a == "--gt-poses") {
      r.gt_poses = true;
    } else if (a == "--device") {
      r.device = needValue(a);
    } else if (a == "--max-frames") {
      r.max_frames = parseInt(a, needValue(a));
    } else if (a == "--keyframe-every") {
      r.keyframe_every = parseInt32(a, needValue(a));
    } else if (a == "--gt-seeding") {
      r.gt_seeding = needValue(a);
    } else if (a == "--seed-stride") {
      r.seed_stride = parseInt32(a, needValue(a));
    } else if (a == "--iterations-per-keyframe") {
      r.iterations_per_keyframe = parseInt32(a, needValue(a));
      if (r.iterations_per_keyframe >= 1) {  // (other values fail Check() below)
        r.mapper_overrides.push_back("training.budget=fixed_per_keyframe");
        r.mapper_overrides.push_back("training.iterations_per_keyframe=" + std::to_string(r.iterations_per_keyframe));
      }
    } else if (a == "--set") {
      r.mapper_overrides.push_back(needValue(a));
    } else if (a == "--profile") {
      r.profile = true;
      r.mapper_overrides.push_back("output.profile_stages=true");
    } else if (a == "--closing-keyframe-gap") {
      r.closing_keyframe_gap = parseInt32(a, needValue(a));
    } else if (a == "--overwrite") {
      r.overwrite = true;
    } else if (a == "--quiet") {
      r.quiet = true;
    } else if (a == "--viewer") {
      r.viewer = true;
    } else if (a == "--viewer-size") {
      const std::string v = needValue(a);
      const size_t x = v.find('x');
      if (x == std::string::npos) throwInputError("command line", a, v, "must be WxH, e.g. 1280x720");
      r.viewer_width = parseInt32(a, v.substr(0, x));
      r.viewer_height = parseInt32(a, v.substr(x + 1));
    } else if (a == "--viewer-camera") {
      r.viewer_camera = needValue(a);
    } else if (a == "--viewer-no-overlays") {
      r.viewer_overlays = false;
    } else if (a == "--viewer-close-on-finish") {
      r.viewer_close_on_finish = true;
    } else if (a == "--viewer-screenshot") {
      r.viewer_screenshot_frame = parseInt(a, needValue(a));
      r.viewer_screenshot_path = needValue(a);
    } else if (a.size() > 1 && a[0] == '-') {
      throwInputError("command line", "flag", a, "is not a known option (see --help)");
    } else {
      positional.push_back(a);
    }
  }
  if (positional.size() != 4)
    throwInputError("command line", "positional arguments", positional.size(),
                    "must be exactly 4: <camera.yaml> <mapper.yaml> <sequence_dir> <output_dir>");
  r.camera_yaml = positional[0];
  r.mapper_yaml = positional[1];
  r.sequence_dir = positional[2];
  r.output_dir = positional[3];
  r.Check();
  return r;
}

RunArgs parseRunArgs(int argc, char** argv, bool* help) {
  std::vector<std::string> args;
  for (int i = 1; i < argc; ++i) args.emplace_back(argv[i]);
  return parseRunArgs(args, help);
}

}  // namespace geogs::system
