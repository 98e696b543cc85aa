#include "orb_slam3/optimizer.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <cmath>

#include "core/error.h"

namespace geogs::orb {
namespace {

template <typename T>
void transformPoint(const T* pose, const T* P, T* Pc) {
  ceres::AngleAxisRotatePoint(pose, P, Pc);
  Pc[0] += pose[3];
  Pc[1] += pose[4];
  Pc[2] += pose[5];
}

/// Reprojection residual of a point observed at (u, v[, u_r]), whitened by 1 / sigma_level.
/// Fields (detail::PoseObservation): pixel (u, v), right coordinate ur, intrinsics, bf, w = 1 / sigma_level;
/// w_disp > 0: third residual is the disparity (u - u_r) whitened by 1 / sigma_disparity; stereo: with depth.
struct ReprojectionResidual : detail::PoseObservation {
  template <typename T>
  bool project(const T* pose, const T* P, T* r) const {
    T Pc[3];
    transformPoint(pose, P, Pc);
    const T inv_z = T(1.0) / Pc[2];
    const T pu = T(fx) * Pc[0] * inv_z + T(cx);
    const T pv = T(fy) * Pc[1] * inv_z + T(cy);
    r[0] = T(w) * (T(u) - pu);
    r[1] = T(w) * (T(v) - pv);
    if (stereo) {
      if (w_disp > 0) r[2] = T(w_disp) * (T(u - ur) - T(bf) * inv_z);  // disparity from the depth sensor
      else r[2] = T(w) * (T(ur) - (pu - T(bf) * inv_z));               // ORB-SLAM's u_r residual
    }
    return true;
  }
};

/// One half of an observation for bundle adjustment: part 0 = (u, v), part 1 = (depth term, 0).
/// Splitting keeps every residual block 2 x (6 + 3), so Ceres uses its compiled <2, 3, 6> Schur
/// eliminator instead of the dynamic-size one (mixed 2- and 3-row blocks were 3x slower).
struct MovingPointResidual : ReprojectionResidual {
  int part = 0;
  template <typename T>
  bool operator()(const T* pose, const T* P, T* r) const {
    T full[3] = {T(0), T(0), T(0)};
    project(pose, P, full);
    if (part == 0) {
      r[0] = full[0];
      r[1] = full[1];
    } else {
      r[0] = full[2];
      r[1] = T(0);
    }
    return true;
  }
};

/// Adds one observation's residual blocks (u,v; plus the depth term for RGB-D points) to a bundle
/// adjustment over (pose, point), shared by local and global BA. Huber thresholds: chi2 95% for
/// 2 dof (u, v) and for 1 dof (depth term, 3.841); robust = false gives plain least squares.
void addMovingPointBlocks(ceres::Problem& problem, const ReprojectionResidual& e, const OptimizerOptions& opt,
                          bool robust, double* pose, double* point) {
  for (int part = 0; part < (e.stereo ? 2 : 1); ++part) {
    auto* functor = new MovingPointResidual();
    static_cast<ReprojectionResidual&>(*functor) = e;
    functor->part = part;
    const double delta = std::sqrt(part == 0 ? opt.chi2_mono : 3.841);
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<MovingPointResidual, 2, 6, 3>(functor),
                             robust ? new ceres::HuberLoss(delta) : nullptr, pose, point);
  }
}

struct FixedPointResidual : ReprojectionResidual {
  double X[3];
  template <typename T>
  bool operator()(const T* pose, T* r) const {
    const T P[3] = {T(X[0]), T(X[1]), T(X[2])};
    return project(pose, P, r);
  }
};

// Squared whitened reprojection error (the chi2 statistic ORB-SLAM thresholds).
double chi2(const ReprojectionResidual& e, const double* pose, const double* P, bool* behind) {
  double Pc[3];
  transformPoint(pose, P, Pc);
  *behind = Pc[2] <= 0;
  double r[3] = {0, 0, 0};
  e.project(pose, P, r);
  return r[0] * r[0] + r[1] * r[1] + (e.stereo ? r[2] * r[2] : 0.0);
}

/// ORB-SLAM's chi2 outlier test of one observation, with the depth term classified on its own when
/// it is a sensor measurement (the disparity residual, depth_sigma_coeff > 0) and
/// opt.depth_outliers_to_mono is on: an observation whose image part (u, v) passes the 2-dof bound
/// but whose depth does not (a raw-Kinect pixel misregistered at a depth edge, a mixed pixel) stays
/// an inlier without its depth term, as ORB-SLAM treats keypoints without valid depth. Sets
/// e->stereo to whether the depth term is used from now on; has_depth: the observation has depth.
/// Returns true for an outlier.
bool classifyObservation(ReprojectionResidual* e, bool has_depth, const double* pose, const double* P,
                         const OptimizerOptions& opt) {
  bool behind = false;
  e->stereo = has_depth;
  const double c2 = chi2(*e, pose, P, &behind);
  if (behind) return true;
  if (c2 <= (has_depth ? opt.chi2_stereo : opt.chi2_mono)) return false;
  if (!(has_depth && e->w_disp > 0 && opt.depth_outliers_to_mono)) return true;
  e->stereo = false;
  return chi2(*e, pose, P, &behind) > opt.chi2_mono;
}

ReprojectionResidual makeResidual(const Features& f, size_t i, const OptimizerOptions& opt) {
  const FrameCalibration& c = *f.calib;
  const cv::KeyPoint& kp = f.keys_un[i];
  ReprojectionResidual e{};
  e.u = kp.pt.x;
  e.v = kp.pt.y;
  e.ur = f.u_right[i];
  e.stereo = f.u_right[i] >= 0;
  e.fx = c.fx();
  e.fy = c.fy();
  e.cx = c.cx();
  e.cy = c.cy();
  e.bf = c.bf;
  e.w = std::sqrt(static_cast<double>(c.inv_level_sigma2[kp.octave]));
  // Depth noise sigma_z = k z^2 gives a disparity noise bf k / 1, independent of depth.
  e.w_disp = opt.depth_sigma_coeff > 0 ? 1.0 / (c.bf * opt.depth_sigma_coeff) : 0.0;
  return e;
}

ceres::Solver::Options solverOptions(int iterations, ceres::LinearSolverType type) {
  ceres::Solver::Options o;
  o.max_num_iterations = iterations;
  o.linear_solver_type = type;
  o.num_threads = 1;  // deterministic results and no contention with tracking on 2 cores
  o.logging_type = ceres::SILENT;
  o.minimizer_progress_to_stdout = false;
  if (type == ceres::SPARSE_SCHUR || type == ceres::SPARSE_NORMAL_CHOLESKY) {
    if (ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE))
      o.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
    else if (ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::EIGEN_SPARSE))
      o.sparse_linear_algebra_library_type = ceres::EIGEN_SPARSE;
    else
      o.linear_solver_type = ceres::DENSE_SCHUR;
  }
  return o;
}

class AbortCallback : public ceres::IterationCallback {
 public:
  explicit AbortCallback(const std::atomic<bool>* abort) : abort_(abort) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary&) override {
    return (abort_ && abort_->load()) ? ceres::SOLVER_TERMINATE_SUCCESSFULLY : ceres::SOLVER_CONTINUE;
  }

 private:
  const std::atomic<bool>* abort_;
};

// Sparse-Schur bundle-adjustment solve shared by local and global BA: points are eliminated first
// (ordering group 0), then poses; `abort` (may be null) stops the solver between iterations.
ceres::Solver::Summary solveBundleAdjustment(ceres::Problem& problem, std::vector<std::array<double, 3>>& points,
                                             std::vector<std::array<double, 6>>& poses, int iterations,
                                             const std::atomic<bool>* abort) {
  ceres::Solver::Options so = solverOptions(iterations, ceres::SPARSE_SCHUR);
  auto* ordering = new ceres::ParameterBlockOrdering;
  for (auto& P : points)
    if (problem.HasParameterBlock(P.data())) ordering->AddElementToGroup(P.data(), 0);
  for (auto& p : poses)
    if (problem.HasParameterBlock(p.data())) ordering->AddElementToGroup(p.data(), 1);
  so.linear_solver_ordering.reset(ordering);
  AbortCallback cb(abort);
  so.callbacks.push_back(&cb);
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  return summary;
}

}  // namespace

void OptimizerOptions::Check() const {
  GEOGS_CHECK_OPTION("OptimizerOptions", *this, chi2_mono, chi2_mono > 0, "> 0");
  GEOGS_CHECK_OPTION("OptimizerOptions", *this, chi2_stereo, chi2_stereo > 0, "> 0");
  GEOGS_CHECK_OPTION("OptimizerOptions", *this, depth_sigma_coeff, depth_sigma_coeff >= 0 && depth_sigma_coeff < 1,
                     "in [0, 1)");
  GEOGS_CHECK_OPTION("OptimizerOptions", *this, pose_rounds, pose_rounds >= 1 && pose_rounds <= 20, "in [1, 20]");
  GEOGS_CHECK_OPTION("OptimizerOptions", *this, pose_iterations, pose_iterations >= 1, ">= 1");
  GEOGS_CHECK_OPTION("OptimizerOptions", *this, ba_iterations_first, ba_iterations_first >= 1, ">= 1");
  GEOGS_CHECK_OPTION("OptimizerOptions", *this, ba_iterations_second, ba_iterations_second >= 0, ">= 0");
  GEOGS_CHECK_OPTION("OptimizerOptions", *this, ba_max_local_keyframes, ba_max_local_keyframes >= 2, ">= 2");
  GEOGS_CHECK_OPTION("OptimizerOptions", *this, essential_graph_min_weight, essential_graph_min_weight >= 1, ">= 1");
  GEOGS_CHECK_OPTION("OptimizerOptions", *this, pose_graph_iterations, pose_graph_iterations >= 1, ">= 1");
  GEOGS_CHECK_OPTION("OptimizerOptions", *this, global_ba_iterations, global_ba_iterations >= 1, ">= 1");
}

namespace detail {

PoseObservation makePoseObservation(const Features& f, size_t i, const OptimizerOptions& opt) {
  return makeResidual(f, i, opt);
}

int poseResidual(const PoseObservation& e, const Eigen::Vector3d& X_world, const Eigen::Isometry3d& T_cam_world,
                 Eigen::Vector3d* r, Eigen::Matrix<double, 3, 6>* J) {
  const Eigen::Vector3d Pc = T_cam_world * X_world;
  if (!(Pc.z() > 1e-9)) return 0;
  const double iz = 1.0 / Pc.z(), x = Pc.x(), y = Pc.y();
  const double pu = e.fx * x * iz + e.cx, pv = e.fy * y * iz + e.cy;
  (*r)(0) = e.w * (e.u - pu);
  (*r)(1) = e.w * (e.v - pv);
  (*r)(2) = 0.0;
  if (e.stereo) {
    if (e.w_disp > 0) (*r)(2) = e.w_disp * ((e.u - e.ur) - e.bf * iz);
    else (*r)(2) = e.w * (e.ur - (pu - e.bf * iz));
  }
  if (J) {
    // d r / d Pc (row 2 zero without depth), then d Pc / d delta = [-[Pc]x | I] (Pc' = Pc + omega x Pc + rho to first order).
    Eigen::Matrix3d dr_dP = Eigen::Matrix3d::Zero();
    dr_dP.row(0) << -e.w * e.fx * iz, 0.0, e.w * e.fx * x * iz * iz;
    dr_dP.row(1) << 0.0, -e.w * e.fy * iz, e.w * e.fy * y * iz * iz;
    if (e.stereo) {
      if (e.w_disp > 0) dr_dP.row(2) << 0.0, 0.0, e.w_disp * e.bf * iz * iz;
      else dr_dP.row(2) << -e.w * e.fx * iz, 0.0, e.w * (e.fx * x - e.bf) * iz * iz;
    }
    Eigen::Matrix3d skew;
    skew << 0, -Pc.z(), Pc.y(), Pc.z(), 0, -Pc.x(), -Pc.y(), Pc.x(), 0;
    J->leftCols<3>() = -dr_dP * skew;
    J->rightCols<3>() = dr_dP;
  }
  return e.stereo ? 3 : 2;
}

Eigen::Isometry3d leftPerturb(const Eigen::Matrix<double, 6, 1>& delta, const Eigen::Isometry3d& T) {
  const Eigen::Vector3d omega = delta.head<3>();
  const double angle = omega.norm();
  const Eigen::Matrix3d dR =
      angle > 0 ? Eigen::AngleAxisd(angle, omega / angle).toRotationMatrix() : Eigen::Matrix3d::Identity();
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = dR * T.linear();
  out.translation() = dR * T.translation() + delta.tail<3>();
  return out;
}

}  // namespace detail

namespace {

struct PoseEdge {
  size_t idx;
  FixedPointResidual e;
  bool has_depth;
};

/// Huber rho(s) of a squared residual s with threshold delta^2 (Ceres' HuberLoss, g2o's RobustKernelHuber).
double huberRho(double s, double delta) { return s <= delta * delta ? s : 2.0 * delta * std::sqrt(s) - delta * delta; }

/// One round of ORB-SLAM's pose-only optimisation: Levenberg-Marquardt on SE(3) with analytic Jacobians,
/// Huber kernels as IRLS weights (robust rounds), the dense depth term (if any) as plain least squares.
/// Minimises sum_i rho(|r_i|^2) + sum_j r_j^2 over the active edges.
Eigen::Isometry3d solvePoseRound(const std::vector<PoseEdge>& edges, const std::vector<bool>& outlier, bool robust,
                                 const DenseDepthTerm* dense, const OptimizerOptions& opt,
                                 const Eigen::Isometry3d& T_init) {
  auto delta2 = [&opt](const PoseEdge& ed) { return ed.e.stereo ? opt.chi2_stereo : opt.chi2_mono; };
  auto cost = [&](const Eigen::Isometry3d& T) {
    double c = dense ? dense->accumulate(T, nullptr, nullptr) : 0.0;
    Eigen::Vector3d r;
    for (const PoseEdge& ed : edges) {
      if (outlier[ed.idx]) continue;
      const Eigen::Vector3d X(ed.e.X[0], ed.e.X[1], ed.e.X[2]);
      if (detail::poseResidual(ed.e, X, T, &r, nullptr) == 0) {
        c += 1e3 * delta2(ed);  // behind the camera: a large, constant penalty (never the minimum)
        continue;
      }
      c += robust ? huberRho(r.squaredNorm(), std::sqrt(delta2(ed))) : r.squaredNorm();
    }
    return c;
  };
  Eigen::Isometry3d T = T_init;
  double c = cost(T);
  double lambda = 1e-4;  // relative damping of diag(H); Ceres' LM starts at a comparable 1e-4 (trust radius 1e4)
  for (int it = 0; it < opt.pose_iterations; ++it) {
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
    Eigen::Vector3d r;
    Eigen::Matrix<double, 3, 6> J;
    for (const PoseEdge& ed : edges) {
      if (outlier[ed.idx]) continue;
      const Eigen::Vector3d X(ed.e.X[0], ed.e.X[1], ed.e.X[2]);
      if (detail::poseResidual(ed.e, X, T, &r, &J) == 0) continue;
      double w = 1.0;
      if (robust) {
        const double s = r.squaredNorm(), d = std::sqrt(delta2(ed));
        if (s > d * d) w = d / std::sqrt(s);  // rho'(s)
      }
      // Without depth, row 2 of r and J is zero (poseResidual), so the 3-row products are exact.
      H.noalias() += w * J.transpose() * J;
      g.noalias() += w * J.transpose() * r;
    }
    if (dense) dense->accumulate(T, &H, &g);
    bool accepted = false;
    Eigen::Matrix<double, 6, 1> step = Eigen::Matrix<double, 6, 1>::Zero();
    for (int attempt = 0; attempt < 10 && !accepted; ++attempt) {
      Eigen::Matrix<double, 6, 6> A = H;
      for (int k = 0; k < 6; ++k) A(k, k) += lambda * std::max(H(k, k), 1e-9);
      step = -A.ldlt().solve(g);
      if (!step.allFinite()) {
        lambda *= 10.0;
        continue;
      }
      const Eigen::Isometry3d T_new = detail::leftPerturb(step, T);
      const double c_new = cost(T_new);
      if (c_new <= c) {
        T = T_new;
        c = c_new;
        lambda = std::max(lambda / 10.0, 1e-12);
        accepted = true;
      } else {
        lambda *= 10.0;
      }
    }
    // Converged: no step lowers the cost, or the step is below numerical noise (1e-10 rad / m).
    if (!accepted || step.norm() < 1e-10) break;
  }
  return T;
}

}  // namespace

int optimizePose(Frame& F, const OptimizerOptions& opt, DenseDepthTerm* dense) {
  const Features& f = *F.feat;
  std::vector<PoseEdge> edges;
  for (size_t i = 0; i < F.size(); ++i) {
    MapPoint* mp = F.map_points[i];
    if (!mp) continue;
    F.outlier[i] = false;
    PoseEdge ed{i, {}, false};
    static_cast<ReprojectionResidual&>(ed.e) = makeResidual(f, i, opt);
    const Eigen::Vector3d P = mp->pos();
    ed.e.X[0] = P.x();
    ed.e.X[1] = P.y();
    ed.e.X[2] = P.z();
    ed.has_depth = ed.e.stereo;
    edges.push_back(ed);
  }
  if (edges.size() < 3) return 0;
  double pose[6];
  poseToParams(F.T_cam_world, pose);
  int n_bad = 0;
  for (int round = 0; round < opt.pose_rounds; ++round) {
    if (!opt.pose_solver_ceres) {
      int n_active = 0;
      for (const PoseEdge& ed : edges) n_active += !F.outlier[ed.idx];
      if (n_active < 10) break;
      if (dense) dense->associate(paramsToPose(pose));
      // Huber in the first two rounds, plain least squares afterwards (as the Ceres path below).
      poseToParams(solvePoseRound(edges, F.outlier, round < 2, dense, opt, paramsToPose(pose)), pose);
    } else {
      ceres::Problem problem;
      int n_active = 0;
      for (const PoseEdge& ed : edges) {
        if (F.outlier[ed.idx]) continue;
        // Huber with delta = sqrt(chi2 bound) in the first rounds; plain least squares afterwards once
        // the outliers are classified (ORB-SLAM drops the kernel at round 2).
        const double delta = std::sqrt(ed.e.stereo ? opt.chi2_stereo : opt.chi2_mono);
        ceres::LossFunction* loss = (round < 2) ? new ceres::HuberLoss(delta) : nullptr;
        ceres::CostFunction* cost =
            ed.e.stereo ? static_cast<ceres::CostFunction*>(
                              new ceres::AutoDiffCostFunction<FixedPointResidual, 3, 6>(new FixedPointResidual(ed.e)))
                        : new ceres::AutoDiffCostFunction<FixedPointResidual, 2, 6>(new FixedPointResidual(ed.e));
        problem.AddResidualBlock(cost, loss, pose);
        ++n_active;
      }
      if (n_active < 10) break;
      if (dense) {
        dense->associate(paramsToPose(pose));
        dense->addToProblem(&problem, pose);
      }
      ceres::Solver::Summary summary;
      // With the dense term the Jacobian has thousands of rows on 6 columns: the normal equations (6 x 6)
      // are far cheaper than a QR of the whole Jacobian and well conditioned for a single pose.
      ceres::Solve(solverOptions(opt.pose_iterations, dense ? ceres::DENSE_NORMAL_CHOLESKY : ceres::DENSE_QR), &problem,
                   &summary);
    }
    n_bad = 0;
    for (PoseEdge& ed : edges) {
      const bool bad = classifyObservation(&ed.e, ed.has_depth, pose, ed.e.X, opt);
      F.outlier[ed.idx] = bad;
      n_bad += bad;
    }
  }
  F.T_cam_world = paramsToPose(pose);
  return static_cast<int>(edges.size()) - n_bad;
}

std::vector<KeyFrame*> localBundleAdjustment(KeyFrame* kf, Map* map, const OptimizerOptions& opt,
                                             const std::atomic<bool>* abort) {
  struct Obs {
    size_t kf_slot, mp_slot, kp_idx;
    ReprojectionResidual e;
  };
  std::vector<KeyFrame*> kfs;  // local first, then fixed
  size_t n_local = 0;
  std::vector<MapPoint*> mps;
  std::vector<Obs> obs;
  std::vector<std::array<double, 6>> poses;
  std::vector<std::array<double, 3>> points;
  std::vector<bool> fixed;
  int epoch = 0;
  {
    std::lock_guard<std::mutex> lock(map->mutex);
    if (kf->isBad()) return {};
    epoch = map->big_change.load();
    kf->ba_local_for_kf = kf->id;
    kfs.push_back(kf);
    for (KeyFrame* n : kf->orderedCovisibles()) {
      if (kfs.size() >= static_cast<size_t>(opt.ba_max_local_keyframes)) break;  // the most covisible ones
      if (n->isBad() || n->ba_local_for_kf == kf->id) continue;
      n->ba_local_for_kf = kf->id;
      kfs.push_back(n);
    }
    n_local = kfs.size();
    for (size_t k = 0; k < n_local; ++k)
      for (MapPoint* mp : kfs[k]->mapPoints()) {
        if (!mp || mp->isBad() || mp->ba_local_for_kf == kf->id) continue;
        mp->ba_local_for_kf = kf->id;
        mps.push_back(mp);
      }
    for (MapPoint* mp : mps)
      for (auto& [okf, idx] : mp->observations()) {
        if (okf->isBad() || okf->ba_local_for_kf == kf->id || okf->ba_fixed_for_kf == kf->id) continue;
        okf->ba_fixed_for_kf = kf->id;
        kfs.push_back(okf);
      }
    std::map<KeyFrame*, size_t, IdLess<KeyFrame>> slot;
    for (size_t k = 0; k < kfs.size(); ++k) {
      slot[kfs[k]] = k;
      std::array<double, 6> p;
      poseToParams(kfs[k]->T_cam_world(), p.data());
      poses.push_back(p);
      // The first keyframe of the map fixes the gauge (its pose is the world frame).
      fixed.push_back(k >= n_local || kfs[k]->is_origin);
    }
    for (size_t m = 0; m < mps.size(); ++m) {
      const Eigen::Vector3d P = mps[m]->pos();
      points.push_back({P.x(), P.y(), P.z()});
      for (auto& [okf, idx] : mps[m]->observations()) {
        auto it = slot.find(okf);
        if (it == slot.end()) continue;
        obs.push_back({it->second, m, idx, makeResidual(*okf->feat, idx, opt)});
      }
    }
  }
  if (n_local == 0 || obs.empty()) return {};
  // Without any fixed keyframe (e.g. a map of two keyframes) the gauge is fixed by the oldest one.
  if (std::none_of(fixed.begin(), fixed.end(), [](bool b) { return b; })) {
    size_t oldest = 0;
    for (size_t k = 1; k < kfs.size(); ++k)
      if (kfs[k]->id < kfs[oldest]->id) oldest = k;
    fixed[oldest] = true;
  }

  std::vector<bool> outlier(obs.size(), false);
  auto solve = [&](int iterations, bool robust) {
    ceres::Problem problem;
    for (size_t o = 0; o < obs.size(); ++o) {
      if (outlier[o]) continue;
      const Obs& ob = obs[o];
      addMovingPointBlocks(problem, ob.e, opt, robust, poses[ob.kf_slot].data(), points[ob.mp_slot].data());
    }
    for (size_t k = 0; k < kfs.size(); ++k)
      if (fixed[k] && problem.HasParameterBlock(poses[k].data())) problem.SetParameterBlockConstant(poses[k].data());
    solveBundleAdjustment(problem, points, poses, iterations, abort);
  };
  std::vector<bool> has_depth(obs.size());
  for (size_t o = 0; o < obs.size(); ++o) has_depth[o] = obs[o].e.stereo;
  auto classify = [&]() {
    for (size_t o = 0; o < obs.size(); ++o)
      outlier[o] = classifyObservation(&obs[o].e, has_depth[o], poses[obs[o].kf_slot].data(),
                                       points[obs[o].mp_slot].data(), opt);
  };
  solve(opt.ba_iterations_first, true);
  if (!(abort && abort->load()) && opt.ba_iterations_second > 0) {
    classify();
    solve(opt.ba_iterations_second, false);
  }
  classify();

  std::vector<KeyFrame*> changed;
  std::lock_guard<std::mutex> lock(map->mutex);
  // A loop correction or map reset happened meanwhile: our solution refers to stale poses.
  if (map->big_change.load() != epoch) return changed;
  for (size_t o = 0; o < obs.size(); ++o) {
    if (!outlier[o]) continue;
    KeyFrame* okf = kfs[obs[o].kf_slot];
    MapPoint* mp = mps[obs[o].mp_slot];
    if (okf->mapPoint(obs[o].kp_idx) == mp) {
      okf->eraseMapPointMatch(obs[o].kp_idx);
      mp->eraseObservation(okf);
    }
  }
  for (size_t k = 0; k < n_local; ++k) {
    if (fixed[k] || kfs[k]->isBad()) continue;
    kfs[k]->setPose(paramsToPose(poses[k].data()));
    changed.push_back(kfs[k]);
  }
  for (size_t m = 0; m < mps.size(); ++m) {
    if (mps[m]->isBad()) continue;
    mps[m]->setPos(Eigen::Vector3d(points[m][0], points[m][1], points[m][2]));
    mps[m]->updateNormalAndDepth();
  }
  return changed;
}

namespace {
/// Relative-pose residual: log of T_ij_meas^-1 * T_iw * T_jw^-1, as [rotation vector, translation].
struct RelativePoseResidual {
  Eigen::Matrix3d R_m;
  Eigen::Vector3d t_m;
  template <typename T>
  bool operator()(const T* pi, const T* pj, T* r) const {
    Eigen::Matrix<T, 3, 3> Ri, Rj;
    ceres::AngleAxisToRotationMatrix(pi, ceres::ColumnMajorAdapter3x3(Ri.data()));
    ceres::AngleAxisToRotationMatrix(pj, ceres::ColumnMajorAdapter3x3(Rj.data()));
    const Eigen::Matrix<T, 3, 1> ti(pi[3], pi[4], pi[5]), tj(pj[3], pj[4], pj[5]);
    const Eigen::Matrix<T, 3, 3> R_ij = Ri * Rj.transpose();
    const Eigen::Matrix<T, 3, 1> t_ij = ti - R_ij * tj;
    const Eigen::Matrix<T, 3, 3> R_e = R_m.transpose().cast<T>() * R_ij;
    const Eigen::Matrix<T, 3, 1> t_e = R_m.transpose().cast<T>() * (t_ij - t_m.cast<T>());
    ceres::RotationMatrixToAngleAxis(ceres::ColumnMajorAdapter3x3(R_e.data()), r);
    r[3] = t_e[0];
    r[4] = t_e[1];
    r[5] = t_e[2];
    return true;
  }
};
}  // namespace

std::vector<KeyFrame*> optimizeEssentialGraph(
    Map* map, KeyFrame* loop_kf, KeyFrame* cur_kf,
    const std::map<KeyFrame*, Eigen::Isometry3d, IdLess<KeyFrame>>& non_corrected,
    const std::map<KeyFrame*, std::set<KeyFrame*, IdLess<KeyFrame>>, IdLess<KeyFrame>>& loop_connections,
    const OptimizerOptions& opt) {
  std::vector<KeyFrame*> kfs = map->keyFrames();
  std::map<KeyFrame*, size_t, IdLess<KeyFrame>> slot;
  std::vector<std::array<double, 6>> poses(kfs.size());
  std::vector<Eigen::Isometry3d> before(kfs.size());
  for (size_t k = 0; k < kfs.size(); ++k) {
    slot[kfs[k]] = k;
    before[k] = kfs[k]->T_cam_world();
    poseToParams(before[k], poses[k].data());
  }
  // Measurements come from the poses before correction wherever available (they carry the local
  // consistency), except for the new loop edges, which use the corrected poses.
  auto uncorrected = [&](KeyFrame* k) {
    auto it = non_corrected.find(k);
    return it != non_corrected.end() ? it->second : k->T_cam_world();
  };
  ceres::Problem problem;
  std::set<std::pair<uint64_t, uint64_t>> inserted;
  auto addEdge = [&](KeyFrame* a, KeyFrame* b, const Eigen::Isometry3d& T_ab) {
    if (!slot.count(a) || !slot.count(b)) return;
    const auto key = std::minmax(a->id, b->id);
    if (!inserted.insert(key).second) return;
    auto* f = new RelativePoseResidual{T_ab.rotation(), T_ab.translation()};
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<RelativePoseResidual, 6, 6, 6>(f), nullptr,
                             poses[slot[a]].data(), poses[slot[b]].data());
  };
  for (auto& [a, set] : loop_connections)
    for (KeyFrame* b : set) {
      if (b->isBad()) continue;
      const bool is_main_loop = (a == cur_kf && b == loop_kf) || (a == loop_kf && b == cur_kf);
      if (!is_main_loop && a->weight(b) < opt.essential_graph_min_weight) continue;
      addEdge(a, b, a->T_cam_world() * b->T_world_cam());
    }
  for (KeyFrame* a : kfs) {
    const Eigen::Isometry3d Ta = uncorrected(a);
    if (KeyFrame* p = a->parent()) addEdge(a, p, Ta * uncorrected(p).inverse());
    for (KeyFrame* l : a->loopEdges())
      if (l->id < a->id && !l->isBad()) addEdge(a, l, Ta * uncorrected(l).inverse());
    for (KeyFrame* n : a->covisiblesByWeight(opt.essential_graph_min_weight))
      if (!n->isBad() && n != a->parent() && n->id < a->id) addEdge(a, n, Ta * uncorrected(n).inverse());
  }
  for (size_t k = 0; k < kfs.size(); ++k) {
    if (!problem.HasParameterBlock(poses[k].data())) continue;
    if (kfs[k] == loop_kf || kfs[k]->is_origin) problem.SetParameterBlockConstant(poses[k].data());
  }
  ceres::Solver::Summary summary;
  ceres::Solve(solverOptions(opt.pose_graph_iterations, ceres::SPARSE_NORMAL_CHOLESKY), &problem, &summary);

  std::vector<KeyFrame*> changed;
  for (size_t k = 0; k < kfs.size(); ++k) {
    kfs[k]->setPose(paramsToPose(poses[k].data()));
    changed.push_back(kfs[k]);
  }
  // Points follow their reference keyframe: P' = T_new^-1 * T_old * P; a point the loop correction
  // already moved follows the keyframe that moved it.
  for (MapPoint* mp : map->mapPoints()) {
    if (mp->isBad()) continue;
    KeyFrame* ref = (mp->corrected_by_kf == cur_kf->id) ? mp->corrected_ref : mp->refKeyFrame();
    if (!ref || !slot.count(ref)) continue;
    const size_t k = slot[ref];
    mp->setPos(kfs[k]->T_world_cam() * (before[k] * mp->pos()));
    mp->updateNormalAndDepth();
  }
  return changed;
}

GlobalBAResult globalBundleAdjustment(Map* map, const OptimizerOptions& opt, const std::atomic<bool>* abort) {
  GlobalBAResult result;
  std::vector<KeyFrame*> kfs;
  std::vector<MapPoint*> mps;
  std::vector<std::array<double, 6>> poses;
  std::vector<std::array<double, 3>> points;
  struct Obs {
    size_t kf_slot, mp_slot;
    ReprojectionResidual e;
  };
  std::vector<Obs> obs;
  std::vector<bool> fixed;
  std::vector<Eigen::Isometry3d> T_fixed;
  {
    std::lock_guard<std::mutex> lock(map->mutex);
    result.epoch = map->big_change.load();
    std::map<KeyFrame*, size_t, IdLess<KeyFrame>> slot;
    for (KeyFrame* kf : map->keyFrames()) {
      if (kf->isBad()) continue;
      slot[kf] = kfs.size();
      kfs.push_back(kf);
      std::array<double, 6> p;
      poseToParams(kf->T_cam_world(), p.data());
      poses.push_back(p);
      T_fixed.push_back(kf->T_cam_world());
      fixed.push_back(kf->is_origin);  // the map's first keyframe is the world frame (gauge)
    }
    for (MapPoint* mp : map->mapPoints()) {
      if (mp->isBad()) continue;
      const size_t m = mps.size();
      size_t n_obs = 0;
      for (auto& [okf, idx] : mp->observations()) {
        auto it = slot.find(okf);
        if (it == slot.end()) continue;
        obs.push_back({it->second, m, makeResidual(*okf->feat, idx, opt)});
        ++n_obs;
      }
      if (n_obs == 0) continue;
      mps.push_back(mp);
      const Eigen::Vector3d P = mp->pos();
      points.push_back({P.x(), P.y(), P.z()});
    }
  }
  if (kfs.size() < 2 || obs.empty()) return result;
  if (std::none_of(fixed.begin(), fixed.end(), [](bool b) { return b; })) fixed[0] = true;  // oldest (id order)

  ceres::Problem problem;
  for (const Obs& ob : obs) {
    addMovingPointBlocks(problem, ob.e, opt, /*robust=*/true, poses[ob.kf_slot].data(), points[ob.mp_slot].data());
  }
  for (size_t k = 0; k < kfs.size(); ++k)
    if (fixed[k] && problem.HasParameterBlock(poses[k].data())) problem.SetParameterBlockConstant(poses[k].data());
  const ceres::Solver::Summary summary =
      solveBundleAdjustment(problem, points, poses, opt.global_ba_iterations, abort);
  if ((abort && abort->load()) || !std::isfinite(summary.final_cost)) return result;
  result.initial_cost = summary.initial_cost;
  result.final_cost = summary.final_cost;
  // Fixed keyframes keep their exact pose (the angle-axis round trip is not bit-exact).
  for (size_t k = 0; k < kfs.size(); ++k)
    result.T_cam_world[kfs[k]] = fixed[k] ? T_fixed[k] : paramsToPose(poses[k].data());
  for (size_t m = 0; m < mps.size(); ++m)
    result.point_in_world[mps[m]] = Eigen::Vector3d(points[m][0], points[m][1], points[m][2]);
  result.ok = true;
  return result;
}

std::vector<KeyFrame*> applyGlobalBundleAdjustment(Map* map, const GlobalBAResult& r) {
  std::vector<KeyFrame*> changed;
  if (!r.ok || map->big_change.load() != r.epoch) return changed;
  // Poses before the merge (they may have moved by local BA during the global one) and after it.
  std::map<KeyFrame*, Eigen::Isometry3d, IdLess<KeyFrame>> T_before, T_after;
  for (KeyFrame* kf : map->keyFrames()) {
    if (kf->isBad()) continue;
    T_before[kf] = kf->T_cam_world();
    auto it = r.T_cam_world.find(kf);
    if (it != r.T_cam_world.end()) T_after[kf] = it->second;
  }
  // Keyframes created during the BA: breadth-first down the spanning tree from corrected ones,
  // keeping each child's pose relative to its parent: T_c_w' = (T_c_w * T_w_p) * T_p_w'.
  std::vector<KeyFrame*> frontier;
  for (auto& [kf, T] : T_after) frontier.push_back(kf);
  for (size_t i = 0; i < frontier.size(); ++i) {
    KeyFrame* p = frontier[i];
    for (KeyFrame* c : p->children()) {
      if (c->isBad() || T_after.count(c) || !T_before.count(c)) continue;
      T_after[c] = (T_before[c] * T_before[p].inverse()) * T_after[p];
      frontier.push_back(c);
    }
  }
  for (auto& [kf, T] : T_after) {
    kf->setPose(T);
    changed.push_back(kf);
  }
  for (MapPoint* mp : map->mapPoints()) {
    if (mp->isBad()) continue;
    auto it = r.point_in_world.find(mp);
    if (it != r.point_in_world.end()) {
      mp->setPos(it->second);
    } else {
      // A point created during the BA moves rigidly with its reference keyframe.
      KeyFrame* ref = mp->refKeyFrame();
      if (!ref || !T_after.count(ref)) continue;
      mp->setPos(T_after[ref].inverse() * (T_before[ref] * mp->pos()));
    }
    mp->updateNormalAndDepth();
  }
  map->big_change++;  // tracking re-reads its reference; local BA in flight discards its solution
  return changed;
}

}  // namespace geogs::orb
