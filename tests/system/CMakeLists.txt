# system/ tests. The unit tests need geogs_core only. The end-to-end test drives the tum_rgbd
# binary (full SLAM), evaluate_rendering and generate_synthetic on a short generated sequence;
# until those targets exist it is compiled with GEOGS_E2E_READY=0 and skips, saying what is missing.
geogs_add_test(system_unit_tests
  SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_system_unit.cpp ${CMAKE_CURRENT_SOURCE_DIR}/test_metrics_plots.cpp
  LIBS geogs_system_core)

set(E2E_MISSING "")
foreach(t tum_rgbd evaluate_rendering generate_synthetic)
  if(NOT TARGET ${t})
    list(APPEND E2E_MISSING ${t})
  endif()
endforeach()
geogs_add_test(system_e2e_tests SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_end_to_end.cpp LIBS geogs_system_core)
if(E2E_MISSING)
  string(REPLACE ";" " " E2E_MISSING_TEXT "${E2E_MISSING}")
  target_compile_definitions(system_e2e_tests PRIVATE GEOGS_E2E_READY=0 GEOGS_E2E_MISSING="${E2E_MISSING_TEXT}")
else()
  target_compile_definitions(system_e2e_tests PRIVATE GEOGS_E2E_READY=1)
  # The binaries it drives must be up to date when the test is built.
  add_dependencies(system_e2e_tests tum_rgbd evaluate_rendering generate_synthetic)
endif()
