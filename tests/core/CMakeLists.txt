geogs_add_test(core_foundation_tests
  SOURCES test_image_io.cpp test_trajectory_io.cpp test_trajectory_eval.cpp test_camera_yaml.cpp test_atomic_file.cpp
  LIBS geogs_core)

# The command-line tool must reproduce the TUM benchmark's evaluate_ate.py figure and fail cleanly.
if(TARGET evaluate_trajectory AND EXISTS "${GEOGS_SHARED_DATA}/trajectories/freiburg1_xyz-groundtruth.txt")
  add_test(NAME cli_evaluate_trajectory_fr1_xyz
           COMMAND evaluate_trajectory ${GEOGS_SHARED_DATA}/trajectories/freiburg1_xyz-groundtruth.txt
                   ${GEOGS_SHARED_DATA}/trajectories/freiburg1_xyz-rgbdslam.txt)
  set_tests_properties(cli_evaluate_trajectory_fr1_xyz PROPERTIES LABELS cpu
                       PASS_REGULAR_EXPRESSION "\\{\"pairs\": 786, \"ate_rmse_m\": 0\\.01347[3-4]")
  add_test(NAME cli_evaluate_trajectory_missing_file
           COMMAND evaluate_trajectory ${GEOGS_SHARED_DATA}/trajectories/freiburg1_xyz-groundtruth.txt
                   /nonexistent/estimate.txt)
  set_tests_properties(cli_evaluate_trajectory_missing_file PROPERTIES LABELS cpu WILL_FAIL TRUE)
endif()
