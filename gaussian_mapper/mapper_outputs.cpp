#include "gaussian_mapper/mapper_outputs.h"

#include <sys/resource.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <iomanip>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/json.h"
#include "gaussian_mapper/gaussian_mapper.h"

#ifdef GEOGS_MAPPER_CUDA
#include <c10/cuda/CUDACachingAllocator.h>
#include <cuda_runtime_api.h>
#endif

namespace geogs::mapper {

namespace {
/// The text outputs are built in memory and written atomically (core/atomic_file.h).
std::ostringstream openOut() {
  std::ostringstream out;
  out << std::setprecision(10);
  return out;
}
void commitOut(const std::string& path, const std::ostringstream& out) {
  const std::string text = out.str();
  writeFileAtomically(path, [&](std::ostream& o) { o << text; });
}
}  // namespace

ImageRGB8 tensorToRgb8(const torch::Tensor& image) {
  const torch::Tensor t =
      image.detach().to(torch::kCPU).to(torch::kFloat32).clamp(0.0, 1.0).mul(255.0f).round().to(torch::kUInt8)
          .permute({1, 2, 0}).contiguous();
  ImageRGB8 out(static_cast<int>(t.size(1)), static_cast<int>(t.size(0)), 3);
  std::memcpy(out.data(), t.data_ptr<uint8_t>(), out.size());
  return out;
}

ImageF tensorToImageF(const torch::Tensor& image) {
  const torch::Tensor t = image.detach().to(torch::kCPU).to(torch::kFloat32).reshape({image.size(-2), image.size(-1)})
                              .contiguous();
  ImageF out(static_cast<int>(t.size(1)), static_cast<int>(t.size(0)), 1);
  std::memcpy(out.data(), t.data_ptr<float>(), out.size() * sizeof(float));
  return out;
}

void writeCamerasJson(const std::string& path, const KeyframeStore& store) {
  Json cameras = Json::array();
  for (const auto& [id, kf] : store.keyframes()) {
    // The pose the map was trained at (with optimization.pose_refinement, the refined one).
    const Eigen::Isometry3d T_cam_world_mapped = kf.T_cam_world_mapped();
    const Eigen::Isometry3d T_world_cam = T_cam_world_mapped.inverse();
    const Eigen::Matrix3d R = T_world_cam.rotation();
    const Eigen::Vector3d c = T_world_cam.translation();
    Json rotation = Json::array();
    for (int r = 0; r < 3; ++r) rotation.push_back({R(r, 0), R(r, 1), R(r, 2)});
    Json T_cam_world = Json::array();
    for (int r = 0; r < 4; ++r)
      for (int cc = 0; cc < 4; ++cc) T_cam_world.push_back(T_cam_world_mapped.matrix()(r, cc));
    Json cam;
    cam["id"] = id;
    cam["img_name"] = "kf_" + std::to_string(id);
    cam["timestamp"] = kf.timestamp;
    cam["width"] = kf.intrinsics.width;
    cam["height"] = kf.intrinsics.height;
    cam["position"] = {c.x(), c.y(), c.z()};
    cam["rotation"] = std::move(rotation);
    cam["fx"] = kf.intrinsics.fx;
    cam["fy"] = kf.intrinsics.fy;
    cam["cx"] = kf.intrinsics.cx;
    cam["cy"] = kf.intrinsics.cy;
    cam["T_cam_world"] = std::move(T_cam_world);
    cam["times_used"] = kf.times_used;
    if (kf.corrected) {  // the tracker's (input) pose beside the refined one
      Json input = Json::array();
      for (int r = 0; r < 4; ++r)
        for (int cc = 0; cc < 4; ++cc) input.push_back(kf.T_cam_world.matrix()(r, cc));
      cam["T_cam_world_input"] = std::move(input);
    }
    cameras.push_back(std::move(cam));
  }
  const std::string text = jsonPretty(cameras) + "\n";
  writeFileAtomically(path, [&](std::ostream& o) { o << text; });
}

void writeTrainingLogCsv(const std::string& path, const std::vector<TrainingLogRow>& rows) {
  std::ostringstream out = openOut();
  out << "iteration,loss,l1,gaussians,time_s,keyframe_id,level\n";
  for (const auto& r : rows)
    out << r.iteration << "," << r.loss << "," << r.l1 << "," << r.gaussians << "," << r.time_s << ","
        << r.keyframe_id << "," << r.level << "\n";
  commitOut(path, out);
}

void writeMapperStatsJson(const std::string& path, const MapperStats& s, bool profile_stages) {
  Json j;
  j["keyframes"] = s.keyframes;
  j["gaussians"] = s.gaussians;
  j["iterations"] = s.iterations;
  j["last_loss"] = s.last_loss;
  j["ema_loss"] = s.ema_loss;
  j["budget"] = s.budget;
  j["ed_steps"] = s.ed_steps;
  j["ed_spawned"] = s.ed_spawned;
  j["map_point_seeds"] = s.map_point_seeds;
  j["depth_seeds"] = s.depth_seeds;
  j["pose_steps"] = s.pose_steps;
  j["pose_correction_mean_m"] = s.pose_correction_mean_m;
  j["pose_correction_max_m"] = s.pose_correction_max_m;
  j["pose_correction_mean_deg"] = s.pose_correction_mean_deg;
  j["pose_correction_max_deg"] = s.pose_correction_max_deg;
  j["ed_guard_steps"] = s.ed_guard_steps;
  j["densify_steps"] = s.densify_steps;
  j["cloned"] = s.cloned;
  j["split"] = s.split;
  j["pruned"] = s.pruned;
  j["rejected_messages"] = s.rejected_messages;
  j["dropped_after_stop"] = s.dropped_after_stop;
  j["map_resets"] = s.map_resets;
  j["peak_gpu_memory_bytes"] = s.peak_gpu_memory_bytes;
  j["peak_rss_bytes"] = s.peak_rss_bytes;
  j["training_seconds"] = s.training_seconds;
  j["training_wall_seconds"] = s.training_wall_seconds;
  j["warm_up_seconds"] = s.warm_up_seconds;
  if (profile_stages) j["profile"] = s.profile.json();
  const std::string text = jsonLine(j) + "\n";
  writeFileAtomically(path, [&](std::ostream& o) { o << text; });
}

int64_t peakRssBytes() {
  rusage u{};
  if (getrusage(RUSAGE_SELF, &u) != 0) return 0;
  return static_cast<int64_t>(u.ru_maxrss) * 1024;  // Linux reports kilobytes
}

int64_t peakCudaBytes([[maybe_unused]] const torch::Device& device) {
#ifdef GEOGS_MAPPER_CUDA
  if (device.is_cuda()) {
    // allocated_bytes[0] is the AGGREGATE stat in libtorch 1.13 and 2.x alike.
    const auto stats = c10::cuda::CUDACachingAllocator::getDeviceStats(device.index() < 0 ? 0 : device.index());
    return static_cast<int64_t>(stats.allocated_bytes[0].peak);
  }
#endif
  return 0;
}

void resetPeakCudaBytes([[maybe_unused]] const torch::Device& device) {
#ifdef GEOGS_MAPPER_CUDA
  if (device.is_cuda()) {
    torch::cuda::synchronize(device.index() < 0 ? -1 : device.index());
    c10::cuda::CUDACachingAllocator::resetPeakStats(device.index() < 0 ? 0 : device.index());
  }
#endif
}

int64_t limitCudaMemory([[maybe_unused]] const torch::Device& device, [[maybe_unused]] int64_t bytes) {
#ifdef GEOGS_MAPPER_CUDA
  if (device.is_cuda()) {
    const int index = device.index() < 0 ? 0 : device.index();
    // The caching allocator keeps its per-device state from the first allocation on; the fraction needs it.
    (void)torch::empty({1}, torch::TensorOptions().device(torch::kCUDA, static_cast<c10::DeviceIndex>(index)));
    size_t free_bytes = 0, total_bytes = 0;
    cudaSetDevice(index);
    if (cudaMemGetInfo(&free_bytes, &total_bytes) != cudaSuccess)
      throwInputError("limitCudaMemory", "device", index, "cudaMemGetInfo failed");
    if (bytes <= 0 || static_cast<size_t>(bytes) > total_bytes)
      throwInputError("limitCudaMemory", "bytes", bytes,
                      "must be in (0, " + std::to_string(total_bytes) + "], the card's memory");
    c10::cuda::CUDACachingAllocator::setMemoryFraction(static_cast<double>(bytes) / static_cast<double>(total_bytes),
                                                       static_cast<c10::DeviceIndex>(index));
    return static_cast<int64_t>(total_bytes);
  }
#endif
  throwInputError("limitCudaMemory", "device", device, "needs a CUDA device in a GEOGS_MAPPER_CUDA build");
}

}  // namespace geogs::mapper
