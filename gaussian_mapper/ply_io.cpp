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
#include "gaussian_mapper/ply_header.h"
#include "gaussian_mapper/torch_utils.h"

namespace geogs::mapper {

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
  PlyVertexData data = readPlyVertexData(path);
  const int64_t n_vertices = data.n_vertices;
  const int stride = data.stride;
  const int degree = data.sh_degree;
  const int64_t n_rest = data.n_rest;
  const std::vector<int>& offsets = data.float_offsets;
  const std::map<std::string, PlyProperty>& props = data.properties;
  std::vector<char>& buf = data.records;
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
  if (data.keyframe_id_offset >= 0 && n_vertices > 0) {
    const torch::Tensor kf_bytes = gatherColumns({data.keyframe_id_offset}, sizeof(int32_t));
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
