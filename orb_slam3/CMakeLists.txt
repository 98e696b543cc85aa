# geogs_tracking: ORB-SLAM3-style RGB-D tracking, local mapping and loop closing.
# OpenCV (core imgproc features2d calib3d), Eigen, Ceres, Threads only: no libtorch, no mapper includes.
file(GLOB GEOGS_TRACKING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(geogs_tracking ${GEOGS_TRACKING_SOURCES})
target_include_directories(geogs_tracking PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(geogs_tracking
  PUBLIC geogs_core Eigen3::Eigen opencv_core opencv_imgproc opencv_features2d opencv_calib3d Threads::Threads
  PRIVATE Ceres::ceres yaml-cpp)
if(NOT TARGET Ceres::ceres)
  target_link_libraries(geogs_tracking PRIVATE ${CERES_LIBRARIES})
endif()
geogs_set_warnings(geogs_tracking)
