# Finds the project's dependencies once, for every module. Modules link imported targets only.
find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)  # core/json.h: every JSON file and line
find_package(CLI11 2.1 REQUIRED)  # core/command_line.h: the tools' and benchmarks' command lines
find_package(OpenMP)

# OpenCV: the tracker needs core, imgproc, features2d, calib3d. imgcodecs is not used anywhere
# (images are decoded with stb / libpng so that the GPU machine's minimal OpenCV suffices).
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc features2d calib3d)
find_package(Ceres REQUIRED)

# stb (header-only image codecs): Debian's libstb-dev puts headers in /usr/include/stb.
find_path(STB_INCLUDE_DIR stb_image.h PATH_SUFFIXES stb)
if(NOT STB_INCLUDE_DIR)
  message(FATAL_ERROR "stb_image.h not found: install libstb-dev (scripts/install_deps.sh)")
endif()
find_package(PNG REQUIRED)  # 16-bit depth PNG writing/reading (stb writes 8-bit only)

# libtorch: Debian's libtorch-dev (1.13, CPU) or a CUDA libtorch 2.x passed via CMAKE_PREFIX_PATH.
find_package(Torch REQUIRED)
set(GEOGS_TORCH_HAS_CUDA OFF)
if(TARGET torch_cuda OR TORCH_CUDA_LIBRARIES OR CAFFE2_USE_CUDA)
  set(GEOGS_TORCH_HAS_CUDA ON)
endif()

# CUDA kernels.
set(GEOGS_CUDA_KERNELS OFF)
if(NOT GEOGS_WITH_CUDA STREQUAL "OFF")
  include(CheckLanguage)
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
      set(CMAKE_CUDA_ARCHITECTURES 90)
    endif()
    enable_language(CUDA)
    set(CMAKE_CUDA_STANDARD 17)
    set(CMAKE_CUDA_STANDARD_REQUIRED ON)
    find_package(CUDAToolkit REQUIRED)
    set(GEOGS_CUDA_KERNELS ON)
  elseif(GEOGS_WITH_CUDA STREQUAL "ON")
    message(FATAL_ERROR "GEOGS_WITH_CUDA=ON but no CUDA compiler (nvcc) was found")
  endif()
  if(GEOGS_WITH_CUDA STREQUAL "ON" AND NOT GEOGS_TORCH_HAS_CUDA)
    message(FATAL_ERROR "GEOGS_WITH_CUDA=ON but libtorch (${Torch_DIR}) is not CUDA-enabled")
  endif()
endif()
# The mapper dispatches to CUDA only when both the kernels and a CUDA libtorch exist.
set(GEOGS_MAPPER_CUDA OFF)
if(GEOGS_CUDA_KERNELS AND GEOGS_TORCH_HAS_CUDA)
  set(GEOGS_MAPPER_CUDA ON)
endif()
# The profile's host-sync count needs libtorch's warning API of 2.1+ (c10::Warning objects, WarningUtils) and its
# CUDA sync debug mode: compile-checked, so that another libtorch only leaves the count out.
set(GEOGS_TORCH_SYNC_DEBUG OFF)
if(GEOGS_MAPPER_CUDA)
  include(CheckCXXSourceCompiles)
  set(CMAKE_REQUIRED_INCLUDES ${TORCH_INCLUDE_DIRS} ${CUDAToolkit_INCLUDE_DIRS})
  set(CMAKE_REQUIRED_FLAGS "-std=c++17 ${TORCH_CXX_FLAGS}")
  set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)
  check_cxx_source_compiles([=[
#include <c10/cuda/CUDAFunctions.h>
#include <c10/util/Exception.h>
#include <optional>
// The constructs of stage_profile.cpp's SyncCounter, so that a libtorch without one leaves the count out
// instead of breaking the build.
struct Counter : c10::WarningHandler {
  Counter() : previous(c10::cuda::warning_state().get_sync_debug_mode()) {
    guard.emplace(this);
    c10::cuda::warning_state().set_sync_debug_mode(c10::cuda::SyncDebugMode::L_WARN);
  }
  ~Counter() override { c10::cuda::warning_state().set_sync_debug_mode(previous); }
  void process(const c10::Warning& w) override { (void)w; ++n; }
  c10::cuda::SyncDebugMode previous;
  std::optional<c10::WarningUtils::WarningHandlerGuard> guard;
  long n = 0;
};
long f() {
  Counter c;
  return c.n;
}
]=] GEOGS_TORCH_SYNC_DEBUG_COMPILES)
  # A result variable of its own: check_cxx_source_compiles skips its test when the variable is already
  # defined, and GEOGS_TORCH_SYNC_DEBUG is (OFF, above).
  set(GEOGS_TORCH_SYNC_DEBUG ${GEOGS_TORCH_SYNC_DEBUG_COMPILES})
  unset(CMAKE_REQUIRED_INCLUDES)
  unset(CMAKE_REQUIRED_FLAGS)
  unset(CMAKE_TRY_COMPILE_TARGET_TYPE)
endif()
message(STATUS "GeoGS: CUDA kernels=${GEOGS_CUDA_KERNELS} torch CUDA=${GEOGS_TORCH_HAS_CUDA} "
               "mapper CUDA dispatch=${GEOGS_MAPPER_CUDA} (GEOGS_WITH_CUDA=${GEOGS_WITH_CUDA})")
