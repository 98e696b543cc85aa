# viewer/ tests. The camera-control and overlay math needs no GL and always runs. The window tests (view_map
# --screenshot against the CPU rasterizer, a live run with --viewer) need the viewer and a display: each starts
# its own Xvfb (Mesa's software GL; scripts/install_deps.sh installs both) and skips, saying why, without one.
geogs_add_test(viewer_math_tests SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_camera_control.cpp LIBS geogs_viewer_math)

if(GEOGS_VIEWER_FOUND)
  geogs_add_test(viewer_window_tests SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_viewer_window.cpp
                 LIBS geogs_core)
  add_dependencies(viewer_window_tests view_map tum_rgbd render_trajectory generate_synthetic geogs_live_viewer)
endif()
