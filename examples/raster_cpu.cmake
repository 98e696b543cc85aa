# CPU reference rasterizer benchmark (cuda_rasterizer/cpu/): build/bin/bench_raster_cpu.
if(TARGET geogs_raster_cpu)
  add_executable(bench_raster_cpu ${CMAKE_CURRENT_LIST_DIR}/bench_raster_cpu.cpp)
  target_link_libraries(bench_raster_cpu PRIVATE geogs_raster_cpu)
  geogs_set_warnings(bench_raster_cpu)
endif()
