geogs_add_test(core_tests
  SOURCES test_image_io.cpp test_trajectory_io.cpp test_trajectory_eval.cpp test_camera_file.cpp test_camera_file_intrinsics.cpp test_camera_file_keys.cpp test_option_table.cpp test_atomic_file.cpp test_rgbd.cpp test_blocking_queue.cpp test_ordered_prefetcher.cpp test_json.cpp test_keyframe_log.cpp
  LIBS geogs_core)

# The command-line tool must reproduce the TUM benchmark's evaluate_ate.py figure and fail cleanly (registered
# only where the shared trajectories exist, since they are the tool's arguments).
if(EXISTS "${GEOGS_SHARED_DATA}/trajectories/freiburg1_xyz-groundtruth.txt")
  add_test(NAME cli_evaluate_trajectory_fr1_xyz
           COMMAND evaluate_trajectory ${GEOGS_SHARED_DATA}/trajectories/freiburg1_xyz-groundtruth.txt
                   ${GEOGS_SHARED_DATA}/trajectories/freiburg1_xyz-rgbdslam.txt)
  set_tests_properties(cli_evaluate_trajectory_fr1_xyz PROPERTIES LABELS cpu
                       PASS_REGULAR_EXPRESSION "\\{\"pairs\":786,\"ate_rmse_m\":0\\.01347[3-4]")
  add_test(NAME cli_evaluate_trajectory_missing_file
           COMMAND evaluate_trajectory ${GEOGS_SHARED_DATA}/trajectories/freiburg1_xyz-groundtruth.txt
                   /nonexistent/estimate.txt)
  set_tests_properties(cli_evaluate_trajectory_missing_file PROPERTIES LABELS cpu WILL_FAIL TRUE)
  # Bad input exits 2 (as every program here), not 1.
  add_test(NAME cli_evaluate_trajectory_bad_input_exits_2
           COMMAND sh -c "\"$<TARGET_FILE:evaluate_trajectory>\" \"$0\" /nonexistent/estimate.txt; test $? -eq 2"
                   ${GEOGS_SHARED_DATA}/trajectories/freiburg1_xyz-groundtruth.txt)
  set_tests_properties(cli_evaluate_trajectory_bad_input_exits_2 PROPERTIES LABELS cpu)
  # The README's `--rpe-frames N`: the interval in frames.
  add_test(NAME cli_evaluate_trajectory_rpe_frames
           COMMAND evaluate_trajectory ${GEOGS_SHARED_DATA}/trajectories/freiburg1_xyz-groundtruth.txt
                   ${GEOGS_SHARED_DATA}/trajectories/freiburg1_xyz-rgbdslam.txt --rpe-frames 10)
  set_tests_properties(cli_evaluate_trajectory_rpe_frames PROPERTIES LABELS cpu
                       PASS_REGULAR_EXPRESSION "\"rpe_delta\":10(\\.0)?,\"rpe_delta_unit\":\"frames\"")
  # No pose pair the interval apart: RPE null, not 0.
  add_test(NAME cli_evaluate_trajectory_no_rpe_pairs_is_null
           COMMAND evaluate_trajectory ${GEOGS_SHARED_DATA}/trajectories/freiburg1_xyz-groundtruth.txt
                   ${GEOGS_SHARED_DATA}/trajectories/freiburg1_xyz-rgbdslam.txt --rpe-delta 100000)
  set_tests_properties(cli_evaluate_trajectory_no_rpe_pairs_is_null PROPERTIES LABELS cpu
                       PASS_REGULAR_EXPRESSION "\"rpe_pairs\":0,\"rpe_trans_rmse_m\":null,\"rpe_rot_rmse_deg\":null")
endif()
