// What a run records about the binary that produced it (summary.json "build"): the source commit and the
// configuration that changes results (build type, CUDA, compiler). Written at build time, so a binary
// reports its own commit even when the checkout has moved on since.
#pragma once

#include <string>

namespace geogs {

struct BuildInfo {
  std::string commit;        ///< git commit of the source tree at build time ("unknown" outside a checkout)
  bool tree_dirty = false;   ///< the tree had uncommitted changes to tracked files at build time
  std::string build_type;    ///< CMAKE_BUILD_TYPE
  bool cuda_kernels = false;  ///< the CUDA rasterizer kernels were built (nvcc found)
  bool mapper_cuda = false;   ///< the mapper can run on CUDA (a CUDA libtorch was found): --device cuda
  std::string compiler;      ///< compiler id and version
  std::string cxx_flags;     ///< CMAKE_CXX_FLAGS + the build type's flags
};

const BuildInfo& buildInfo();

}  // namespace geogs
