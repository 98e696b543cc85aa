# geogs_core: the shared layer. Eigen + stb/libpng + yaml-cpp only; no OpenCV, no libtorch.
file(GLOB GEOGS_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(geogs_core ${GEOGS_CORE_SOURCES})
target_include_directories(geogs_core PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(geogs_core SYSTEM PRIVATE ${STB_INCLUDE_DIR})
target_link_libraries(geogs_core PUBLIC Eigen3::Eigen yaml-cpp Threads::Threads PRIVATE PNG::PNG)
geogs_set_warnings(geogs_core)
