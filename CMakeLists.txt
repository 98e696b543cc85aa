cmake_minimum_required(VERSION 3.18)
project(GeoGS_SLAM VERSION 0.1 LANGUAGES C CXX)

# ---------------------------------------------------------------------------------------------
# Options
#   GEOGS_WITH_CUDA = AUTO|ON|OFF
#     AUTO: the CUDA rasterizer kernels are compiled whenever nvcc is found (CI has nvcc but no GPU,
#           so the kernels are at least compiled there), and the mapper dispatches to them at run
#           time only when libtorch itself is CUDA-enabled (a PyTorch install's libtorch 2.x).
#     ON:   like AUTO but nvcc and a CUDA libtorch are required.
#     OFF:  CPU only (Debian's libtorch-dev 1.13).
#   CMAKE_CUDA_ARCHITECTURES defaults to 90 (H100/H200); override for other GPUs.
# ---------------------------------------------------------------------------------------------
set(GEOGS_WITH_CUDA "AUTO" CACHE STRING "Build CUDA kernels: AUTO, ON or OFF")
set_property(CACHE GEOGS_WITH_CUDA PROPERTY STRINGS AUTO ON OFF)
option(GEOGS_BUILD_TESTS "Build the GoogleTest suite" ON)
option(GEOGS_WERROR "Treat warnings as errors in project code" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_CUDA_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(GeogsWarnings)
include(GeogsDependencies)

# Layers, bottom-up (see README "Architecture"). Each folder is one library.
add_subdirectory(core)             # geogs_core: shared layer (camera, images, messages, queue, IO)
add_subdirectory(datasets)         # geogs_datasets: TUM / Replica / 7-Scenes loaders, synthetic generator
add_subdirectory(cuda_rasterizer)  # geogs_raster_cpu (+ geogs_raster_cuda): no libtorch
add_subdirectory(orb_slam3)        # geogs_tracking: no libtorch
add_subdirectory(gaussian_mapper)  # geogs_mapper: libtorch
add_subdirectory(system)           # geogs_system: wires tracker -> queue -> mapper
add_subdirectory(viewer)           # geogs_viewer (GLFW, OpenGL, Dear ImGui): above system/, optional
add_subdirectory(examples)

if(GEOGS_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
