// Per-stage wall-time profile of the mapper's loop (`output.profile_stages`, `--profile`).
//
// CUDA work is asynchronous: without a synchronisation a stage's timer would only see its kernel launches
// and the next blocking call would be charged with everything queued before it. So when profiling is on,
// every stage boundary synchronises the device first. That makes a profiled run slower than an unprofiled
// one: read the shares of a profiled run and the it/s of an unprofiled one. When profiling is off a
// StageTimer does nothing (no clock read, no synchronisation).
// On CUDA (libtorch >= 2.1, cmake's GEOGS_TORCH_SYNC_DEBUG check) a profiled stage also counts the host synchronisations libtorch makes in it (its
// sync debug mode set to warn while a timer lives, the warnings counted instead of printed; the timer's own
// boundary synchronisations are not counted): `host_syncs` per stage, the figure behind "<= 1 per iteration".
#pragma once

#include <torch/torch.h>

#include <array>
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>

#include "core/json.h"

namespace geogs::mapper {

/// The pieces of mapping, in the order one training iteration runs them (then the message handlers).
enum class MapperStage : int {
  kDensifyDecide = 0,  ///< density control (scheduled by the previous iteration): which rows clone, split and are
                       ///< pruned, and the step's one count read
  kDensifyBuild,       ///< density control: the clones (TPD on parent and clone) and the split children
  kDensifyRebuild,     ///< density control: model and optimiser rebuilt in one gather + append, statistics reset
  kOpacityReset,       ///< the 3DGS opacity reset
  kEdRender,           ///< ED: render the keyframe (no gradients)
  kEdCandidates,       ///< ED: residual map, candidate pixels, the step's one count read (|V| and mean residual)
  kEdSample,           ///< ED: the weighted draw of N pixels, back-projection
  kEdFootprint,      ///< ED: the seeds' image footprint (coverage rule only; k-NN on the seeds' device)
  kEdInsert,         ///< ED: the memory guard, the seeds' scales, insertion into model and optimiser
  kPick,             ///< keyframe choice (times-of-use schedule) and its pyramid level image
  kSchedule,         ///< SH degree, learning rates, smoothing-filter refresh
  kForward,          ///< rasterizer forward (projection, binning, blending)
  kLoss,             ///< photometric loss (L1 + D-SSIM) forward
  kBackward,         ///< autograd backward through loss and rasterizer
  kReadback,         ///< host reads of the loss values (log rows; every iteration on the CPU)
  kDensityStats,     ///< accumulation of the view-space gradient norms and max radii
  kOptimizer,        ///< Adam step and gradient reset
  kKeyframeStore,    ///< a keyframe message's images as tensors on the device (colour, depth, mask, pyramid)
  kSeeding,          ///< its seeds built: map points, depth at keypoints (or a grid), the coverage footprint
  kSeedInsert,       ///< their scales (k-NN), insertion into model and optimiser, depth-cache flush, initial map
  kPoseUpdate,       ///< a pose-update message (local BA, loop closing)
  kCount
};

const char* toString(MapperStage s);

struct StageProfile {
  std::array<double, static_cast<int>(MapperStage::kCount)> seconds{};
  std::array<int64_t, static_cast<int>(MapperStage::kCount)> calls{};
  /// The first call's time: one-time costs (CUDA's lazy module loading of a kernel's first use, the caching
  /// allocator's first cudaMalloc of a size) land there, so `seconds - first_seconds` is the steady state.
  std::array<double, static_cast<int>(MapperStage::kCount)> first_seconds{};
  /// Host synchronisations counted in the stage: libtorch's (CUDA, libtorch >= 2.1; else 0 and
  /// host_syncs_counted false) and the CUDA rasterizer's own (raster::cudaHostSyncCount: one per forward).
  std::array<int64_t, static_cast<int>(MapperStage::kCount)> host_syncs{};
  bool host_syncs_counted = false;

  double& secondsOf(MapperStage s) { return seconds[static_cast<size_t>(s)]; }
  int64_t& callsOf(MapperStage s) { return calls[static_cast<size_t>(s)]; }
  double total() const;
  /// {"forward": {"seconds": s, "calls": n, "ms_per_call": m, "first_call_ms": f[, "host_syncs": k]}, ...} for the
  /// stages that ran.
  Json json() const;
  std::string toJson() const { return jsonLine(json()); }
};

/// Charges the time since construction (or the last lap) to a stage. Inactive when `profile` is null.
class StageTimer {
 public:
  StageTimer(StageProfile* profile, const torch::Device& device);
  ~StageTimer();
  StageTimer(const StageTimer&) = delete;
  StageTimer& operator=(const StageTimer&) = delete;
  /// Synchronises the device (CUDA), then adds the time (and the host syncs) since the previous lap to `stage`.
  void lap(MapperStage stage);

 private:
  struct SyncCounter;  // defined where libtorch can count them (stage_profile.cpp)
  void synchronize() const;
  int64_t syncsSoFar() const;
  StageProfile* profile_;
  torch::Device device_;
  std::chrono::steady_clock::time_point last_;
  std::unique_ptr<SyncCounter> syncs_;
  int64_t last_syncs_ = 0;
  int64_t raster_syncs_base_ = 0;  // raster::cudaHostSyncCount() when counting began
};

}  // namespace geogs::mapper
