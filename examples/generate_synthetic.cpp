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
#include <vector>

#include "core/command_line.h"
#include "core/error.h"
#include "core/json.h"
#include "datasets/synthetic_dataset.h"

#ifdef _OPENMP
#include <omp.h>
#endif

namespace {

int threads() {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

}  // namespace

int main(int argc, char** argv) {
  geogs::SyntheticOptions opt;
  std::string format = "tum", motion;
  std::vector<double> room, depth_offset;
  CLI::App app{"Writes a synthetic RGB-D sequence with exact ground truth in a dataset's layout (a summary table, "
               "then one JSON line)"};
  app.add_option("--out", opt.out_dir, "output directory")->required();
  app.add_option("--format", format, "dataset layout: tum, replica or sevenscenes")->capture_default_str();
  app.add_option("--frames", opt.frames, "frames")->capture_default_str();
  app.add_option("--width", opt.width, "image width")->capture_default_str();
  app.add_option("--height", opt.height, "image height")->capture_default_str();
  app.add_option("--seed", opt.seed, "random seed")->capture_default_str();
  app.add_option("--trajectory", opt.motion.trajectory_file, "follow a TUM ground-truth file (re-centred in the room)");
  app.add_option("--motion", motion, "handheld, loop (one closed loop: the last pose equals the first) or file");
  app.add_option("--depth-noise", opt.noise.sigma, "Kinect-like depth noise sigma * z^2 (sigma in 1/m, e.g. 0.0015)")
      ->check(geogs::kFinite);
  app.add_flag("--holes", opt.noise.holes, "Kinect-like holes (grazing angles, edges, range, blob dropouts)");
  app.add_flag("--no-shadows{false}", opt.room.shadows, "no shadows in the rendered room");
  app.add_flag("--overwrite", opt.overwrite, "replace the dataset files in a non-empty --out directory");
  app.add_option("--motion-wander", opt.motion.wander, "handheld motion's wander")->check(geogs::kFinite);
  app.add_option("--focal", opt.focal, "focal length in pixels (default 525 * W / 640)")->check(geogs::kFinite);
  app.add_option("--supersample", opt.supersample, "samples per pixel side")->capture_default_str();
  app.add_flag("--unregistered-depth", opt.unregistered_depth,
               "a Kinect v1 as 7-Scenes ships it: depth from a second camera, not registered to the colour image; "
               "ground truth and camera.yaml are the depth camera's");
  app.add_option("--depth-focal", opt.depth_focal, "the depth camera's focal length (default 585 * W / 640)")
      ->check(geogs::kFinite);
  app.add_option("--depth-offset", depth_offset, "the depth camera's centre in the colour camera (m; -0.025 0 0)")
      ->expected(3)
      ->check(geogs::kFinite);
  app.add_option("--fps", opt.motion.fps, "frame rate")->capture_default_str()->check(geogs::kFinite);
  app.add_option("--rolling-shutter", opt.rolling_shutter_readout,
                 "rows read out over S seconds (first to last row; colour and registered depth)")
      ->check(geogs::kFinite);
  app.add_option("--room", room, "interior extent x y z (m)")->expected(3)->check(geogs::kFinite);
  if (const auto rc = geogs::parseCommandLine(app, argc, argv)) return *rc;
  try {
    opt.format = geogs::parseDatasetFormat(format);
    const bool motion_given = !motion.empty();
    if (motion_given) opt.motion.kind = geogs::parseMotionKind(motion);
    if (room.size() == 3) opt.room.size = Eigen::Vector3d(room[0], room[1], room[2]);
    if (depth_offset.size() == 3) opt.depth_offset = Eigen::Vector3d(depth_offset[0], depth_offset[1], depth_offset[2]);
    if (motion_given && opt.motion.kind == geogs::MotionKind::kFile && opt.motion.trajectory_file.empty())
      geogs::throwInputError("command line", "--motion file needs --trajectory TUM_FILE");
    if (!opt.motion.trajectory_file.empty()) opt.motion.kind = geogs::MotionKind::kFile;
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
  } catch (const geogs::InputError& e) {
    std::fprintf(stderr, "generate_synthetic: %s\n", e.what());
    return 2;  // bad input, as every program of the project
  } catch (const std::exception& e) {
    std::fprintf(stderr, "generate_synthetic: error: %s\n", e.what());
    return 1;
  }
}
