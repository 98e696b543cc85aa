// Descriptor matching (ORB-SLAM's ORBmatcher): guided search by projection, brute-force matching with
// Lowe's ratio test (our replacement for DBoW2's SearchByBoW), epipolar search for triangulation and
// map point fusion. Every search rejects matches whose orientation change disagrees with the three
// dominant ones (rotation histogram of 30 bins).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <set>
#include <utility>
#include <vector>

#include "orb_slam3/frame.h"
#include "orb_slam3/map.h"

namespace geogs::orb {

struct MatcherOptions {
  int th_high = 100;        ///< max Hamming distance for a match (of 256 bits)
  int th_low = 50;          ///< stricter threshold for fusion / triangulation
  float nn_ratio = 0.8f;    ///< best / second-best distance ratio
  bool check_orientation = true;
  void Check() const;
};

class Matcher {
 public:
  explicit Matcher(const MatcherOptions& options = {}) : opt_(options) { opt_.Check(); }

  /// Local-map search: points with track_in_view set are matched in a window of th * r(view angle) * s^level.
  int searchByProjection(Frame& frame, const std::vector<MapPoint*>& points, float th) const;
  /// Motion-model search: the previous frame's points projected with frame.T_cam_world.
  int searchByProjection(Frame& frame, const Frame& last, float th) const;
  /// Relocalisation: points of `kf` not in `already`, projected with frame.T_cam_world.
  int searchByProjection(Frame& frame, KeyFrame* kf, const std::set<MapPoint*, IdLess<MapPoint>>& already, float th,
                         int max_dist) const;
  /// Loop: `points` projected into kf with T_cam_world; fills matched[i] for kf's keypoints.
  int searchByProjection(KeyFrame* kf, const Eigen::Isometry3d& T_cam_world, const std::vector<MapPoint*>& points,
                         std::vector<MapPoint*>* matched, float th) const;
  /// Brute force between two feature sets with the ratio test (cross-checked) and orientation check.
  /// Only indices with mask_a[i] / mask_b[j] true are considered (empty mask = all).
  std::vector<std::pair<size_t, size_t>> matchBruteForce(const Features& a, const Features& b,
                                                         const std::vector<bool>& mask_a,
                                                         const std::vector<bool>& mask_b, float ratio) const;
  /// Unmatched keypoint pairs of kf1 / kf2 consistent with the epipolar geometry (Sampson-like distance
  /// to the epipolar line below 3.84 sigma^2, the 95% chi2 bound for 1 dof).
  std::vector<std::pair<size_t, size_t>> searchForTriangulation(KeyFrame* kf1, KeyFrame* kf2) const;
  /// Projects `points` into kf and fuses them with its observations (keeps the better observed point).
  int fuse(KeyFrame* kf, const std::vector<MapPoint*>& points, float th, Map* map) const;
  /// Fuse with an explicit pose (loop correction); replaced[i] receives kf's point that should be replaced.
  int fuse(KeyFrame* kf, const Eigen::Isometry3d& T_cam_world, const std::vector<MapPoint*>& points, float th,
           std::vector<MapPoint*>* replace_point) const;

  const MatcherOptions& options() const { return opt_; }
  static float radiusByViewingCos(float view_cos) { return view_cos > 0.998f ? 2.5f : 4.0f; }

 private:
  MatcherOptions opt_;
};

}  // namespace geogs::orb
