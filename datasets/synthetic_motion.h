// Camera trajectories for synthetic sequences (world frame of SyntheticRoom: z up, metres).
// Camera frame: OpenCV (x right, y down, z forward); poses are T_world_cam.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

namespace geogs {

enum class MotionKind {
  kHandheld,  ///< smooth hand-held sweep around the room centre (sums of slow sinusoids + tremor)
  kLoop,      ///< one closed loop around the room: the last frame's pose equals the first's
  kFile,      ///< a real TUM ground-truth trajectory, resampled and re-centred in the room
};

/// "handheld", "loop", "file".
MotionKind parseMotionKind(const std::string& name);

struct MotionOptions {
  MotionKind kind = MotionKind::kHandheld;
  std::string trajectory_file;  ///< TUM file for kFile
  double fps = 30.0;            ///< frame rate (Kinect / TUM)
  double camera_height = 1.4;   ///< mean eye height (m) for handheld/loop
  /// Handheld: amplitude of the horizontal wander (m); loop: the loop's semi-axes are scaled to
  /// fit inside the free central region of the room.
  double wander = 0.8;
  /// Peak yaw sweep of the handheld motion (rad). 0.9 rad keeps the angular speed near 25 deg/s,
  /// the order of the TUM fr1 sequences, so that ORB matching between frames is easy.
  double yaw_sweep = 0.9;
  void Check() const;
};

/// The camera-to-world poses of `frames` frames (frame i at time i / fps) inside a room of interior
/// [0, room_size]. For kFile the TUM trajectory is sampled at t0 + i / fps with slerp/linear
/// interpolation and translated (never rotated: TUM's mocap frame is z up like the room) so that its
/// bounding box is centred in the room horizontally and its height range fits; throws InputError if
/// the file is shorter than the sequence, or its extent does not fit the room with 0.3 m clearance.
std::vector<Eigen::Isometry3d> generateMotion(const MotionOptions& options, int frames,
                                              const Eigen::Vector3d& room_size, uint32_t seed);

/// T_world_cam of a camera at `eye` looking at `target` with world +z as up (roll 0), then rolled
/// by `roll` radians about its optical axis.
Eigen::Isometry3d lookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, double roll = 0.0);

}  // namespace geogs
