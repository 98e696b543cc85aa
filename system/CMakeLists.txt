# system/: the thin layer that wires the tracker to the Gaussian mapper, plus what the example
# binaries share.
#
#   geogs_system_core : depends on geogs_core only (argument parsing, run statistics and
#                       summary.json, the output directory's lock, --realtime pacing, Ctrl-C, the
#                       ground-truth keyframe feeder,
#                       CPU image metrics, PNG plots, the live viewer's GL-free interface and its
#                       loader). Always built, so its tests always run.
#   geogs_system      : SlamSystem (tracker in the caller's thread -> listener -> mapper thread) and
#                       the shared example driver, over the tracker, the mapper and the datasets.
#   geogs_system_render : renders a saved PLY map at given poses (evaluation tools); needs the mapper.
add_library(geogs_system_core
  ${CMAKE_CURRENT_SOURCE_DIR}/gt_feeder.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/image_metrics.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/live_view.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/live_viewer_loader.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/output_dir.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/pacing.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/plots.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/run_args.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/run_stats.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/stop_signal.cpp)
target_include_directories(geogs_system_core PUBLIC ${PROJECT_SOURCE_DIR})
# CMAKE_DL_LIBS: live_viewer_loader.cpp dlopens the viewer library (only with --viewer).
target_link_libraries(geogs_system_core PUBLIC geogs_core Eigen3::Eigen Threads::Threads ${CMAKE_DL_LIBS})
if(OpenMP_CXX_FOUND)
  # image_metrics.cpp parallelises the SSIM window over rows (deterministic for any thread count).
  target_link_libraries(geogs_system_core PRIVATE OpenMP::OpenMP_CXX)
endif()
geogs_set_warnings(geogs_system_core)

add_library(geogs_system_render ${CMAKE_CURRENT_SOURCE_DIR}/map_render.cpp)
target_include_directories(geogs_system_render PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(geogs_system_render PUBLIC geogs_system_core geogs_mapper)
geogs_set_warnings(geogs_system_render)

add_library(geogs_system
  ${CMAKE_CURRENT_SOURCE_DIR}/slam_system.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/keyframe_replay.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/live_source.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/rgbd_driver.cpp)
target_include_directories(geogs_system PUBLIC ${PROJECT_SOURCE_DIR})
# The mapper is linked here and into examples only, never into orb_slam3.
target_link_libraries(geogs_system PUBLIC geogs_system_core geogs_system_render geogs_tracking geogs_mapper
                      geogs_datasets)
geogs_set_warnings(geogs_system)
