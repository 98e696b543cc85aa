// Built instead of cuda/*.cu when nvcc is absent: same symbols, reporting that CUDA is unavailable.
#include <stdexcept>

#include "cuda_rasterizer/rasterizer.h"

namespace geogs::raster {

bool cudaKernelsAvailable() { return false; }

int64_t cudaHostSyncCount() { return 0; }

CudaForwardState forwardCuda(const CameraParams&, const RasterSettings&, const GaussianInputs<float>&,
                             const RenderOutputs<float>&, const BufferAlloc&, const BufferAlloc&,
                             const BufferAlloc&, void*) {
  throw std::runtime_error("forwardCuda: this build has no CUDA kernels (configure with nvcc present)");
}

void backwardCuda(const CameraParams&, const RasterSettings&, const GaussianInputs<float>&,
                  const CudaForwardState&, const OutputGrads<float>&, const GaussianGrads<float>&, void*) {
  throw std::runtime_error("backwardCuda: this build has no CUDA kernels (configure with nvcc present)");
}

}  // namespace geogs::raster
