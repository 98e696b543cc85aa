// render_trajectory: renders a saved Gaussian map at every pose of a TUM trajectory.
//
//   render_trajectory <map.ply> <camera.yaml> <trajectory.txt> <out_dir> [--background black|white]
//       [--device cpu|cuda]
//
// camera.yaml is an ORB-SLAM3-style camera file (core/camera_file.h) with width and height; the
// renders use its pinhole part (the map lives in undistorted image space). One PNG per pose,
// named by its timestamp with 6 decimals (e.g. 1305031102.175304.png), as TUM names its images.
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <string>

#include "core/camera_file.h"
#include "core/command_line.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/trajectory_io.h"
#include "gaussian_mapper/ply_io.h"
#include "system/image_metrics.h"
#include "system/map_render.h"

using namespace geogs;
using namespace geogs::system;

namespace {

struct Args {
  std::string map, camera, trajectory, out_dir;
  std::string background = "black", device = "cpu";
};

int run(const Args& a) {
  const CameraFile cam = readCameraYaml(a.camera);
  PinholeIntrinsics k = cam.intrinsics;
  if (k.width <= 0 || k.height <= 0) throwInputError(a.camera, "Camera.width/Camera.height", "(missing)", "are required to render");
  k.dist = {0, 0, 0, 0, 0};
  k.check(a.camera);
  const torch::Device device = parseTorchDevice(a.device, "--device");
  const mapper::GaussianModel model = mapper::loadPly(a.map, device);
  const Trajectory traj = readTumTrajectory(a.trajectory);
  std::filesystem::create_directories(a.out_dir);
  MapRenderOptions ro;
  ro.white_background = a.background == "white";
  for (const StampedPose& p : traj) {
    char name[64];
    std::snprintf(name, sizeof(name), "%.6f.png", p.timestamp);
    writePNG((std::filesystem::path(a.out_dir) / name).string(), toRgb8(renderMap(model, p.T_world_cam.inverse(), k, ro)));
  }
  std::printf("rendered %zu poses of %s (%lld Gaussians) into %s\n", traj.size(), a.map.c_str(),
              static_cast<long long>(model.size()), a.out_dir.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  Args a;
  CLI::App app{"Renders a saved Gaussian map at every pose of a TUM trajectory: one PNG per pose, named by its "
               "timestamp with 6 decimals, as TUM names its images"};
  app.add_option("MAP", a.map, "the map (3DGS PLY)")->required();
  app.add_option("CAMERA", a.camera, "ORB-SLAM3-style camera file with Camera.width / height (its pinhole part)")
      ->required();
  app.add_option("TRAJECTORY", a.trajectory, "TUM trajectory (world-from-camera)")->required();
  app.add_option("OUT_DIR", a.out_dir, "where the renders go")->required();
  app.add_option("--background", a.background, "black or white")
      ->capture_default_str()
      ->check(CLI::IsMember({"black", "white"}));
  app.add_option("--device", a.device, "cpu or cuda")->capture_default_str();
  if (const auto rc = parseCommandLine(app, argc, argv)) return *rc;
  try {
    return run(a);
  } catch (const InputError& e) {
    std::cerr << "render_trajectory: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "render_trajectory: error: " << e.what() << "\n";
    return 1;
  }
}
