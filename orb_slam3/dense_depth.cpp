#include "orb_slam3/dense_depth.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>

#include "core/error.h"
#include "orb_slam3/pose_params.h"

namespace geogs::orb {

void DenseDepthOptions::Check() const {
  const char* S = "DenseDepthOptions";
  GEOGS_CHECK_OPTION(S, *this, weight, std::isfinite(weight) && weight >= 0, "finite and >= 0 (0 = off)");
  GEOGS_CHECK_OPTION(S, *this, stride, stride >= 1 && stride <= 64, "in [1, 64] pixels");
  GEOGS_CHECK_OPTION(S, *this, normal_step, normal_step >= 1 && normal_step <= 16, "in [1, 16] pixels");
  GEOGS_CHECK_OPTION(S, *this, noise_coeff, noise_coeff >= 0 && noise_coeff < 1, "in [0, 1) (sigma = k z^2, 1/m)");
  GEOGS_CHECK_OPTION(S, *this, sigma_floor_m, sigma_floor_m > 0 && std::isfinite(sigma_floor_m),
                     "finite and > 0 (m)");
  GEOGS_CHECK_OPTION(S, *this, huber_delta, huber_delta > 0 && std::isfinite(huber_delta), "finite and > 0");
  GEOGS_CHECK_OPTION(S, *this, max_distance_m, max_distance_m > 0 && std::isfinite(max_distance_m),
                     "finite and > 0 (m)");
  GEOGS_CHECK_OPTION(S, *this, max_normal_angle_deg, max_normal_angle_deg > 0 && max_normal_angle_deg <= 90,
                     "in (0, 90] degrees");
  GEOGS_CHECK_OPTION(S, *this, max_depth_jump_ratio, max_depth_jump_ratio > 0 && max_depth_jump_ratio < 1,
                     "in (0, 1)");
  GEOGS_CHECK_OPTION(S, *this, min_depth_m, min_depth_m > 0, "> 0 (m)");
  GEOGS_CHECK_OPTION(S, *this, max_depth_m, max_depth_m > min_depth_m && std::isfinite(max_depth_m),
                     "finite and > min_depth_m");
  GEOGS_CHECK_OPTION(S, *this, min_correspondences, min_correspondences >= 6, ">= 6 (a pose has 6 dof)");
}

RayTable::RayTable(const PinholeIntrinsics& camera) : camera_(camera) {
  camera_.check("RayTable");
  const int w = camera_.width, h = camera_.height;
  rays_.resize(2 * static_cast<size_t>(w) * static_cast<size_t>(h));
  if (!camera_.hasDistortion()) {
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u) {
        const size_t i = static_cast<size_t>(v) * static_cast<size_t>(w) + static_cast<size_t>(u);
        rays_[2 * i] = static_cast<float>((u - camera_.cx) / camera_.fx);
        rays_[2 * i + 1] = static_cast<float>((v - camera_.cy) / camera_.fy);
      }
    return;
  }
  std::vector<cv::Point2f> px;
  px.reserve(static_cast<size_t>(w) * static_cast<size_t>(h));
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) px.emplace_back(static_cast<float>(u), static_cast<float>(v));
  const cv::Matx33d K(camera_.fx, 0, camera_.cx, 0, camera_.fy, camera_.cy, 0, 0, 1);
  const std::vector<double> dist(camera_.dist.begin(), camera_.dist.end());
  std::vector<cv::Point2f> un;
  cv::undistortPoints(px, un, K, dist);  // normalised coordinates (no P)
  for (size_t i = 0; i < un.size(); ++i) {
    rays_[2 * i] = un[i].x;
    rays_[2 * i + 1] = un[i].y;
  }
}

bool RayTable::project(const Eigen::Vector3d& p, int* u, int* v) const {
  if (!(p.z() > 1e-6)) return false;
  double x = p.x() / p.z(), y = p.y() / p.z();
  if (camera_.hasDistortion()) {
    const auto& d = camera_.dist;  // k1 k2 p1 p2 k3
    const double r2 = x * x + y * y;
    const double radial = 1 + r2 * (d[0] + r2 * (d[1] + r2 * d[4]));
    const double xd = x * radial + 2 * d[2] * x * y + d[3] * (r2 + 2 * x * x);
    const double yd = y * radial + d[2] * (r2 + 2 * y * y) + 2 * d[3] * x * y;
    x = xd;
    y = yd;
  }
  const double uf = camera_.fx * x + camera_.cx, vf = camera_.fy * y + camera_.cy;
  const long ui = std::lround(uf), vi = std::lround(vf);
  if (ui < 0 || vi < 0 || ui >= camera_.width || vi >= camera_.height) return false;
  *u = static_cast<int>(ui);
  *v = static_cast<int>(vi);
  return true;
}

DepthImageModel::DepthImageModel(std::shared_ptr<const RayTable> rays, const cv::Mat& depth_m,
                                 const DenseDepthOptions& opt)
    : rays_(std::move(rays)), depth_(depth_m.clone()), opt_(opt) {
  if (depth_.type() != CV_32F || depth_.cols != rays_->camera().width || depth_.rows != rays_->camera().height)
    throwInputError("DepthImageModel", "depth image", std::to_string(depth_.cols) + "x" + std::to_string(depth_.rows),
                    "must be CV_32F of the camera's size");
}

bool DepthImageModel::vertex(int u, int v, Eigen::Vector3d* p) const {
  const double z = depth_.at<float>(v, u);
  if (!(z >= opt_.min_depth_m && z <= opt_.max_depth_m)) return false;
  const Eigen::Vector2d r = rays_->ray(u, v);
  *p = Eigen::Vector3d(r.x() * z, r.y() * z, z);
  return true;
}

bool DepthImageModel::vertexNormal(int u, int v, Eigen::Vector3d* p, Eigen::Vector3d* n) const {
  const int s = opt_.normal_step;
  if (u < s || v < s || u + s >= depth_.cols || v + s >= depth_.rows) return false;
  Eigen::Vector3d c, l, r, t, b;
  if (!vertex(u, v, &c) || !vertex(u - s, v, &l) || !vertex(u + s, v, &r) || !vertex(u, v - s, &t) ||
      !vertex(u, v + s, &b))
    return false;
  const double jump = opt_.max_depth_jump_ratio * c.z();
  for (const Eigen::Vector3d* q : {&l, &r, &t, &b})
    if (std::abs(q->z() - c.z()) > jump) return false;
  Eigen::Vector3d nn = (r - l).cross(b - t);
  const double len = nn.norm();
  if (!(len > 0)) return false;
  nn /= len;
  if (nn.dot(c) > 0) nn = -nn;  // facing the camera
  *p = c;
  *n = nn;
  return true;
}

DenseDepthTerm::DenseDepthTerm(std::shared_ptr<const DepthImageModel> reference, const Eigen::Isometry3d& T_ref_world,
                               const DepthImageModel& current, const DenseDepthOptions& opt)
    : ref_(std::move(reference)), T_ref_world_(T_ref_world), T_world_ref_(T_ref_world.inverse()), opt_(opt) {
  opt_.Check();
  const int s = opt_.stride;
  // Samples centred in their stride cell.
  for (int v = s / 2; v < current.height(); v += s)
    for (int u = s / 2; u < current.width(); u += s) {
      Sample smp;
      if (current.vertexNormal(u, v, &smp.p, &smp.n)) samples_.push_back(smp);
    }
}

int DenseDepthTerm::associate(const Eigen::Isometry3d& T_cam_world) {
  corr_.clear();
  const Eigen::Isometry3d T_ref_cam = T_ref_world_ * T_cam_world.inverse();
  const Eigen::Matrix3d R_world_ref = T_world_ref_.linear();
  const double cos_max = std::cos(opt_.max_normal_angle_deg * M_PI / 180.0);
  const double max_d2 = opt_.max_distance_m * opt_.max_distance_m;
  double sum_e2 = 0;
  for (const Sample& smp : samples_) {
    const Eigen::Vector3d q = T_ref_cam * smp.p;
    int u = 0, v = 0;
    if (!ref_->rays().project(q, &u, &v)) continue;
    Eigen::Vector3d V, N;
    if (!ref_->vertexNormal(u, v, &V, &N)) continue;
    if ((q - V).squaredNorm() > max_d2) continue;
    if ((T_ref_cam.linear() * smp.n).dot(N) < cos_max) continue;
    Correspondence c;
    c.p = smp.p;
    c.n_w = R_world_ref * N;
    c.d_w = c.n_w.dot(T_world_ref_ * V);
    const double e = N.dot(q - V);
    const double sigma = std::max(opt_.sigma_floor_m, opt_.noise_coeff * V.z() * V.z());
    const double z = std::abs(e) / sigma;
    const double w_huber = z <= opt_.huber_delta ? 1.0 : opt_.huber_delta / z;
    c.scale = std::sqrt(opt_.weight * w_huber) / sigma;
    sum_e2 += e * e;
    corr_.push_back(c);
  }
  rms_ = corr_.empty() ? 0.0 : std::sqrt(sum_e2 / static_cast<double>(corr_.size()));
  return static_cast<int>(corr_.size());
}

namespace {

/// All point-to-plane residuals of one association on the pose [angle-axis, t] of T_cam_world, with
/// analytic Jacobians: r_i = s_i (n_i . T_world_cam p_i - d_i). Derivatives are taken for a left
/// perturbation T' = exp(delta) T (delta = [omega, rho]) and chained with d delta / d params.
class PointToPlaneCost : public ceres::CostFunction {
 public:
  explicit PointToPlaneCost(const std::vector<DenseDepthTerm::Correspondence>* corr) : corr_(corr) {
    set_num_residuals(static_cast<int>(corr->size()));
    mutable_parameter_block_sizes()->push_back(6);
  }

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const double* p = parameters[0];
    double R_cw_d[9];
    ceres::AngleAxisToRotationMatrix(p, ceres::ColumnMajorAdapter3x3(R_cw_d));
    const Eigen::Map<const Eigen::Matrix3d> R_cw(R_cw_d);  // column major
    const Eigen::Vector3d t_cw(p[3], p[4], p[5]);
    const Eigen::Matrix3d R_wc = R_cw.transpose();
    const Eigen::Vector3d t_wc = -(R_wc * t_cw);
    Eigen::Matrix<double, 6, 6> D = Eigen::Matrix<double, 6, 6>::Zero();  // d delta / d params
    if (jacobians && jacobians[0]) D = deltaJacobian(p, R_cw, t_cw);
    const auto& corr = *corr_;
    for (size_t i = 0; i < corr.size(); ++i) {
      const auto& c = corr[i];
      const Eigen::Vector3d X = R_wc * c.p + t_wc;
      residuals[i] = c.scale * (c.n_w.dot(X) - c.d_w);
      if (jacobians && jacobians[0]) {
        const Eigen::Vector3d m = R_cw * c.n_w;  // the normal in the current camera frame
        Eigen::Matrix<double, 1, 6> Jd;
        Jd.head<3>() = c.scale * m.cross(c.p).transpose();
        Jd.tail<3>() = -c.scale * m.transpose();
        Eigen::Map<Eigen::Matrix<double, 1, 6>>(jacobians[0] + 6 * i) = Jd * D;
      }
    }
    return true;
  }

 private:
  /// delta(params) with exp(delta) ~ T(params) T(params0)^-1 to first order: omega from the skew part
  /// of R R0^T, rho = t - R R0^T t0. Differentiated with jets at params0.
  static Eigen::Matrix<double, 6, 6> deltaJacobian(const double* p0, const Eigen::Matrix3d& R0,
                                                   const Eigen::Vector3d& t0) {
    using J = ceres::Jet<double, 6>;
    J p[6];
    for (int k = 0; k < 6; ++k) p[k] = J(p0[k], k);
    J Rd[9];
    ceres::AngleAxisToRotationMatrix(p, ceres::ColumnMajorAdapter3x3(Rd));
    const Eigen::Map<const Eigen::Matrix<J, 3, 3>> R(Rd);
    const Eigen::Matrix<J, 3, 3> A = R * R0.transpose().cast<J>();
    const Eigen::Matrix<J, 3, 1> rho = Eigen::Matrix<J, 3, 1>(p[3], p[4], p[5]) - A * t0.cast<J>();
    const J om[3] = {J(0.5) * (A(2, 1) - A(1, 2)), J(0.5) * (A(0, 2) - A(2, 0)), J(0.5) * (A(1, 0) - A(0, 1))};
    Eigen::Matrix<double, 6, 6> D;
    for (int r = 0; r < 3; ++r) {
      D.row(r) = om[r].v.transpose();
      D.row(3 + r) = rho(r).v.transpose();
    }
    return D;
  }

  const std::vector<DenseDepthTerm::Correspondence>* corr_;
};

}  // namespace

void DenseDepthTerm::addToProblem(ceres::Problem* problem, double* pose6) const {
  if (static_cast<int>(corr_.size()) < opt_.min_correspondences || opt_.weight <= 0) return;
  problem->AddResidualBlock(new PointToPlaneCost(&corr_), nullptr, pose6);
}

double DenseDepthTerm::accumulate(const Eigen::Isometry3d& T_cam_world, Eigen::Matrix<double, 6, 6>* H,
                                  Eigen::Matrix<double, 6, 1>* g) const {
  if (static_cast<int>(corr_.size()) < opt_.min_correspondences || opt_.weight <= 0) return 0.0;
  const Eigen::Matrix3d R_cw = T_cam_world.linear();
  const Eigen::Isometry3d T_wc = T_cam_world.inverse();
  double cost = 0.0;
  for (const Correspondence& c : corr_) {
    const double r = c.scale * (c.n_w.dot(T_wc * c.p) - c.d_w);
    cost += r * r;
    if (!H) continue;
    // As in PointToPlaneCost, before its chain to the angle-axis parameters.
    const Eigen::Vector3d m = R_cw * c.n_w;
    Eigen::Matrix<double, 1, 6> J;
    J.head<3>() = c.scale * m.cross(c.p).transpose();
    J.tail<3>() = -c.scale * m.transpose();
    H->noalias() += J.transpose() * J;
    g->noalias() += J.transpose() * r;
  }
  return cost;
}

Eigen::Isometry3d alignDepth(DenseDepthTerm& term, const Eigen::Isometry3d& T_cam_world_init, int rounds,
                             int iterations) {
  Eigen::Isometry3d T = T_cam_world_init;
  for (int round = 0; round < rounds; ++round) {
    term.associate(T);
    ceres::Problem problem;
    double pose[6];
    poseToParams(T, pose);
    term.addToProblem(&problem, pose);
    if (problem.NumResidualBlocks() == 0) break;
    ceres::Solver::Options o;
    o.max_num_iterations = iterations;
    o.linear_solver_type = ceres::DENSE_QR;
    o.num_threads = 1;
    o.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(o, &problem, &summary);
    T = paramsToPose(pose);
  }
  return T;
}

}  // namespace geogs::orb
