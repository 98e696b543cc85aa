// The libtorch-free half of loadPly (ply_io.h): the header parsed and checked against the 3DGS layout, and
// the vertex records read, with every size checked against the file before anything is allocated. loadPly
// turns the result into tensors. Split out so that the parsing of untrusted bytes can be fuzzed and
// sanitised without libtorch (tests/fuzz/fuzz_ply_header.cpp); the rules are those documented at loadPly.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace geogs::mapper {

struct PlyProperty {
  std::string type;  ///< PLY scalar type name as written (float, float32, int, ...)
  int offset = 0;    ///< byte offset inside one vertex record
};

struct PlyVertexData {
  int64_t n_vertices = 0;
  int stride = 0;         ///< bytes per vertex record
  int sh_degree = 0;      ///< from the f_rest count
  int64_t n_rest = 0;     ///< SH rest coefficients per channel (K - 1)
  /// Byte offsets of the float properties in the model's order:
  /// x y z f_dc_0..2 f_rest_0..(3 n_rest - 1) opacity scale_0..2 rot_0..3.
  std::vector<int> float_offsets;
  int keyframe_id_offset = -1;  ///< offset of the int property keyframe_id, -1 if absent
  std::map<std::string, PlyProperty> properties;  ///< every vertex property by name
  /// n_vertices * stride bytes of vertex records (at least 1 byte, so that data() is a valid pointer).
  std::vector<char> records;
};

/// Reads the header and the vertex records of a 3DGS PLY. Throws InputError naming the file (and line) and
/// the problem, as documented at loadPly; the values themselves (finite or not) are not checked here.
PlyVertexData readPlyVertexData(const std::string& path);

/// The PLY files are binary_little_endian: reading and writing them byte-for-byte needs a little-endian host.
bool hostIsLittleEndian();

}  // namespace geogs::mapper
