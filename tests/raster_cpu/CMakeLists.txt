# CPU reference rasterizer (cuda_rasterizer/cpu/): gradient checks and forward rules. CPU only, CI.
if(TARGET geogs_raster_cpu)
  geogs_add_test(raster_cpu_tests
    SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_raster_cpu_forward.cpp
            ${CMAKE_CURRENT_SOURCE_DIR}/test_raster_cpu_gradients.cpp
    LIBS geogs_raster_cpu GTest::gmock)
endif()
# The tests compare float camera parameters and float kernels against double references on
# purpose; every such promotion is intended.
if(TARGET raster_cpu_tests)
  target_compile_options(raster_cpu_tests PRIVATE -Wno-double-promotion)
endif()
