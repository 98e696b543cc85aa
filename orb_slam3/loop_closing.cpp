#include "orb_slam3/loop_closing.h"

#include <chrono>

#include <Eigen/Geometry>
#include <algorithm>
#include <map>


namespace geogs::orb {

// ---------------------------------------------------------------------------------------------- database
KeyFrameDatabase::Trained KeyFrameDatabase::trainVocabulary(const std::vector<KeyFrame*>& kfs,
                                                             const VocabularyOptions& options) {
  int rows = 0;
  for (KeyFrame* kf : kfs) rows += kf->feat->descriptors.rows;
  cv::Mat all(rows, 32, CV_8U);
  std::vector<int> image_of_row;
  image_of_row.reserve(static_cast<size_t>(rows));
  int r = 0;
  for (KeyFrame* kf : kfs) {
    const cv::Mat& d = kf->feat->descriptors;
    d.copyTo(all.rowRange(r, r + d.rows));
    r += d.rows;
    image_of_row.insert(image_of_row.end(), static_cast<size_t>(d.rows), static_cast<int>(kf->id));
  }
  VocabularyOptions o = options;
  // Keep ~8 training descriptors per word so that every word is well populated.
  o.num_words = std::max(2, std::min(options.num_words, rows / 8));
  Trained t;
  t.vocab.train(all, image_of_row, o);
  t.bows.reserve(kfs.size());
  for (KeyFrame* kf : kfs) t.bows.push_back(t.vocab.transform(kf->feat->descriptors));
  return t;
}

void KeyFrameDatabase::install(Trained trained, const std::vector<KeyFrame*>& kfs) {
  vocab_ = std::move(trained.vocab);
  inverted_.assign(static_cast<size_t>(vocab_.numWords()), {});
  for (size_t i = 0; i < kfs.size(); ++i) {
    kfs[i]->has_bow = false;
    add(kfs[i], std::move(trained.bows[i]));
  }
}

void KeyFrameDatabase::add(KeyFrame* kf, BowVector bow) {
  if (!trained()) return;
  if (!kf->has_bow) {
    kf->bow = std::move(bow);
    kf->has_bow = true;
  }
  for (auto& [w, v] : kf->bow) inverted_[static_cast<size_t>(w)].push_back(kf);
}

void KeyFrameDatabase::clear() {
  vocab_ = Vocabulary();
  inverted_.clear();
}

std::vector<KeyFrame*> KeyFrameDatabase::detectLoopCandidates(KeyFrame* kf, double min_score,
                                                              uint64_t min_id_gap) const {
  if (!trained() || !kf->has_bow) return {};
  const auto connected = kf->connectedSet();
  std::vector<KeyFrame*> sharing;
  for (auto& [w, v] : kf->bow)
    for (KeyFrame* ki : inverted_[static_cast<size_t>(w)]) {
      if (ki->isBad() || ki == kf || connected.count(ki)) continue;
      if (ki->id + min_id_gap > kf->id) continue;  // recent keyframes: odometry, not a loop
      if (ki->loop_query != kf->id) {
        ki->loop_query = kf->id;
        ki->loop_words = 0;
        sharing.push_back(ki);
      }
      ki->loop_words++;
    }
  if (sharing.empty()) return {};
  int max_common = 0;
  for (KeyFrame* ki : sharing) max_common = std::max(max_common, ki->loop_words);
  // Only keyframes sharing at least 80% of the best word count are scored (ORB-SLAM2).
  const int min_common = static_cast<int>(0.8f * static_cast<float>(max_common));
  std::vector<KeyFrame*> scored;
  for (KeyFrame* ki : sharing) {
    ki->loop_score = 0;
    if (ki->loop_words <= min_common) continue;
    ki->loop_score = Vocabulary::score(kf->bow, ki->bow);
    if (ki->loop_score >= min_score) scored.push_back(ki);
  }
  double best_acc = 0;
  std::vector<std::pair<double, KeyFrame*>> acc;
  for (KeyFrame* ki : scored) {
    double s = ki->loop_score, best = ki->loop_score;
    KeyFrame* best_kf = ki;
    for (KeyFrame* n : ki->bestCovisibles(10)) {
      if (n->loop_query == kf->id && n->loop_words > min_common && n->loop_score > 0) {
        s += n->loop_score;
        if (n->loop_score > best) {
          best = n->loop_score;
          best_kf = n;
        }
      }
    }
    acc.emplace_back(s, best_kf);
    best_acc = std::max(best_acc, s);
  }
  std::vector<KeyFrame*> out;
  std::set<KeyFrame*, IdLess<KeyFrame>> added;
  for (auto& [s, k] : acc)
    if (s > 0.75 * best_acc && added.insert(k).second) out.push_back(k);
  return out;
}

std::vector<KeyFrame*> KeyFrameDatabase::detectRelocalizationCandidates(const BowVector& bow,
                                                                        uint64_t query_id) const {
  if (!trained()) return {};
  std::vector<KeyFrame*> sharing;
  for (auto& [w, v] : bow)
    for (KeyFrame* ki : inverted_[static_cast<size_t>(w)]) {
      if (ki->isBad()) continue;
      if (ki->reloc_query != query_id) {
        ki->reloc_query = query_id;
        ki->reloc_words = 0;
        sharing.push_back(ki);
      }
      ki->reloc_words++;
    }
  if (sharing.empty()) return {};
  int max_common = 0;
  for (KeyFrame* ki : sharing) max_common = std::max(max_common, ki->reloc_words);
  const int min_common = static_cast<int>(0.8f * static_cast<float>(max_common));
  std::vector<KeyFrame*> scored;
  for (KeyFrame* ki : sharing) {
    ki->reloc_score = 0;
    if (ki->reloc_words <= min_common) continue;
    ki->reloc_score = Vocabulary::score(bow, ki->bow);
    scored.push_back(ki);
  }
  double best_acc = 0;
  std::vector<std::pair<double, KeyFrame*>> acc;
  for (KeyFrame* ki : scored) {
    double s = ki->reloc_score, best = ki->reloc_score;
    KeyFrame* best_kf = ki;
    for (KeyFrame* n : ki->bestCovisibles(10)) {
      if (n->reloc_query != query_id || n->reloc_score <= 0) continue;
      s += n->reloc_score;
      if (n->reloc_score > best) {
        best = n->reloc_score;
        best_kf = n;
      }
    }
    acc.emplace_back(s, best_kf);
    best_acc = std::max(best_acc, s);
  }
  std::sort(acc.begin(), acc.end(), [](const auto& a, const auto& b) {
    return a.first != b.first ? a.first > b.first : a.second->id < b.second->id;
  });
  std::vector<KeyFrame*> out;
  std::set<KeyFrame*, IdLess<KeyFrame>> added;
  for (auto& [s, k] : acc)
    if (s > 0.75 * best_acc && added.insert(k).second) out.push_back(k);
  return out;
}

// ---------------------------------------------------------------------------------------------- SE(3) RANSAC
Se3RansacResult se3Ransac(const std::vector<Eigen::Vector3d>& p1, const std::vector<Eigen::Vector3d>& p2,
                          const std::vector<cv::Point2f>& uv1, const std::vector<cv::Point2f>& uv2,
                          const std::vector<float>& sigma2_1, const std::vector<float>& sigma2_2,
                          const FrameCalibration& c, int iterations, int min_inliers, std::mt19937_64* rng) {
  Se3RansacResult best;
  const size_t n = p1.size();
  if (n < 3 || static_cast<int>(n) < min_inliers) return best;
  constexpr double kChi2 = 9.210;  // chi2(2 dof) 99%
  auto project = [&](const Eigen::Vector3d& P, double* u, double* v) {
    if (P.z() <= 0) return false;
    *u = c.fx() * P.x() / P.z() + c.cx();
    *v = c.fy() * P.y() / P.z() + c.cy();
    return true;
  };
  auto countInliers = [&](const Eigen::Isometry3d& T12, std::vector<bool>* inl) {
    const Eigen::Isometry3d T21 = T12.inverse();
    int count = 0;
    inl->assign(n, false);
    for (size_t i = 0; i < n; ++i) {
      double u, v;
      if (!project(T12 * p2[i], &u, &v)) continue;
      const double e1 = (u - static_cast<double>(uv1[i].x)) * (u - static_cast<double>(uv1[i].x)) + (v - static_cast<double>(uv1[i].y)) * (v - static_cast<double>(uv1[i].y));
      if (e1 > kChi2 * static_cast<double>(sigma2_1[i])) continue;
      if (!project(T21 * p1[i], &u, &v)) continue;
      const double e2 = (u - static_cast<double>(uv2[i].x)) * (u - static_cast<double>(uv2[i].x)) + (v - static_cast<double>(uv2[i].y)) * (v - static_cast<double>(uv2[i].y));
      if (e2 > kChi2 * static_cast<double>(sigma2_2[i])) continue;
      (*inl)[i] = true;
      ++count;
    }
    return count;
  };
  auto fit = [&](const std::vector<size_t>& idx) {
    Eigen::Matrix3Xd A(3, idx.size()), B(3, idx.size());
    for (size_t k = 0; k < idx.size(); ++k) {
      A.col(static_cast<long>(k)) = p2[idx[k]];
      B.col(static_cast<long>(k)) = p1[idx[k]];
    }
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.matrix() = Eigen::umeyama(A, B, false);
    return T;
  };
  std::uniform_int_distribution<size_t> pick(0, n - 1);
  std::vector<bool> inl;
  for (int it = 0; it < iterations; ++it) {
    size_t a = pick(*rng), b = pick(*rng), d = pick(*rng);
    if (a == b || a == d || b == d) continue;
    // Degenerate (nearly collinear) samples give an ill-defined rotation.
    if ((p2[b] - p2[a]).cross(p2[d] - p2[a]).norm() < 1e-6) continue;
    const Eigen::Isometry3d T = fit({a, b, d});
    const int cnt = countInliers(T, &inl);
    if (cnt > best.num_inliers) {
      best.num_inliers = cnt;
      best.T_1_2 = T;
      best.inlier = inl;
    }
  }
  if (best.num_inliers < std::max(3, min_inliers)) {
    best.ok = false;
    return best;
  }
  // Refit on all inliers (twice: the inlier set may grow).
  for (int r = 0; r < 2; ++r) {
    std::vector<size_t> idx;
    for (size_t i = 0; i < n; ++i)
      if (best.inlier[i]) idx.push_back(i);
    const Eigen::Isometry3d T = fit(idx);
    const int cnt = countInliers(T, &inl);
    if (cnt < best.num_inliers) break;
    best.T_1_2 = T;
    best.inlier = inl;
    best.num_inliers = cnt;
  }
  best.ok = best.num_inliers >= min_inliers;
  return best;
}

// ---------------------------------------------------------------------------------------------- loop closer
LoopCloser::LoopCloser(TrackingContext& context, KeyFrameDatabase* db)
    : ctx_(context), db_(db), rng_(context.options.seed) {}

void LoopCloser::reset() {
  abort_gba_ = true;  // the map is being cleared: a running global BA must not merge
  consistent_groups_.clear();
  enough_consistent_.clear();
  last_loop_kf_id_ = 0;
  matched_kf_ = nullptr;
}

bool LoopCloser::process(KeyFrame* kf) {
  {
    std::unique_lock<std::mutex> lock(ctx_.map.mutex);
    if (kf->isBad()) return false;
    if (!detectLoop(kf)) return false;
    if (!computeSE3(kf)) {
      std::lock_guard<std::mutex> sl(ctx_.stats_mutex);
      ctx_.stats.loop_rejected_geometry++;
      return false;
    }
    abort_gba_ = true;  // a global BA of the previous loop is now stale (ORB-SLAM: mbStopGBA)
    correctLoop(kf);
  }
  if (!ctx_.options.global_ba_after_loop) return true;
  if (gba_thread_.joinable()) gba_thread_.join();  // aborted above; its merge sees the new epoch
  abort_gba_ = false;
  const bool threaded = ctx_.options.local_mapping_thread && !ctx_.options.deterministic;
  if (threaded)
    gba_thread_ = std::thread([this] {
      // An exception must not escape a std::thread (terminate): keep it for Tracker::shutdown().
      try {
        runGlobalBA();
      } catch (...) {
        std::lock_guard<std::mutex> lock(gba_error_mutex_);
        if (!gba_error_) gba_error_ = std::current_exception();
      }
    });
  else runGlobalBA();
  return true;
}

LoopCloser::~LoopCloser() {
  abort_gba_ = true;
  if (gba_thread_.joinable()) gba_thread_.join();
}

void LoopCloser::waitGlobalBA() {
  if (gba_thread_.joinable()) gba_thread_.join();
}

std::exception_ptr LoopCloser::takeThreadError() {
  std::lock_guard<std::mutex> lock(gba_error_mutex_);
  std::exception_ptr e = gba_error_;
  gba_error_ = nullptr;
  return e;
}

void LoopCloser::runGlobalBA() {
  Map& map = ctx_.map;
  const auto t0 = std::chrono::steady_clock::now();
  const GlobalBAResult r = globalBundleAdjustment(&map, ctx_.options.optimizer, &abort_gba_);
  std::lock_guard<std::mutex> lock(map.mutex);
  const std::vector<KeyFrame*> changed = (abort_gba_.load()) ? std::vector<KeyFrame*>{}
                                                             : applyGlobalBundleAdjustment(&map, r);
  {
    std::lock_guard<std::mutex> sl(ctx_.stats_mutex);
    if (changed.empty()) ctx_.stats.global_ba_aborted++;
    else ctx_.stats.global_ba_runs++;
    ctx_.stats.global_ba_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  ctx_.publish_poses(changed, true);
}

bool LoopCloser::detectLoop(KeyFrame* kf) {
  const TrackerOptions& o = ctx_.options;
  Map& map = ctx_.map;
  if (!db_->trained() || !kf->has_bow) return false;
  if (static_cast<int>(map.numKeyFrames()) < o.loop_min_keyframe_gap ||
      (last_loop_kf_id_ > 0 && kf->id < last_loop_kf_id_ + static_cast<uint64_t>(o.loop_min_keyframe_gap))) {
    return false;
  }
  // The lowest similarity to a covisible keyframe: a loop candidate must look at least as similar.
  double min_score = 1.0;
  for (KeyFrame* n : kf->orderedCovisibles()) {
    if (n->isBad() || !n->has_bow) continue;
    min_score = std::min(min_score, Vocabulary::score(kf->bow, n->bow));
  }
  std::vector<KeyFrame*> candidates =
      db_->detectLoopCandidates(kf, min_score, static_cast<uint64_t>(o.loop_min_keyframe_gap));
  if (candidates.empty()) {
    consistent_groups_.clear();
    return false;
  }
  {
    std::lock_guard<std::mutex> sl(ctx_.stats_mutex);
    ctx_.stats.loop_candidates++;
  }
  // Temporal consistency: a candidate's covisible group must overlap a group that was consistent
  // for the previous keyframes.
  enough_consistent_.clear();
  std::vector<Group> current_groups;
  std::vector<bool> prev_consistent(consistent_groups_.size(), false);
  for (KeyFrame* cand : candidates) {
    Group g;
    g.kfs = cand->connectedSet();
    g.kfs.insert(cand);
    bool enough = false, consistent_for_some = false;
    for (size_t i = 0; i < consistent_groups_.size(); ++i) {
      bool shared = false;
      for (KeyFrame* k : g.kfs)
        if (consistent_groups_[i].kfs.count(k)) {
          shared = true;
          break;
        }
      if (!shared) continue;
      consistent_for_some = true;
      const int consistency = consistent_groups_[i].consistency + 1;
      if (!prev_consistent[i]) {
        current_groups.push_back({g.kfs, consistency});
        prev_consistent[i] = true;
      }
      if (consistency >= o.loop_consistency && !enough) {
        enough_consistent_.push_back(cand);
        enough = true;
      }
    }
    if (!consistent_for_some) current_groups.push_back({g.kfs, 0});
    if (o.loop_consistency <= 0 && !enough) enough_consistent_.push_back(cand);
  }
  consistent_groups_ = current_groups;
  if (!enough_consistent_.empty()) {
    std::lock_guard<std::mutex> sl(ctx_.stats_mutex);
    ctx_.stats.loop_consistent++;
  }
  return !enough_consistent_.empty();
}

bool LoopCloser::computeSE3(KeyFrame* kf) {
  const TrackerOptions& o = ctx_.options;
  const Matcher& matcher = ctx_.matcher;
  const FrameCalibration& c = *kf->feat->calib;
  std::vector<bool> mask_cur(kf->feat->size());
  for (size_t i = 0; i < mask_cur.size(); ++i) mask_cur[i] = kf->mapPoint(i) && !kf->mapPoint(i)->isBad();
  for (KeyFrame* cand : enough_consistent_) {
    if (cand->isBad()) continue;
    std::vector<bool> mask_c(cand->feat->size());
    for (size_t i = 0; i < mask_c.size(); ++i) mask_c[i] = cand->mapPoint(i) && !cand->mapPoint(i)->isBad();
    auto matches = matcher.matchBruteForce(*kf->feat, *cand->feat, mask_cur, mask_c, 0.75f);
    if (matches.size() < 20) continue;
    std::vector<Eigen::Vector3d> p1, p2;
    std::vector<cv::Point2f> uv1, uv2;
    std::vector<float> s1, s2;
    for (auto& [i, j] : matches) {
      p1.push_back(kf->T_cam_world() * kf->mapPoint(i)->pos());
      p2.push_back(cand->T_cam_world() * cand->mapPoint(j)->pos());
      uv1.push_back(kf->feat->keys_un[i].pt);
      uv2.push_back(cand->feat->keys_un[j].pt);
      s1.push_back(c.level_sigma2[kf->feat->keys_un[i].octave]);
      s2.push_back(c.level_sigma2[cand->feat->keys_un[j].octave]);
    }
    Se3RansacResult r = se3Ransac(p1, p2, uv1, uv2, s1, s2, c, o.loop_ransac_iterations, 20, &rng_);
    if (!r.ok) continue;
    // Guided search: the candidate's covisible neighbourhood projected with the corrected pose.
    const Eigen::Isometry3d T_cw = r.T_1_2 * cand->T_cam_world();
    std::vector<MapPoint*> matched(kf->feat->size(), nullptr);
    for (size_t k = 0; k < matches.size(); ++k)
      if (r.inlier[k]) matched[matches[k].first] = cand->mapPoint(matches[k].second);
    std::vector<MapPoint*> loop_points;
    std::vector<KeyFrame*> group = cand->orderedCovisibles();
    group.push_back(cand);
    for (KeyFrame* g : group) {
      if (g->isBad()) continue;
      for (MapPoint* mp : g->mapPoints()) {
        if (!mp || mp->isBad() || mp->loop_point_for_kf == kf->id) continue;
        mp->loop_point_for_kf = kf->id;
        loop_points.push_back(mp);
      }
    }
    matcher.searchByProjection(kf, T_cw, loop_points, &matched, 10);
    int total = 0;
    for (MapPoint* mp : matched) total += mp != nullptr;
    if (total < o.loop_min_matches) continue;
    // ORB-SLAM3-style geometric confirmation: the corrected pose must also explain the loop points in
    // a covisible keyframe of the current one (moved rigidly with it) - unless the evidence of this
    // keyframe alone is overwhelming (twice the required matches, half the putative matches inliers),
    // as at the last keyframe of a sequence whose neighbours look elsewhere.
    bool confirmed = kf->orderedCovisibles().empty() ||
                     (total >= 2 * o.loop_min_matches && 2 * static_cast<size_t>(r.num_inliers) >= matches.size());
    for (KeyFrame* n : kf->bestCovisibles(2)) {
      if (n->isBad()) continue;
      const Eigen::Isometry3d T_nw = (n->T_cam_world() * kf->T_world_cam()) * T_cw;
      std::vector<MapPoint*> matched_n(n->feat->size(), nullptr);
      const int m = matcher.searchByProjection(n, T_nw, loop_points, &matched_n, 10);
      if (2 * m >= o.loop_min_matches) {
        confirmed = true;
        break;
      }
    }
    if (!confirmed) continue;
    matched_kf_ = cand;
    T_cw_corrected_ = T_cw;
    current_matched_points_ = matched;
    loop_map_points_ = loop_points;
    return true;
  }
  return false;
}

void LoopCloser::correctLoop(KeyFrame* kf) {
  Map& map = ctx_.map;
  const Matcher& matcher = ctx_.matcher;
  map.big_change++;  // local BA in flight discards its result
  kf->updateConnections();
  std::vector<KeyFrame*> connected = kf->orderedCovisibles();
  connected.push_back(kf);
  std::map<KeyFrame*, Eigen::Isometry3d, IdLess<KeyFrame>> corrected, non_corrected;
  const Eigen::Isometry3d T_wc_cur = kf->T_world_cam();
  for (KeyFrame* ki : connected) {
    if (ki->isBad()) continue;
    non_corrected[ki] = ki->T_cam_world();
    // T_i_w' = (T_i_w * T_w_cur) * T_cur_w': the window moves rigidly with the current keyframe.
    corrected[ki] = (ki == kf) ? T_cw_corrected_ : (ki->T_cam_world() * T_wc_cur) * T_cw_corrected_;
  }
  for (auto& [ki, T_new] : corrected) {
    const Eigen::Isometry3d T_old = non_corrected[ki];
    for (MapPoint* mp : ki->mapPoints()) {
      if (!mp || mp->isBad() || mp->corrected_by_kf == kf->id) continue;
      mp->setPos(T_new.inverse() * (T_old * mp->pos()));
      mp->corrected_by_kf = kf->id;
      mp->corrected_ref = ki;
      mp->updateNormalAndDepth();
    }
    ki->setPose(T_new);
  }
  for (auto& [ki, T_new] : corrected) ki->updateConnections();
  // The loop's map points replace the current keyframe's duplicates.
  for (size_t i = 0; i < current_matched_points_.size(); ++i) {
    MapPoint* loop_mp = current_matched_points_[i];
    if (!loop_mp || loop_mp->isBad()) continue;
    MapPoint* cur_mp = kf->mapPoint(i);
    if (cur_mp && !cur_mp->isBad()) {
      if (cur_mp != loop_mp) cur_mp->replace(loop_mp);
    } else {
      kf->addMapPoint(loop_mp, i);
      loop_mp->addObservation(kf, i);
      loop_mp->computeDistinctiveDescriptor();
    }
  }
  // Fuse the loop neighbourhood into every corrected keyframe.
  for (auto& [ki, T_new] : corrected) {
    std::vector<MapPoint*> replace;
    matcher.fuse(ki, T_new, loop_map_points_, 4, &replace);
    for (size_t k = 0; k < replace.size(); ++k)
      if (replace[k] && replace[k] != loop_map_points_[k] && !loop_map_points_[k]->isBad())
        replace[k]->replace(loop_map_points_[k]);
  }
  // New edges created by the fusion (the loop connections).
  std::map<KeyFrame*, std::set<KeyFrame*, IdLess<KeyFrame>>, IdLess<KeyFrame>> loop_connections;
  std::set<KeyFrame*, IdLess<KeyFrame>> window(connected.begin(), connected.end());
  for (auto& [ki, T_new] : corrected) {
    const auto prev = ki->connectedSet();
    ki->updateConnections();
    std::set<KeyFrame*, IdLess<KeyFrame>> added;
    for (KeyFrame* n : ki->connectedSet())
      if (!prev.count(n) && !window.count(n)) added.insert(n);
    if (!added.empty()) loop_connections[ki] = added;
  }
  loop_connections[kf].insert(matched_kf_);
  auto changed = optimizeEssentialGraph(&map, matched_kf_, kf, non_corrected, loop_connections,
                                        ctx_.options.optimizer);
  matched_kf_->addLoopEdge(kf);
  kf->addLoopEdge(matched_kf_);
  last_loop_kf_id_ = kf->id;
  map.big_change++;
  {
    std::lock_guard<std::mutex> sl(ctx_.stats_mutex);
    ctx_.stats.loops_closed++;
    ctx_.stats.loop_pairs.emplace_back(kf->id, matched_kf_->id);
  }
  ctx_.publish_poses(changed, true);
}

}  // namespace geogs::orb
