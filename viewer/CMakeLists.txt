# viewer/: the window above system/ (nothing below it depends on GL).
#
#   geogs_viewer_math : camera control (orbit, fly, follow) and overlay geometry. Eigen only: always built, so
#                       its unit tests always run.
#   geogs_viewer      : the GLFW + OpenGL + Dear ImGui window (viewer_app, gl_window); view_map links it.
#   geogs_live_viewer : a MODULE (lib/libgeogs_live_viewer.so) that the RGB-D examples dlopen with --viewer
#                       (system/live_viewer_loader.cpp), so that a run without --viewer never maps a GL library.
#
# GEOGS_WITH_VIEWER = AUTO (built when GLFW, OpenGL and Dear ImGui are found; the GPU prefix builds have none
# and stay as they are), ON (required) or OFF.
set(GEOGS_WITH_VIEWER "AUTO" CACHE STRING "Build the viewer: AUTO, ON or OFF")
set_property(CACHE GEOGS_WITH_VIEWER PROPERTY STRINGS AUTO ON OFF)

add_library(geogs_viewer_math
  ${CMAKE_CURRENT_SOURCE_DIR}/camera_control.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/overlay_geometry.cpp)
target_include_directories(geogs_viewer_math PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(geogs_viewer_math PUBLIC geogs_core Eigen3::Eigen)
geogs_set_warnings(geogs_viewer_math)

set(GEOGS_VIEWER_FOUND OFF)
if(NOT GEOGS_WITH_VIEWER STREQUAL "OFF")
  find_package(glfw3 CONFIG QUIET)
  set(OpenGL_GL_PREFERENCE GLVND)
  find_package(OpenGL QUIET)
  find_package(PkgConfig QUIET)
  if(PkgConfig_FOUND)
    pkg_check_modules(IMGUI QUIET IMPORTED_TARGET imgui)
  endif()
  if(TARGET glfw AND OpenGL_FOUND AND IMGUI_FOUND)
    set(GEOGS_VIEWER_FOUND ON)
  elseif(GEOGS_WITH_VIEWER STREQUAL "ON")
    message(FATAL_ERROR "GEOGS_WITH_VIEWER=ON but GLFW (${glfw3_FOUND}), OpenGL (${OpenGL_FOUND}) or Dear ImGui "
                        "(${IMGUI_FOUND}) is missing: apt install libglfw3-dev libgl-dev libimgui-dev")
  else()
    message(STATUS "GeoGS: viewer off (needs libglfw3-dev, libgl-dev and libimgui-dev)")
  endif()
endif()
set(GEOGS_VIEWER_FOUND ${GEOGS_VIEWER_FOUND} PARENT_SCOPE)

if(GEOGS_VIEWER_FOUND)
  add_library(geogs_viewer
    ${CMAKE_CURRENT_SOURCE_DIR}/gl_window.cpp
    ${CMAKE_CURRENT_SOURCE_DIR}/viewer_app.cpp)
  # Debian's libimgui-dev puts the GLFW / OpenGL 3 backends' headers in imgui/backends (the code is in libimgui.a).
  target_include_directories(geogs_viewer PUBLIC ${PROJECT_SOURCE_DIR} ${IMGUI_INCLUDEDIR}/backends)
  # Dear ImGui 1.86's OpenGL 3 backend loads GL itself (dlopen), hence CMAKE_DL_LIBS.
  target_link_libraries(geogs_viewer PUBLIC geogs_viewer_math geogs_system_core geogs_core glfw OpenGL::GL
                        PkgConfig::IMGUI ${CMAKE_DL_LIBS} Threads::Threads)
  geogs_set_warnings(geogs_viewer)

  add_library(geogs_live_viewer MODULE ${CMAKE_CURRENT_SOURCE_DIR}/live_viewer_module.cpp)
  target_link_libraries(geogs_live_viewer PRIVATE geogs_viewer)
  geogs_set_warnings(geogs_live_viewer)
endif()
