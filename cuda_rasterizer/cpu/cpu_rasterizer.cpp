// Placeholder until the CPU reference rasterizer lands.
#include "cuda_rasterizer/rasterizer.h"
