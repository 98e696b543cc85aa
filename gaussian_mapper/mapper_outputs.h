// What a mapping run leaves on disk:
//   map.ply            the final map in the standard 3DGS PLY layout (ply_io.h)
//   cameras.json       keyframe cameras in 3DGS's cameras.json layout (id, img_name, width, height,
//                      position = camera centre in world, rotation = R_world_cam rows, fx, fy) plus
//                      timestamp and the row-major 4x4 T_cam_world
//   renders/kf_<id>.png  a render of every keyframe at training resolution
//   training_log.csv   iteration,loss,l1,gaussians,time_s,keyframe_id,level
//   mapper_stats.json  keyframes, Gaussians, iterations, losses, ED/densify counts, peak memory
#pragma once

#include <torch/torch.h>

#include <string>
#include <vector>

#include "core/image.h"
#include "gaussian_mapper/keyframe_store.h"

namespace geogs::mapper {

struct MapperStats;
struct TrainingLogRow;

/// (3, H, W) float in [0, 1] (any device) -> 8-bit RGB (rounded, clamped).
ImageRGB8 tensorToRgb8(const torch::Tensor& image);
/// (H, W) or (1, H, W) float -> ImageF.
ImageF tensorToImageF(const torch::Tensor& image);

void writeCamerasJson(const std::string& path, const KeyframeStore& store);
void writeTrainingLogCsv(const std::string& path, const std::vector<TrainingLogRow>& rows);
/// `profile_stages`: also write the per-stage profile (output.profile_stages).
void writeMapperStatsJson(const std::string& path, const MapperStats& stats, bool profile_stages = false);

/// Current peak resident set size of this process in bytes (getrusage).
int64_t peakRssBytes();
/// Peak bytes allocated by the CUDA caching allocator on `device` (0 on CPU or CPU-only builds).
int64_t peakCudaBytes(const torch::Device& device);
/// Starts a new peak for peakCudaBytes (after a device synchronisation, so that no queued work is counted in the
/// old window); no-op on CPU or CPU-only builds.
void resetPeakCudaBytes(const torch::Device& device);
/// Caps what the CUDA caching allocator may hold on `device` at `bytes` (its per-process memory fraction of the
/// card's total), so that a larger card answers "does it fit in N GiB" for a smaller one. Allocations past the cap
/// fail as out of memory, as they would on the smaller card; the CUDA context and the driver's own memory lie
/// outside the cap (a smaller card has them too, outside its usable memory). Throws when `device` is not CUDA,
/// when the build has no CUDA, or when `bytes` exceeds the card's memory. Makes `device` the current CUDA device
/// (cudaMemGetInfo reads the current one). Returns the card's total bytes.
int64_t limitCudaMemory(const torch::Device& device, int64_t bytes);

}  // namespace geogs::mapper
