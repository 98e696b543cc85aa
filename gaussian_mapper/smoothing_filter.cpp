#include "gaussian_mapper/smoothing_filter.h"

#include <limits>

#include "core/error.h"

namespace geogs::mapper {

torch::Tensor smoothingFilterVariance(const torch::Tensor& means, const std::vector<SmoothingView>& views,
                                      double variance_px2, double z_near) {
  const char* where = "smoothingFilterVariance";
  if (!means.defined() || means.dim() != 2 || means.size(1) != 3)
    throwInputError(where, "means", means.defined() ? means.dim() : -1, "must be an (N,3) tensor");
  if (!(variance_px2 > 0)) throwInputError(where, "variance_px2", variance_px2, "must be > 0");
  torch::NoGradGuard no_grad;
  const torch::Tensor X = means.detach().to(torch::kFloat64);
  const auto n = X.size(0);
  const double inf = std::numeric_limits<double>::infinity();
  torch::Tensor min_rate = torch::full({n}, inf, X.options());  // min z / f over the views that see it
  constexpr double kMargin = 0.15;  // Mip-Splatting's frustum margin (fraction of the image size)
  for (const SmoothingView& v : views) {
    const PinholeIntrinsics& k = v.intrinsics;
    const Eigen::Matrix3d R = v.T_cam_world.linear();
    const Eigen::Vector3d t = v.T_cam_world.translation();
    const torch::Tensor Rt = torch::tensor({R(0, 0), R(1, 0), R(2, 0), R(0, 1), R(1, 1), R(2, 1), R(0, 2), R(1, 2), R(2, 2)},
                                           X.options()).view({3, 3});  // R^T: point_in_cam = X R^T + t
    const torch::Tensor tt = torch::tensor({t.x(), t.y(), t.z()}, X.options());
    const torch::Tensor P = X.matmul(Rt) + tt;
    const torch::Tensor z = P.select(1, 2);
    const torch::Tensor zs = z.clamp_min(z_near);
    const torch::Tensor u = k.fx * P.select(1, 0) / zs + k.cx, w = k.fy * P.select(1, 1) / zs + k.cy;
    const torch::Tensor seen = (z > z_near) & (u >= -kMargin * k.width) & (u <= (1 + kMargin) * k.width) &
                               (w >= -kMargin * k.height) & (w <= (1 + kMargin) * k.height);
    const double f = 0.5 * (k.fx + k.fy);
    min_rate = torch::where(seen, torch::minimum(min_rate, z / f), min_rate);
  }
  const torch::Tensor seen_any = torch::isfinite(min_rate);
  torch::Tensor rate = min_rate;
  if (seen_any.any().item<bool>()) {
    const torch::Tensor max_seen = torch::where(seen_any, min_rate, torch::zeros_like(min_rate)).max();
    rate = torch::where(seen_any, min_rate, max_seen.expand_as(min_rate));
  } else {
    rate = torch::zeros_like(min_rate);
  }
  return (variance_px2 * rate * rate).view({n, 1}).to(means.dtype()).to(means.device());
}

}  // namespace geogs::mapper
