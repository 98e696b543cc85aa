# geogs_core: the shared layer. Eigen + stb/libpng + yaml-cpp + nlohmann-json + CLI11 only; no OpenCV, no libtorch.
file(GLOB GEOGS_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(geogs_core ${GEOGS_CORE_SOURCES})
target_include_directories(geogs_core PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(geogs_core SYSTEM PRIVATE ${STB_INCLUDE_DIR})
target_link_libraries(geogs_core PUBLIC Eigen3::Eigen yaml-cpp nlohmann_json::nlohmann_json CLI11::CLI11
                      Threads::Threads PRIVATE PNG::PNG)
geogs_set_warnings(geogs_core)

# summary.json's "build": the commit is re-read at every build (a custom target that rewrites the generated
# file only when the commit or the dirty flag changes); the configuration at configure time.
set(GEOGS_BUILD_COMMIT_CPP ${CMAKE_BINARY_DIR}/generated/build_commit.cpp)
add_custom_target(geogs_build_commit
  COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DOUT=${GEOGS_BUILD_COMMIT_CPP}
          -P ${PROJECT_SOURCE_DIR}/cmake/GeogsBuildCommit.cmake
  BYPRODUCTS ${GEOGS_BUILD_COMMIT_CPP}
  COMMENT "GeoGS: build commit" VERBATIM)
target_sources(geogs_core PRIVATE ${GEOGS_BUILD_COMMIT_CPP})
add_dependencies(geogs_core geogs_build_commit)
string(TOUPPER "${CMAKE_BUILD_TYPE}" GEOGS_BUILD_TYPE_UPPER)
set(GEOGS_BUILD_CUDA_KERNELS 0)
set(GEOGS_BUILD_MAPPER_CUDA 0)
if(GEOGS_CUDA_KERNELS)
  set(GEOGS_BUILD_CUDA_KERNELS 1)
endif()
if(GEOGS_MAPPER_CUDA)
  set(GEOGS_BUILD_MAPPER_CUDA 1)
endif()
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/build_info.cpp PROPERTIES COMPILE_DEFINITIONS
  "GEOGS_BUILD_TYPE=\"${CMAKE_BUILD_TYPE}\";GEOGS_BUILD_CUDA_KERNELS=${GEOGS_BUILD_CUDA_KERNELS};GEOGS_BUILD_MAPPER_CUDA=${GEOGS_BUILD_MAPPER_CUDA};GEOGS_BUILD_COMPILER=\"${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION}\";GEOGS_BUILD_CXX_FLAGS=\"${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${GEOGS_BUILD_TYPE_UPPER}}\"")
