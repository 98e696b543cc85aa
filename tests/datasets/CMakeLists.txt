geogs_add_test(datasets_tests
  SOURCES test_loaders.cpp test_bad_input.cpp test_synthetic.cpp
  LIBS geogs_datasets)

# The generator's command line: a small sequence must come out and be readable; bad input must fail.
add_test(NAME cli_generate_synthetic_small
         COMMAND generate_synthetic --out ${CMAKE_CURRENT_BINARY_DIR}/cli_synthetic --format replica --frames 3
                 --width 64 --height 48 --seed 3 --overwrite)
set_tests_properties(cli_generate_synthetic_small PROPERTIES LABELS cpu
                     PASS_REGULAR_EXPRESSION "\"format\":\"replica\",\"frames\":3")
add_test(NAME cli_generate_synthetic_bad_frames
         COMMAND generate_synthetic --out ${CMAKE_CURRENT_BINARY_DIR}/cli_bad --frames 0)
set_tests_properties(cli_generate_synthetic_bad_frames PROPERTIES LABELS cpu WILL_FAIL TRUE)

# ORB-trackability of the synthetic images (OpenCV's ORB, as the tracker uses).
geogs_add_test(datasets_orb_tests
  SOURCES test_synthetic_orb.cpp
  LIBS geogs_datasets opencv_core opencv_features2d)
