#include "gaussian_mapper/ply_io.h"

#include <algorithm>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "core/atomic_file.h"
#include "core/error.h"
#include "gaussian_mapper/torch_utils.h"

namespace geogs::mapper {

namespace {

bool hostIsLittleEndian() {
  const uint32_t one = 1;
  unsigned char b = 0;
  std::memcpy(&b, &one, 1);
  return b == 1;
}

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

struct PlyProperty {
  std::string type;
  int offset = 0;  // byte offset inside one vertex record
};

}  // namespace

void savePly(const GaussianModel& model, const std::string& path, const PlyWriteOptions& options) {
  if (!hostIsLittleEndian()) throwInputError(path, "savePly supports little-endian hosts only");
  const int64_t n = model.size();
  const int64_t n_rest = model.featuresRest().size(1);  // K - 1
  torch::NoGradGuard no_grad;
  const auto cpu = torch::TensorOptions().dtype(torch::kFloat32).device(torch::kCPU);
  // Row layout: x y z | nx ny nz | f_dc (3) | f_rest channel-major (3 (K-1)) | opacity | scale (3) | rot (4)
  const torch::Tensor rest_cm = model.featuresRest().detach().transpose(1, 2).reshape({n, 3 * n_rest});
  const torch::Tensor rows = torch::cat({model.means().detach(), torch::zeros({n, 3}, model.means().options()),
                                         model.featuresDc().detach().reshape({n, 3}), rest_cm,
                                         model.opacityLogits().detach(), model.logScales().detach(),
                                         model.rawRotations().detach()},
                                        1)
                                 .to(cpu)
                                 .contiguous();
  const int64_t n_float = rows.size(1);
  torch::Tensor kf;
  if (options.write_keyframe_ids) {
    kf = model.keyframeIds().to(torch::kCPU);
    if (n > 0 && (kf.max().item<int64_t>() > std::numeric_limits<int32_t>::max() ||
                  kf.min().item<int64_t>() < std::numeric_limits<int32_t>::min()))
      throwInputError(path, "keyframe_id", kf.max().item<int64_t>(), "must fit the PLY int (int32) property");
    kf = kf.to(torch::kInt32).contiguous();
  }

  AtomicOutputFile file(path);  // written under a temporary name, renamed when complete
  std::ofstream f(file.tempPath(), std::ios::binary | std::ios::trunc);
  if (!f) throw OutputError(path, path + ": cannot open for writing (directory missing or not writable?)");
  std::ostringstream h;
  h << "ply\nformat binary_little_endian 1.0\nelement vertex " << n << "\n";
  for (const char* p : {"x", "y", "z", "nx", "ny", "nz"}) h << "property float " << p << "\n";
  for (int i = 0; i < 3; ++i) h << "property float f_dc_" << i << "\n";
  for (int64_t i = 0; i < 3 * n_rest; ++i) h << "property float f_rest_" << i << "\n";
  h << "property float opacity\n";
  for (int i = 0; i < 3; ++i) h << "property float scale_" << i << "\n";
  for (int i = 0; i < 4; ++i) h << "property float rot_" << i << "\n";
  if (options.write_keyframe_ids) h << "property int keyframe_id\n";
  h << "end_header\n";
  const std::string header = h.str();
  f.write(header.data(), static_cast<std::streamsize>(header.size()));
  // Records are interleaved [62 floats | int32 keyframe id]: reinterpret both as bytes (one memcpy
  // each) and concatenate the byte columns, so no host loop over Gaussians is needed.
  auto asBytes = [n](const torch::Tensor& t, int64_t bytes_per_row) {
    torch::Tensor b = torch::empty({n, bytes_per_row}, torch::kUInt8);
    if (n > 0) std::memcpy(b.data_ptr<uint8_t>(), t.data_ptr(), static_cast<size_t>(n * bytes_per_row));
    return b;
  };
  torch::Tensor records = asBytes(rows, n_float * static_cast<int64_t>(sizeof(float)));
  if (options.write_keyframe_ids) records = torch::cat({records, asBytes(kf, sizeof(int32_t))}, 1).contiguous();
  f.write(reinterpret_cast<const char*>(records.data_ptr<uint8_t>()), static_cast<std::streamsize>(records.numel()));
  f.close();
  if (f.fail()) throw OutputError(path, path + ": I/O error while writing (disk full?)");
  file.commit();
}

GaussianModel loadPly(const std::string& path, torch::Device device) {
  if (!hostIsLittleEndian()) throwInputError(path, "loadPly supports little-endian hosts only");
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
  std::map<std::string, PlyProperty> props;
  int stride = 0;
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
  std::vector<int> offsets;  // float properties in the model's layout order
  for (const char* p : {"x", "y", "z"}) offsets.push_back(require(p).offset);
  for (int i = 0; i < 3; ++i) offsets.push_back(require("f_dc_" + std::to_string(i)).offset);
  const int64_t n_rest = n_rest_props / 3;  // SH rest coefficients per channel (K - 1)
  for (int64_t i = 0; i < n_rest_props; ++i) offsets.push_back(require("f_rest_" + std::to_string(i)).offset);
  offsets.push_back(require("opacity").offset);
  for (int i = 0; i < 3; ++i) offsets.push_back(require("scale_" + std::to_string(i)).offset);
  for (int i = 0; i < 4; ++i) offsets.push_back(require("rot_" + std::to_string(i)).offset);
  const auto kf_it = props.find("keyframe_id");
  if (kf_it != props.end() && kf_it->second.type != "int" && kf_it->second.type != "int32")
    throwInputError(path, "property keyframe_id type", kf_it->second.type, "must be int");

  // ---- data ----------------------------------------------------------------------------------
  const size_t bytes = static_cast<size_t>(n_vertices) * static_cast<size_t>(stride);
  // The header's vertex count is checked against what the file holds before the buffer is allocated: a
  // corrupt or hostile count must not become a multi-gigabyte allocation.
  {
    const std::streampos data_start = f.tellg();
    f.seekg(0, std::ios::end);
    const std::streamoff left = f.tellg() - data_start;
    f.seekg(data_start);
    if (left < 0 || static_cast<size_t>(left) < bytes)
      throwInputError(path, "element vertex", n_vertices,
                      "needs " + std::to_string(bytes) + " bytes of vertex data, the file holds " +
                          std::to_string(std::max<std::streamoff>(left, 0)) + " (truncated file or corrupt header)");
  }
  std::vector<char> buf(std::max<size_t>(bytes, 1));  // >= 1 byte: a valid pointer for from_blob
  f.read(buf.data(), static_cast<std::streamsize>(bytes));
  if (static_cast<size_t>(f.gcount()) != bytes) {
    throwInputError(path, "vertex data", std::to_string(f.gcount()) + " of " + std::to_string(bytes) + " bytes",
                    "truncated: file ends inside vertex " + std::to_string(f.gcount() / std::max(stride, 1)));
  }
  const int64_t n_float = static_cast<int64_t>(offsets.size());
  // Gather the needed byte columns of all records at once (index_select over a (N, stride) byte
  // view of the data), then reinterpret them as floats with one memcpy: no host loop over records.
  const torch::Tensor records =
      torch::from_blob(buf.data(), {n_vertices, static_cast<int64_t>(stride)}, torch::kUInt8);
  auto gatherColumns = [&](const std::vector<int>& offs, int64_t width) {
    std::vector<int64_t> cols;
    for (int o : offs)
      for (int64_t b = 0; b < width; ++b) cols.push_back(o + b);
    return records.index_select(1, torch::tensor(cols, torch::kInt64)).contiguous();
  };
  torch::Tensor rows = torch::empty({n_vertices, n_float}, torch::kFloat32);
  if (n_vertices > 0) {
    const torch::Tensor float_bytes = gatherColumns(offsets, sizeof(float));
    std::memcpy(rows.data_ptr<float>(), float_bytes.data_ptr<uint8_t>(), static_cast<size_t>(float_bytes.numel()));
  }
  torch::Tensor kf = torch::full({n_vertices}, int64_t{-1}, torch::kInt64);
  if (kf_it != props.end() && n_vertices > 0) {
    const torch::Tensor kf_bytes = gatherColumns({kf_it->second.offset}, sizeof(int32_t));
    torch::Tensor kf32 = torch::empty({n_vertices}, torch::kInt32);
    std::memcpy(kf32.data_ptr<int32_t>(), kf_bytes.data_ptr<uint8_t>(), static_cast<size_t>(kf_bytes.numel()));
    kf = kf32.to(torch::kInt64);
  }
  // Non-finite values: name the first offending property and vertex.
  const torch::Tensor bad = torch::logical_not(torch::isfinite(rows));
  if (bad.any().item<bool>()) {
    const torch::Tensor idx = torch::nonzero(bad)[0];
    const int64_t vi = idx[0].item<int64_t>(), pj = idx[1].item<int64_t>();
    std::string pname;
    for (const auto& [name, p] : props)
      if (p.offset == offsets[static_cast<size_t>(pj)]) pname = name;
    throwInputError(path, "vertex " + std::to_string(vi) + " property " + pname, rows[vi][pj].item<float>(), "must be finite");
  }

  GaussianModel model(degree, device, torch::kFloat32);
  const auto opt = torch::TensorOptions().dtype(torch::kFloat32).device(device);
  GaussianTensors r;
  int64_t c = 0;
  auto take = [&](int64_t k) {
    torch::Tensor t = rows.narrow(1, c, k);
    c += k;
    return t;
  };
  r.means = take(3);
  r.features_dc = take(3).reshape({n_vertices, 1, 3});
  r.features_rest = take(3 * n_rest).reshape({n_vertices, 3, n_rest}).transpose(1, 2);  // channel-major -> (N,K-1,3)
  r.opacity_logits = take(1);
  r.log_scales = take(3);
  r.rotations = take(4);
  r.keyframe_ids = kf;
  for (torch::Tensor* t : {&r.means, &r.features_dc, &r.features_rest, &r.opacity_logits, &r.log_scales, &r.rotations})
    *t = t->contiguous().to(opt);
  r.keyframe_ids = r.keyframe_ids.to(device);
  model.append(r, nullptr);
  model.setActiveShDegree(degree);
  return model;
}

}  // namespace geogs::mapper
