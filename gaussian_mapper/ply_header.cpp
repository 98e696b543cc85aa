#include "gaussian_mapper/ply_header.h"

#include <algorithm>
#include <cstring>
#include <fstream>
#include <sstream>

#include "core/error.h"
#include "cuda_rasterizer/rasterizer.h"

namespace geogs::mapper {

bool hostIsLittleEndian() {
  const uint32_t one = 1;
  unsigned char b = 0;
  std::memcpy(&b, &one, 1);
  return b == 1;
}

namespace {

int shDegreeForRestCount(int64_t n_rest) {
  for (int d = 0; d <= raster::kMaxShDegree; ++d)
    if (n_rest == 3 * ((d + 1) * (d + 1) - 1)) return d;
  return -1;
}

// Size in bytes of a PLY scalar type name (both the classic and the sized spellings), 0 if unknown.
int plyTypeSize(const std::string& t) {
  static const std::map<std::string, int> sizes = {
      {"char", 1}, {"uchar", 1}, {"int8", 1}, {"uint8", 1}, {"short", 2}, {"ushort", 2}, {"int16", 2},
      {"uint16", 2}, {"int", 4}, {"uint", 4}, {"int32", 4}, {"uint32", 4}, {"float", 4}, {"float32", 4},
      {"double", 8}, {"float64", 8}};
  const auto it = sizes.find(t);
  return it == sizes.end() ? 0 : it->second;
}

}  // namespace

PlyVertexData readPlyVertexData(const std::string& path) {
  if (!hostIsLittleEndian()) throwInputError(path, "loadPly supports little-endian hosts only");
  PlyVertexData out;
  std::ifstream f(path, std::ios::binary);
  if (!f) throwInputError(path, "cannot open (missing file or no permission)");

  // ---- header ------------------------------------------------------------------------------
  std::string line;
  int line_no = 0;
  auto where = [&]() { return path + ":" + std::to_string(line_no); };
  if (!std::getline(f, line) || (++line_no, line != "ply" && line != "ply\r"))
    throwInputError(path + ":1", "magic", line, "must be 'ply' (not a PLY file)");
  int64_t n_vertices = -1;
  bool in_vertex = false, format_ok = false, header_done = false;
  std::map<std::string, PlyProperty>& props = out.properties;
  int& stride = out.stride;
  while (std::getline(f, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string kw;
    ls >> kw;
    if (kw == "end_header") {
      header_done = true;
      break;
    }
    if (kw == "comment" || kw == "obj_info" || kw.empty()) continue;
    if (kw == "format") {
      std::string fmt, ver;
      ls >> fmt >> ver;
      if (fmt != "binary_little_endian") throwInputError(where(), "format", fmt, "must be binary_little_endian (3DGS PLY)");
      format_ok = true;
    } else if (kw == "element") {
      std::string name;
      int64_t count = -1;
      ls >> name >> count;
      if (name == "vertex") {
        if (n_vertices >= 0) throwInputError(where(), "element vertex", "second", "must appear once");
        if (!ls || count < 0) throwInputError(where(), "element vertex count", count, "must be a non-negative integer");
        n_vertices = count;
        in_vertex = true;
      } else {
        if (n_vertices < 0) throwInputError(where(), "element", name, "must come after element vertex (unsupported layout)");
        in_vertex = false;  // later elements are ignored (their data follows the vertices)
      }
    } else if (kw == "property") {
      if (!in_vertex) continue;
      std::string type, name;
      ls >> type;
      if (type == "list") throwInputError(where(), "property", "list", "vertex list properties are not supported");
      ls >> name;
      const int size = plyTypeSize(type);
      if (size == 0 || name.empty()) throwInputError(where(), "property type", type, "must be a PLY scalar type");
      if (props.count(name)) throwInputError(where(), "property", name, "must not be duplicated");
      props[name] = PlyProperty{type, stride};
      stride += size;
    } else {
      throwInputError(where(), "header keyword", kw, "must be format/element/property/comment/end_header");
    }
  }
  if (!header_done) throwInputError(path, "end_header", "missing", "header must end with end_header (truncated file?)");
  if (!format_ok) throwInputError(path, "format", "missing", "header must declare binary_little_endian");
  if (n_vertices < 0) throwInputError(path, "element vertex", "missing", "header must declare element vertex");

  auto require = [&](const std::string& name) -> const PlyProperty& {
    const auto it = props.find(name);
    if (it == props.end()) throwInputError(path, "property " + name, "missing", "required by the 3DGS PLY layout");
    if (it->second.type != "float" && it->second.type != "float32")
      throwInputError(path, "property " + name + " type", it->second.type, "must be float");
    return it->second;
  };
  int64_t n_rest_props = 0;
  while (props.count("f_rest_" + std::to_string(n_rest_props))) ++n_rest_props;
  const int degree = shDegreeForRestCount(n_rest_props);
  if (degree < 0)
    throwInputError(path, "f_rest property count", n_rest_props, "must be 0, 9, 24 or 45 (3 ((d+1)^2 - 1), d = 0..3)");
  std::vector<int>& offsets = out.float_offsets;  // float properties in the model's layout order
  for (const char* p : {"x", "y", "z"}) offsets.push_back(require(p).offset);
  for (int i = 0; i < 3; ++i) offsets.push_back(require("f_dc_" + std::to_string(i)).offset);
  const int64_t n_rest = n_rest_props / 3;  // SH rest coefficients per channel (K - 1)
  out.n_rest = n_rest;
  out.sh_degree = degree;
  for (int64_t i = 0; i < n_rest_props; ++i) offsets.push_back(require("f_rest_" + std::to_string(i)).offset);
  offsets.push_back(require("opacity").offset);
  for (int i = 0; i < 3; ++i) offsets.push_back(require("scale_" + std::to_string(i)).offset);
  for (int i = 0; i < 4; ++i) offsets.push_back(require("rot_" + std::to_string(i)).offset);
  const auto kf_it = props.find("keyframe_id");
  if (kf_it != props.end() && kf_it->second.type != "int" && kf_it->second.type != "int32")
    throwInputError(path, "property keyframe_id type", kf_it->second.type, "must be int");

  // ---- data ----------------------------------------------------------------------------------
  // The header's vertex count is checked against what the file holds before the buffer is allocated: a
  // corrupt or hostile count must not become a multi-gigabyte allocation. The count is compared as
  // n_vertices <= left / stride, never through the product n_vertices * stride, which a count near 2^62
  // wraps to a small number: such a header then passed this check and loadPly's gather read far past the
  // buffer (found while splitting this function out for tests/fuzz/fuzz_ply_header.cpp).
  size_t bytes = 0;
  {
    const std::streampos data_start = f.tellg();
    f.seekg(0, std::ios::end);
    const std::streamoff left = std::max<std::streamoff>(f.tellg() - data_start, 0);
    f.seekg(data_start);
    const uint64_t records_present = static_cast<uint64_t>(left) / static_cast<uint64_t>(std::max(stride, 1));
    if (static_cast<uint64_t>(n_vertices) > records_present)
      throwInputError(path, "element vertex", n_vertices,
                      "needs " + std::to_string(n_vertices) + " x " + std::to_string(stride) +
                          " bytes of vertex data, the file holds " + std::to_string(left) +
                          " (truncated file or corrupt header)");
    bytes = static_cast<size_t>(n_vertices) * static_cast<size_t>(stride);  // <= left: cannot wrap
  }
  std::vector<char>& buf = out.records;
  buf.resize(std::max<size_t>(bytes, 1));  // >= 1 byte: a valid pointer for from_blob
  f.read(buf.data(), static_cast<std::streamsize>(bytes));
  if (static_cast<size_t>(f.gcount()) != bytes) {
    throwInputError(path, "vertex data", std::to_string(f.gcount()) + " of " + std::to_string(bytes) + " bytes",
                    "truncated: file ends inside vertex " + std::to_string(f.gcount() / std::max(stride, 1)));
  }
  out.n_vertices = n_vertices;
  out.keyframe_id_offset = kf_it == props.end() ? -1 : kf_it->second.offset;
  return out;
}

}  // namespace geogs::mapper
