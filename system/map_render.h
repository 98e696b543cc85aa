// Rendering a saved Gaussian map (3DGS PLY) at arbitrary poses, for the evaluation tools
// (evaluate_rendering, render_trajectory). Uses the mapper's rasterize function without gradients.
#pragma once

#include <Eigen/Geometry>
#include <string>

#include "core/camera.h"
#include "core/image.h"
#include "gaussian_mapper/gaussian_model.h"

namespace geogs::system {

struct MapRenderOptions {
  bool white_background = false;  ///< mapper's Model.white_background (black is Photo-SLAM's default)
  /// Near/far planes (m): the mapper's training defaults (MapperTrainingOptions z_near / z_far).
  double z_near = 0.01;
  double z_far = 100.0;
  int sh_degree = -1;           ///< -1: the model's active degree; else clamped to [0, maxShDegree()]
  double scale_modifier = 1.0;  ///< multiplies every scale (viewer control); > 0
  void Check() const;
};

/// Renders `model` at T_cam_world with `intrinsics` (must be undistorted: the map was trained on
/// undistorted images). Returns a float RGB image in [0,1] (interleaved, clamped), on the CPU.
ImageF renderMap(const mapper::GaussianModel& model, const Eigen::Isometry3d& T_cam_world,
                 const PinholeIntrinsics& intrinsics, const MapRenderOptions& options = {});

/// "cpu" or "cuda" -> torch device; throws InputError naming `where` if CUDA is unavailable.
torch::Device parseTorchDevice(const std::string& name, const std::string& where);

}  // namespace geogs::system
