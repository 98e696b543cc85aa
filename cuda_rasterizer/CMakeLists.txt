# cuda_rasterizer/: no libtorch anywhere in this folder.
#   geogs_raster_cpu  : cpu/*.cpp, the reference rasterizer (float and double), OpenMP across tiles.
#   geogs_raster_cuda : cuda/*.cu compiled by nvcc when GEOGS_CUDA_KERNELS; otherwise
#                       cuda_unavailable.cpp provides the same symbols (cudaKernelsAvailable() = false).
file(GLOB RASTER_CPU_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cpu/*.cpp)
add_library(geogs_raster_cpu ${RASTER_CPU_SOURCES})
target_include_directories(geogs_raster_cpu PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(geogs_raster_cpu PUBLIC Eigen3::Eigen)
if(OpenMP_CXX_FOUND)
  target_link_libraries(geogs_raster_cpu PUBLIC OpenMP::OpenMP_CXX)
endif()
geogs_set_warnings(geogs_raster_cpu)

file(GLOB RASTER_CUDA_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cuda/*.cu
     ${CMAKE_CURRENT_SOURCE_DIR}/cuda/*.cpp)
if(GEOGS_CUDA_KERNELS)
  add_library(geogs_raster_cuda ${RASTER_CUDA_SOURCES})
  target_include_directories(geogs_raster_cuda PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(geogs_raster_cuda PUBLIC CUDA::cudart)
  target_compile_options(geogs_raster_cuda PRIVATE
    $<$<COMPILE_LANGUAGE:CUDA>:--use_fast_math --expt-relaxed-constexpr -lineinfo>)
  set_target_properties(geogs_raster_cuda PROPERTIES CUDA_SEPARABLE_COMPILATION OFF)
  target_compile_definitions(geogs_raster_cuda PUBLIC GEOGS_HAVE_CUDA_KERNELS=1)
else()
  add_library(geogs_raster_cuda ${CMAKE_CURRENT_SOURCE_DIR}/cuda_unavailable.cpp)
  target_include_directories(geogs_raster_cuda PUBLIC ${PROJECT_SOURCE_DIR})
  geogs_set_warnings(geogs_raster_cuda)
endif()
