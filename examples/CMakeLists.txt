# The programs users run (binaries land in build/bin/).
#
#   RGB-D SLAM, one per dataset layout (all share system/rgbd_driver.cpp): tum_rgbd, replica_rgbd, sevenscenes_rgbd
#   Evaluation: evaluate_trajectory (ATE / RPE as the TUM tools), evaluate_rendering (PSNR, SSIM and, given a
#     TorchScript module, LPIPS of a saved map at every pose), render_trajectory (a saved map along a trajectory)
#   Data: generate_synthetic (generated RGB-D sequences in TUM / Replica / 7-Scenes layout)
#   Viewer: view_map (a saved map in the window; with the viewer only)
#   Benchmarks (a table and a JSON line each): bench_tracking, bench_raster_cpu, bench_mapper_core, and
#     bench_rasterizer (CUDA kernels against the CPU reference; with the CUDA kernels only)
function(geogs_add_program name)
  add_executable(${name} ${CMAKE_CURRENT_SOURCE_DIR}/${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN})
  geogs_set_warnings(${name})
endfunction()

foreach(example tum_rgbd replica_rgbd sevenscenes_rgbd)
  geogs_add_program(${example} geogs_system)
  if(GEOGS_VIEWER_FOUND)
    add_dependencies(${example} geogs_live_viewer)  # loaded at run time with --viewer, never linked
  endif()
endforeach()

geogs_add_program(evaluate_trajectory geogs_datasets)
geogs_add_program(evaluate_rendering geogs_system_render geogs_datasets)
geogs_add_program(render_trajectory geogs_system_render geogs_core)
geogs_add_program(generate_synthetic geogs_datasets)
if(OpenMP_CXX_FOUND)
  target_link_libraries(generate_synthetic PRIVATE OpenMP::OpenMP_CXX)
endif()
if(GEOGS_VIEWER_FOUND)
  geogs_add_program(view_map geogs_viewer geogs_system)
endif()

geogs_add_program(bench_tracking geogs_tracking geogs_datasets geogs_core)
geogs_add_program(bench_raster_cpu geogs_raster_cpu geogs_core)
geogs_add_program(bench_mapper_core geogs_mapper)
if(GEOGS_CUDA_KERNELS)
  geogs_add_program(bench_rasterizer geogs_raster_cuda geogs_raster_cpu geogs_core CUDA::cudart)
endif()
