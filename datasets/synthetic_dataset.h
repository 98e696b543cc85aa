// Synthetic RGB-D sequences with exact ground truth: a SyntheticRoom ray-cast along a camera
// motion, written in the TUM, Replica (NICE-SLAM) or 7-Scenes layout, so that every loader of
// datasets/sequence.h reads it back. The output directory also gets `camera.yaml` (ORB-SLAM3 style
// intrinsics + depth factor: the loaders use it) and `synthetic.txt` (the generator's settings).
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/image.h"
#include "datasets/sequence.h"
#include "datasets/synthetic_motion.h"
#include "datasets/synthetic_scene.h"

namespace geogs {

struct DepthNoiseOptions {
  /// Kinect-like axial noise: depth += N(0, (sigma * z^2)^2), sigma in 1/m (0 = exact depth).
  /// Kinect v1 measures about 0.0012-0.0019 (Nguyen et al., 3DIMPVT 2012).
  double sigma = 0.0;
  /// Structured holes as a Kinect makes them: grazing surfaces, depth discontinuities, out-of-range
  /// and random blob dropouts.
  bool holes = false;
  double min_range = 0.4;  ///< Kinect v1 returns nothing closer than ~0.4-0.5 m
  double max_range = 8.0;  ///< nor farther than ~8 m
  /// Grazing-angle cut: no return when |cos(incidence)| < this (0.1 = 84 deg from the normal).
  double min_cos_incidence = 0.1;
  /// Depth discontinuity: a pixel whose 4-neighbour is nearer by more than this fraction of its depth
  /// is dropped (the IR projector/camera baseline shadows edges).
  double edge_fraction = 0.04;
  double dropout_fraction = 0.02;  ///< fraction of pixels in random blob dropouts
  void Check() const;
};

struct SyntheticOptions {
  std::string out_dir;
  DatasetFormat format = DatasetFormat::kTum;
  int frames = 300;
  int width = 640;
  int height = 480;
  /// Focal length in pixels; 0 = 525 * width / 640 (the Kinect / TUM ROS default).
  double focal = 0.0;
  uint32_t seed = 1;
  MotionOptions motion;
  RoomOptions room;
  DepthNoiseOptions noise;
  /// Rays per pixel per axis for the RGB image (1 = one ray; textures are band-limited anyway,
  /// 2 anti-aliases silhouettes at 4x the cost). Depth always uses the pixel-centre ray.
  int supersample = 1;
  int jpeg_quality = 95;  ///< Replica / 7-Scenes colour JPEGs
  double first_timestamp = 0.0;  ///< TUM timestamps are first_timestamp + i / fps
  /// Camera path clearance (m): furniture closer than this to any camera position is removed.
  double clearance = 0.35;
  /// A non-empty out_dir is an error (stale frames of an older, longer sequence would be read back
  /// as part of this one) unless overwrite is set: then the dataset files of every format are
  /// removed first (rgb/, depth/, results/, frame-* files, index files); nothing else is touched.
  bool overwrite = false;
  /// A Kinect v1 without registration, as 7-Scenes ships its frames: the depth map is taken by a second
  /// camera (focal `depth_focal`, optical centre at `depth_offset` in the colour camera's frame, same
  /// orientation and image size) and is NOT resampled into the colour image. The motion, the ground truth,
  /// camera.yaml and camera-intrinsics.txt then describe the DEPTH camera, as 7-Scenes' do (its poses come
  /// from KinectFusion on the depth stream, its published focal length is the depth camera's 585).
  bool unregistered_depth = false;
  double depth_focal = 0.0;  ///< 0 = 585 * width / 640 (7-Scenes' published focal length)
  /// Kinect v1's colour/IR baseline is ~2.5 cm along x; seen from behind the sensor the IR camera is left of the
  /// colour camera (x < 0).
  Eigen::Vector3d depth_offset{-0.025, 0.0, 0.0};
  /// Rolling shutter (seconds from the first to the last row, 0 = global shutter): row y of frame i is taken
  /// at t_i + (y / (H - 1) - 1/2) * readout, from the pose interpolated along the path there (the convention of
  /// orb_slam3/rolling_shutter.h). Applies to the colour image and to the registered depth rendered with it
  /// (a rolling-shutter RGB-D camera); an unregistered depth camera stays global-shutter. The ground truth is
  /// the middle row's pose. At most one frame period.
  double rolling_shutter_readout = 0.0;
  void Check() const;
};

struct SyntheticResult {
  /// The intrinsics written to camera.yaml: the colour camera's, or the depth camera's when
  /// `unregistered_depth` is set.
  PinholeIntrinsics intrinsics;
  std::vector<Eigen::Isometry3d> T_world_cam;  ///< per frame (the depth camera's when `unregistered_depth`)
  std::vector<double> timestamps;
  int removed_objects = 0;
  double seconds = 0.0;  ///< wall time
};

/// Renders and writes the whole sequence. Throws InputError for bad options or unwritable output.
SyntheticResult generateSyntheticSequence(const SyntheticOptions& options);

/// Intrinsics of the colour images the generator renders for these options.
PinholeIntrinsics syntheticIntrinsics(const SyntheticOptions& options);
/// Intrinsics of its depth maps: the colour camera's unless `unregistered_depth` is set.
PinholeIntrinsics syntheticDepthIntrinsics(const SyntheticOptions& options);

/// Renders one view: linear-shaded sRGB image, exact depth (z in the camera, metres; 0 where the ray
/// escapes, which cannot happen inside the room) and |cos| of the incidence angle.
/// `row_poses` (may be null, else [K.height]): a rolling-shutter view, row y seen from row_poses[y]
/// (T_world_cam ignored).
void renderView(const SyntheticRoom& room, const PinholeIntrinsics& K, const Eigen::Isometry3d& T_world_cam,
                int supersample, ImageRGB8* rgb, ImageF* depth, ImageF* cos_incidence,
                const std::vector<Eigen::Isometry3d>* row_poses = nullptr);

/// Applies DepthNoiseOptions to an exact depth map; deterministic in (seed, frame).
void applyDepthNoise(const DepthNoiseOptions& options, const ImageF& cos_incidence, uint64_t seed, int frame,
                     ImageF* depth);

}  // namespace geogs
