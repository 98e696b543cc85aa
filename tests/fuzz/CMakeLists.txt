# Fuzz targets for the readers of untrusted input files (see README "Fuzzing"); all but ply_load without libtorch.
# One source per target, built two ways:
#  - the normal build: each target is linked with replay_main.cpp and registered as the ctest test
#    fuzz_replay_<name> (label cpu), which runs the seed corpus corpus/<name>/ and every input that once was
#    a finding, regressions/<name>/;
#  - GEOGS_FUZZ=ON (scripts/fuzz.sh; clang with -fsanitize=fuzzer-no-link,address,undefined in the flags):
#    linked with libFuzzer, and run by scripts/fuzz.sh.
# The mapper's option and PLY readers are compiled into their targets from source (mapper_options.cpp and
# ply_header.cpp include no torch) rather than linked from geogs_mapper, which links libtorch.
option(GEOGS_FUZZ "Link the fuzz targets with libFuzzer (clang; see scripts/fuzz.sh)" OFF)
set(GEOGS_FUZZ_DIR ${CMAKE_CURRENT_SOURCE_DIR})

function(geogs_add_fuzz_target name)
  cmake_parse_arguments(F "" "CORPUS" "SOURCES;LIBS" ${ARGN})
  if(NOT F_CORPUS)
    set(F_CORPUS ${name})
  endif()
  set(exe fuzz_${name})
  if(GEOGS_FUZZ)
    add_executable(${exe} ${F_SOURCES})
    target_link_options(${exe} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(${exe} ${F_SOURCES} ${GEOGS_FUZZ_DIR}/replay_main.cpp)
    add_test(NAME fuzz_replay_${name}
             COMMAND ${exe} ${GEOGS_FUZZ_DIR}/corpus/${F_CORPUS} ${GEOGS_FUZZ_DIR}/regressions/${F_CORPUS})
    set_tests_properties(fuzz_replay_${name} PROPERTIES LABELS cpu TIMEOUT 300)
  endif()
  target_link_libraries(${exe} PRIVATE ${F_LIBS})
  geogs_set_warnings(${exe})
endfunction()

geogs_add_fuzz_target(camera_file
  SOURCES fuzz_camera_file.cpp LIBS geogs_core)
geogs_add_fuzz_target(mapper_options
  SOURCES fuzz_mapper_options.cpp ${PROJECT_SOURCE_DIR}/gaussian_mapper/mapper_options.cpp LIBS geogs_core)
geogs_add_fuzz_target(trajectory SOURCES fuzz_trajectory.cpp LIBS geogs_core)
geogs_add_fuzz_target(keyframe_log SOURCES fuzz_keyframe_log.cpp LIBS geogs_core)
geogs_add_fuzz_target(dataset_lists SOURCES fuzz_dataset_lists.cpp LIBS geogs_datasets)
geogs_add_fuzz_target(image SOURCES fuzz_image.cpp LIBS geogs_core)
geogs_add_fuzz_target(ply_header
  SOURCES fuzz_ply_header.cpp ${PROJECT_SOURCE_DIR}/gaussian_mapper/ply_header.cpp LIBS geogs_core)
# loadPly as a whole, libtorch included, on the PLY inputs (replayed in CI; fuzzed by scripts/fuzz.sh only when
# named, --targets ply_load, since its sanitizer build compiles the mapper).
geogs_add_fuzz_target(ply_load SOURCES fuzz_ply_load.cpp LIBS geogs_mapper CORPUS ply_header)
