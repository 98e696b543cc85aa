// RGB-D frames (ORB-SLAM3's Frame for the RGB-D sensor): ORB features, explicit keypoint undistortion,
// the depth at each keypoint, its virtual right coordinate u_r = u - bf / d, the close/far split
// (ThDepth) and a grid over the undistorted image for fast area queries.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "core/camera.h"
#include "core/image.h"
#include "orb_slam3/orb_extractor.h"
#include "orb_slam3/rolling_shutter.h"

namespace geogs::orb {

class MapPoint;
class KeyFrame;

/// Calibration shared by frames: undistorted pinhole, virtual baseline and the undistorted image bounds.
struct FrameCalibration {
  PinholeIntrinsics camera;  ///< with the original distortion
  double bf = 0;             ///< baseline * fx
  double th_depth = 0;       ///< close/far threshold (m)
  float min_x = 0, max_x = 0, min_y = 0, max_y = 0;  ///< bounds of the undistorted image
  float grid_inv_w = 0, grid_inv_h = 0;              ///< cells per pixel
  std::vector<float> scale_factors, level_sigma2, inv_level_sigma2;
  float log_scale_factor = 0;
  int n_levels = 8;
  /// Rolling-shutter readout time, first to last row (s); 0 = global shutter (see rolling_shutter.h).
  double readout_seconds = 0;
  double fx() const { return camera.fx; }
  double fy() const { return camera.fy; }
  double cx() const { return camera.cx; }
  double cy() const { return camera.cy; }
  /// Computes the undistorted bounds (by undistorting the image corners) and the grid factors.
  static std::shared_ptr<FrameCalibration> create(const PinholeIntrinsics& camera, double bf, double th_depth,
                                                  const OrbExtractor& extractor);
  /// Undistorts pixel positions with OpenCV's iterative model (k1 k2 p1 p2 k3).
  std::vector<cv::Point2f> undistort(const std::vector<cv::Point2f>& pts) const;
};

/// The feature part of a frame, shared (immutable) with the keyframe made from it.
struct Features {
  static constexpr int kGridCols = 64, kGridRows = 48;
  std::shared_ptr<const FrameCalibration> calib;
  std::vector<cv::KeyPoint> keys;     ///< as detected (distorted)
  std::vector<cv::KeyPoint> keys_un;  ///< undistorted (and rolling-shutter compensated when the frame was)
  std::vector<float> depth;           ///< metres, <= 0 when unknown (at the middle row's time, see keys_un)
  std::vector<float> depth_measured;  ///< as read from the depth map (before rolling-shutter compensation)
  std::vector<float> u_right;         ///< virtual right coordinate, < 0 when unknown
  cv::Mat descriptors;                ///< N x 32, CV_8U
  /// Keypoint indices by grid cell, in increasing order within a cell: cell (col, row) holds
  /// grid_items[grid_start[c] .. grid_start[c + 1]) with c = col * kGridRows + row (one allocation per frame
  /// instead of one vector per cell).
  std::vector<uint32_t> grid_start;
  std::vector<uint32_t> grid_items;

  size_t size() const { return keys_un.size(); }
  /// Keypoints whose undistorted position lies within r of (x, y) (square window), optionally
  /// restricted to octaves [min_level, max_level] (negative = no bound).
  std::vector<size_t> featuresInArea(float x, float y, float r, int min_level = -1, int max_level = -1) const;
  /// The same into `out` (cleared first): the matchers' per-point loops reuse one buffer instead of
  /// allocating a vector per map point.
  void featuresInArea(float x, float y, float r, int min_level, int max_level, std::vector<size_t>* out) const;
  /// Back-projects keypoint i with its depth into the camera frame (requires depth[i] > 0).
  Eigen::Vector3d unproject(size_t i) const;
  bool posInGrid(const cv::KeyPoint& kp, int* gx, int* gy) const;
};

class Frame {
 public:
  Frame() = default;
  /// A frame from the ORB features extracted from its image (OrbExtractor::extract, on any thread): looks up
  /// depth (metres) at each keypoint. With calib->readout_seconds > 0 and a `motion` (the camera's twist
  /// during this frame, e.g. the motion model's), the undistorted keypoints and their depths are moved to the
  /// middle row's capture time (compensateRollingShutter); without a motion the frame is taken as
  /// global-shutter.
  Frame(uint64_t id, double timestamp, std::vector<cv::KeyPoint> keys, cv::Mat descriptors, const cv::Mat& depth_m,
        std::shared_ptr<const FrameCalibration> calib, const CameraTwist* motion = nullptr);

  /// Builds a frame from given (distorted) keypoints, descriptors and a per-keypoint depth (m, <= 0 =
  /// none): undistortion, virtual right coordinate and grid as for extracted features (tests, tools).
  static Frame fromKeypoints(uint64_t id, double timestamp, std::vector<cv::KeyPoint> keys, cv::Mat descriptors,
                             const std::vector<float>& depth, std::shared_ptr<const FrameCalibration> calib,
                             const CameraTwist* motion = nullptr);

  /// Rebuilds the features' undistorted positions and depths with a new rolling-shutter motion estimate
  /// (keypoint indices, descriptors and matches stay valid). No-op for a global-shutter calibration.
  void compensateRollingShutter(const CameraTwist& motion);

  uint64_t id = 0;
  double timestamp = 0;
  std::shared_ptr<const Features> feat;
  std::vector<MapPoint*> map_points;
  std::vector<bool> outlier;
  Eigen::Isometry3d T_cam_world = Eigen::Isometry3d::Identity();
  bool has_pose = false;
  KeyFrame* ref_kf = nullptr;

  size_t size() const { return feat ? feat->size() : 0; }
  Eigen::Vector3d cameraCenter() const { return T_cam_world.inverse().translation(); }
  /// ORB-SLAM's isInFrustum: projects `mp`, checks image bounds, depth range and viewing angle
  /// (cos > view_cos_limit), and fills the map point's track_* fields. Returns false if not visible.
  bool isInFrustum(MapPoint* mp, float view_cos_limit) const;
};

}  // namespace geogs::orb
