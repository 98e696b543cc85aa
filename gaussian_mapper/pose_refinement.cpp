#include "gaussian_mapper/pose_refinement.h"

#include <cmath>
#include <cstring>

#include "core/error.h"

namespace geogs::mapper {

torch::Tensor poseGradientSums(const torch::Tensor& means, const torch::Tensor& raw_rotations,
                               const torch::Tensor& dL_dmeans, const torch::Tensor& dL_drotations) {
  const char* where = "poseGradientSums";
  if (means.dim() != 2 || means.size(1) != 3) throwInputError(where, "means", means.sizes(), "must be (N,3)");
  const int64_t n = means.size(0);
  if (raw_rotations.sizes() != torch::IntArrayRef({n, 4}))
    throwInputError(where, "raw_rotations", raw_rotations.sizes(), "must be (N,4)");
  if (dL_dmeans.sizes() != means.sizes()) throwInputError(where, "dL_dmeans", dL_dmeans.sizes(), "must be (N,3)");
  if (dL_drotations.sizes() != raw_rotations.sizes())
    throwInputError(where, "dL_drotations", dL_drotations.sizes(), "must be (N,4)");
  torch::NoGradGuard no_grad;
  // float64: N reaches millions and the terms cancel.
  const torch::Tensor p = means.to(torch::kFloat64), g = dL_dmeans.to(torch::kFloat64);
  const torch::Tensor q = raw_rotations.to(torch::kFloat64), gq = dL_drotations.to(torch::kFloat64);
  const torch::Tensor w = q.slice(1, 0, 1), x = q.slice(1, 1, 4);
  const torch::Tensor gw = gq.slice(1, 0, 1), gx = gq.slice(1, 1, 4);
  const torch::Tensor du = 0.5 * (w * gx - gw * x + torch::cross(x, gx, 1));
  return torch::cat({g.sum(0), torch::cross(p, g, 1).sum(0), du.sum(0)});
}

Vector6d poseTwistGradientFromSums(const Eigen::Matrix<double, 9, 1>& sums, const Eigen::Isometry3d& T_cam_world) {
  const Eigen::Matrix3d R = T_cam_world.linear();
  const Eigen::Vector3d t = T_cam_world.translation();
  const Eigen::Vector3d R_Sg = R * sums.segment<3>(0);
  Vector6d out;
  out.head<3>() = R_Sg;
  out.tail<3>() = R * sums.segment<3>(3) + t.cross(R_Sg) + R * sums.segment<3>(6);
  return out;
}

Vector6d poseTwistGradient(const torch::Tensor& means, const torch::Tensor& raw_rotations,
                           const torch::Tensor& dL_dmeans, const torch::Tensor& dL_drotations,
                           const Eigen::Isometry3d& T_cam_world) {
  const torch::Tensor sums = poseGradientSums(means, raw_rotations, dL_dmeans, dL_drotations).to(torch::kCPU).contiguous();
  Eigen::Matrix<double, 9, 1> s;
  std::memcpy(s.data(), sums.data_ptr<double>(), 9 * sizeof(double));
  return poseTwistGradientFromSums(s, T_cam_world);
}

Eigen::Isometry3d twistMotion(const Vector6d& v_omega) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  const Eigen::Vector3d omega = v_omega.tail<3>();
  const double angle = omega.norm();
  if (angle > 0) T.linear() = Eigen::AngleAxisd(angle, omega / angle).toRotationMatrix();
  T.translation() = v_omega.head<3>();
  return T;
}

bool poseAdamStep(PoseAdamState& s, const Vector6d& gradient, double rotation_lr, double translation_lr,
                  Eigen::Isometry3d& T_correction) {
  if (!gradient.allFinite()) return false;
  constexpr double kBeta1 = 0.9, kBeta2 = 0.999, kEps = 1e-15;
  ++s.steps;
  s.m = kBeta1 * s.m + (1 - kBeta1) * gradient;
  s.v = kBeta2 * s.v + (1 - kBeta2) * gradient.cwiseProduct(gradient);
  const double c1 = 1 - std::pow(kBeta1, static_cast<double>(s.steps));
  const double c2 = 1 - std::pow(kBeta2, static_cast<double>(s.steps));
  Vector6d step;
  for (int i = 0; i < 6; ++i) {
    const double lr = i < 3 ? translation_lr : rotation_lr;
    step[i] = lr * (s.m[i] / c1) / (std::sqrt(s.v[i] / c2) + kEps);
  }
  T_correction = twistMotion(-step) * T_correction;
  // Keeps the composed rotation orthonormal over thousands of steps.
  T_correction.linear() = Eigen::Quaterniond(T_correction.linear()).normalized().toRotationMatrix();
  return true;
}

}  // namespace geogs::mapper
