// Mapper-side keyframe pose refinement (optimization.pose_refinement; ours, Photo-SLAM trains at the tracker's
// poses). A keyframe is rendered at T_used = T_correction * T_cam_world; one training render's gradient with
// respect to a camera-frame twist delta = (v, omega), T_used <- Exp(delta) T_used, is read off the gradients the
// rasterizer already returns for the Gaussians, so neither rasterizer needs a pose input:
//
// Rendering the world from Exp(delta) T_used equals rendering the world moved by W = T_used^-1 Exp(delta) T_used
// from T_used. To first order in delta, with T_used = (R, t), p_c = R p + t and g = dL/dp (world) of each mean,
//   p' = p + R^T (omega x p_c + v)           =>  dL/dv     = sum_i R g_i,
//                                                 dL/domega = sum_i p_c,i x (R g_i) + R sum_i du_i,
// and each Gaussian's orientation turns by R^T Exp(omega) R, a rotation about u = R^T omega: its quaternion
// q = (w, x) becomes (1, u / 2) (x) q (Hamilton product, wxyz), so with gq = (gw, gx) = dL/dq
//   du_i = (-gw x + w gx + x x gx) / 2.
// The raw (unnormalised) quaternions and their gradients can be used as they are: turning q by a unit
// quaternion commutes with the rasterizer's normalisation. Not modelled: the view direction of the SH colour,
// which the moved Gaussians see from the unmoved camera centre (for a rotation omega it turns by omega; SH
// degree 0 is exact). tests/mapper_core/test_pose_refinement.cpp checks the gradient against central
// differences of renders of the moved scene on the CPU rasterizer, and that moving the scene renders what moving
// the camera renders.
#pragma once

#include <torch/torch.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>

namespace geogs::mapper {

using Vector6d = Eigen::Matrix<double, 6, 1>;

/// The gradient's three sums over the Gaussians, in the world frame, as one (9) float64 tensor on the inputs'
/// device (no host synchronisation, no copy of the pose to the device):
///   [S_g, S_pg, S_u] = [sum_i g_i, sum_i p_i x g_i, sum_i du_i].
/// means (N,3) world, raw_rotations (N,4) wxyz, dL_dmeans (N,3), dL_drotations (N,4); one device and dtype.
torch::Tensor poseGradientSums(const torch::Tensor& means, const torch::Tensor& raw_rotations,
                               const torch::Tensor& dL_dmeans, const torch::Tensor& dL_drotations);
/// dL/d(v, omega) at delta = 0 from the sums (read back to the host) and the pose the render used:
///   dL/dv = R S_g, dL/domega = R S_pg + t x (R S_g) + R S_u   (R a x R b = R (a x b), p_c = R p + t).
Vector6d poseTwistGradientFromSums(const Eigen::Matrix<double, 9, 1>& sums, const Eigen::Isometry3d& T_cam_world);
/// Both steps (a host synchronisation): the gradient of the render at T_cam_world.
Vector6d poseTwistGradient(const torch::Tensor& means, const torch::Tensor& raw_rotations,
                           const torch::Tensor& dL_dmeans, const torch::Tensor& dL_drotations,
                           const Eigen::Isometry3d& T_cam_world);

/// The rigid motion Exp(delta) of a camera-frame twist (v, omega): rotation by |omega| about omega, then + v
/// (the first-order SE(3) exponential: the steps are small and each one is re-linearised).
Eigen::Isometry3d twistMotion(const Vector6d& v_omega);

/// Adam (beta 0.9 / 0.999, eps 1e-15 as the map's) on one keyframe's correction; the twist is re-linearised at
/// zero after every step, so only the moments persist.
struct PoseAdamState {
  Vector6d m = Vector6d::Zero();
  Vector6d v = Vector6d::Zero();
  int64_t steps = 0;
};

/// One step: T_correction <- Exp(-step) T_correction, step from the gradient (v, omega) and the two rates.
/// A non-finite gradient is skipped (returns false), so one degenerate render cannot poison a pose.
bool poseAdamStep(PoseAdamState& state, const Vector6d& gradient, double rotation_lr, double translation_lr,
                  Eigen::Isometry3d& T_correction);

}  // namespace geogs::mapper
