// generate_synthetic --out DIR --format tum|replica|sevenscenes --frames N --width W --height H --seed S
//                    [--trajectory TUM_FILE] [--motion handheld|loop] [--depth-noise SIGMA] [--holes]
//                    [--focal F] [--supersample K] [--room X Y Z] [--fps F]
//                    [--unregistered-depth [--depth-focal F] [--depth-offset X Y Z]] [--rolling-shutter S]
// Writes a synthetic RGB-D sequence with exact ground truth (see datasets/synthetic_dataset.h).
// Prints a summary table, then one JSON line.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

#include "core/error.h"
#include "core/json.h"
#include "datasets/synthetic_dataset.h"

#ifdef _OPENMP
#include <omp.h>
#endif

namespace {

void usage() {
  std::fprintf(stderr,
               "usage: generate_synthetic --out DIR [--format tum|replica|sevenscenes] [--frames N] [--width W]\n"
               "         [--height H] [--seed S] [--trajectory TUM_FILE | --motion handheld|loop]\n"
               "         [--depth-noise SIGMA] [--holes] [--focal F] [--supersample K] [--room X Y Z] [--fps F]\n"
               "         [--no-shadows] [--motion-wander M] [--overwrite]\n"
               "         [--unregistered-depth [--depth-focal F] [--depth-offset X Y Z]] [--rolling-shutter S]\n"
               "  --rolling-shutter  rows read out over S seconds (first to last row; colour and registered depth)\n"
               "  defaults: tum, 300 frames, 640x480, seed 1, handheld motion, exact depth, focal 525*W/640\n"
               "  --trajectory    follow a TUM ground-truth file (re-centred in the room)\n"
               "  --motion loop   one closed loop: the last frame's pose equals the first's\n"
               "  --depth-noise   Kinect-like noise sigma*z^2 (sigma in 1/m, e.g. 0.0015)\n"
               "  --holes         Kinect-like holes (grazing angles, edges, range, blob dropouts)\n"
               "  --overwrite     replace the dataset files in a non-empty --out directory\n"
               "  --unregistered-depth  a Kinect v1 as 7-Scenes ships it: depth from a second camera (focal\n"
               "                  --depth-focal, default 585*W/640; centre --depth-offset in the colour camera,\n"
               "                  default -0.025 0 0 m), not registered to the colour image; ground truth and\n"
               "                  camera.yaml are the depth camera's\n");
}

double number(const std::string& flag, const char* v) {
  char* end = nullptr;
  const double d = std::strtod(v, &end);
  if (end == v || *end != '\0' || !std::isfinite(d)) geogs::throwInputError("command line", flag, v, "must be a number");
  return d;
}
int integer(const std::string& flag, const char* v) {
  const double d = number(flag, v);
  if (d != std::floor(d) || std::abs(d) > 1e9) geogs::throwInputError("command line", flag, v, "must be an integer");
  return static_cast<int>(d);
}

int threads() {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

}  // namespace

int main(int argc, char** argv) {
  try {
    geogs::SyntheticOptions opt;
    bool motion_given = false;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      auto next = [&]() -> const char* {
        if (i + 1 >= argc) geogs::throwInputError("command line", a + " needs a value");
        return argv[++i];
      };
      if (a == "--out") opt.out_dir = next();
      else if (a == "--format") opt.format = geogs::parseDatasetFormat(next());
      else if (a == "--frames") opt.frames = integer(a, next());
      else if (a == "--width") opt.width = integer(a, next());
      else if (a == "--height") opt.height = integer(a, next());
      else if (a == "--seed") {
        const int s = integer(a, next());
        if (s < 0) geogs::throwInputError("command line", a, s, "must be >= 0");
        opt.seed = static_cast<uint32_t>(s);
      } else if (a == "--trajectory") {
        opt.motion.kind = geogs::MotionKind::kFile;
        opt.motion.trajectory_file = next();
      } else if (a == "--motion") {
        opt.motion.kind = geogs::parseMotionKind(next());
        motion_given = true;
      } else if (a == "--depth-noise") opt.noise.sigma = number(a, next());
      else if (a == "--holes") opt.noise.holes = true;
      else if (a == "--no-shadows") opt.room.shadows = false;
      else if (a == "--overwrite") opt.overwrite = true;
      else if (a == "--motion-wander") opt.motion.wander = number(a, next());
      else if (a == "--focal") opt.focal = number(a, next());
      else if (a == "--supersample") opt.supersample = integer(a, next());
      else if (a == "--unregistered-depth") opt.unregistered_depth = true;
      else if (a == "--depth-focal") opt.depth_focal = number(a, next());
      else if (a == "--depth-offset") {
        for (int k = 0; k < 3; ++k) opt.depth_offset[k] = number(a, next());
      }
      else if (a == "--fps") opt.motion.fps = number(a, next());
      else if (a == "--rolling-shutter") opt.rolling_shutter_readout = number(a, next());
      else if (a == "--room") {
        for (int k = 0; k < 3; ++k) opt.room.size[k] = number(a, next());
      } else if (a == "-h" || a == "--help") {
        usage();
        return 0;
      } else {
        usage();
        geogs::throwInputError("command line", "unknown argument " + a);
      }
    }
    if (motion_given && opt.motion.kind == geogs::MotionKind::kFile && opt.motion.trajectory_file.empty())
      geogs::throwInputError("command line", "--motion file needs --trajectory TUM_FILE");
    if (!opt.motion.trajectory_file.empty()) opt.motion.kind = geogs::MotionKind::kFile;
    if (opt.out_dir.empty()) {
      usage();
      geogs::throwInputError("command line", "--out DIR is required");
    }
    const geogs::SyntheticResult r = geogs::generateSyntheticSequence(opt);
    double path = 0;
    for (size_t i = 1; i < r.T_world_cam.size(); ++i)
      path += (r.T_world_cam[i].translation() - r.T_world_cam[i - 1].translation()).norm();
    std::printf("%-16s %s\n%-16s %s\n%-16s %d\n%-16s %dx%d f=%.3f\n%-16s %.3f m\n%-16s %d\n%-16s %d\n%-16s %.2f s\n",
                "output", opt.out_dir.c_str(), "format", geogs::toString(opt.format).c_str(), "frames", opt.frames,
                "camera", opt.width, opt.height, r.intrinsics.fx, "path length", path, "removed objects",
                r.removed_objects, "threads", threads(), "wall time", r.seconds);
    using geogs::jsonRounded;
    const geogs::Json line = {{"out", opt.out_dir},
                              {"format", geogs::toString(opt.format)},
                              {"frames", opt.frames},
                              {"width", opt.width},
                              {"height", opt.height},
                              {"fx", jsonRounded(r.intrinsics.fx, 6)},
                              {"seed", opt.seed},
                              {"path_length_m", jsonRounded(path, 6)},
                              {"removed_objects", r.removed_objects},
                              {"seconds", jsonRounded(r.seconds, 3)},
                              {"frames_per_second", jsonRounded(opt.frames / r.seconds, 3)}};
    std::printf("%s\n", geogs::jsonLine(line).c_str());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "generate_synthetic: error: %s\n", e.what());
    return 1;
  }
}
