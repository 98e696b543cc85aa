# GPU parity tests (label gpu: need an NVIDIA GPU; CI only compiles them, scripts/test.sh runs
# ctest -LE gpu). Built whenever the CUDA kernels are (nvcc present).
if(GEOGS_CUDA_KERNELS)
  geogs_add_test(raster_gpu_tests
    SOURCES test_raster_parity.cpp test_cuda_ops.cpp
    LIBS geogs_raster_cuda geogs_raster_cpu CUDA::cudart
    LABELS gpu)
  # Host-only (label cpu, runs in CI): the CUDA projection helpers compiled for the host must match
  # the CPU reference bit for bit.
  geogs_add_test(raster_gpu_host_tests
    SOURCES test_projection_bits.cu
    LIBS geogs_raster_cpu CUDA::cudart)
  target_compile_options(raster_gpu_host_tests PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--expt-relaxed-constexpr>)
endif()
