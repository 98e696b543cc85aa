// Dense geometric term for frame tracking: projective point-to-plane alignment of the current
// frame's depth image against a reference keyframe's depth image (KinectFusion's ICP, Newcombe et
// al. 2011, with the projective data association of Blais & Levine 1995), added to the feature
// reprojection residuals of the pose-only optimisation (optimizePose).
//
// Residual of a sampled current pixel with back-projected point p (camera frame) and the reference
// pixel it projects to (vertex V, normal N, reference frame):
//     r = N . (T_ref_world T_world_cam(pose) p - V) / sigma(z_ref),  sigma = max(floor, k z^2)
// Correspondences are gated by distance and normal angle and re-associated at every outlier round
// of optimizePose; the Huber kernel is applied as iteratively re-weighted least squares (weights
// fixed within a round, from the residuals at association time).
#pragma once

#include <Eigen/Geometry>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "core/camera.h"

namespace ceres {
class Problem;
}

namespace geogs::orb {

struct DenseDepthOptions {
  /// Weight of one dense residual relative to one feature residual (both in sigma units). 0 = off
  /// (ORB-SLAM3's feature-only pose optimisation). Camera file key Tracking.DenseDepthWeight. Depth
  /// samples are many (~2100 at the default stride) and, on a real sensor, their errors are spatially
  /// correlated (a Kinect's depth error is structured, not white).
  double weight = 0.0;
  /// Sampling stride of the current depth image in pixels (12: 53 x 40 samples at 640 x 480). Its
  /// cost in the pose optimisation (4 rounds x 10 iterations) is ~1.5-3 ms per frame on the 2-core
  /// machine; stride 8 (4800 samples) costs ~5 ms and breaks the 20 ms median budget. Finer sampling
  /// mostly adds correlated, not new, information.
  int stride = 12;
  /// Pixel offset of the central differences that give the normals (2: smooths Kinect's 1-px
  /// quantisation steps while staying inside small surfaces).
  int normal_step = 2;
  /// Depth noise sigma = max(sigma_floor_m, noise_coeff z^2): Kinect v1 axial noise ~0.0015 z^2
  /// (Khoshelham & Elberink 2012); the floor keeps near points (and noise-free synthetic depth) from
  /// getting unbounded weight.
  double noise_coeff = 0.0015;
  double sigma_floor_m = 0.002;
  /// Huber threshold in sigma units (1.345: 95% efficiency under Gaussian noise).
  double huber_delta = 1.345;
  /// Gating of a correspondence: point distance (m) and angle between the normals (degrees).
  /// KinectFusion uses 10 cm / 20 deg for frame-to-model at 30 Hz; our prediction (motion model +
  /// features) is better, so 5 cm suffices and rejects more occlusion boundaries.
  double max_distance_m = 0.05;
  double max_normal_angle_deg = 30.0;
  /// Neighbours whose depth differs by more than this fraction of the centre depth make the normal
  /// invalid (depth discontinuities: the normal would span two surfaces).
  double max_depth_jump_ratio = 0.05;
  double min_depth_m = 0.1;  ///< valid depth range (Kinect v1 returns no depth below ~0.4 m anyway)
  double max_depth_m = 6.0;  ///< beyond ~6 m Kinect depth noise exceeds the gating distance
  /// Minimum correspondences for the term to be used in a round (too few: their plane normals may
  /// not constrain all 6 dof).
  int min_correspondences = 100;
  void Check() const;
};

/// Undistorted unit-depth rays of every pixel of a camera (x/z, y/z), built once per camera.
class RayTable {
 public:
  explicit RayTable(const PinholeIntrinsics& camera);
  const PinholeIntrinsics& camera() const { return camera_; }
  /// Ray of pixel (u, v) (pixel centres at integer coordinates).
  Eigen::Vector2d ray(int u, int v) const {
    const size_t i = static_cast<size_t>(v) * static_cast<size_t>(camera_.width) + static_cast<size_t>(u);
    return {rays_[2 * i], rays_[2 * i + 1]};
  }
  /// Projects a camera-frame point to the nearest pixel (with distortion). False if behind the
  /// camera or outside the image.
  bool project(const Eigen::Vector3d& p, int* u, int* v) const;

 private:
  PinholeIntrinsics camera_;
  std::vector<float> rays_;
};

/// A depth image (metres, CV_32F, 0 = invalid) with its rays: vertices and normals on demand.
class DepthImageModel {
 public:
  /// Copies `depth_m` (the caller's buffer may be reused).
  DepthImageModel(std::shared_ptr<const RayTable> rays, const cv::Mat& depth_m, const DenseDepthOptions& opt);
  const RayTable& rays() const { return *rays_; }
  int width() const { return depth_.cols; }
  int height() const { return depth_.rows; }
  /// Vertex and unit normal (facing the camera) at pixel (u, v); false where depth or the normal's
  /// neighbourhood is invalid.
  bool vertexNormal(int u, int v, Eigen::Vector3d* p, Eigen::Vector3d* n) const;

 private:
  bool vertex(int u, int v, Eigen::Vector3d* p) const;
  std::shared_ptr<const RayTable> rays_;
  cv::Mat depth_;
  DenseDepthOptions opt_;
};

/// The dense term of one pose solve: samples of the current depth, the reference model and its
/// pose (fixed during the solve).
class DenseDepthTerm {
 public:
  DenseDepthTerm(std::shared_ptr<const DepthImageModel> reference, const Eigen::Isometry3d& T_ref_world,
                 const DepthImageModel& current, const DenseDepthOptions& opt);
  /// Projective association at the pose estimate T_cam_world; computes the IRLS weights. Returns
  /// the number of correspondences.
  int associate(const Eigen::Isometry3d& T_cam_world);
  /// Adds the associated residuals as one block on `pose6` ([angle-axis, t] of T_cam_world, see
  /// poseToParams). Does nothing with fewer than opt.min_correspondences correspondences.
  void addToProblem(ceres::Problem* problem, double* pose6) const;
  /// The same residuals as Gauss-Newton terms at T_cam_world, for the left perturbation T' = exp(delta) T
  /// (delta = [omega, rho], T' = [Exp(omega) R, Exp(omega) t + rho]): H += J^T J, g += J^T r. Returns sum r^2;
  /// with H = g = null only the cost. Inactive (adds nothing, returns 0) under the same rule as addToProblem.
  double accumulate(const Eigen::Isometry3d& T_cam_world, Eigen::Matrix<double, 6, 6>* H,
                    Eigen::Matrix<double, 6, 1>* g) const;
  int numSamples() const { return static_cast<int>(samples_.size()); }
  int numCorrespondences() const { return static_cast<int>(corr_.size()); }
  /// RMS point-to-plane distance (m) of the last association.
  double rmsDistance() const { return rms_; }

  struct Correspondence {
    Eigen::Vector3d p;    ///< current point, camera frame
    Eigen::Vector3d n_w;  ///< reference normal, world frame
    double d_w;           ///< plane offset: n_w . X = d_w
    double scale;         ///< sqrt(weight * irls weight) / sigma
  };

 private:
  struct Sample {
    Eigen::Vector3d p, n;  ///< current vertex and normal, camera frame
  };
  std::shared_ptr<const DepthImageModel> ref_;
  Eigen::Isometry3d T_ref_world_, T_world_ref_;
  DenseDepthOptions opt_;
  std::vector<Sample> samples_;
  std::vector<Correspondence> corr_;
  double rms_ = 0;
};

/// Aligns the current depth to the reference by the dense term alone (Levenberg-Marquardt with
/// `rounds` re-associations), from T_cam_world_init. For tests and tools.
Eigen::Isometry3d alignDepth(DenseDepthTerm& term, const Eigen::Isometry3d& T_cam_world_init, int rounds = 8,
                             int iterations = 10);

}  // namespace geogs::orb
