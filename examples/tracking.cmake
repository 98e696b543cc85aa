# Tracking-only benchmark: build/bin/bench_tracking.
if(TARGET geogs_tracking AND TARGET geogs_datasets)
  add_executable(bench_tracking ${CMAKE_CURRENT_LIST_DIR}/bench_tracking.cpp)
  target_link_libraries(bench_tracking PRIVATE geogs_tracking geogs_datasets geogs_core)
  geogs_set_warnings(bench_tracking)
endif()
