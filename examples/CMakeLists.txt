# Executables. Each topic has its own fragment examples/<topic>.cmake (so that authors do not
# collide); every binary lands in build/bin/.
file(GLOB EXAMPLE_FRAGMENTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cmake)
foreach(fragment ${EXAMPLE_FRAGMENTS})
  include(${fragment})
endforeach()
