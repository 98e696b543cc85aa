#include "orb_slam3/map.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace geogs::orb {

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
// Two clones chosen once at load time (ifunc): the POPCNT instruction on every x86-64 CPU since 2008, the
// generic bit count elsewhere (the build targets baseline x86-64, which has no POPCNT).
__attribute__((target_clones("popcnt", "default")))
#endif
int descriptorDistance(const uchar* a, const uchar* b) {
  int d = 0;
  for (int i = 0; i < 4; ++i) {
    uint64_t x, y;
    std::memcpy(&x, a + 8 * i, 8);
    std::memcpy(&y, b + 8 * i, 8);
    d += __builtin_popcountll(x ^ y);
  }
  return d;
}

// ---------------------------------------------------------------------------------------------- MapPoint
MapPoint::MapPoint(uint64_t mp_id, const Eigen::Vector3d& p, KeyFrame* ref_kf, Map* map)
    : id(mp_id), pos_(p), ref_kf_(ref_kf), map_(map) {
  if (ref_kf) first_kf_id = ref_kf->id;
}

void MapPoint::addObservation(KeyFrame* kf, size_t idx) {
  if (obs_.count(kf)) return;
  obs_[kf] = idx;
  n_obs_ += (kf->feat->u_right[idx] >= 0) ? 2 : 1;
}

void MapPoint::eraseObservation(KeyFrame* kf) {
  auto it = obs_.find(kf);
  if (it == obs_.end()) return;
  n_obs_ -= (kf->feat->u_right[it->second] >= 0) ? 2 : 1;
  obs_.erase(it);
  if (ref_kf_ == kf) ref_kf_ = obs_.empty() ? nullptr : obs_.begin()->first;
  if (n_obs_ <= 2) setBad();
}

long MapPoint::indexInKeyFrame(KeyFrame* kf) const {
  auto it = obs_.find(kf);
  return it == obs_.end() ? -1 : static_cast<long>(it->second);
}

void MapPoint::setBad() {
  if (bad_) return;
  bad_ = true;
  auto obs = obs_;
  obs_.clear();
  n_obs_ = 0;
  for (auto& [kf, idx] : obs) kf->eraseMapPointMatch(idx);
  if (map_) map_->eraseMapPoint(this);
}

void MapPoint::replace(MapPoint* other) {
  if (other == this || other == nullptr) return;
  auto obs = obs_;
  obs_.clear();
  bad_ = true;
  replaced_ = other;
  for (auto& [kf, idx] : obs) {
    if (!other->isInKeyFrame(kf)) {
      kf->addMapPoint(other, idx);
      other->addObservation(kf, idx);
    } else {
      kf->eraseMapPointMatch(idx);
    }
  }
  other->increaseFound(found_);
  other->increaseVisible(visible_);
  other->computeDistinctiveDescriptor();
  if (map_) map_->eraseMapPoint(this);
}

void MapPoint::computeDistinctiveDescriptor() {
  if (bad_ || obs_.empty()) return;
  std::vector<const uchar*> d;
  d.reserve(obs_.size());
  for (auto& [kf, idx] : obs_)
    if (!kf->isBad()) d.push_back(kf->feat->descriptors.ptr(static_cast<int>(idx)));
  if (d.empty()) return;
  const size_t n = d.size();
  size_t best = 0;
  int best_median = INT32_MAX;
  std::vector<int> row(n);
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = 0; j < n; ++j) row[j] = (i == j) ? 0 : descriptorDistance(d[i], d[j]);
    std::sort(row.begin(), row.end());
    const int median = row[(n - 1) / 2];
    if (median < best_median) {
      best_median = median;
      best = i;
    }
  }
  descriptor_ = cv::Mat(1, 32, CV_8U);
  std::copy(d[best], d[best] + 32, descriptor_.ptr());
}

void MapPoint::updateNormalAndDepth() {
  if (bad_ || obs_.empty() || ref_kf_ == nullptr) return;
  Eigen::Vector3d n = Eigen::Vector3d::Zero();
  int count = 0;
  for (auto& [kf, idx] : obs_) {
    n += (pos_ - kf->cameraCenter()).normalized();
    ++count;
  }
  (void)count;
  normal_ = n.normalized();
  auto it = obs_.find(ref_kf_);
  if (it == obs_.end()) return;
  const FrameCalibration& c = *ref_kf_->feat->calib;
  const double dist = (pos_ - ref_kf_->cameraCenter()).norm();
  const int level = ref_kf_->feat->keys_un[it->second].octave;
  // A point seen at level l at distance d is expected at level 0 up to d * s^l and at the top level
  // down to d * s^l / s^(L-1).
  max_dist_ = static_cast<float>(dist * static_cast<double>(c.scale_factors[level]));
  min_dist_ = max_dist_ / c.scale_factors[c.n_levels - 1];
}

int MapPoint::predictScale(float dist, const FrameCalibration& c) const {
  const float ratio = max_dist_ / std::max(dist, 1e-6f);
  int level = static_cast<int>(std::ceil(std::log(ratio) / c.log_scale_factor));
  return std::clamp(level, 0, c.n_levels - 1);
}

// ---------------------------------------------------------------------------------------------- KeyFrame
KeyFrame::KeyFrame(uint64_t kf_id, const Frame& frame)
    : id(kf_id), frame_id(frame.id), timestamp(frame.timestamp), feat(frame.feat), T_cw_(frame.T_cam_world),
      mps_(frame.map_points) {}

void KeyFrame::eraseMapPointMatch(MapPoint* mp) {
  long idx = mp->indexInKeyFrame(this);
  if (idx >= 0) mps_[static_cast<size_t>(idx)] = nullptr;
}

std::set<MapPoint*, IdLess<MapPoint>> KeyFrame::mapPointSet() const {
  std::set<MapPoint*, IdLess<MapPoint>> s;
  for (MapPoint* mp : mps_)
    if (mp && !mp->isBad()) s.insert(mp);
  return s;
}

int KeyFrame::trackedMapPoints(int min_obs) const {
  int n = 0;
  for (MapPoint* mp : mps_)
    if (mp && !mp->isBad() && (min_obs <= 0 || mp->numObs() >= min_obs)) ++n;
  return n;
}

void KeyFrame::addConnection(KeyFrame* kf, int w) {
  auto it = conn_.find(kf);
  if (it != conn_.end() && it->second == w) return;
  conn_[kf] = w;
  updateBestCovisibles();
}

void KeyFrame::eraseConnection(KeyFrame* kf) {
  if (conn_.erase(kf)) updateBestCovisibles();
}

void KeyFrame::updateBestCovisibles() {
  std::vector<std::pair<int, KeyFrame*>> v;
  v.reserve(conn_.size());
  for (auto& [kf, w] : conn_) v.emplace_back(w, kf);
  // Highest weight first; ties by id for reproducibility.
  std::sort(v.begin(), v.end(), [](const auto& a, const auto& b) {
    return a.first != b.first ? a.first > b.first : a.second->id < b.second->id;
  });
  ordered_conn_.clear();
  ordered_w_.clear();
  for (auto& [w, kf] : v) {
    ordered_conn_.push_back(kf);
    ordered_w_.push_back(w);
  }
}

void KeyFrame::updateConnections() {
  std::map<KeyFrame*, int, IdLess<KeyFrame>> counter;
  for (MapPoint* mp : mps_) {
    if (!mp || mp->isBad()) continue;
    for (auto& [kf, idx] : mp->observations())
      if (kf != this && !kf->isBad()) counter[kf]++;
  }
  if (counter.empty()) return;
  // ORB-SLAM: an edge needs >= 15 shared points; if none qualifies keep the best one.
  constexpr int kMinShared = 15;
  int max_w = 0;
  KeyFrame* max_kf = nullptr;
  for (auto& [kf, w] : counter) {
    if (w > max_w) {
      max_w = w;
      max_kf = kf;
    }
  }
  conn_.clear();
  for (auto& [kf, w] : counter) {
    if (w >= kMinShared) {
      conn_[kf] = w;
      kf->addConnection(this, w);
    }
  }
  if (conn_.empty() && max_kf) {
    conn_[max_kf] = max_w;
    max_kf->addConnection(this, max_w);
  }
  updateBestCovisibles();
  if (first_connection_ && !is_origin && !ordered_conn_.empty()) {
    parent_ = ordered_conn_.front();
    parent_->children_.insert(this);
    first_connection_ = false;
  }
}

std::vector<KeyFrame*> KeyFrame::bestCovisibles(size_t n) const {
  if (ordered_conn_.size() <= n) return ordered_conn_;
  return {ordered_conn_.begin(), ordered_conn_.begin() + static_cast<long>(n)};
}

std::vector<KeyFrame*> KeyFrame::covisiblesByWeight(int w) const {
  std::vector<KeyFrame*> out;
  for (size_t i = 0; i < ordered_conn_.size() && ordered_w_[i] >= w; ++i) out.push_back(ordered_conn_[i]);
  return out;
}

std::set<KeyFrame*, IdLess<KeyFrame>> KeyFrame::connectedSet() const {
  std::set<KeyFrame*, IdLess<KeyFrame>> s;
  for (auto& [kf, w] : conn_) s.insert(kf);
  return s;
}

int KeyFrame::weight(KeyFrame* kf) const {
  auto it = conn_.find(kf);
  return it == conn_.end() ? 0 : it->second;
}

void KeyFrame::changeParent(KeyFrame* kf) {
  if (parent_) parent_->children_.erase(this);
  parent_ = kf;
  if (kf) kf->children_.insert(this);
}

void KeyFrame::setErase(Map* map) {
  if (loop_edges_.empty()) not_erase_ = false;
  if (to_be_erased_) setBadFlag(map);
}

bool KeyFrame::isInImage(float u, float v) const {
  const FrameCalibration& c = *feat->calib;
  return u >= c.min_x && u < c.max_x && v >= c.min_y && v < c.max_y;
}

void KeyFrame::setBadFlag(Map* map) {
  if (is_origin || bad_) return;
  if (not_erase_) {
    to_be_erased_ = true;
    return;
  }
  for (auto& [kf, w] : conn_) kf->eraseConnection(this);
  for (size_t i = 0; i < mps_.size(); ++i)
    if (mps_[i]) mps_[i]->eraseObservation(this);
  conn_.clear();
  ordered_conn_.clear();
  ordered_w_.clear();
  // Re-attach the children: repeatedly give the child with the strongest covisibility to any
  // candidate parent (the parent or an already re-attached child) that child as its new parent.
  std::set<KeyFrame*, IdLess<KeyFrame>> candidates;
  if (parent_) candidates.insert(parent_);
  while (!children_.empty()) {
    bool found = false;
    int max_w = -1;
    KeyFrame *best_child = nullptr, *best_parent = nullptr;
    for (KeyFrame* child : children_) {
      if (child->isBad()) continue;
      for (KeyFrame* cand : child->ordered_conn_) {
        if (!candidates.count(cand)) continue;
        const int w = child->weight(cand);
        if (w > max_w) {
          max_w = w;
          best_child = child;
          best_parent = cand;
          found = true;
        }
      }
    }
    if (!found) break;
    best_child->changeParent(best_parent);
    candidates.insert(best_child);
    children_.erase(best_child);
  }
  for (KeyFrame* child : std::set<KeyFrame*, IdLess<KeyFrame>>(children_)) child->changeParent(parent_);
  children_.clear();
  if (parent_) {
    parent_->children_.erase(this);
    T_cam_parent = T_cw_ * parent_->T_world_cam();
  }
  bad_ = true;
  map->eraseKeyFrame(this);
}

// ---------------------------------------------------------------------------------------------- Map
KeyFrame* Map::createKeyFrame(const Frame& frame) {
  kf_storage_.push_back(std::make_unique<KeyFrame>(kf_storage_.size(), frame));
  KeyFrame* kf = kf_storage_.back().get();
  if (keyframes_.empty()) {
    kf->is_origin = true;
    origin_ = kf;
  }
  keyframes_.insert(kf);
  return kf;
}

MapPoint* Map::createMapPoint(const Eigen::Vector3d& p, KeyFrame* ref_kf) {
  mp_storage_.push_back(std::make_unique<MapPoint>(next_mp_id_++, p, ref_kf, this));
  MapPoint* mp = mp_storage_.back().get();
  points_.insert(mp);
  return mp;
}

void Map::clear() {
  for (MapPoint* mp : points_) mp->markBadForReset();
  for (KeyFrame* kf : keyframes_) kf->markBadForReset();
  keyframes_.clear();
  points_.clear();
  origin_ = nullptr;
}

}  // namespace geogs::orb
