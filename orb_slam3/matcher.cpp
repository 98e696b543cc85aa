#include "orb_slam3/matcher.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"

namespace geogs::orb {
namespace {
constexpr int kHistoLength = 30;

// Keeps the indices of the three most populated orientation bins (ORB-SLAM's ComputeThreeMaxima);
// a second/third bin is dropped if it holds less than 10% of the first.
void threeMaxima(const std::vector<std::vector<size_t>>& histo, int* i1, int* i2, int* i3) {
  size_t m1 = 0, m2 = 0, m3 = 0;
  *i1 = *i2 = *i3 = -1;
  for (int i = 0; i < kHistoLength; ++i) {
    const size_t s = histo[i].size();
    if (s > m1) {
      m3 = m2; *i3 = *i2;
      m2 = m1; *i2 = *i1;
      m1 = s; *i1 = i;
    } else if (s > m2) {
      m3 = m2; *i3 = *i2;
      m2 = s; *i2 = i;
    } else if (s > m3) {
      m3 = s; *i3 = i;
    }
  }
  if (m2 < 0.1 * m1) { *i2 = -1; *i3 = -1; }
  else if (m3 < 0.1 * m1) { *i3 = -1; }
}

int rotBin(float angle_a, float angle_b) {
  float rot = angle_a - angle_b;
  if (rot < 0) rot += 360.0f;
  int bin = static_cast<int>(std::lround(rot * (1.0f / 360.0f) * kHistoLength));
  if (bin == kHistoLength) bin = 0;
  return bin;
}

// Indices of entries that fall outside the three dominant rotation bins.
std::vector<size_t> rotationOutliers(const std::vector<std::vector<size_t>>& histo) {
  int i1, i2, i3;
  threeMaxima(histo, &i1, &i2, &i3);
  std::vector<size_t> out;
  for (int i = 0; i < kHistoLength; ++i) {
    if (i == i1 || i == i2 || i == i3) continue;
    out.insert(out.end(), histo[i].begin(), histo[i].end());
  }
  return out;
}

// Clears the matches outside the three dominant rotation bins; returns how many were cleared.
int unmatchRotationOutliers(const std::vector<std::vector<size_t>>& histo, std::vector<MapPoint*>* map_points) {
  const std::vector<size_t> out = rotationOutliers(histo);
  for (size_t j : out) (*map_points)[j] = nullptr;
  return static_cast<int>(out.size());
}
}  // namespace

void MatcherOptions::Check() const {
  GEOGS_CHECK_OPTION("MatcherOptions", *this, th_high, th_high > 0 && th_high <= 256, "in (0, 256]");
  GEOGS_CHECK_OPTION("MatcherOptions", *this, th_low, th_low > 0 && th_low <= th_high, "in (0, th_high]");
  GEOGS_CHECK_OPTION("MatcherOptions", *this, nn_ratio, nn_ratio > 0 && nn_ratio <= 1, "in (0, 1]");
}

int Matcher::searchByProjection(Frame& F, const std::vector<MapPoint*>& points, float th) const {
  int n = 0;
  const Features& f = *F.feat;
  std::vector<size_t> idx;
  for (MapPoint* mp : points) {
    if (!mp->track_in_view || mp->isBad()) continue;
    const int level = mp->track_scale_level;
    const float r = radiusByViewingCos(mp->track_view_cos) * th * f.calib->scale_factors[level];
    f.featuresInArea(mp->track_proj_x, mp->track_proj_y, r, level - 1, level, &idx);
    if (idx.empty()) continue;
    const uchar* d_mp = mp->descriptor().ptr();
    int best = 256, best2 = 256, best_level = -1, best_level2 = -1;
    long best_idx = -1;
    for (size_t i : idx) {
      if (F.map_points[i] && F.map_points[i]->numObs() > 0) continue;
      if (f.u_right[i] > 0 && std::fabs(mp->track_proj_xr - f.u_right[i]) > r) continue;
      const int d = descriptorDistance(d_mp, f.descriptors.ptr(static_cast<int>(i)));
      if (d < best) {
        best2 = best;
        best_level2 = best_level;
        best = d;
        best_level = f.keys_un[i].octave;
        best_idx = static_cast<long>(i);
      } else if (d < best2) {
        best_level2 = f.keys_un[i].octave;
        best2 = d;
      }
    }
    if (best <= opt_.th_high) {
      if (best_level == best_level2 && best > opt_.nn_ratio * best2) continue;
      F.map_points[static_cast<size_t>(best_idx)] = mp;
      ++n;
    }
  }
  return n;
}

int Matcher::searchByProjection(Frame& cur, const Frame& last, float th) const {
  int n = 0;
  std::vector<std::vector<size_t>> histo(kHistoLength);
  const Features& f = *cur.feat;
  const FrameCalibration& c = *f.calib;
  const Eigen::Isometry3d T_cur_last = cur.T_cam_world * last.T_cam_world.inverse();
  // Camera moving forward / backward by more than a baseline: the point's scale changes predictably.
  const double tz = T_cur_last.inverse().translation().z();
  const bool forward = tz > c.bf / c.fx(), backward = -tz > c.bf / c.fx();
  std::vector<size_t> idx;
  for (size_t i = 0; i < last.size(); ++i) {
    MapPoint* mp = last.map_points[i];
    if (!mp || last.outlier[i] || mp->isBad()) continue;
    const Eigen::Vector3d Pc = cur.T_cam_world * mp->pos();
    if (Pc.z() <= 0) continue;
    const double inv_z = 1.0 / Pc.z();
    const float u = static_cast<float>(c.fx() * Pc.x() * inv_z + c.cx());
    const float v = static_cast<float>(c.fy() * Pc.y() * inv_z + c.cy());
    if (u < c.min_x || u > c.max_x || v < c.min_y || v > c.max_y) continue;
    const int last_octave = last.feat->keys_un[i].octave;
    const float r = th * c.scale_factors[last_octave];
    if (forward) f.featuresInArea(u, v, r, last_octave, -1, &idx);
    else if (backward) f.featuresInArea(u, v, r, 0, last_octave, &idx);
    else f.featuresInArea(u, v, r, last_octave - 1, last_octave + 1, &idx);
    if (idx.empty()) continue;
    const float ur = static_cast<float>(static_cast<double>(u) - c.bf * inv_z);
    const uchar* d_mp = mp->descriptor().ptr();
    int best = 256;
    long best_idx = -1;
    for (size_t j : idx) {
      if (cur.map_points[j] && cur.map_points[j]->numObs() > 0) continue;
      if (f.u_right[j] > 0 && std::fabs(ur - f.u_right[j]) > r) continue;
      const int d = descriptorDistance(d_mp, f.descriptors.ptr(static_cast<int>(j)));
      if (d < best) {
        best = d;
        best_idx = static_cast<long>(j);
      }
    }
    if (best <= opt_.th_high) {
      cur.map_points[static_cast<size_t>(best_idx)] = mp;
      ++n;
      if (opt_.check_orientation)
        histo[rotBin(last.feat->keys_un[i].angle, f.keys_un[static_cast<size_t>(best_idx)].angle)].push_back(
            static_cast<size_t>(best_idx));
    }
  }
  if (opt_.check_orientation) n -= unmatchRotationOutliers(histo, &cur.map_points);
  return n;
}

int Matcher::searchByProjection(Frame& cur, KeyFrame* kf, const std::set<MapPoint*, IdLess<MapPoint>>& already,
                                float th, int max_dist) const {
  int n = 0;
  std::vector<std::vector<size_t>> histo(kHistoLength);
  const Features& f = *cur.feat;
  const FrameCalibration& c = *f.calib;
  const Eigen::Vector3d Ow = cur.cameraCenter();
  const auto& mps = kf->mapPoints();
  std::vector<size_t> idx;
  for (size_t i = 0; i < mps.size(); ++i) {
    MapPoint* mp = mps[i];
    if (!mp || mp->isBad() || already.count(mp)) continue;
    const Eigen::Vector3d Pc = cur.T_cam_world * mp->pos();
    if (Pc.z() <= 0) continue;
    const float u = static_cast<float>(c.fx() * Pc.x() / Pc.z() + c.cx());
    const float v = static_cast<float>(c.fy() * Pc.y() / Pc.z() + c.cy());
    if (u < c.min_x || u > c.max_x || v < c.min_y || v > c.max_y) continue;
    const float dist = static_cast<float>((mp->pos() - Ow).norm());
    if (dist < mp->minDistance() || dist > mp->maxDistance()) continue;
    const int level = mp->predictScale(dist, c);
    const float r = th * c.scale_factors[level];
    f.featuresInArea(u, v, r, level - 1, level + 1, &idx);
    const uchar* d_mp = mp->descriptor().ptr();
    int best = 256;
    long best_idx = -1;
    for (size_t j : idx) {
      if (cur.map_points[j]) continue;
      const int d = descriptorDistance(d_mp, f.descriptors.ptr(static_cast<int>(j)));
      if (d < best) {
        best = d;
        best_idx = static_cast<long>(j);
      }
    }
    if (best <= max_dist) {
      cur.map_points[static_cast<size_t>(best_idx)] = mp;
      ++n;
      if (opt_.check_orientation)
        histo[rotBin(kf->feat->keys_un[i].angle, f.keys_un[static_cast<size_t>(best_idx)].angle)].push_back(
            static_cast<size_t>(best_idx));
    }
  }
  if (opt_.check_orientation) n -= unmatchRotationOutliers(histo, &cur.map_points);
  return n;
}

int Matcher::searchByProjection(KeyFrame* kf, const Eigen::Isometry3d& T_cw, const std::vector<MapPoint*>& points,
                                std::vector<MapPoint*>* matched, float th) const {
  const Features& f = *kf->feat;
  const FrameCalibration& c = *f.calib;
  const Eigen::Vector3d Ow = T_cw.inverse().translation();
  std::set<MapPoint*, IdLess<MapPoint>> already;
  for (MapPoint* mp : *matched)
    if (mp) already.insert(mp);
  int n = 0;
  std::vector<size_t> idx;
  for (MapPoint* mp : points) {
    if (mp->isBad() || already.count(mp)) continue;
    const Eigen::Vector3d Pc = T_cw * mp->pos();
    if (Pc.z() <= 0) continue;
    const float u = static_cast<float>(c.fx() * Pc.x() / Pc.z() + c.cx());
    const float v = static_cast<float>(c.fy() * Pc.y() / Pc.z() + c.cy());
    if (!kf->isInImage(u, v)) continue;
    const Eigen::Vector3d PO = mp->pos() - Ow;
    const float dist = static_cast<float>(PO.norm());
    if (dist < mp->minDistance() || dist > mp->maxDistance()) continue;
    if (PO.dot(mp->normal()) < 0.5 * static_cast<double>(dist)) continue;  // viewing angle > 60 deg
    const int level = mp->predictScale(dist, c);
    const float r = th * c.scale_factors[level];
    f.featuresInArea(u, v, r, -1, -1, &idx);
    const uchar* d_mp = mp->descriptor().ptr();
    int best = 256;
    long best_idx = -1;
    for (size_t j : idx) {
      if ((*matched)[j]) continue;
      const int kp_level = f.keys_un[j].octave;
      if (kp_level < level - 1 || kp_level > level) continue;
      const int d = descriptorDistance(d_mp, f.descriptors.ptr(static_cast<int>(j)));
      if (d < best) {
        best = d;
        best_idx = static_cast<long>(j);
      }
    }
    if (best <= opt_.th_low) {
      (*matched)[static_cast<size_t>(best_idx)] = mp;
      ++n;
    }
  }
  return n;
}

std::vector<std::pair<size_t, size_t>> Matcher::matchBruteForce(const Features& a, const Features& b,
                                                                const std::vector<bool>& mask_a,
                                                                const std::vector<bool>& mask_b, float ratio) const {
  std::vector<std::pair<size_t, size_t>> out;
  const size_t na = a.size(), nb = b.size();
  if (na == 0 || nb == 0) return out;
  std::vector<int> best_ab(na, -1), best_ba(nb, -1), dist_ab(na, 256);
  std::vector<int> b_best(nb, 256);
  for (size_t i = 0; i < na; ++i) {
    if (!mask_a.empty() && !mask_a[i]) continue;
    const uchar* da = a.descriptors.ptr(static_cast<int>(i));
    int d1 = 256, d2 = 256, j1 = -1;
    for (size_t j = 0; j < nb; ++j) {
      if (!mask_b.empty() && !mask_b[j]) continue;
      const int d = descriptorDistance(da, b.descriptors.ptr(static_cast<int>(j)));
      if (d < d1) {
        d2 = d1;
        d1 = d;
        j1 = static_cast<int>(j);
      } else if (d < d2) {
        d2 = d;
      }
      if (d < b_best[j]) {
        b_best[j] = d;
        best_ba[j] = static_cast<int>(i);
      }
    }
    if (j1 >= 0 && d1 <= opt_.th_low && d1 < ratio * d2) {
      best_ab[i] = j1;
      dist_ab[i] = d1;
    }
  }
  std::vector<std::vector<size_t>> histo(kHistoLength);
  std::vector<std::pair<size_t, size_t>> cand;
  for (size_t i = 0; i < na; ++i) {
    const int j = best_ab[i];
    if (j < 0 || best_ba[static_cast<size_t>(j)] != static_cast<int>(i)) continue;  // mutual best
    if (opt_.check_orientation)
      histo[rotBin(a.keys_un[i].angle, b.keys_un[static_cast<size_t>(j)].angle)].push_back(cand.size());
    cand.emplace_back(i, static_cast<size_t>(j));
  }
  std::vector<bool> keep(cand.size(), true);
  if (opt_.check_orientation)
    for (size_t k : rotationOutliers(histo)) keep[k] = false;
  for (size_t k = 0; k < cand.size(); ++k)
    if (keep[k]) out.push_back(cand[k]);
  return out;
}

std::vector<std::pair<size_t, size_t>> Matcher::searchForTriangulation(KeyFrame* kf1, KeyFrame* kf2) const {
  const Features& f1 = *kf1->feat;
  const Features& f2 = *kf2->feat;
  const FrameCalibration& c = *f1.calib;
  // Fundamental matrix F12 = K^-T [t12]x R12 K^-1 with T_12 = T_1w * T_w2 (x1^T F12 x2 = 0).
  const Eigen::Isometry3d T12 = kf1->T_cam_world() * kf2->T_world_cam();
  const Eigen::Matrix3d R12 = T12.rotation();
  const Eigen::Vector3d t12 = T12.translation();
  Eigen::Matrix3d tx;
  tx << 0, -t12.z(), t12.y(), t12.z(), 0, -t12.x(), -t12.y(), t12.x(), 0;
  Eigen::Matrix3d K;
  K << c.fx(), 0, c.cx(), 0, c.fy(), c.cy(), 0, 0, 1;
  const Eigen::Matrix3d Kinv = K.inverse();
  const Eigen::Matrix3d F21 = (Kinv.transpose() * tx * R12 * Kinv).transpose();  // x2^T F21 x1 = 0
  // Epipole of camera 1 in image 2: a keypoint near it gives no depth information.
  const Eigen::Vector3d C1_in_2 = kf2->T_cam_world() * kf1->cameraCenter();
  const double ex = c.fx() * C1_in_2.x() / C1_in_2.z() + c.cx(), ey = c.fy() * C1_in_2.y() / C1_in_2.z() + c.cy();
  std::vector<int> match12(f1.size(), -1), dist12(f1.size(), 256);
  std::vector<int> best_for2(f2.size(), 256), best_of2(f2.size(), -1);
  for (size_t i = 0; i < f1.size(); ++i) {
    if (kf1->mapPoint(i)) continue;
    const cv::KeyPoint& k1 = f1.keys_un[i];
    const Eigen::Vector3d l2 = F21 * Eigen::Vector3d(k1.pt.x, k1.pt.y, 1.0);
    const double ln = l2.x() * l2.x() + l2.y() * l2.y();
    if (ln == 0) continue;
    const uchar* d1 = f1.descriptors.ptr(static_cast<int>(i));
    int best = opt_.th_low + 1;
    long best_j = -1;
    for (size_t j = 0; j < f2.size(); ++j) {
      if (kf2->mapPoint(j)) continue;
      const int d = descriptorDistance(d1, f2.descriptors.ptr(static_cast<int>(j)));
      if (d >= best) continue;
      const cv::KeyPoint& k2 = f2.keys_un[j];
      const bool stereo2 = f2.u_right[j] >= 0;
      if (!stereo2) {
        const double dx = ex - static_cast<double>(k2.pt.x), dy = ey - static_cast<double>(k2.pt.y);
        if (dx * dx + dy * dy < 100 * static_cast<double>(c.scale_factors[k2.octave])) continue;
      }
      const double num = l2.x() * static_cast<double>(k2.pt.x) + l2.y() * static_cast<double>(k2.pt.y) + l2.z();
      if (num * num / ln >= 3.84 * static_cast<double>(c.level_sigma2[k2.octave])) continue;
      best = d;
      best_j = static_cast<long>(j);
    }
    if (best_j >= 0) {
      match12[i] = static_cast<int>(best_j);
      dist12[i] = best;
      if (best < best_for2[static_cast<size_t>(best_j)]) {
        best_for2[static_cast<size_t>(best_j)] = best;
        best_of2[static_cast<size_t>(best_j)] = static_cast<int>(i);
      }
    }
  }
  std::vector<std::vector<size_t>> histo(kHistoLength);
  std::vector<std::pair<size_t, size_t>> cand;
  for (size_t i = 0; i < f1.size(); ++i) {
    const int j = match12[i];
    if (j < 0 || best_of2[static_cast<size_t>(j)] != static_cast<int>(i)) continue;
    if (opt_.check_orientation)
      histo[rotBin(f1.keys_un[i].angle, f2.keys_un[static_cast<size_t>(j)].angle)].push_back(cand.size());
    cand.emplace_back(i, static_cast<size_t>(j));
  }
  std::vector<bool> keep(cand.size(), true);
  if (opt_.check_orientation)
    for (size_t k : rotationOutliers(histo)) keep[k] = false;
  std::vector<std::pair<size_t, size_t>> out;
  for (size_t k = 0; k < cand.size(); ++k)
    if (keep[k]) out.push_back(cand[k]);
  return out;
}

namespace {
// Shared by both fuse variants: finds the best keypoint of kf for `mp` seen with T_cw, or -1.
long fuseCandidate(KeyFrame* kf, const Eigen::Isometry3d& T_cw, MapPoint* mp, float th, int th_low, bool check_reproj) {
  const Features& f = *kf->feat;
  const FrameCalibration& c = *f.calib;
  const Eigen::Vector3d P = mp->pos();
  const Eigen::Vector3d Pc = T_cw * P;
  if (Pc.z() <= 0) return -1;
  const double inv_z = 1.0 / Pc.z();
  const double u = c.fx() * Pc.x() * inv_z + c.cx(), v = c.fy() * Pc.y() * inv_z + c.cy();
  if (!kf->isInImage(static_cast<float>(u), static_cast<float>(v))) return -1;
  const double ur = u - c.bf * inv_z;
  const Eigen::Vector3d PO = P - T_cw.inverse().translation();
  const float dist = static_cast<float>(PO.norm());
  if (dist < mp->minDistance() || dist > mp->maxDistance()) return -1;
  if (PO.dot(mp->normal()) < 0.5 * static_cast<double>(dist)) return -1;
  const int level = mp->predictScale(dist, c);
  const float r = th * c.scale_factors[level];
  auto idx = f.featuresInArea(static_cast<float>(u), static_cast<float>(v), r);
  const uchar* d_mp = mp->descriptor().ptr();
  int best = 256;
  long best_idx = -1;
  for (size_t j : idx) {
    const cv::KeyPoint& kp = f.keys_un[j];
    if (kp.octave < level - 1 || kp.octave > level) continue;
    if (check_reproj) {
      const double ex = u - static_cast<double>(kp.pt.x), ey = v - static_cast<double>(kp.pt.y);
      if (f.u_right[j] >= 0) {
        const double er = ur - static_cast<double>(f.u_right[j]);
        if ((ex * ex + ey * ey + er * er) * static_cast<double>(c.inv_level_sigma2[kp.octave]) > 7.8) continue;  // chi2 3 dof 95%
      } else if ((ex * ex + ey * ey) * static_cast<double>(c.inv_level_sigma2[kp.octave]) > 5.99) {  // chi2 2 dof 95%
        continue;
      }
    }
    const int d = descriptorDistance(d_mp, f.descriptors.ptr(static_cast<int>(j)));
    if (d < best) {
      best = d;
      best_idx = static_cast<long>(j);
    }
  }
  return best <= th_low ? best_idx : -1;
}
}  // namespace

int Matcher::fuse(KeyFrame* kf, const std::vector<MapPoint*>& points, float th, Map* /*map*/) const {
  int n = 0;
  for (MapPoint* mp : points) {
    if (!mp || mp->isBad() || mp->isInKeyFrame(kf)) continue;
    const long j = fuseCandidate(kf, kf->T_cam_world(), mp, th, opt_.th_low, true);
    if (j < 0) continue;
    MapPoint* existing = kf->mapPoint(static_cast<size_t>(j));
    if (existing) {
      if (!existing->isBad()) {
        if (existing->numObs() > mp->numObs()) mp->replace(existing);
        else existing->replace(mp);
      }
    } else {
      mp->addObservation(kf, static_cast<size_t>(j));
      kf->addMapPoint(mp, static_cast<size_t>(j));
    }
    ++n;
  }
  return n;
}

int Matcher::fuse(KeyFrame* kf, const Eigen::Isometry3d& T_cw, const std::vector<MapPoint*>& points, float th,
                  std::vector<MapPoint*>* replace_point) const {
  int n = 0;
  replace_point->assign(points.size(), nullptr);
  for (size_t i = 0; i < points.size(); ++i) {
    MapPoint* mp = points[i];
    if (mp->isBad() || mp->isInKeyFrame(kf)) continue;
    const long j = fuseCandidate(kf, T_cw, mp, th, opt_.th_low, false);
    if (j < 0) continue;
    MapPoint* existing = kf->mapPoint(static_cast<size_t>(j));
    if (existing) {
      if (!existing->isBad()) (*replace_point)[i] = existing;
    } else {
      mp->addObservation(kf, static_cast<size_t>(j));
      kf->addMapPoint(mp, static_cast<size_t>(j));
    }
    ++n;
  }
  return n;
}

}  // namespace geogs::orb
