// Place recognition and loop closing without a prebuilt vocabulary: an online-trained flat vocabulary
// with an inverted index (KeyFrameDatabase) proposes candidates (ORB-SLAM2's scoring: shared words,
// covisibility-accumulated scores, temporal consistency), an SE(3) RANSAC on 3D-3D matches verifies
// them (depth makes the scale observable, so no Sim(3) is needed), and the correction propagates
// over the covisible window, fuses the duplicated points and optimises the essential graph.
#pragma once

#include <Eigen/Geometry>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>
#include <random>
#include <set>
#include <vector>

#include "orb_slam3/map.h"
#include "orb_slam3/matcher.h"
#include "orb_slam3/optimizer.h"
#include "orb_slam3/tracking_context.h"
#include "orb_slam3/vocabulary.h"

namespace geogs::orb {

class KeyFrameDatabase {
 public:
  bool trained() const { return vocab_.trained(); }
  const Vocabulary& vocabulary() const { return vocab_; }
  // Training and indexing come in two halves, so that the long half runs without the map mutex (training on the
  // first keyframes takes ~0.5 s, a BoW transform ~4 ms: under the mutex they stalled tracking for as long). A
  // keyframe's descriptors never change once it exists, so reading them needs no lock.
  /// A vocabulary trained on `kfs`' descriptors, and each keyframe's BoW in it (what install() indexes).
  struct Trained {
    Vocabulary vocab;
    std::vector<BowVector> bows;  ///< one per keyframe, in order
  };
  static Trained trainVocabulary(const std::vector<KeyFrame*>& kfs, const VocabularyOptions& options);
  /// Installs a trained vocabulary and indexes `kfs` (the keyframes it was trained on) with their BoW.
  /// Caller holds the map mutex.
  void install(Trained trained, const std::vector<KeyFrame*>& kfs);
  /// kf's BoW in the current vocabulary, for add(kf, bow) (no lock needed: only this database's owner trains).
  BowVector bowOf(const KeyFrame* kf) const { return vocab_.transform(kf->feat->descriptors); }
  /// Sets kf->bow (if not set yet) to `bow` and indexes kf. Caller holds the map mutex.
  void add(KeyFrame* kf, BowVector bow);
  void clear();
  /// Keyframes not covisible with kf and at least min_id_gap keyframes older that look like it
  /// (score >= min_score), the best of each covisible group.
  std::vector<KeyFrame*> detectLoopCandidates(KeyFrame* kf, double min_score, uint64_t min_id_gap) const;
  /// Keyframes that look like a frame with BoW `bow` (query id = frame id).
  std::vector<KeyFrame*> detectRelocalizationCandidates(const BowVector& bow, uint64_t query_id) const;

 private:
  Vocabulary vocab_;
  std::vector<std::vector<KeyFrame*>> inverted_;
};

/// Result of the SE(3) RANSAC between two keyframes' matched map points.
struct Se3RansacResult {
  bool ok = false;
  Eigen::Isometry3d T_1_2 = Eigen::Isometry3d::Identity();  ///< point_in_cam1 = T_1_2 * point_in_cam2
  std::vector<bool> inlier;
  int num_inliers = 0;
};

/// 3-point SE(3) RANSAC (Horn/Umeyama closed form) over 3D-3D correspondences p1[i] ~ T * p2[i]; a pair is
/// an inlier when it reprojects within chi2(2 dof, 99%) = 9.21 sigma^2 in both images. Refits on inliers.
Se3RansacResult se3Ransac(const std::vector<Eigen::Vector3d>& p1, const std::vector<Eigen::Vector3d>& p2,
                          const std::vector<cv::Point2f>& uv1, const std::vector<cv::Point2f>& uv2,
                          const std::vector<float>& sigma2_1, const std::vector<float>& sigma2_2,
                          const FrameCalibration& calib, int iterations, int min_inliers, std::mt19937_64* rng);

class LoopCloser {
 public:
  LoopCloser(TrackingContext& context, KeyFrameDatabase* db);
  ~LoopCloser();
  /// Processes one keyframe: detects a loop and corrects it, then runs a global BA (ORB-SLAM's
  /// RunGlobalBundleAdjustment): in its own thread when local mapping is threaded (a newer loop
  /// aborts it), synchronously otherwise (deterministic). Returns true if a loop was closed.
  /// Caller must NOT hold the map mutex.
  bool process(KeyFrame* kf);
  /// Aborts a running global BA (map reset); its result is discarded. Caller may hold the map mutex.
  void reset();
  /// Waits for a running global BA to finish and merge (end of a sequence). No map mutex held.
  void waitGlobalBA();
  /// The error that ended the last threaded global BA (e.g. a listener that threw), or null; clears it.
  std::exception_ptr takeThreadError();

 private:
  bool detectLoop(KeyFrame* kf);
  bool computeSE3(KeyFrame* kf);
  void correctLoop(KeyFrame* kf);
  void runGlobalBA();  ///< solve, then merge under the map mutex and publish the pose changes

  TrackingContext& ctx_;
  KeyFrameDatabase* db_;
  std::mt19937_64 rng_;
  uint64_t last_loop_kf_id_ = 0;
  struct Group {
    std::set<KeyFrame*, IdLess<KeyFrame>> kfs;
    int consistency;
  };
  std::vector<Group> consistent_groups_;
  std::vector<KeyFrame*> enough_consistent_;
  KeyFrame* matched_kf_ = nullptr;
  Eigen::Isometry3d T_cw_corrected_ = Eigen::Isometry3d::Identity();
  std::vector<MapPoint*> current_matched_points_;  ///< per keypoint of the current keyframe
  std::vector<MapPoint*> loop_map_points_;
  std::thread gba_thread_;
  std::atomic<bool> abort_gba_{false};
  std::mutex gba_error_mutex_;
  std::exception_ptr gba_error_;  ///< first exception of a threaded global BA (rethrown by Tracker::shutdown)
};

}  // namespace geogs::orb
