#include "system/map_render.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/error.h"
#include "gaussian_mapper/rasterize_function.h"

namespace geogs::system {

void MapRenderOptions::Check() const {
  const char* s = "MapRenderOptions";
  GEOGS_CHECK_OPTION(s, *this, z_near, std::isfinite(z_near) && z_near > 0, "finite and > 0");
  GEOGS_CHECK_OPTION(s, *this, z_far, std::isfinite(z_far) && z_far > z_near, "finite and > z_near");
  GEOGS_CHECK_OPTION(s, *this, sh_degree, sh_degree >= -1, ">= -1");
  GEOGS_CHECK_OPTION(s, *this, scale_modifier, std::isfinite(scale_modifier) && scale_modifier > 0, "finite and > 0");
}

torch::Device parseTorchDevice(const std::string& name, const std::string& where) {
  if (name == "cpu") return torch::Device(torch::kCPU);
  if (name == "cuda") {
    if (!torch::cuda::is_available()) throwInputError(where, "device", name, "needs a CUDA libtorch and a visible GPU");
    return torch::Device(torch::kCUDA, 0);
  }
  throwInputError(where, "device", name, "must be 'cpu' or 'cuda'");
}

ImageF renderMap(const mapper::GaussianModel& model, const Eigen::Isometry3d& T_cam_world,
                 const PinholeIntrinsics& intrinsics, const MapRenderOptions& options) {
  options.Check();
  intrinsics.check("renderMap intrinsics");
  const int w = intrinsics.width, h = intrinsics.height;
  const float bg = options.white_background ? 1.0f : 0.0f;
  ImageF out(w, h, 3, bg);
  if (model.size() == 0) return out;
  torch::NoGradGuard no_grad;
  raster::RasterSettings settings;
  settings.sh_degree = options.sh_degree < 0 ? model.activeShDegree() : std::min(options.sh_degree, model.maxShDegree());
  settings.sh_coeffs = model.shCoeffs();
  for (float& b : settings.background) b = bg;
  const raster::CameraParams cam = mapper::makeCameraParams(intrinsics, T_cam_world, static_cast<float>(options.z_near),
                                                            static_cast<float>(options.z_far));
  const torch::Tensor scales = options.scale_modifier == 1.0 ? model.scales() : model.scales() * options.scale_modifier;
  const mapper::RenderResult r = mapper::rasterizeGaussians(model.means(), scales, model.rotations(),
                                                            model.opacities(), model.shs(), torch::Tensor(), cam,
                                                            settings);
  // (3, H, W) planar -> (H, W, 3) interleaved, clamped to the displayable range.
  const torch::Tensor hwc = r.color.detach().clamp(0.0, 1.0).permute({1, 2, 0}).contiguous().to(torch::kCPU, torch::kFloat);
  std::memcpy(out.data(), hwc.data_ptr<float>(), sizeof(float) * out.size());
  return out;
}

}  // namespace geogs::system
