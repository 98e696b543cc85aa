// One interface for every RGB-D dataset: a Sequence is an ordered list of frames (timestamp, RGB,
// depth in metres, optional ground-truth pose) with the camera intrinsics. Images are loaded lazily
// by frame(i), which is const and thread-safe (it keeps no state).
//
// Formats (openSequence(format, dir, options)):
//  - "tum":         rgb.txt + depth.txt (associated by nearest timestamp, |dt| < max_dt, greedily as
//                   the TUM tool associate.py does) or an ORB-SLAM3 associations file
//                   ("t_rgb rgb/x.png t_depth depth/x.png"); groundtruth.txt optional; depth factor
//                   5000 by default (ORB-SLAM3's TUM2.yaml uses 5208 for freiburg2: pass it via
//                   options.depth_factor or the camera yaml's DepthMapFactor).
//  - "replica":     NICE-SLAM layout results/frameNNNNNN.jpg, results/depthNNNNNN.png, traj.txt (one
//                   row-major 4x4 T_world_cam per line), depth scale 6553.5, timestamps i/30 s.
//  - "sevenscenes": frame-NNNNNN.{color.jpg|color.png, depth.png, pose.txt}, camera-intrinsics.txt
//                   (3x3 K), depth in millimetres (0 and 65535 invalid), timestamps i/30 s.
// Intrinsics, in order of precedence: options.camera_file (ORB-SLAM3 camera yaml), <dir>/camera.yaml
// if present (the synthetic generator writes it), then the format's default (TUM: freiburg1/2/3
// calibration chosen by "freiburgN" in the directory name, else the TUM ROS default 525/525/319.5/239.5;
// Replica: 600/600/599.5/339.5; 7-Scenes: camera-intrinsics.txt, else 585/585/320/240). Width and
// height always come from the first RGB image; a camera file that disagrees is an error.
// Depth factor, in order: options.depth_factor, the DepthMapFactor of <dir>/camera.yaml (it belongs
// to the data), that of options.camera_file, the format default.
#pragma once

#include <Eigen/Geometry>
#include <cstddef>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/image.h"
#include "core/trajectory_io.h"

namespace geogs {

enum class DatasetFormat { kTum, kReplica, kSevenScenes };

/// "tum", "replica", "sevenscenes" (also "7scenes"); throws InputError otherwise.
DatasetFormat parseDatasetFormat(const std::string& name);
std::string toString(DatasetFormat format);

struct Frame {
  size_t index = 0;
  double timestamp = 0.0;  ///< seconds (of the RGB image)
  ImageRGB8 rgb;           ///< 3 channels, as stored (distorted if intrinsics().hasDistortion())
  ImageF depth;            ///< metres, 0 = invalid, same size as rgb
  /// Ground truth camera-to-world (point_in_world = T_world_cam * point_in_cam), if known.
  std::optional<Eigen::Isometry3d> T_world_cam;
  std::string rgb_path, depth_path;
};

/// What a loader knows about a frame before loading it.
struct FrameRecord {
  double timestamp = 0.0;        ///< RGB timestamp (s)
  double depth_timestamp = 0.0;  ///< depth timestamp (s)
  std::string rgb_path, depth_path;
  std::optional<Eigen::Isometry3d> T_world_cam;
};

struct SequenceOptions {
  /// Raw depth units per metre. 0 = DepthMapFactor of <dir>/camera.yaml (the data's own file) if
  /// present, else of camera_file, else the format default (TUM 5000, Replica 6553.5, 7-Scenes 1000).
  double depth_factor = 0.0;
  /// TUM only: ORB-SLAM3-style associations file (absolute, or relative to the sequence dir).
  /// Empty = associate rgb.txt and depth.txt by timestamp.
  std::string association_file;
  /// ORB-SLAM3-style camera yaml (absolute or relative to the dir). Empty = <dir>/camera.yaml if present.
  std::string camera_file;
  /// `key=value` assignments applied to camera_file as read (the command line's --set for camera keys).
  std::vector<std::string> camera_overrides;
  /// TUM: max |t_rgb - t_depth| (s) for association; 0.02 s is associate.py's default.
  double max_dt = 0.02;
  /// TUM: a frame's ground-truth pose is interpolated between the two groundtruth.txt samples around
  /// its timestamp when both are within this many seconds (mocap runs at 100+ Hz; 0.02 s as max_dt).
  double max_gt_dt = 0.02;
  void Check() const;
};

class Sequence {
 public:
  Sequence(std::string name, DatasetFormat format, std::string directory, PinholeIntrinsics intrinsics,
           double depth_factor, std::vector<FrameRecord> records, Trajectory ground_truth);

  const std::string& name() const { return name_; }
  DatasetFormat format() const { return format_; }
  const std::string& directory() const { return directory_; }
  size_t size() const { return records_.size(); }
  const PinholeIntrinsics& intrinsics() const { return intrinsics_; }
  double depthFactor() const { return depth_factor_; }

  /// Loads frame i (0-based). Throws std::out_of_range for a bad index and InputError for an
  /// unreadable image or an RGB/depth size that differs from the intrinsics.
  Frame frame(size_t i) const;
  const FrameRecord& record(size_t i) const { return records_.at(i); }
  const std::vector<FrameRecord>& records() const { return records_; }
  std::vector<double> timestamps() const;

  /// Ground-truth poses of the frames that have one, at the frames' RGB timestamps.
  Trajectory groundTruth() const;
  /// The raw ground-truth file content (TUM groundtruth.txt at mocap rate; per-frame otherwise).
  const Trajectory& rawGroundTruth() const { return raw_ground_truth_; }
  bool hasGroundTruth() const;

 private:
  std::string name_;
  DatasetFormat format_;
  std::string directory_;
  PinholeIntrinsics intrinsics_;
  double depth_factor_;
  std::vector<FrameRecord> records_;
  Trajectory raw_ground_truth_;
};

std::unique_ptr<Sequence> openSequence(DatasetFormat format, const std::string& dir,
                                       const SequenceOptions& options = {});
std::unique_ptr<Sequence> openSequence(const std::string& format, const std::string& dir,
                                       const SequenceOptions& options = {});

/// Default intrinsics of a format (width/height 0 where they come from the images).
/// For TUM, `dir` selects freiburg1/2/3 by name.
PinholeIntrinsics defaultIntrinsics(DatasetFormat format, const std::string& dir = "");
double defaultDepthFactor(DatasetFormat format);

}  // namespace geogs
