#include "core/trajectory_eval.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <numeric>
#include <tuple>

#include "core/error.h"

namespace geogs {

std::vector<std::pair<size_t, size_t>> associateTimestamps(const std::vector<double>& first,
                                                           const std::vector<double>& second, double max_dt,
                                                           double offset) {
  if (!(std::isfinite(max_dt) && max_dt > 0)) throwInputError("associateTimestamps", "max_dt", max_dt, "must be > 0");
  if (!std::isfinite(offset)) throwInputError("associateTimestamps", "offset", offset, "must be finite");
  // Candidate set identical to associate.py's double loop, found with a sorted index of `second`
  // instead of the O(N*M) loop.
  std::vector<size_t> order(second.size());
  std::iota(order.begin(), order.end(), size_t{0});
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return second[a] < second[b]; });
  std::vector<double> shifted(second.size());
  for (size_t k = 0; k < order.size(); ++k) shifted[k] = second[order[k]] + offset;
  struct Cand {
    double diff, a, b;
    size_t i, j;
  };
  std::vector<Cand> cands;
  for (size_t i = 0; i < first.size(); ++i) {
    const double a = first[i];
    auto lo = std::lower_bound(shifted.begin(), shifted.end(), a - max_dt);
    for (auto it = lo; it != shifted.end() && *it <= a + max_dt; ++it) {
      const double diff = std::abs(a - *it);
      if (diff < max_dt) {
        const size_t j = order[static_cast<size_t>(it - shifted.begin())];
        cands.push_back({diff, a, second[j], i, j});
      }
    }
  }
  // associate.py sorts tuples (diff, a, b): ties broken by a, then b.
  std::sort(cands.begin(), cands.end(),
            [](const Cand& x, const Cand& y) { return std::tie(x.diff, x.a, x.b) < std::tie(y.diff, y.a, y.b); });
  std::vector<char> used_first(first.size(), 0), used_second(second.size(), 0);
  std::vector<std::pair<size_t, size_t>> matches;
  for (const Cand& c : cands) {
    if (used_first[c.i] || used_second[c.j]) continue;
    used_first[c.i] = used_second[c.j] = 1;
    matches.emplace_back(c.i, c.j);
  }
  std::sort(matches.begin(), matches.end(), [&](const auto& x, const auto& y) {
    return std::tie(first[x.first], x.first) < std::tie(first[y.first], y.first);
  });
  return matches;
}

std::vector<std::optional<Eigen::Isometry3d>> posesAtTimestamps(const Trajectory& poses,
                                                                const std::vector<double>& timestamps, double max_dt) {
  std::vector<double> stamps(poses.size());
  for (size_t j = 0; j < poses.size(); ++j) stamps[j] = poses[j].timestamp;
  std::vector<std::optional<Eigen::Isometry3d>> out(timestamps.size());
  for (const auto& [i, j] : associateTimestamps(timestamps, stamps, max_dt)) out[i] = poses[j].T_world_cam;
  return out;
}

Alignment alignPoints(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst, bool with_scale) {
  if (src.cols() != dst.cols())
    throwInputError("alignPoints", "point counts", std::to_string(src.cols()) + " vs " + std::to_string(dst.cols()),
                    "must be equal");
  const Eigen::Index n = src.cols();
  if (n < 3) throwInputError("alignPoints", "point count", n, "must be >= 3");
  if (!src.allFinite() || !dst.allFinite()) throwInputError("alignPoints", "points contain NaN or Inf");
  const Eigen::Vector3d mu_src = src.rowwise().mean();
  const Eigen::Vector3d mu_dst = dst.rowwise().mean();
  const Eigen::Matrix3Xd a = src.colwise() - mu_src;
  const Eigen::Matrix3Xd b = dst.colwise() - mu_dst;
  // Umeyama 1991, Eq. (38)-(42): Sigma = (1/n) sum b_i a_i^T = U D V^T; R = U S V^T with
  // S = diag(1, 1, det(U)det(V)) guarding against a reflection; s = tr(D S) / sigma_src^2.
  const Eigen::Matrix3d sigma = (b * a.transpose()) / static_cast<double>(n);
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(sigma, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Vector3d S(1, 1, 1);
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0) S(2) = -1;
  Alignment al;
  al.R = svd.matrixU() * S.asDiagonal() * svd.matrixV().transpose();
  if (with_scale) {
    const double var_src = a.squaredNorm() / static_cast<double>(n);
    if (!(var_src > 0)) throwInputError("alignPoints", "source points are all identical (zero variance)");
    al.scale = svd.singularValues().dot(S) / var_src;
  }
  al.t = mu_dst - al.scale * (al.R * mu_src);
  return al;
}

ErrorStats computeStats(std::vector<double> e) {
  ErrorStats s;
  s.count = e.size();
  if (e.empty()) return s;
  double sum = 0, sq = 0;
  for (double v : e) {
    sum += v;
    sq += v * v;
  }
  const double n = static_cast<double>(e.size());
  s.mean = sum / n;
  s.rmse = std::sqrt(sq / n);
  s.stddev = std::sqrt(std::max(0.0, sq / n - s.mean * s.mean));
  std::sort(e.begin(), e.end());
  s.min = e.front();
  s.max = e.back();
  const size_t m = e.size() / 2;
  s.median = (e.size() % 2) ? e[m] : 0.5 * (e[m - 1] + e[m]);  // numpy.median
  return s;
}

void TrajectoryEvalOptions::Check() const {
  GEOGS_CHECK_OPTION("TrajectoryEvalOptions", *this, max_dt, std::isfinite(max_dt) && max_dt > 0, "finite and > 0");
  GEOGS_CHECK_OPTION("TrajectoryEvalOptions", *this, offset, std::isfinite(offset), "finite");
  GEOGS_CHECK_OPTION("TrajectoryEvalOptions", *this, rpe_delta, std::isfinite(rpe_delta) && rpe_delta > 0,
                     "finite and > 0");
  if (rpe_delta_in_frames)
    GEOGS_CHECK_OPTION("TrajectoryEvalOptions", *this, rpe_delta, rpe_delta == std::floor(rpe_delta),
                       "an integer when rpe_delta_in_frames");
}

TrajectoryEvalResult evaluateTrajectory(const Trajectory& gt, const Trajectory& est,
                                        const TrajectoryEvalOptions& options) {
  options.Check();
  std::vector<double> tg(gt.size()), te(est.size());
  for (size_t i = 0; i < gt.size(); ++i) tg[i] = gt[i].timestamp;
  for (size_t i = 0; i < est.size(); ++i) te[i] = est[i].timestamp;
  TrajectoryEvalResult r;
  r.matches = associateTimestamps(tg, te, options.max_dt, options.offset);
  const size_t n = r.matches.size();
  if (n < 3)
    throwInputError("evaluateTrajectory", "associated pairs", n,
                    "must be >= 3 (check the timestamps of both files and --max-dt " + std::to_string(options.max_dt) +
                        ")");
  Eigen::Matrix3Xd P_gt(3, n), P_est(3, n);
  for (size_t k = 0; k < n; ++k) {
    P_gt.col(static_cast<Eigen::Index>(k)) = gt[r.matches[k].first].T_world_cam.translation();
    P_est.col(static_cast<Eigen::Index>(k)) = est[r.matches[k].second].T_world_cam.translation();
  }
  r.alignment = alignPoints(P_est, P_gt, options.sim3);
  r.ate_errors.resize(n);
  for (size_t k = 0; k < n; ++k) {
    const auto c = static_cast<Eigen::Index>(k);
    r.ate_errors[k] = (r.alignment.apply(P_est.col(c)) - P_gt.col(c)).norm();
    if (k > 0) r.gt_length_m += (P_gt.col(c) - P_gt.col(c - 1)).norm();
  }
  r.ate = computeStats(r.ate_errors);

  // RPE over the matched pairs (GT timestamps drive the interval).
  std::vector<double> rpe_t, rpe_r;
  for (size_t i = 0; i < n; ++i) {
    size_t j = 0;
    if (options.rpe_delta_in_frames) {
      j = i + static_cast<size_t>(options.rpe_delta);
      if (j >= n) break;
    } else {
      const double target = tg[r.matches[i].first] + options.rpe_delta;
      // First match at or after target, or the one before it if closer.
      size_t lo = i + 1, hi = n;
      while (lo < hi) {
        const size_t mid = (lo + hi) / 2;
        if (tg[r.matches[mid].first] < target) lo = mid + 1; else hi = mid;
      }
      if (lo >= n) break;  // the interval runs past the end
      j = lo;
      if (j > i + 1 && std::abs(tg[r.matches[j - 1].first] - target) < std::abs(tg[r.matches[j].first] - target)) --j;
    }
    const Eigen::Isometry3d& Qi = gt[r.matches[i].first].T_world_cam;
    const Eigen::Isometry3d& Qj = gt[r.matches[j].first].T_world_cam;
    const Eigen::Isometry3d& Pi = est[r.matches[i].second].T_world_cam;
    const Eigen::Isometry3d& Pj = est[r.matches[j].second].T_world_cam;
    const Eigen::Isometry3d dQ = Qi.inverse() * Qj;
    Eigen::Isometry3d dP = Pi.inverse() * Pj;
    dP.translation() *= r.alignment.scale;
    const Eigen::Isometry3d E = dQ.inverse() * dP;
    rpe_t.push_back(E.translation().norm());
    // angle = acos((tr(R) - 1) / 2), clamped against round-off.
    const double c = std::clamp((E.linear().trace() - 1.0) * 0.5, -1.0, 1.0);
    rpe_r.push_back(std::acos(c) * 180.0 / M_PI);
  }
  r.rpe_trans = computeStats(rpe_t);
  r.rpe_rot_deg = computeStats(rpe_r);
  return r;
}

bool interpolatePose(const Trajectory& traj, double t, double max_gap, Eigen::Isometry3d* T_world_cam) {
  if (traj.empty()) return false;
  auto it = std::lower_bound(traj.begin(), traj.end(), t,
                             [](const StampedPose& p, double v) { return p.timestamp < v; });
  if (it != traj.end() && it->timestamp == t) {
    *T_world_cam = it->T_world_cam;
    return true;
  }
  if (it == traj.begin() || it == traj.end()) return false;
  const StampedPose& b = *it;
  const StampedPose& a = *(it - 1);
  if (t - a.timestamp > max_gap || b.timestamp - t > max_gap) return false;
  const double u = (t - a.timestamp) / (b.timestamp - a.timestamp);
  const Eigen::Quaterniond qa(a.T_world_cam.rotation()), qb(b.T_world_cam.rotation());
  T_world_cam->setIdentity();
  T_world_cam->linear() = qa.slerp(u, qb).toRotationMatrix();
  T_world_cam->translation() = (1 - u) * a.T_world_cam.translation() + u * b.T_world_cam.translation();
  return true;
}

Trajectory applyKeyframeCorrections(const Trajectory& poses, std::vector<KeyframeCorrection> corrections) {
  if (corrections.empty()) return poses;
  std::sort(corrections.begin(), corrections.end(),
            [](const KeyframeCorrection& a, const KeyframeCorrection& b) { return a.timestamp < b.timestamp; });
  Trajectory out = poses;
  for (StampedPose& p : out) {
    auto next = std::lower_bound(corrections.begin(), corrections.end(), p.timestamp,
                                 [](const KeyframeCorrection& c, double t) { return c.timestamp < t; });
    auto nearest = next;
    if (next == corrections.end() || (next != corrections.begin() &&
                                      p.timestamp - std::prev(next)->timestamp <= next->timestamp - p.timestamp))
      nearest = std::prev(next);
    p.T_world_cam = nearest->W.inverse() * p.T_world_cam;
  }
  return out;
}

}  // namespace geogs
