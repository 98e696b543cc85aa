# tests/mapper: the mapping thread and its pieces (options, seeding/scale rules, ED, keyframe schedule,
# pose updates, CPU end-to-end mapping on a synthetic sequence).
geogs_add_test(mapper_unit_tests
  SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_mapper_options.cpp
          ${CMAKE_CURRENT_SOURCE_DIR}/test_initialization.cpp
          ${CMAKE_CURRENT_SOURCE_DIR}/test_error_guided.cpp
          ${CMAKE_CURRENT_SOURCE_DIR}/test_keyframe_store.cpp
          ${CMAKE_CURRENT_SOURCE_DIR}/test_smoothing_filter.cpp
  LIBS geogs_mapper)
geogs_add_test(mapper_thread_tests
  SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_gaussian_mapper.cpp
          ${CMAKE_CURRENT_SOURCE_DIR}/test_photo_slam_baseline.cpp
  LIBS geogs_mapper geogs_datasets)
if(GEOGS_MAPPER_CUDA)
  geogs_add_test(mapper_thread_gpu_tests SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_mapper_gpu.cpp
                 LIBS geogs_mapper geogs_datasets LABELS gpu)
endif()
# Manual CPU-budget measurement on the shared 7-Scenes frames (DISABLED test; see the source), and the
# evaluation's downsample checked against the mapper's training targets.
geogs_add_test(mapper_sevenscenes_tests
  SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_sevenscenes_cpu_budget.cpp ${CMAKE_CURRENT_SOURCE_DIR}/test_training_targets.cpp
  LIBS geogs_mapper geogs_datasets geogs_system_core)
