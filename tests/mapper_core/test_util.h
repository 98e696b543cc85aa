// Shared fixtures of the mapper-core tests.
#pragma once

#include <torch/torch.h>

#include <string>

#include "cuda_rasterizer/rasterizer.h"

namespace geogs::mapper::test {

/// A camera at the world origin looking down +z (T_cam_world = identity).
inline raster::CameraParams frontCamera(int width, int height, float f = 40.0f) {
  raster::CameraParams c;
  c.width = width;
  c.height = height;
  c.fx = f;
  c.fy = f * 1.05f;  // fx != fy so the two focal lengths are not confused
  c.cx = 0.5f * static_cast<float>(width) - 0.3f;   // off-centre principal point (full pinhole)
  c.cy = 0.5f * static_cast<float>(height) + 0.2f;
  return c;
}

/// Leaf tensors of a random, well-conditioned scene in front of frontCamera: Gaussians well inside
/// the image at depth 2..3, moderate opacities (away from the 0.99 clamp and 1/255 cut), moderately
/// anisotropic scales, random rotations, SH of `k` coefficients.
struct Scene {
  torch::Tensor means, scales, rotations, opacities, sh;
};

inline Scene randomScene(int n, int k, torch::Dtype dtype, uint64_t seed, float half_extent_xy = 0.25f) {
  torch::manual_seed(seed);
  const auto o = torch::TensorOptions().dtype(dtype);
  Scene s;
  s.means = torch::cat({(torch::rand({n, 2}, o) * 2 - 1) * half_extent_xy, 2.0 + torch::rand({n, 1}, o)}, 1);
  s.scales = 0.03 + 0.05 * torch::rand({n, 3}, o);
  s.rotations = torch::randn({n, 4}, o);
  s.opacities = 0.3 + 0.4 * torch::rand({n, 1}, o);
  s.sh = 0.4 * torch::randn({n, k, 3}, o);
  s.sh.select(1, 0).add_(1.0);  // positive DC so colours stay above the 0 clamp
  return s;
}

}  // namespace geogs::mapper::test
