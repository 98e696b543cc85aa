#include "core/build_info.h"

namespace geogs {
namespace build_info_detail {
extern const char* const kCommit;
extern const bool kTreeDirty;
}  // namespace build_info_detail

const BuildInfo& buildInfo() {
  static const BuildInfo info = [] {
    BuildInfo b;
    b.commit = build_info_detail::kCommit;
    b.tree_dirty = build_info_detail::kTreeDirty;
    b.build_type = GEOGS_BUILD_TYPE;
    b.cuda_kernels = GEOGS_BUILD_CUDA_KERNELS != 0;
    b.mapper_cuda = GEOGS_BUILD_MAPPER_CUDA != 0;
    b.compiler = GEOGS_BUILD_COMPILER;
    b.cxx_flags = GEOGS_BUILD_CXX_FLAGS;
    return b;
  }();
  return info;
}

}  // namespace geogs
