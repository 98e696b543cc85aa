# Mapper core: Gaussian map, Adam, autograd rasterize function, losses, density control, PLY.
geogs_add_test(mapper_core_tests
  SOURCES test_adam.cpp test_gaussian_model.cpp test_density_control.cpp test_rasterize_function.cpp
          test_losses.cpp test_ply_io.cpp test_pose_refinement.cpp
  LIBS geogs_mapper)
# CUDA paths vs CPU (label gpu; built only when the mapper dispatches to CUDA).
if(GEOGS_MAPPER_CUDA)
  geogs_add_test(mapper_core_gpu_tests SOURCES test_mapper_core_gpu.cpp LIBS geogs_mapper LABELS gpu)
endif()
