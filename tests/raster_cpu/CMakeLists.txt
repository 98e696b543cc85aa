# CPU reference rasterizer (cuda_rasterizer/cpu/): gradient checks and forward rules. CPU only, CI.
geogs_add_test(raster_cpu_tests
  SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_raster_cpu_forward.cpp
          ${CMAKE_CURRENT_SOURCE_DIR}/test_raster_cpu_gradients.cpp
          ${CMAKE_CURRENT_SOURCE_DIR}/test_tile_cull.cpp
  LIBS geogs_raster_cpu GTest::gmock)
# The tests compare float camera parameters and float kernels against double references on
# purpose; every such promotion is intended.
target_compile_options(raster_cpu_tests PRIVATE -Wno-double-promotion)
