# geogs_datasets: TUM / Replica / 7-Scenes loaders and the synthetic sequence generator.
# Depends on geogs_core only (no OpenCV, no libtorch).
file(GLOB GEOGS_DATASETS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(geogs_datasets ${GEOGS_DATASETS_SOURCES})
target_link_libraries(geogs_datasets PUBLIC geogs_core)
if(OpenMP_CXX_FOUND)
  # The synthetic generator renders frames in parallel.
  target_link_libraries(geogs_datasets PRIVATE OpenMP::OpenMP_CXX)
endif()
geogs_set_warnings(geogs_datasets)
