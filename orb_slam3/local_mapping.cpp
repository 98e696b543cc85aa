#include "orb_slam3/local_mapping.h"

#include <Eigen/SVD>
#include <chrono>
#include <cmath>
#include <cstdio>

namespace geogs::orb {

LocalMapper::LocalMapper(TrackingContext& context, bool threaded)
    : ctx_(context), threaded_(threaded), loop_closer_(context, &db_) {
  if (threaded_) {
    thread_ = std::thread([this] { run(); });
    if (ctx_.options.loop_closing) loop_thread_ = std::thread([this] { loopRun(); });
  }
}

LocalMapper::~LocalMapper() { finish(); }

void LocalMapper::insert(KeyFrameJob job) {
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    queue_.push_back(std::move(job));
    abort_ba_ = true;
  }
  queue_cv_.notify_one();
}

size_t LocalMapper::queueSize() const {
  std::lock_guard<std::mutex> lock(queue_mutex_);
  return queue_.size();
}

void LocalMapper::processAll() {
  while (true) {
    KeyFrameJob job;
    {
      std::lock_guard<std::mutex> lock(queue_mutex_);
      if (queue_.empty()) break;
      job = std::move(queue_.front());
      queue_.pop_front();
    }
    abort_ba_ = false;
    processJob(job);
    if (ctx_.options.loop_closing) loop_closer_.process(job.kf);
  }
}

void LocalMapper::run() {
  while (true) {
    KeyFrameJob job;
    {
      std::unique_lock<std::mutex> lock(queue_mutex_);
      idle_ = queue_.empty();
      queue_cv_.wait(lock, [&] { return finish_ || !queue_.empty(); });
      if (queue_.empty() && finish_) break;
      idle_ = false;
      job = std::move(queue_.front());
      queue_.pop_front();
      abort_ba_ = false;
    }
    try {
      processJob(job);
    } catch (...) {
      keepThreadError("local mapping");
    }
    if (ctx_.options.loop_closing) {
      {
        std::lock_guard<std::mutex> lock(loop_mutex_);
        loop_queue_.push_back(job.kf);
      }
      loop_cv_.notify_one();
    }
  }
  idle_ = true;
}

void LocalMapper::keepThreadError(const char* thread_name) {
  std::lock_guard<std::mutex> lock(error_mutex_);
  try {
    throw;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "[LocalMapper] %s thread: %s\n", thread_name, e.what());
  } catch (...) {
    std::fprintf(stderr, "[LocalMapper] %s thread: unknown exception\n", thread_name);
  }
  if (!thread_error_) thread_error_ = std::current_exception();
}

void LocalMapper::rethrowThreadError() {
  std::exception_ptr e;
  {
    std::lock_guard<std::mutex> lock(error_mutex_);
    e = thread_error_;
    thread_error_ = nullptr;
  }
  if (!e) e = loop_closer_.takeThreadError();
  if (e) std::rethrow_exception(e);
}

void LocalMapper::loopRun() {
  while (true) {
    KeyFrame* kf = nullptr;
    {
      std::unique_lock<std::mutex> lock(loop_mutex_);
      loop_cv_.wait(lock, [&] { return loop_finish_ || !loop_queue_.empty(); });
      if (loop_queue_.empty() && loop_finish_) break;
      kf = loop_queue_.front();
      loop_queue_.pop_front();
    }
    std::lock_guard<std::mutex> pl(process_mutex_);
    try {
      loop_closer_.process(kf);
    } catch (...) {
      keepThreadError("loop closing");
    }
  }
}

void LocalMapper::finish() {
  if (threaded_) {
    {
      std::lock_guard<std::mutex> lock(queue_mutex_);
      finish_ = true;
    }
    queue_cv_.notify_all();
    if (thread_.joinable()) thread_.join();
    {
      std::lock_guard<std::mutex> lock(loop_mutex_);
      loop_finish_ = true;
    }
    loop_cv_.notify_all();
    if (loop_thread_.joinable()) loop_thread_.join();
  } else {
    processAll();
  }
  loop_closer_.waitGlobalBA();  // the final map includes the last loop's global BA
}

void LocalMapper::reset() {
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    queue_.clear();
    abort_ba_ = true;
  }
  {
    std::lock_guard<std::mutex> lock(loop_mutex_);
    loop_queue_.clear();
  }
  std::lock_guard<std::mutex> pl(process_mutex_);
  std::lock_guard<std::mutex> ml(ctx_.map.mutex);
  recent_points_.clear();
  db_.clear();
  loop_closer_.reset();
}

void LocalMapper::processJob(KeyFrameJob& job) {
  std::lock_guard<std::mutex> pl(process_mutex_);
  const auto t0 = std::chrono::steady_clock::now();
  struct Timer {  // adds the elapsed time to the statistics however we leave
    TrackingContext& ctx;
    std::chrono::steady_clock::time_point t0;
    ~Timer() {
      std::lock_guard<std::mutex> sl(ctx.stats_mutex);
      ctx.stats.local_mapping_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    }
  } timer{ctx_, t0};
  KeyFrame* kf = job.kf;
  Map& map = ctx_.map;
  std::vector<KeyFrame*> vocabulary_keyframes;  // the keyframes to train the vocabulary on, once there are enough
  {
    std::lock_guard<std::mutex> lock(map.mutex);
    if (kf->isBad()) return;
    processNewKeyFrame(kf);
    if (!db_.trained() && static_cast<int>(map.numKeyFrames()) >= ctx_.options.vocabulary_train_keyframes)
      vocabulary_keyframes = map.keyFrames();
    mapPointCulling(kf);
    createNewMapPoints(kf, job.rgb);
  }
  // The place-recognition database, its long part without the map mutex (tracking goes on meanwhile): the
  // vocabulary trained on the first keyframes, or the new keyframe's BoW. Relocalisation and loop detection see
  // the keyframe once it is indexed, before loop closing is handed it.
  if (!vocabulary_keyframes.empty()) {
    VocabularyOptions vo;
    vo.num_words = ctx_.options.vocabulary_words;
    vo.seed = ctx_.options.seed;
    KeyFrameDatabase::Trained trained = KeyFrameDatabase::trainVocabulary(vocabulary_keyframes, vo);
    std::lock_guard<std::mutex> lock(map.mutex);
    db_.install(std::move(trained), vocabulary_keyframes);
  } else if (db_.trained()) {
    BowVector bow = db_.bowOf(kf);
    std::lock_guard<std::mutex> lock(map.mutex);
    if (!kf->isBad()) db_.add(kf, std::move(bow));
  }
  // Publish before the (long) local BA: the mapper gets the keyframe early; BA pose changes follow.
  ctx_.publish_keyframe(kf, job.rgb, job.depth);
  {
    std::lock_guard<std::mutex> lock(map.mutex);
    if (kf->isBad()) return;
    searchInNeighbors(kf);
  }
  bool run_ba;
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    run_ba = queue_.empty() || !threaded_;
  }
  if (run_ba) {
    size_t n_kfs;
    {
      std::lock_guard<std::mutex> lock(map.mutex);
      n_kfs = map.numKeyFrames();
    }
    if (n_kfs > 2) {
      const auto tb = std::chrono::steady_clock::now();
      auto changed = localBundleAdjustment(kf, &map, ctx_.options.optimizer, threaded_ ? &abort_ba_ : nullptr);
      {
        std::lock_guard<std::mutex> sl(ctx_.stats_mutex);
        ctx_.stats.local_ba_runs++;
        ctx_.stats.local_ba_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - tb).count();
      }
      if (!changed.empty()) {
        std::lock_guard<std::mutex> lock(map.mutex);
        ctx_.publish_poses(changed, false);
      }
    }
    std::lock_guard<std::mutex> lock(map.mutex);
    keyFrameCulling(kf);
  }
}

void LocalMapper::processNewKeyFrame(KeyFrame* kf) {
  for (size_t i = 0; i < kf->feat->size(); ++i) {
    MapPoint* mp = kf->mapPoint(i);
    if (!mp) continue;
    if (mp->isBad()) {
      kf->eraseMapPointMatch(i);
      continue;
    }
    if (!mp->isInKeyFrame(kf)) {
      mp->addObservation(kf, i);
      mp->updateNormalAndDepth();
      mp->computeDistinctiveDescriptor();
    } else {
      recent_points_.push_back(mp);  // created by tracking for this keyframe
    }
  }
  kf->updateConnections();
  // (The keyframe database is updated by processJob, partly without the map mutex.)
}

void LocalMapper::mapPointCulling(KeyFrame* kf) {
  // ORB-SLAM3 RGB-D: a recent point must be found in >= 25% of the frames predicted to see it and,
  // two keyframes after its creation, be observed by >= 3 (stereo observations count 2).
  constexpr int kMinObs = 3;
  for (auto it = recent_points_.begin(); it != recent_points_.end();) {
    MapPoint* mp = *it;
    if (mp->isBad()) {
      it = recent_points_.erase(it);
    } else if (mp->foundRatio() < 0.25f) {
      mp->setBad();
      it = recent_points_.erase(it);
    } else if (kf->id >= mp->first_kf_id + 2 && mp->numObs() <= kMinObs) {
      mp->setBad();
      it = recent_points_.erase(it);
    } else if (kf->id >= mp->first_kf_id + 3) {
      it = recent_points_.erase(it);
    } else {
      ++it;
    }
  }
}

namespace {
Eigen::Vector3d triangulate(const Eigen::Vector3d& xn1, const Eigen::Vector3d& xn2, const Eigen::Isometry3d& T1w,
                            const Eigen::Isometry3d& T2w) {
  // Linear (DLT) triangulation: x cross (P X) = 0 for both views, solved by SVD.
  Eigen::Matrix<double, 3, 4> P1 = T1w.matrix().topRows<3>(), P2 = T2w.matrix().topRows<3>();
  Eigen::Matrix4d A;
  A.row(0) = xn1.x() * P1.row(2) - P1.row(0);
  A.row(1) = xn1.y() * P1.row(2) - P1.row(1);
  A.row(2) = xn2.x() * P2.row(2) - P2.row(0);
  A.row(3) = xn2.y() * P2.row(2) - P2.row(1);
  Eigen::JacobiSVD<Eigen::Matrix4d> svd(A, Eigen::ComputeFullV);
  Eigen::Vector4d X = svd.matrixV().col(3);
  if (std::fabs(X(3)) < 1e-12) return Eigen::Vector3d::Constant(std::nan(""));
  return X.head<3>() / X(3);
}

bool reprojectionOk(const Features& f, size_t i, const Eigen::Isometry3d& Tcw, const Eigen::Vector3d& X) {
  const FrameCalibration& c = *f.calib;
  const Eigen::Vector3d Pc = Tcw * X;
  if (Pc.z() <= 0) return false;
  const double u = c.fx() * Pc.x() / Pc.z() + c.cx(), v = c.fy() * Pc.y() / Pc.z() + c.cy();
  const cv::KeyPoint& kp = f.keys_un[i];
  const double s2 = c.level_sigma2[kp.octave];
  const double ex = u - static_cast<double>(kp.pt.x), ey = v - static_cast<double>(kp.pt.y);
  if (f.u_right[i] < 0) return ex * ex + ey * ey <= 5.991 * s2;  // chi2(2) 95%
  const double er = (u - c.bf / Pc.z()) - static_cast<double>(f.u_right[i]);
  return ex * ex + ey * ey + er * er <= 7.8 * s2;  // chi2(3) 95%
}

Eigen::Vector3f colorAt(const ImageRGB8& rgb, const cv::KeyPoint& kp) {
  if (rgb.empty()) return Eigen::Vector3f::Constant(0.5f);
  const int x = std::clamp(static_cast<int>(std::lround(kp.pt.x)), 0, rgb.width() - 1);
  const int y = std::clamp(static_cast<int>(std::lround(kp.pt.y)), 0, rgb.height() - 1);
  return Eigen::Vector3f(rgb.at(x, y, 0), rgb.at(x, y, 1), rgb.at(x, y, 2)) / 255.0f;
}
}  // namespace

void LocalMapper::createNewMapPoints(KeyFrame* kf, const ImageRGB8& rgb) {
  const TrackerOptions& o = ctx_.options;
  Map& map = ctx_.map;
  const Features& f1 = *kf->feat;
  const FrameCalibration& c = *f1.calib;
  const double baseline = c.bf / c.fx();
  const float ratio_factor = 1.5f * (c.scale_factors.size() > 1 ? c.scale_factors[1] : 1.2f);
  const Eigen::Isometry3d T1w = kf->T_cam_world();
  const Eigen::Vector3d O1 = kf->cameraCenter();
  const Eigen::Matrix3d R_w1 = T1w.rotation().transpose();
  for (KeyFrame* kf2 : kf->bestCovisibles(static_cast<size_t>(o.covisible_for_triangulation))) {
    if (kf2->isBad()) continue;
    const Eigen::Vector3d O2 = kf2->cameraCenter();
    if ((O2 - O1).norm() < baseline) continue;  // RGB-D: below the virtual baseline depth is better
    const Features& f2 = *kf2->feat;
    const Eigen::Isometry3d T2w = kf2->T_cam_world();
    const Eigen::Matrix3d R_w2 = T2w.rotation().transpose();
    for (auto& [i1, i2] : ctx_.matcher.searchForTriangulation(kf, kf2)) {
      const cv::KeyPoint& k1 = f1.keys_un[i1];
      const cv::KeyPoint& k2 = f2.keys_un[i2];
      const bool stereo1 = f1.depth[i1] > 0, stereo2 = f2.depth[i2] > 0;
      const Eigen::Vector3d xn1((static_cast<double>(k1.pt.x) - c.cx()) / c.fx(), (static_cast<double>(k1.pt.y) - c.cy()) / c.fy(), 1.0);
      const Eigen::Vector3d xn2((static_cast<double>(k2.pt.x) - c.cx()) / c.fx(), (static_cast<double>(k2.pt.y) - c.cy()) / c.fy(), 1.0);
      const Eigen::Vector3d ray1 = R_w1 * xn1, ray2 = R_w2 * xn2;
      const double cos_rays = ray1.dot(ray2) / (ray1.norm() * ray2.norm());
      // Parallax the virtual stereo pair would give: 2 atan(b/2 / d).
      const double cos_st1 = stereo1 ? std::cos(2 * std::atan2(baseline / 2, f1.depth[i1])) : 2.0;
      const double cos_st2 = stereo2 ? std::cos(2 * std::atan2(baseline / 2, f2.depth[i2])) : 2.0;
      const double cos_st = std::min(cos_st1, cos_st2);
      Eigen::Vector3d X;
      if (cos_rays < cos_st && cos_rays > 0 && (stereo1 || stereo2 || cos_rays < 0.9998)) {
        X = triangulate(xn1, xn2, T1w, T2w);
        if (!X.allFinite()) continue;
      } else if (stereo1 && cos_st1 < cos_st2) {
        X = kf->T_world_cam() * f1.unproject(i1);
      } else if (stereo2 && cos_st2 < cos_st1) {
        X = kf2->T_world_cam() * f2.unproject(i2);
      } else {
        continue;  // no parallax and no depth
      }
      if (!reprojectionOk(f1, i1, T1w, X) || !reprojectionOk(f2, i2, T2w, X)) continue;
      // Scale consistency: the distance ratio must agree with the octave ratio.
      const double d1 = (X - O1).norm(), d2 = (X - O2).norm();
      if (d1 == 0 || d2 == 0) continue;
      const double ratio_dist = d2 / d1;
      const double ratio_octave = c.scale_factors[k1.octave] / c.scale_factors[k2.octave];
      if (ratio_dist * static_cast<double>(ratio_factor) < ratio_octave || ratio_dist > ratio_octave * static_cast<double>(ratio_factor)) continue;
      MapPoint* mp = map.createMapPoint(X, kf);
      mp->addObservation(kf, i1);
      mp->addObservation(kf2, i2);
      kf->addMapPoint(mp, i1);
      kf2->addMapPoint(mp, i2);
      mp->computeDistinctiveDescriptor();
      mp->updateNormalAndDepth();
      mp->color = colorAt(rgb, f1.keys[i1]);
      mp->depth_in_first_kf = (T1w * X).z();
      recent_points_.push_back(mp);
    }
  }
}

void LocalMapper::searchInNeighbors(KeyFrame* kf) {
  std::vector<KeyFrame*> targets;
  for (KeyFrame* n : kf->bestCovisibles(10)) {
    if (n->isBad() || n->fuse_target_for_kf == kf->id) continue;
    n->fuse_target_for_kf = kf->id;
    targets.push_back(n);
  }
  const size_t first = targets.size();
  for (size_t t = 0; t < first; ++t)
    for (KeyFrame* n2 : targets[t]->bestCovisibles(5)) {
      if (n2->isBad() || n2->fuse_target_for_kf == kf->id || n2 == kf) continue;
      n2->fuse_target_for_kf = kf->id;
      targets.push_back(n2);
    }
  const Matcher& matcher = ctx_.matcher;
  Map& map = ctx_.map;
  std::vector<MapPoint*> own;
  for (MapPoint* mp : kf->mapPoints())
    if (mp && !mp->isBad()) own.push_back(mp);
  for (KeyFrame* t : targets) matcher.fuse(t, own, 3, &map);
  std::vector<MapPoint*> cand;
  for (KeyFrame* t : targets)
    for (MapPoint* mp : t->mapPoints()) {
      if (!mp || mp->isBad() || mp->fuse_candidate_for_kf == kf->id) continue;
      mp->fuse_candidate_for_kf = kf->id;
      cand.push_back(mp);
    }
  matcher.fuse(kf, cand, 3, &map);
  for (MapPoint* mp : kf->mapPoints())
    if (mp && !mp->isBad()) {
      mp->computeDistinctiveDescriptor();
      mp->updateNormalAndDepth();
    }
  kf->updateConnections();
}

void LocalMapper::keyFrameCulling(KeyFrame* kf) {
  // A keyframe is redundant when >= 90% of its close points are seen by >= 3 other keyframes at the
  // same or a finer scale (ORB-SLAM3, RGB-D: only points closer than ThDepth count).
  constexpr double kRedundant = 0.9;
  constexpr int kObsThreshold = 3;
  Map& map = ctx_.map;
  const double th_depth = kf->feat->calib->th_depth;
  for (KeyFrame* k : kf->orderedCovisibles()) {
    if (k->isBad() || k->is_origin || k == kf) continue;
    int n_mps = 0, n_redundant = 0;
    const Features& f = *k->feat;
    for (size_t i = 0; i < f.size(); ++i) {
      MapPoint* mp = k->mapPoint(i);
      if (!mp || mp->isBad()) continue;
      if (static_cast<double>(f.depth[i]) > th_depth || f.depth[i] < 0) continue;
      ++n_mps;
      if (mp->numObs() <= kObsThreshold) continue;
      const int level = f.keys_un[i].octave;
      int n_obs = 0;
      for (auto& [ok, idx] : mp->observations()) {
        if (ok == k || ok->isBad()) continue;
        if (ok->feat->keys_un[idx].octave <= level + 1 && ++n_obs >= kObsThreshold) break;
      }
      if (n_obs >= kObsThreshold) ++n_redundant;
    }
    if (n_mps > 0 && n_redundant > kRedundant * n_mps) {
      k->setBadFlag(&map);
      if (k->isBad()) {
        std::lock_guard<std::mutex> sl(ctx_.stats_mutex);
        ctx_.stats.keyframes_culled++;
      }
    }
  }
}

}  // namespace geogs::orb
