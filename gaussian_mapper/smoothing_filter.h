// 3D smoothing filter of Mip-Splatting (Yu et al., CVPR 2024, Sec. 5.1, eq. 7-9): the sampling limit of
// the training views, per Gaussian. Used by GaussianMapper when training.smoothing_filter_3d is on; the
// model applies it (GaussianModel::setSmoothingVariance).
#pragma once

#include <torch/torch.h>

#include <Eigen/Geometry>
#include <vector>

#include "core/camera.h"

namespace geogs::mapper {

/// A training view: pose and intrinsics at training resolution.
struct SmoothingView {
  Eigen::Isometry3d T_cam_world = Eigen::Isometry3d::Identity();
  PinholeIntrinsics intrinsics;
};

/// Per-Gaussian filter variance (N,1), metres^2: var_k = variance_px2 * (min_n z_kn / f_n)^2 over the
/// views n that see mean k (z_kn > z_near and the projection within the image enlarged by 15% on each
/// side, Mip-Splatting's margin), f_n = (fx + fy) / 2. z / f is the footprint of one pixel at depth z, so
/// the filter is variance_px2 squared pixels of the Gaussian's sharpest view. Gaussians no view sees get
/// the largest variance of the seen ones (as Mip-Splatting); all zero when none is seen. `means`: (N,3),
/// any device and float dtype; the result has the same device and dtype.
torch::Tensor smoothingFilterVariance(const torch::Tensor& means, const std::vector<SmoothingView>& views,
                                      double variance_px2, double z_near);

}  // namespace geogs::mapper
