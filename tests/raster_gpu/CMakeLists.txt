# GPU parity tests (label gpu: need an NVIDIA GPU; CI only compiles them, scripts/test.sh runs
# ctest -LE gpu). Built whenever the CUDA kernels are (nvcc present).
if(GEOGS_CUDA_KERNELS)
  geogs_add_test(test_raster_gpu
    SOURCES raster_parity_test.cpp cuda_ops_test.cpp
    LIBS geogs_raster_cuda geogs_raster_cpu CUDA::cudart
    LABELS gpu)
  # Host-only (label cpu, runs in CI): the CUDA projection helpers compiled for the host must match
  # the CPU reference bit for bit.
  geogs_add_test(test_raster_cuda_host
    SOURCES projection_bits_test.cu
    LIBS geogs_raster_cpu CUDA::cudart)
  target_compile_options(test_raster_cuda_host PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--expt-relaxed-constexpr>)
endif()
