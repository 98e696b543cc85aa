#include "gaussian_mapper/stage_profile.h"

#include <cstdio>

#include "cuda_rasterizer/rasterizer.h"

#ifdef GEOGS_MAPPER_CUDA
#include <torch/cuda.h>
#ifdef GEOGS_TORCH_SYNC_DEBUG  // libtorch's warning API of 2.1+ (compile-checked by cmake)
#include <c10/cuda/CUDAFunctions.h>
#include <c10/util/Exception.h>

#include <optional>
#define GEOGS_COUNT_HOST_SYNCS 1
#endif
#endif

namespace geogs::mapper {

const char* toString(MapperStage s) {
  switch (s) {
    case MapperStage::kDensifyDecide: return "densify_decide";
    case MapperStage::kDensifyBuild: return "densify_build";
    case MapperStage::kDensifyRebuild: return "densify_rebuild";
    case MapperStage::kOpacityReset: return "opacity_reset";
    case MapperStage::kEdRender: return "ed_render";
    case MapperStage::kEdCandidates: return "ed_candidates";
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
    case MapperStage::kKeyframeStore: return "keyframe_store";
    case MapperStage::kSeeding: return "seeding";
    case MapperStage::kSeedInsert: return "seed_insert";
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
        {"ms_per_call", 1e3 * seconds[i] / static_cast<double>(calls[i])},
        {"first_call_ms", 1e3 * first_seconds[i]}};
    if (host_syncs_counted) out[toString(static_cast<MapperStage>(i))]["host_syncs"] = host_syncs[i];
  }
  return out;
}

#ifdef GEOGS_COUNT_HOST_SYNCS
// libtorch reports each synchronising CUDA call (a device-to-host copy, a pageable host-to-device copy, a
// stream or device synchronisation, an op that sizes its output on the host such as nonzero) as a warning
// when its sync debug mode is "warn"; this handler counts the warnings of the thread it is installed on.
struct StageTimer::SyncCounter : c10::WarningHandler {
  SyncCounter() : previous(c10::cuda::warning_state().get_sync_debug_mode()) {
    guard.emplace(this);
    c10::cuda::warning_state().set_sync_debug_mode(c10::cuda::SyncDebugMode::L_WARN);
  }
  ~SyncCounter() override { c10::cuda::warning_state().set_sync_debug_mode(previous); }
  void process(const c10::Warning& /*warning*/) override { ++count; }
  c10::cuda::SyncDebugMode previous;
  std::optional<c10::WarningUtils::WarningHandlerGuard> guard;
  int64_t count = 0;
};
#else
struct StageTimer::SyncCounter {
  int64_t count = 0;
};
#endif

StageTimer::StageTimer(StageProfile* profile, const torch::Device& device) : profile_(profile), device_(device) {
  if (profile_ == nullptr) return;
  synchronize();  // work queued before this point is not ours
#ifdef GEOGS_COUNT_HOST_SYNCS
  if (device_.is_cuda()) {
    syncs_ = std::make_unique<SyncCounter>();
    raster_syncs_base_ = raster::cudaHostSyncCount();
    profile_->host_syncs_counted = true;
  }
#endif
  last_ = std::chrono::steady_clock::now();
}

StageTimer::~StageTimer() = default;

int64_t StageTimer::syncsSoFar() const {
  // libtorch's count plus the rasterizer's own (its pair-count read is a raw CUDA call libtorch does not see).
  return syncs_ ? syncs_->count + (raster::cudaHostSyncCount() - raster_syncs_base_) : 0;
}

void StageTimer::synchronize() const {
#ifdef GEOGS_MAPPER_CUDA
  if (!device_.is_cuda()) return;
  // The timer's own boundary synchronisation is not the code's: not counted. Only libtorch's count is put
  // back (restoring syncsSoFar() here would fold the rasterizer's count into libtorch's at every boundary and
  // charge each later stage of the timer one sync per forward it never made).
  const int64_t before = syncs_ ? syncs_->count : 0;
  torch::cuda::synchronize(device_.index() < 0 ? -1 : device_.index());
  if (syncs_) syncs_->count = before;
#endif
}

void StageTimer::lap(MapperStage stage) {
  if (profile_ == nullptr) return;
  synchronize();
  const auto now = std::chrono::steady_clock::now();
  const double dt = std::chrono::duration<double>(now - last_).count();
  profile_->secondsOf(stage) += dt;
  if (profile_->callsOf(stage)++ == 0) profile_->first_seconds[static_cast<size_t>(stage)] = dt;
  const int64_t syncs = syncsSoFar();
  profile_->host_syncs[static_cast<size_t>(stage)] += syncs - last_syncs_;
  last_syncs_ = syncs;
  last_ = now;
}

}  // namespace geogs::mapper
