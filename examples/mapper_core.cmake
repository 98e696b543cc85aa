# Mapper-core benchmark (gaussian_mapper/: autograd render, losses, Adam, density control, PLY):
# build/bin/bench_mapper_core.
if(TARGET geogs_mapper)
  add_executable(bench_mapper_core ${CMAKE_CURRENT_LIST_DIR}/bench_mapper_core.cpp)
  target_link_libraries(bench_mapper_core PRIVATE geogs_mapper)
  geogs_set_warnings(bench_mapper_core)
endif()
