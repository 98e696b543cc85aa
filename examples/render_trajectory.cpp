// render_trajectory: renders a saved Gaussian map at every pose of a TUM trajectory.
//
//   render_trajectory <map.ply> <camera.yaml> <trajectory.txt> <out_dir> [--background black|white]
//       [--device cpu|cuda]
//
// camera.yaml is an ORB-SLAM3-style camera file (core/camera_yaml.h) with width and height; the
// renders use its pinhole part (the map lives in undistorted image space). One PNG per pose,
// named by its timestamp with 6 decimals (e.g. 1305031102.175304.png), as TUM names its images.
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "core/camera_yaml.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/trajectory_io.h"
#include "gaussian_mapper/ply_io.h"
#include "system/image_metrics.h"
#include "system/map_render.h"

using namespace geogs;
using namespace geogs::system;

namespace {

const char* kUsage =
    "usage: render_trajectory <map.ply> <camera.yaml> <trajectory.txt> <out_dir> [--background black|white]\n"
    "          [--device cpu|cuda]\n";

int run(int argc, char** argv) {
  std::vector<std::string> pos;
  std::string background = "black", device_name = "cpu";
  for (int i = 1; i < argc; ++i) {
    const std::string s = argv[i];
    if ((s == "--background" || s == "--device") && i + 1 < argc) {
      (s == "--background" ? background : device_name) = argv[++i];
    } else if (s == "-h" || s == "--help") {
      std::cout << kUsage;
      return 0;
    } else if (s.size() > 1 && s[0] == '-') {
      throwInputError("command line", "flag", s, "is not a known option (or misses its value)");
    } else {
      pos.push_back(s);
    }
  }
  if (pos.size() != 4) throwInputError("command line", "positional arguments", pos.size(), "must be 4");
  if (background != "black" && background != "white") throwInputError("command line", "--background", background, "must be black or white");
  const CameraFile cam = readCameraYaml(pos[1]);
  PinholeIntrinsics k = cam.intrinsics;
  if (k.width <= 0 || k.height <= 0) throwInputError(pos[1], "Camera.width/Camera.height", "(missing)", "are required to render");
  k.dist = {0, 0, 0, 0, 0};
  k.check(pos[1]);
  const torch::Device device = parseTorchDevice(device_name, "--device");
  const mapper::GaussianModel model = mapper::loadPly(pos[0], device);
  const Trajectory traj = readTumTrajectory(pos[2]);
  std::filesystem::create_directories(pos[3]);
  MapRenderOptions ro;
  ro.white_background = background == "white";
  for (const StampedPose& p : traj) {
    char name[64];
    std::snprintf(name, sizeof(name), "%.6f.png", p.timestamp);
    writePNG((std::filesystem::path(pos[3]) / name).string(), toRgb8(renderMap(model, p.T_world_cam.inverse(), k, ro)));
  }
  std::printf("rendered %zu poses of %s (%lld Gaussians) into %s\n", traj.size(), pos[0].c_str(),
              static_cast<long long>(model.size()), pos[3].c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const InputError& e) {
    std::cerr << "render_trajectory: " << e.what() << "\n" << kUsage;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "render_trajectory: error: " << e.what() << "\n";
    return 1;
  }
}
