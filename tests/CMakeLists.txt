# Tests: one sub-folder per source folder. geogs_add_test(NAME SOURCES ... LIBS ... [LABELS ...]).
# Names: a folder's test programs are <folder>[_<part>]_tests (core_tests, tracking_system_tests, raster_gpu_tests),
# their sources test_<what>.cpp (.cu for CUDA), shared helpers in support/ (header-only).
# Label `gpu`: needs an NVIDIA GPU; excluded from CI (scripts/test.sh runs ctest -LE gpu).
# Tests that need ../shared/data find it through GEOGS_SHARED_DATA and skip (GTEST_SKIP) if absent.
find_package(GTest REQUIRED)
include(GoogleTest)
get_filename_component(GEOGS_SHARED_DATA_DEFAULT "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)
set(GEOGS_SHARED_DATA "${GEOGS_SHARED_DATA_DEFAULT}" CACHE PATH "Shared real data (../shared/data)")

function(geogs_add_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE GEOGS_SHARED_DATA="${GEOGS_SHARED_DATA}"
                             GEOGS_SOURCE_DIR="${PROJECT_SOURCE_DIR}" GEOGS_BINARY_DIR="${CMAKE_BINARY_DIR}")
  geogs_set_warnings(${name})
  set(labels ${T_LABELS})
  if(NOT labels)
    set(labels cpu)
  endif()
  gtest_discover_tests(${name} PROPERTIES LABELS "${labels}" DISCOVERY_TIMEOUT 60)
endfunction()

# One folder per source folder it tests (support/ holds header-only helpers shared by all of them).
foreach(dir core datasets raster_cpu raster_gpu tracking mapper_core mapper system viewer fuzz)
  add_subdirectory(${dir})
endforeach()
