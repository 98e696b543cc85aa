# tests/mapper: the mapping thread and its pieces (options, seeding/scale rules, ED, keyframe schedule,
# pose updates, CPU end-to-end mapping on a synthetic sequence).
if(TARGET geogs_mapper)
  geogs_add_test(mapper_unit_tests
    SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_mapper_options.cpp
            ${CMAKE_CURRENT_SOURCE_DIR}/test_initialization.cpp
            ${CMAKE_CURRENT_SOURCE_DIR}/test_error_guided.cpp
            ${CMAKE_CURRENT_SOURCE_DIR}/test_keyframe_store.cpp
    LIBS geogs_mapper)
  if(TARGET geogs_datasets)
    geogs_add_test(mapper_thread_tests
      SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_gaussian_mapper.cpp
      LIBS geogs_mapper geogs_datasets)
  endif()
endif()
