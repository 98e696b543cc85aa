// Seeded random Gaussian scenes as torch tensors (the mapper-core tests; tests/support/gaussian_scenes.h has the
// host-array ones of the rasterizer tests).
#pragma once

#include <torch/torch.h>

#include <cstdint>

namespace geogs::test {

/// Leaf tensors of a random, well-conditioned scene in front of a camera at the origin looking down +z: Gaussians
/// near the optical axis (|x|, |y| < half_extent_xy) at depth 2..3, moderate opacities (away from the 0.99 clamp and
/// the 1/255 cut), moderately anisotropic scales, random rotations, SH of `k` coefficients.
struct TensorScene {
  torch::Tensor means, scales, rotations, opacities, sh;
};

inline TensorScene randomTensorScene(int n, int k, torch::Dtype dtype, uint64_t seed, float half_extent_xy = 0.25f) {
  torch::manual_seed(seed);
  const auto o = torch::TensorOptions().dtype(dtype);
  TensorScene s;
  s.means = torch::cat({(torch::rand({n, 2}, o) * 2 - 1) * half_extent_xy, 2.0 + torch::rand({n, 1}, o)}, 1);
  s.scales = 0.03 + 0.05 * torch::rand({n, 3}, o);
  s.rotations = torch::randn({n, 4}, o);
  s.opacities = 0.3 + 0.4 * torch::rand({n, 1}, o);
  s.sh = 0.4 * torch::randn({n, k, 3}, o);
  s.sh.select(1, 0).add_(1.0);  // positive DC so colours stay above the 0 clamp
  return s;
}

}  // namespace geogs::test
