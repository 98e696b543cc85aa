#include "gaussian_mapper/keyframe_store.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "gaussian_mapper/torch_utils.h"

namespace geogs::mapper {

torch::Tensor rgbToTensor(const ImageRGB8& rgb, const torch::Device& device) {
  const int64_t H = rgb.height(), W = rgb.width();
  // Channels first while still 8-bit (the upload's one host copy out of the message's buffer makes the layout),
  // then float on the device: converting the permuted view to float first made a strided float image and a
  // second transposing copy.
  const torch::Tensor hwc = torch::from_blob(const_cast<uint8_t*>(rgb.data()), {H, W, 3}, torch::kUInt8);
  return toDeviceAsync(hwc.permute({2, 0, 1}), device).to(torch::kFloat32).div_(255.0f);
}

torch::Tensor depthToTensor(const ImageF& depth, const torch::Device& device) {
  const int64_t H = depth.height(), W = depth.width();
  const torch::Tensor t =
      toDeviceAsync(torch::from_blob(const_cast<float*>(depth.data()), {H, W}, torch::kFloat32), device);
  return torch::where(torch::isfinite(t), t, torch::zeros_like(t));
}

torch::Tensor downsampleImage(const torch::Tensor& image, int factor) {
  if (factor == 1) return image;
  return torch::avg_pool2d(image.unsqueeze(0), {factor, factor}, {factor, factor}).squeeze(0).contiguous();
}

torch::Tensor downsampleDepth(const torch::Tensor& depth, int factor) {
  if (factor == 1) return depth;
  const torch::Tensor valid = (depth > 0).to(depth.scalar_type());
  const torch::Tensor sum = torch::avg_pool2d((depth * valid).unsqueeze(0).unsqueeze(0), {factor, factor}, {factor, factor});
  const torch::Tensor cnt = torch::avg_pool2d(valid.unsqueeze(0).unsqueeze(0), {factor, factor}, {factor, factor});
  return torch::where(cnt > 0, sum / cnt.clamp_min(1e-12), torch::zeros_like(sum)).squeeze(0).squeeze(0).contiguous();
}

PinholeIntrinsics downsampleIntrinsics(const PinholeIntrinsics& K, int factor) {
  PinholeIntrinsics k = K.scaled(1.0 / factor);
  k.width = K.width / factor;
  k.height = K.height / factor;
  return k;
}

KeyframeStore::KeyframeStore(KeyframeScheduleOptions options, double resolution_scale, torch::Device device,
                             uint64_t seed)
    : options_(options), device_(device), seed_(seed), rng_(seed) {
  options_.Check();
  factor_ = static_cast<int>(std::lround(1.0 / resolution_scale));
  if (!(factor_ == 1 || factor_ == 2 || factor_ == 4))
    throwInputError("KeyframeStore", "resolution_scale", resolution_scale, "must be 1, 0.5 or 0.25");
}

MapperKeyframe& KeyframeStore::add(const KeyframeMessage& m, int64_t iteration) {
  const std::string where = "keyframe " + std::to_string(m.id);
  if (contains(m.id)) throwInputError(where, "id", m.id, "is already in the mapper's keyframe store");
  m.intrinsics.check(where + " intrinsics");
  if (m.rgb.channels() != 3) throwInputError(where, "rgb.channels", m.rgb.channels(), "must be 3");
  if (m.rgb.width() != m.intrinsics.width || m.rgb.height() != m.intrinsics.height)
    throwInputError(where, "rgb size", std::to_string(m.rgb.width()) + "x" + std::to_string(m.rgb.height()),
                    "must equal the intrinsics' " + std::to_string(m.intrinsics.width) + "x" +
                        std::to_string(m.intrinsics.height));
  if (!m.depth.empty() && (m.depth.width() != m.rgb.width() || m.depth.height() != m.rgb.height() ||
                           m.depth.channels() != 1))
    throwInputError(where, "depth size",
                    std::to_string(m.depth.width()) + "x" + std::to_string(m.depth.height()) + "x" +
                        std::to_string(m.depth.channels()),
                    "must be a 1-channel image of the rgb size");
  if (!m.T_cam_world.matrix().allFinite()) throwInputError(where, "T_cam_world", "not finite", "must be finite");
  if (!m.undistortion_mask.empty() && (m.undistortion_mask.width() != m.rgb.width() ||
                                       m.undistortion_mask.height() != m.rgb.height() ||
                                       m.undistortion_mask.channels() != 1))
    throwInputError(where, "undistortion_mask size",
                    std::to_string(m.undistortion_mask.width()) + "x" + std::to_string(m.undistortion_mask.height()),
                    "must be a 1-channel image of the rgb size");
  const int min_side = std::min(m.rgb.width(), m.rgb.height()) / factor_;
  const int coarsest = 1 << (options_.pyramid_enabled ? options_.pyramid_num_sub_levels : 0);
  if (min_side / coarsest < 4)
    throwInputError(where, "rgb size", std::to_string(m.rgb.width()) + "x" + std::to_string(m.rgb.height()),
                    "is too small for the training resolution and pyramid (coarsest level < 4 px)");

  MapperKeyframe kf;
  kf.id = m.id;
  kf.timestamp = m.timestamp;
  kf.T_cam_world = m.T_cam_world;
  kf.creation_iteration = iteration;
  kf.image = downsampleImage(rgbToTensor(m.rgb, device_), factor_);
  kf.intrinsics = downsampleIntrinsics(m.intrinsics, factor_);
  kf.intrinsics.width = static_cast<int>(kf.image.size(2));
  kf.intrinsics.height = static_cast<int>(kf.image.size(1));
  kf.depth = m.depth.empty() ? torch::zeros({kf.image.size(1), kf.image.size(2)},
                                            torch::TensorOptions().dtype(torch::kFloat32).device(device_))
                             : downsampleDepth(depthToTensor(m.depth, device_), factor_);
  if (!m.undistortion_mask.empty()) {
    const torch::Tensor bytes = torch::from_blob(const_cast<uint8_t*>(m.undistortion_mask.data()),
                                                 {1, m.undistortion_mask.height(), m.undistortion_mask.width()},
                                                 torch::kUInt8);
    const torch::Tensor full = toDeviceAsync(bytes, device_).to(torch::kFloat32).div(255.0f);
    kf.mask = downsampleImage(full, factor_);
  }
  if (options_.pyramid_enabled) {
    const int L = options_.pyramid_num_sub_levels;
    for (int l = 0; l < L; ++l) {
      const int f = 1 << (L - l);  // Photo-SLAM factor 0.5^(L - l)
      kf.pyramid_images.push_back(downsampleImage(kf.image, f));
      kf.pyramid_depths.push_back(downsampleDepth(kf.depth, f));
      if (kf.mask.defined()) kf.pyramid_masks.push_back(downsampleImage(kf.mask, f));
      PinholeIntrinsics k = downsampleIntrinsics(kf.intrinsics, f);
      k.width = static_cast<int>(kf.pyramid_images.back().size(2));
      k.height = static_cast<int>(kf.pyramid_images.back().size(1));
      kf.pyramid_intrinsics.push_back(k);
      kf.pyramid_uses_left.push_back(options_.pyramid_sub_level_times_of_use);
    }
  }
  kf.remaining_times_of_use = options_.new_keyframe_times_of_use;
  auto [it, ok] = keyframes_.emplace(m.id, std::move(kf));
  (void)ok;
  shuffled_ = false;  // Photo-SLAM re-draws the permutation when a keyframe is added
  return it->second;
}

MapperKeyframe& KeyframeStore::at(uint64_t id) {
  auto it = keyframes_.find(id);
  if (it == keyframes_.end()) throwInputError("KeyframeStore", "keyframe id", id, "is unknown");
  return it->second;
}
const MapperKeyframe& KeyframeStore::at(uint64_t id) const {
  auto it = keyframes_.find(id);
  if (it == keyframes_.end()) throwInputError("KeyframeStore", "keyframe id", id, "is unknown");
  return it->second;
}

void KeyframeStore::clear() {
  rng_.seed(seed_);
  keyframes_.clear();
  order_.clear();
  shuffled_ = false;
  cursor_ = 0;
}

bool KeyframeStore::setPose(uint64_t id, const Eigen::Isometry3d& T_cam_world) {
  auto it = keyframes_.find(id);
  if (it == keyframes_.end()) return false;
  if (!T_cam_world.matrix().allFinite())
    throwInputError("keyframe " + std::to_string(id), "T_cam_world", "not finite", "must be finite");
  it->second.T_cam_world = T_cam_world;
  return true;
}

void KeyframeStore::increaseTimesOfUse(uint64_t id, int times) { at(id).remaining_times_of_use += times; }

void KeyframeStore::reshuffle() {
  order_.clear();
  for (const auto& kv : keyframes_) order_.push_back(kv.first);
  std::shuffle(order_.begin(), order_.end(), rng_);
  if (cursor_ >= order_.size()) cursor_ = 0;
  shuffled_ = true;
}

MapperKeyframe* KeyframeStore::useNextKeyframe() {
  if (keyframes_.empty()) return nullptr;
  if (!shuffled_) reshuffle();
  const size_t n = order_.size();
  // Next keyframe in the permutation with uses left. Photo-SLAM's loop grants the refill as soon as it
  // wraps back to its start index, before looking at that index, so a keyframe with uses left sitting at
  // the start position triggers a needless refill of every keyframe; the intent ("add one use to all if
  // they are all unavailable") is implemented here: refill only when a full pass finds none.
  for (size_t step = 1; step <= n; ++step) {
    const size_t idx = (cursor_ + step) % n;
    MapperKeyframe& kf = keyframes_.at(order_[idx]);
    if (kf.remaining_times_of_use > 0) {
      cursor_ = idx;
      --kf.remaining_times_of_use;
      ++kf.times_used;
      return &kf;
    }
  }
  for (auto& kv : keyframes_) kv.second.remaining_times_of_use += 1;
  cursor_ = (cursor_ + 1) % n;
  MapperKeyframe& kf = keyframes_.at(order_[cursor_]);
  --kf.remaining_times_of_use;
  ++kf.times_used;
  return &kf;
}

TrainingView KeyframeStore::takeTrainingView(MapperKeyframe& kf) const {
  for (size_t l = 0; l < kf.pyramid_uses_left.size(); ++l) {
    if (kf.pyramid_uses_left[l] > 0) {
      --kf.pyramid_uses_left[l];
      return TrainingView{&kf, static_cast<int>(l), kf.pyramid_images[l], kf.pyramid_intrinsics[l],
                          kf.mask.defined() ? kf.pyramid_masks[l] : torch::Tensor(), kf.pyramid_depths[l]};
    }
  }
  TrainingView v = fullView(kf);
  v.level = static_cast<int>(kf.pyramid_images.size());
  return v;
}

TrainingView KeyframeStore::fullView(const MapperKeyframe& kf) {
  return TrainingView{&kf, static_cast<int>(kf.pyramid_images.size()), kf.image, kf.intrinsics, kf.mask, kf.depth};
}

}  // namespace geogs::mapper
