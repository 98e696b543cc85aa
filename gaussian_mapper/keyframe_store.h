// Keyframes on the mapper side: pose, training-resolution images as device tensors, the coarse-to-fine
// image pyramid, and Photo-SLAM's randomised "times of use" schedule that picks the keyframe of each
// training iteration.
//
// Photo-SLAM's schedule (gaussian_mapper.cpp, useOneRandomSlidingWindowKeyframe), restated:
//  * each keyframe holds `remaining_times_of_use`; a new keyframe gets new_keyframe_times_of_use, local
//    BA / loop closure add their increments;
//  * keyframes are visited in a random permutation (re-drawn whenever a keyframe is added); the next
//    keyframe in the permutation with remaining uses > 0 is chosen and one use is consumed;
//  * if a full pass finds none available, every keyframe gets one more use (so training never starves
//    and old keyframes keep being revisited). (Photo-SLAM's loop refills on wrapping to its start index
//    even when that keyframe still has uses; we refill only when none has any, as its comment intends.)
// Pyramid (GausPyramid.*): a keyframe's first sub_level_times_of_use uses train at level 0 (factor
// 0.5^L of the training resolution), the next ones at level 1, ..., then at full training resolution.
#pragma once

#include <torch/torch.h>

#include <Eigen/Geometry>
#include <cstdint>
#include <map>
#include <random>
#include <vector>

#include "core/camera.h"
#include "core/keyframe_messages.h"
#include "gaussian_mapper/mapper_options.h"
#include "gaussian_mapper/pose_refinement.h"

namespace geogs::mapper {

struct MapperKeyframe {
  uint64_t id = 0;
  double timestamp = 0.0;
  Eigen::Isometry3d T_cam_world = Eigen::Isometry3d::Identity();
  PinholeIntrinsics intrinsics;   ///< at training resolution
  torch::Tensor image;            ///< (3, H, W) float in [0, 1], training resolution, on the mapper device
  torch::Tensor depth;            ///< (H, W) float metres, 0 = invalid, training resolution
  /// (1, H, W) float in [0, 1]: the fraction of each training pixel inside the undistorted image (the
  /// black border undistortion leaves is 0). Undefined when the camera has no distortion.
  torch::Tensor mask;
  std::vector<torch::Tensor> pyramid_masks;  ///< mask at each coarse level (when mask is defined)
  /// pyramid_images[l], l < num_sub_levels: factor 0.5^(num_sub_levels - l) of `image`.
  std::vector<torch::Tensor> pyramid_images;
  std::vector<torch::Tensor> pyramid_depths;  ///< depth at each coarse level (downsampleDepth of `depth`)
  std::vector<PinholeIntrinsics> pyramid_intrinsics;
  std::vector<int> pyramid_uses_left;  ///< uses left at each coarse level
  int remaining_times_of_use = 0;
  int times_used = 0;                  ///< Photo-SLAM kfs_used_times_ (drives the position lr step)
  int64_t creation_iteration = 0;
  bool seeded = false;                 ///< its depth/map-point seeds were handed to the model
  /// Mapper-side pose refinement (optimization.pose_refinement): the map is trained at
  /// T_correction * T_cam_world, a correction in the camera frame, kept when the tracker moves T_cam_world.
  /// `corrected` is false until a correction is set, and then the pose is T_cam_world bit for bit.
  Eigen::Isometry3d T_correction = Eigen::Isometry3d::Identity();
  bool corrected = false;
  PoseAdamState pose_adam;

  Eigen::Isometry3d T_world_cam() const { return T_cam_world.inverse(); }
  /// The pose the map is trained and rendered at.
  Eigen::Isometry3d T_cam_world_mapped() const { return corrected ? T_correction * T_cam_world : T_cam_world; }
  /// The correction as a motion of the world: T_cam_world_mapped = T_cam_world * W_world_correction().
  Eigen::Isometry3d W_world_correction() const { return T_cam_world.inverse() * T_cam_world_mapped(); }
};

/// The image/intrinsics a training iteration uses.
struct TrainingView {
  const MapperKeyframe* keyframe = nullptr;
  int level = 0;  ///< 0..num_sub_levels (num_sub_levels = full training resolution)
  torch::Tensor image;
  PinholeIntrinsics intrinsics;
  torch::Tensor mask;  ///< (1, H, W) of the level, or undefined (every pixel valid)
  torch::Tensor depth;  ///< (H, W) sensor depth of the level in metres, 0 = invalid
};

/// RGB8 image -> (3, H, W) float in [0, 1] on `device`.
torch::Tensor rgbToTensor(const ImageRGB8& rgb, const torch::Device& device);
/// Float depth (metres) -> (H, W) on `device`; non-finite values become 0 (invalid).
torch::Tensor depthToTensor(const ImageF& depth, const torch::Device& device);
/// (3, H, W) -> (3, H/f, W/f) by f x f box averaging (f = 1 returns the input). Sizes are floored.
torch::Tensor downsampleImage(const torch::Tensor& image, int factor);
/// (H, W) depth box-downsampled over the VALID pixels of each f x f block (0 where none is valid), so
/// invalid (0) depth never drags a block average towards the camera.
torch::Tensor downsampleDepth(const torch::Tensor& depth, int factor);
/// Intrinsics after f x f box downsampling to (width / f, height / f) (pixel-centre convention of
/// PinholeIntrinsics::scaled).
PinholeIntrinsics downsampleIntrinsics(const PinholeIntrinsics& intrinsics, int factor);

class KeyframeStore {
 public:
  KeyframeStore(KeyframeScheduleOptions options, double resolution_scale, torch::Device device, uint64_t seed);

  /// Validates and stores a keyframe (images resized to the training resolution, pyramid built) with
  /// new_keyframe_times_of_use uses. Throws InputError naming the keyframe id and field on bad input
  /// (size mismatch, wrong channel count, non-finite pose or intrinsics, duplicate id).
  MapperKeyframe& add(const KeyframeMessage& message, int64_t iteration);

  bool contains(uint64_t id) const { return keyframes_.count(id) > 0; }
  MapperKeyframe& at(uint64_t id);
  const MapperKeyframe& at(uint64_t id) const;
  size_t size() const { return keyframes_.size(); }
  bool empty() const { return keyframes_.empty(); }
  const std::map<uint64_t, MapperKeyframe>& keyframes() const { return keyframes_; }
  std::map<uint64_t, MapperKeyframe>& keyframes() { return keyframes_; }

  /// Drops every keyframe (the tracker reset its map); the sampling state starts over.
  void clear();
  /// Sets a keyframe's pose (T_cam_world); returns false if the id is unknown.
  bool setPose(uint64_t id, const Eigen::Isometry3d& T_cam_world);
  void increaseTimesOfUse(uint64_t id, int times);

  /// Photo-SLAM's schedule: picks the next keyframe, consumes one use, counts times_used. nullptr if empty.
  MapperKeyframe* useNextKeyframe();
  /// The view of one use of `kf`: consumes one use of its current coarse level if the pyramid is on.
  TrainingView takeTrainingView(MapperKeyframe& kf) const;
  /// Full training-resolution view (no pyramid bookkeeping), e.g. for ED and evaluation.
  static TrainingView fullView(const MapperKeyframe& kf);

  const KeyframeScheduleOptions& options() const { return options_; }
  int downsampleFactor() const { return factor_; }
  const torch::Device& device() const { return device_; }

 private:
  void reshuffle();

  KeyframeScheduleOptions options_;
  int factor_ = 1;  ///< input / training resolution (1, 2 or 4)
  torch::Device device_;
  uint64_t seed_;
  std::mt19937_64 rng_;
  std::map<uint64_t, MapperKeyframe> keyframes_;
  std::vector<uint64_t> order_;  ///< permutation of keyframe ids
  bool shuffled_ = false;
  size_t cursor_ = 0;
};

}  // namespace geogs::mapper
