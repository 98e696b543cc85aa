# system/ tests. The unit tests need geogs_core only. The end-to-end test drives the tum_rgbd
# binary (full SLAM) and evaluate_rendering on a short generated synthetic sequence; until the
# tracker, mapper and generator exist it is compiled with GEOGS_E2E_READY=0 and skips, saying why.
geogs_add_test(system_unit_tests
  SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_system_unit.cpp ${CMAKE_CURRENT_SOURCE_DIR}/test_metrics_plots.cpp
  LIBS geogs_system_core)
