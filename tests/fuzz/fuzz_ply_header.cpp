// Fuzz target: the 3DGS PLY header and vertex records (gaussian_mapper/ply_header.cpp, the libtorch-free
// half of loadPly). What it accepts must be safe for loadPly's gather: every offset inside a record and
// n_vertices * stride bytes present. The gather itself is repeated here in plain C++ (loadPly does it with
// torch's index_select over a from_blob view), so that an inconsistent size reaches ASan.
#include <cstring>
#include <string>

#include "core/error.h"
#include "gaussian_mapper/ply_header.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace geogs;
  static const std::string path = fuzz::scratchPath("map.ply");
  fuzz::writeBytes(path, data, size);
  mapper::PlyVertexData v;
  try {
    v = mapper::readPlyVertexData(path);
  } catch (const InputError&) {
    return 0;
  }
  if (v.n_vertices < 0 || v.stride <= 0 || v.sh_degree < 0 || v.sh_degree > 3)
    fuzz::fuzzFail("readPlyVertexData accepted a negative count, an empty record or an SH degree outside 0..3");
  const size_t expected_floats = 3 + 3 + static_cast<size_t>(3 * v.n_rest) + 1 + 3 + 4;
  if (v.float_offsets.size() != expected_floats) fuzz::fuzzFail("float offset count does not match the SH degree");
  for (int o : v.float_offsets)
    if (o < 0 || o + 4 > v.stride) fuzz::fuzzFail("a float property lies outside the vertex record");
  if (v.keyframe_id_offset >= 0 && v.keyframe_id_offset + 4 > v.stride)
    fuzz::fuzzFail("keyframe_id lies outside the vertex record");
  float sink = 0;
  for (int64_t i = 0; i < v.n_vertices; ++i) {
    const char* rec = v.records.data() + static_cast<size_t>(i) * static_cast<size_t>(v.stride);
    for (int o : v.float_offsets) {
      float f;
      std::memcpy(&f, rec + o, sizeof f);
      sink += f;
    }
  }
  volatile float keep = sink;  // the reads must not be optimised away
  (void)keep;
  return 0;
}
