#include "gaussian_mapper/stage_profile.h"

#include <cstdio>

#ifdef GEOGS_MAPPER_CUDA
#include <torch/cuda.h>
#endif

namespace geogs::mapper {

const char* toString(MapperStage s) {
  switch (s) {
    case MapperStage::kDensify: return "densify";
    case MapperStage::kOpacityReset: return "opacity_reset";
    case MapperStage::kEdRender: return "ed_render";
    case MapperStage::kEdSample: return "ed_sample";
    case MapperStage::kEdFootprint: return "ed_footprint";
    case MapperStage::kEdInsert: return "ed_insert";
    case MapperStage::kPick: return "pick";
    case MapperStage::kSchedule: return "schedule";
    case MapperStage::kForward: return "forward";
    case MapperStage::kLoss: return "loss";
    case MapperStage::kBackward: return "backward";
    case MapperStage::kReadback: return "readback";
    case MapperStage::kDensityStats: return "density_stats";
    case MapperStage::kOptimizer: return "optimizer";
    case MapperStage::kSeeding: return "seeding";
    case MapperStage::kPoseUpdate: return "pose_update";
    case MapperStage::kCount: break;
  }
  return "?";
}

double StageProfile::total() const {
  double t = 0;
  for (double s : seconds) t += s;
  return t;
}

Json StageProfile::json() const {
  Json out = Json::object();
  for (int i = 0; i < static_cast<int>(MapperStage::kCount); ++i) {
    if (calls[i] == 0) continue;
    out[toString(static_cast<MapperStage>(i))] = {
        {"seconds", seconds[i]},
        {"calls", calls[i]},
        {"ms_per_call", 1e3 * seconds[i] / static_cast<double>(calls[i])}};
  }
  return out;
}

StageTimer::StageTimer(StageProfile* profile, const torch::Device& device) : profile_(profile), device_(device) {
  if (profile_ == nullptr) return;
  synchronize();  // work queued before this point is not ours
  last_ = std::chrono::steady_clock::now();
}

void StageTimer::synchronize() const {
#ifdef GEOGS_MAPPER_CUDA
  if (device_.is_cuda()) torch::cuda::synchronize(device_.index() < 0 ? -1 : device_.index());
#endif
}

void StageTimer::lap(MapperStage stage) {
  if (profile_ == nullptr) return;
  synchronize();
  const auto now = std::chrono::steady_clock::now();
  profile_->secondsOf(stage) += std::chrono::duration<double>(now - last_).count();
  ++profile_->callsOf(stage);
  last_ = now;
}

}  // namespace geogs::mapper
