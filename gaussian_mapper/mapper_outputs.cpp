#include "gaussian_mapper/mapper_outputs.h"

#include <sys/resource.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <iomanip>

#include "core/atomic_file.h"
#include "core/error.h"
#include "gaussian_mapper/gaussian_mapper.h"

#ifdef GEOGS_MAPPER_CUDA
#include <c10/cuda/CUDACachingAllocator.h>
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
  std::ostringstream out = openOut();
  out << "[\n";
  bool first = true;
  for (const auto& [id, kf] : store.keyframes()) {
    const Eigen::Isometry3d T_world_cam = kf.T_world_cam();
    const Eigen::Matrix3d R = T_world_cam.rotation();
    const Eigen::Vector3d c = T_world_cam.translation();
    out << (first ? "" : ",\n") << "  {\"id\": " << id << ", \"img_name\": \"kf_" << id << "\", \"timestamp\": "
        << kf.timestamp << ", \"width\": " << kf.intrinsics.width << ", \"height\": " << kf.intrinsics.height
        << ", \"position\": [" << c.x() << ", " << c.y() << ", " << c.z() << "], \"rotation\": [";
    for (int r = 0; r < 3; ++r)
      out << (r ? ", " : "") << "[" << R(r, 0) << ", " << R(r, 1) << ", " << R(r, 2) << "]";
    out << "], \"fx\": " << kf.intrinsics.fx << ", \"fy\": " << kf.intrinsics.fy << ", \"cx\": " << kf.intrinsics.cx
        << ", \"cy\": " << kf.intrinsics.cy << ", \"T_cam_world\": [";
    for (int r = 0; r < 4; ++r)
      for (int cc = 0; cc < 4; ++cc) out << ((r || cc) ? ", " : "") << kf.T_cam_world.matrix()(r, cc);
    out << "], \"times_used\": " << kf.times_used << "}";
    first = false;
  }
  out << "\n]\n";
  commitOut(path, out);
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
  std::ostringstream out = openOut();
  out << "{\"keyframes\": " << s.keyframes << ", \"gaussians\": " << s.gaussians << ", \"iterations\": "
      << s.iterations << ", \"last_loss\": " << s.last_loss << ", \"ema_loss\": " << s.ema_loss
      << ", \"budget\": " << s.budget << ", \"ed_steps\": " << s.ed_steps << ", \"ed_spawned\": " << s.ed_spawned << ", \"ed_guard_steps\": " << s.ed_guard_steps
      << ", \"densify_steps\": " << s.densify_steps << ", \"cloned\": " << s.cloned << ", \"split\": " << s.split
      << ", \"pruned\": " << s.pruned << ", \"rejected_messages\": " << s.rejected_messages
      << ", \"dropped_after_stop\": " << s.dropped_after_stop << ", \"map_resets\": " << s.map_resets
      << ", \"peak_gpu_memory_bytes\": " << s.peak_gpu_memory_bytes
      << ", \"peak_rss_bytes\": " << s.peak_rss_bytes << ", \"training_seconds\": " << s.training_seconds;
  out << ", \"training_wall_seconds\": " << s.training_wall_seconds;
  if (profile_stages) out << ", \"profile\": " << s.profile.toJson();
  out << "}\n";
  commitOut(path, out);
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

}  // namespace geogs::mapper
