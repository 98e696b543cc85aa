// Warm-up of the mapper's device code before the first keyframe.
//
// On CUDA the first use of a kernel loads its module (lazy loading, the default since CUDA 11.7), the first
// batched matrix product creates cuBLAS's handle, and the caching allocator's first blocks and the page-locked
// staging buffers are allocated on first need. In a real run those one-time costs land in the first calls of
// each stage: on an H200 host, ~70 ms in the first density-control build, ~80 ms in the first ED draw, ~30 ms
// in the first density decision and ~0.3 s in the first keyframe's upload and seeding (BENCHMARKS.md,
// "Session 20"), i.e. stalls of the mapping loop while the tracker already sends keyframes. The mapper thread
// instead runs the whole loop on a small generated keyframe set while it waits for the first message:
// training iterations, density control (a pass that clones, one that splits), ED, seeding from map points and
// from depth at keypoints, in scratch mappers whose maps are then dropped.
#pragma once

#include <torch/torch.h>

#include <vector>

#include "gaussian_mapper/gaussian_mapper.h"  // MapperStats, GaussianMapperOptions

namespace geogs::mapper {

struct WarmUpSummary {
  double seconds = 0.0;
  /// The scratch mappers' stats (the clone pass, the split pass): which of the loop's paths the warm-up went
  /// through.
  std::vector<MapperStats> passes;
};

/// Runs two scratch mappers with `options`' switches (TPD, CS rule, ED, pyramid, smoothing filter) over three
/// generated 320x240 keyframes of a textured plane: 6 iterations each, density control at iterations 3, 6
/// and 9 with every seen Gaussian over the gradient threshold (the first pass clones all of them, the second
/// splits all of them), ED every 4. Nothing of it is kept; the caller's own mapper and
/// generators are untouched (the scratch mapper draws from its own).
WarmUpSummary warmUpMapperKernels(const GaussianMapperOptions& options, const torch::Device& device);

}  // namespace geogs::mapper
