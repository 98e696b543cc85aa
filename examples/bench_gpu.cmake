# GPU benchmark of the rasterizer and the fused mapping-step ops; needs the CUDA kernels.
if(GEOGS_CUDA_KERNELS AND TARGET geogs_raster_cuda AND TARGET geogs_raster_cpu)
  add_executable(bench_rasterizer ${CMAKE_CURRENT_LIST_DIR}/bench_rasterizer.cpp)
  target_link_libraries(bench_rasterizer PRIVATE geogs_raster_cuda geogs_raster_cpu CUDA::cudart)
  geogs_set_warnings(bench_rasterizer)
endif()
