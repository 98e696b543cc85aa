# system/ tests. The unit tests need geogs_core only. The end-to-end test drives the tum_rgbd
# binary (full SLAM), evaluate_rendering and generate_synthetic on a short generated sequence.
geogs_add_test(system_unit_tests
  SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_system_unit.cpp ${CMAKE_CURRENT_SOURCE_DIR}/test_metrics_plots.cpp
  LIBS geogs_system_core)

geogs_add_test(system_e2e_tests SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_end_to_end.cpp LIBS geogs_system_core)
# The binaries it drives must be up to date when the test is built.
add_dependencies(system_e2e_tests tum_rgbd evaluate_rendering generate_synthetic)

# SlamSystem in-process (the API without the driver), checked against the ground truth and the tum_rgbd binary.
geogs_add_test(system_inprocess_tests SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_slam_system.cpp
               ${CMAKE_CURRENT_SOURCE_DIR}/test_keyframe_replay.cpp LIBS geogs_system)
add_dependencies(system_inprocess_tests tum_rgbd)
