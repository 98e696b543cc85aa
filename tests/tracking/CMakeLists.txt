# Tests of the tracking front end.
geogs_add_test(tracking_unit_tests
  SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_orb_extractor.cpp
          ${CMAKE_CURRENT_SOURCE_DIR}/test_optimizer.cpp ${CMAKE_CURRENT_SOURCE_DIR}/test_vocabulary.cpp
          ${CMAKE_CURRENT_SOURCE_DIR}/test_global_ba.cpp ${CMAKE_CURRENT_SOURCE_DIR}/test_dense_depth.cpp
          ${CMAKE_CURRENT_SOURCE_DIR}/test_map.cpp ${CMAKE_CURRENT_SOURCE_DIR}/test_rolling_shutter.cpp
  LIBS geogs_tracking)
geogs_add_test(tracking_system_tests
  SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_tracker_synthetic.cpp
  LIBS geogs_tracking)
# Real Kinect frames (../shared/data; the test skips without them).
geogs_add_test(tracking_real_tests
  SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_tracker_real.cpp
  LIBS geogs_tracking geogs_datasets)
