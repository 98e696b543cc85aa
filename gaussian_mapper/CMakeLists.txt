# geogs_mapper: the Gaussian map, the torch autograd rasterize function, losses, density control,
# the paper's TPD/CS/ED and the mapping thread. The only module that includes libtorch.
file(GLOB MAPPER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(geogs_mapper ${MAPPER_SOURCES})
target_include_directories(geogs_mapper PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(geogs_mapper PUBLIC geogs_core geogs_raster_cpu geogs_raster_cuda ${TORCH_LIBRARIES}
                      yaml-cpp)
target_compile_options(geogs_mapper PUBLIC ${TORCH_CXX_FLAGS})
if(GEOGS_MAPPER_CUDA)
  target_compile_definitions(geogs_mapper PUBLIC GEOGS_MAPPER_CUDA=1)
  if(GEOGS_TORCH_SYNC_DEBUG)
    target_compile_definitions(geogs_mapper PRIVATE GEOGS_TORCH_SYNC_DEBUG=1)
  endif()
endif()
if(OpenMP_CXX_FOUND)
  target_link_libraries(geogs_mapper PUBLIC OpenMP::OpenMP_CXX)
endif()
geogs_set_warnings(geogs_mapper)
