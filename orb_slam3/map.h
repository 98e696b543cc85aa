// The sparse map: map points, keyframes, the covisibility graph (weight = shared map points) and the
// spanning tree (each keyframe's parent = its most covisible older keyframe), as in ORB-SLAM.
// Concurrency: one mutex (Map::mutex) guards every map structure; tracking, local mapping and loop
// closing hold it while they read or modify the map and release it around long solves.
#pragma once

#include <Eigen/Geometry>
#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <set>
#include <vector>

#include "orb_slam3/frame.h"
#include "orb_slam3/vocabulary.h"

namespace geogs::orb {

class Map;

/// Orders by id so that every iteration over the map is reproducible (pointer order is not).
template <class T>
struct IdLess {
  bool operator()(const T* a, const T* b) const { return a->id < b->id; }
};

class MapPoint {
 public:
  /// `map` may be null for temporary (visual-odometry) points that never enter the map.
  MapPoint(uint64_t id, const Eigen::Vector3d& point_in_world, KeyFrame* ref_kf, Map* map);

  const uint64_t id;
  uint64_t first_kf_id = 0;
  Eigen::Vector3f color = Eigen::Vector3f::Zero();
  double depth_in_first_kf = 0;

  Eigen::Vector3d pos() const { return pos_; }
  void setPos(const Eigen::Vector3d& p) { pos_ = p; }
  const Eigen::Vector3d& normal() const { return normal_; }
  float minDistance() const { return 0.8f * min_dist_; }  // ORB-SLAM's 0.8 / 1.2 scale-invariance margins
  float maxDistance() const { return 1.2f * max_dist_; }
  const cv::Mat& descriptor() const { return descriptor_; }
  KeyFrame* refKeyFrame() const { return ref_kf_; }

  const std::map<KeyFrame*, size_t, IdLess<KeyFrame>>& observations() const { return obs_; }
  /// ORB-SLAM's count: an observation with depth (stereo) counts 2.
  int numObs() const { return n_obs_; }
  void addObservation(KeyFrame* kf, size_t idx);
  void eraseObservation(KeyFrame* kf);  ///< sets bad when fewer than 2 remain
  bool isInKeyFrame(KeyFrame* kf) const { return obs_.count(kf) > 0; }
  long indexInKeyFrame(KeyFrame* kf) const;

  bool isBad() const { return bad_; }
  void setBad();  ///< removes it from every keyframe
  void replace(MapPoint* other);
  void markBadForReset() { bad_ = true; }
  MapPoint* replaced() const { return replaced_; }

  void setDescriptor(const cv::Mat& d) { descriptor_ = d.clone(); }
  void computeDistinctiveDescriptor();  ///< the observation descriptor with least median distance to the others
  void updateNormalAndDepth();          ///< mean viewing direction and scale-invariance distances
  int predictScale(float dist, const FrameCalibration& calib) const;

  void increaseVisible(int n = 1) { visible_ += n; }
  void increaseFound(int n = 1) { found_ += n; }
  float foundRatio() const { return static_cast<float>(found_) / static_cast<float>(std::max(visible_, 1)); }

  // Tracking scratch (protected by the map mutex; written by tracking only).
  bool track_in_view = false;
  float track_proj_x = 0, track_proj_y = 0, track_proj_xr = 0, track_view_cos = 0;
  int track_scale_level = 0;
  uint64_t track_ref_for_frame = UINT64_MAX, last_frame_seen = UINT64_MAX;
  // Local mapping / loop closing scratch.
  uint64_t ba_local_for_kf = UINT64_MAX, fuse_candidate_for_kf = UINT64_MAX, loop_point_for_kf = UINT64_MAX;
  uint64_t corrected_by_kf = UINT64_MAX;
  KeyFrame* corrected_ref = nullptr;

 private:
  Eigen::Vector3d pos_;
  Eigen::Vector3d normal_ = Eigen::Vector3d::Zero();
  float min_dist_ = 0, max_dist_ = 0;
  cv::Mat descriptor_;
  KeyFrame* ref_kf_;
  Map* map_;
  std::map<KeyFrame*, size_t, IdLess<KeyFrame>> obs_;
  int n_obs_ = 0;
  int visible_ = 1, found_ = 1;
  bool bad_ = false;
  MapPoint* replaced_ = nullptr;
};

class KeyFrame {
 public:
  KeyFrame(uint64_t id, const Frame& frame);

  const uint64_t id;
  const uint64_t frame_id;
  const double timestamp;
  const std::shared_ptr<const Features> feat;
  bool is_origin = false;  ///< first keyframe of the current map: fixed gauge, never culled

  const Eigen::Isometry3d& T_cam_world() const { return T_cw_; }
  Eigen::Isometry3d T_world_cam() const { return T_cw_.inverse(); }
  Eigen::Vector3d cameraCenter() const { return T_cw_.inverse().translation(); }
  void setPose(const Eigen::Isometry3d& T_cam_world) { T_cw_ = T_cam_world; }

  // Map point associations, one slot per keypoint.
  std::vector<MapPoint*>& mapPoints() { return mps_; }
  const std::vector<MapPoint*>& mapPoints() const { return mps_; }
  MapPoint* mapPoint(size_t i) const { return mps_[i]; }
  void addMapPoint(MapPoint* mp, size_t i) { mps_[i] = mp; }
  void eraseMapPointMatch(size_t i) { mps_[i] = nullptr; }
  void eraseMapPointMatch(MapPoint* mp);
  std::set<MapPoint*, IdLess<MapPoint>> mapPointSet() const;
  /// Map points with at least min_obs observations (ORB-SLAM's TrackedMapPoints).
  int trackedMapPoints(int min_obs) const;

  // Covisibility graph.
  void updateConnections();  ///< recomputes the weights from shared map points (>= 15, else the best one)
  void addConnection(KeyFrame* kf, int weight);
  void eraseConnection(KeyFrame* kf);
  std::vector<KeyFrame*> bestCovisibles(size_t n) const;
  std::vector<KeyFrame*> covisiblesByWeight(int w) const;
  /// A copy (ORB-SLAM's GetVectorCovisibleKeyFrames): callers that cull or re-link keyframes while they
  /// iterate change ordered_conn_ underneath, which a reference would not survive.
  std::vector<KeyFrame*> orderedCovisibles() const { return ordered_conn_; }
  std::set<KeyFrame*, IdLess<KeyFrame>> connectedSet() const;
  int weight(KeyFrame* kf) const;

  // Spanning tree and loop edges.
  KeyFrame* parent() const { return parent_; }
  void changeParent(KeyFrame* kf);
  const std::set<KeyFrame*, IdLess<KeyFrame>>& children() const { return children_; }
  void addLoopEdge(KeyFrame* kf) { not_erase_ = true; loop_edges_.insert(kf); }
  const std::set<KeyFrame*, IdLess<KeyFrame>>& loopEdges() const { return loop_edges_; }

  bool isBad() const { return bad_; }
  /// Removes the keyframe from the map: its points lose the observation, covisible keyframes lose the
  /// edge and its children are re-attached to the spanning tree (ORB-SLAM's SetBadFlag). No-op for the
  /// origin keyframe and for keyframes protected by setNotErase.
  void setBadFlag(Map* map);
  void setNotErase() { not_erase_ = true; }
  void setErase(Map* map);
  void markBadForReset() { bad_ = true; }
  bool isInImage(float u, float v) const;

  // Bag of words (once the vocabulary exists).
  BowVector bow;
  bool has_bow = false;

  // Pose relative to the parent, recorded when the keyframe is removed (trajectory of culled keyframes).
  Eigen::Isometry3d T_cam_parent = Eigen::Isometry3d::Identity();

  // Scratch for local mapping / tracking / loop closing (map mutex).
  uint64_t track_ref_for_frame = UINT64_MAX, fuse_target_for_kf = UINT64_MAX;
  uint64_t ba_local_for_kf = UINT64_MAX, ba_fixed_for_kf = UINT64_MAX;
  uint64_t loop_query = UINT64_MAX, reloc_query = UINT64_MAX;
  int loop_words = 0, reloc_words = 0;
  double loop_score = 0, reloc_score = 0;

 private:
  void updateBestCovisibles();
  Eigen::Isometry3d T_cw_ = Eigen::Isometry3d::Identity();
  std::vector<MapPoint*> mps_;
  std::map<KeyFrame*, int, IdLess<KeyFrame>> conn_;
  std::vector<KeyFrame*> ordered_conn_;
  std::vector<int> ordered_w_;
  bool first_connection_ = true;
  KeyFrame* parent_ = nullptr;
  std::set<KeyFrame*, IdLess<KeyFrame>> children_, loop_edges_;
  bool not_erase_ = false, to_be_erased_ = false, bad_ = false;
};

class Map {
 public:
  std::mutex mutex;  ///< guards everything below and every KeyFrame / MapPoint field

  KeyFrame* createKeyFrame(const Frame& frame);
  MapPoint* createMapPoint(const Eigen::Vector3d& point_in_world, KeyFrame* ref_kf);
  void eraseKeyFrame(KeyFrame* kf) { keyframes_.erase(kf); }
  void eraseMapPoint(MapPoint* mp) { points_.erase(mp); }

  std::vector<KeyFrame*> keyFrames() const { return {keyframes_.begin(), keyframes_.end()}; }
  std::vector<MapPoint*> mapPoints() const { return {points_.begin(), points_.end()}; }
  size_t numKeyFrames() const { return keyframes_.size(); }
  /// Keyframes ever created in this map (the next keyframe's id).
  size_t numKeyFramesCreated() const { return kf_storage_.size(); }
  size_t numMapPoints() const { return points_.size(); }
  /// Every keyframe ever created (also removed ones, for trajectory output), by id.
  const std::vector<std::unique_ptr<KeyFrame>>& allKeyFramesEver() const { return kf_storage_; }
  KeyFrame* origin() const { return origin_; }
  /// Forgets every keyframe and point (map reset after early tracking loss). Caller holds the mutex.
  /// The objects stay allocated (frames recorded before the reset still point at them) but are
  /// marked bad; ids keep increasing.
  void clear();

  /// Incremented on every loop correction and map reset (tracking re-reads its last frame's pose then).
  std::atomic<int> big_change{0};

 private:
  std::set<KeyFrame*, IdLess<KeyFrame>> keyframes_;
  std::set<MapPoint*, IdLess<MapPoint>> points_;
  std::vector<std::unique_ptr<KeyFrame>> kf_storage_;
  std::vector<std::unique_ptr<MapPoint>> mp_storage_;
  uint64_t next_mp_id_ = 0;
  KeyFrame* origin_ = nullptr;
};

/// Hamming distance of two 32-byte ORB descriptors.
int descriptorDistance(const uchar* a, const uchar* b);
inline int descriptorDistance(const cv::Mat& a, const cv::Mat& b) { return descriptorDistance(a.ptr(), b.ptr()); }

}  // namespace geogs::orb
