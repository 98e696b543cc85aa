// libtorch version shims and small tensor-checking helpers shared by the mapper.
//
// The mapper must compile against Debian's libtorch 1.13 (CPU) and a CUDA libtorch 2.x. Everything
// here uses only APIs that exist unchanged in both; version-dependent spellings are wrapped below so
// that the rest of gaussian_mapper/ never tests TORCH_VERSION_* itself.
#pragma once

#include <torch/torch.h>
#include <torch/version.h>

#include <cstdint>
#include <sstream>
#include <string>
#include <vector>

#include "core/error.h"

#ifdef GEOGS_MAPPER_CUDA
#include <c10/cuda/CUDAStream.h>
#endif

namespace geogs::mapper {

/// libtorch major version this translation unit was compiled against (1 or 2).
constexpr int kTorchVersionMajor = TORCH_VERSION_MAJOR;

/// Shape of a tensor as "[a, b, c]" for error messages.
inline std::string shapeString(const torch::Tensor& t) {
  if (!t.defined()) return "<undefined>";
  std::ostringstream os;
  os << "[";
  for (int64_t i = 0; i < t.dim(); ++i) os << (i ? ", " : "") << t.size(i);
  os << "]";
  return os.str();
}

/// Throws InputError "<where>: <name> has shape [..]: must be [..]" unless `t` is defined and has
/// exactly the given shape; an entry of -1 in `shape` matches any size.
inline void checkShape(const torch::Tensor& t, const std::vector<int64_t>& shape, const std::string& where,
                       const std::string& name) {
  bool ok = t.defined() && t.dim() == static_cast<int64_t>(shape.size());
  for (size_t i = 0; ok && i < shape.size(); ++i) ok = shape[i] < 0 || t.size(static_cast<int64_t>(i)) == shape[i];
  if (!ok) {
    std::ostringstream want;
    want << "[";
    for (size_t i = 0; i < shape.size(); ++i) want << (i ? ", " : "") << (shape[i] < 0 ? std::string("*") : std::to_string(shape[i]));
    want << "]";
    throwInputError(where, name + " shape", shapeString(t), "must be " + want.str());
  }
}

/// Throws InputError unless every element of the floating-point tensor `t` is finite.
/// Synchronises with the device (one scalar read); use in API entry points, not inner loops.
inline void checkFinite(const torch::Tensor& t, const std::string& where, const std::string& name) {
  if (t.numel() == 0) return;
  const torch::Tensor bad = torch::logical_not(torch::isfinite(t));
  const int64_t n_bad = bad.sum().item<int64_t>();
  if (n_bad > 0) {
    throwInputError(where, name, std::to_string(n_bad) + " non-finite values",
                    "must contain only finite numbers");
  }
}

/// Raw pointer to the current CUDA stream of `device` as void* (the rasterizer contract takes the
/// stream type-erased so that cuda_rasterizer/ needs no torch headers). nullptr on CPU builds.
inline void* currentCudaStream([[maybe_unused]] const torch::Device& device) {
#ifdef GEOGS_MAPPER_CUDA
  // c10::cuda::getCurrentCUDAStream(index).stream() has the same spelling in 1.13 and 2.x.
  return static_cast<void*>(c10::cuda::getCurrentCUDAStream(device.index()).stream());
#else
  return nullptr;
#endif
}

/// A host tensor on `device`, without a host sync on CUDA: staged through page-locked memory and copied
/// asynchronously on the current stream (a copy from pageable memory waits for the stream; the pinned block
/// is not reused before the copy has run: the caching host allocator records the copy's event). Off CUDA a
/// copy. Either way the result is contiguous and never aliases `host` (which may be a view of a caller's buffer,
/// strided: the one host copy also makes the layout, e.g. an interleaved image's channels first).
inline torch::Tensor toDeviceAsync(const torch::Tensor& host, const torch::Device& device) {
  if (!device.is_cuda()) return host.clone(at::MemoryFormat::Contiguous).to(device);
  torch::Tensor pinned = torch::empty(host.sizes(), host.options().pinned_memory(true));
  pinned.copy_(host);
  return pinned.to(device, /*non_blocking=*/true);
}

/// Boolean row mask -> int64 row indices, on the mask's device. torch::nonzero returns (K, 1)
/// in both versions; squeeze to (K).
inline torch::Tensor maskToIndices(const torch::Tensor& mask) {
  return torch::nonzero(mask).view({-1});
}

/// Clears the gradient of a leaf tensor in place. (Tensor::grad() returns a mutable reference in
/// both 1.13 and 2.x; resetting it to an undefined tensor is what zero_grad(set_to_none) does.)
inline void clearGrad(torch::Tensor& t) {
  if (t.defined() && t.grad().defined()) t.mutable_grad() = torch::Tensor();
}

}  // namespace geogs::mapper
