// 3DGS PLY: bit-exact round trip, channel-major f_rest layout read back from the raw bytes,
// degree inference, and InputErrors for missing / corrupt / truncated files naming file and property.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "core/error.h"
#include "gaussian_mapper/ply_io.h"
#include "tests/support/temp_dir.h"

namespace geogs::mapper {
namespace {

namespace fs = std::filesystem;

std::string tempPath(const std::string& name) { return (test::tempDir("mapper_core_ply") / name).string(); }

GaussianModel randomModel(int degree, int n, uint64_t seed) {
  torch::manual_seed(seed);
  GaussianModel m(degree, torch::kCPU, torch::kFloat32);
  m.add(torch::randn({n, 3}), torch::rand({n, 3}), 0.01 + 0.1 * torch::rand({n, 3}), 0.05 + 0.9 * torch::rand({n}),
        torch::randint(0, 1000, {n}, torch::kInt64));
  // Non-trivial SH rest and rotations so the layout is exercised.
  if (m.featuresRest().size(1) > 0) m.assignRows(kFeaturesRest, torch::arange(n), torch::randn({n, m.shCoeffs() - 1, 3}));
  m.assignRows(kRotations, torch::arange(n), torch::randn({n, 4}));
  return m;
}

std::string readAll(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

void writeAll(const std::string& path, const std::string& data) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(data.data(), static_cast<std::streamsize>(data.size()));
}

std::string loadError(const std::string& path) {
  try {
    loadPly(path);
  } catch (const InputError& e) {
    return e.what();
  }
  return "<no InputError>";
}

TEST(PlyIo, RoundTripIsBitExact) {
  for (int degree : {0, 1, 3}) {
    const GaussianModel m = randomModel(degree, 257, 10 + static_cast<uint64_t>(degree));
    const std::string path = tempPath("rt" + std::to_string(degree) + ".ply");
    savePly(m, path);
    const GaussianModel l = loadPly(path);
    ASSERT_EQ(l.size(), m.size());
    EXPECT_EQ(l.maxShDegree(), degree);
    EXPECT_EQ(l.activeShDegree(), degree);
    for (int g = 0; g < kNumParamGroups; ++g)
      EXPECT_TRUE(torch::equal(l.param(static_cast<ParamGroup>(g)), m.param(static_cast<ParamGroup>(g)))) << paramGroupName(static_cast<ParamGroup>(g));
    EXPECT_TRUE(torch::equal(l.keyframeIds(), m.keyframeIds()));
    // Saving the loaded model reproduces the file byte for byte.
    const std::string path2 = tempPath("rt" + std::to_string(degree) + "b.ply");
    savePly(l, path2);
    EXPECT_EQ(readAll(path), readAll(path2));
  }
}

TEST(PlyIo, LayoutIsThe3dgsOneWithChannelMajorRest) {
  const GaussianModel m = randomModel(3, 2, 20);
  const std::string path = tempPath("layout.ply");
  savePly(m, path, PlyWriteOptions{false});
  const std::string data = readAll(path);
  const size_t hdr_end = data.find("end_header\n");
  ASSERT_NE(hdr_end, std::string::npos);
  const std::string header = data.substr(0, hdr_end);
  EXPECT_NE(header.find("format binary_little_endian 1.0\nelement vertex 2\nproperty float x\n"), std::string::npos);
  EXPECT_NE(header.find("property float nz\nproperty float f_dc_0\n"), std::string::npos);
  EXPECT_NE(header.find("property float f_rest_44\nproperty float opacity\nproperty float scale_0\n"), std::string::npos);
  EXPECT_EQ(header.find("keyframe_id"), std::string::npos);
  const size_t stride = (3 + 3 + 3 + 45 + 1 + 3 + 4) * sizeof(float);  // 62 floats, as 3DGS viewers expect
  ASSERT_EQ(data.size() - (hdr_end + 11), 2 * stride);
  auto value = [&](int vertex, int prop) {
    float f;
    std::memcpy(&f, data.data() + hdr_end + 11 + vertex * stride + prop * sizeof(float), sizeof(float));
    return f;
  };
  // Channel-major: f_rest_{c * 15 + j} = features_rest[i][j][c].
  for (int j : {0, 4, 14})
    for (int c = 0; c < 3; ++c) EXPECT_EQ(value(1, 9 + c * 15 + j), m.featuresRest()[1][j][c].item<float>()) << j << "," << c;
  EXPECT_EQ(value(1, 3), 0.0f);                                             // nx
  EXPECT_EQ(value(0, 54), m.opacityLogits()[0][0].item<float>());           // opacity is the logit
  EXPECT_EQ(value(0, 55), m.logScales()[0][0].item<float>());               // scale_0 is the log-scale
  EXPECT_EQ(value(0, 58), m.rawRotations()[0][0].item<float>());            // rot_0 = w
  const GaussianModel l = loadPly(path);
  EXPECT_EQ(l.keyframeIds()[0].item<int64_t>(), -1);  // no keyframe_id property
}

TEST(PlyIo, ErrorsNameFileAndProblem) {
  const GaussianModel m = randomModel(3, 10, 30);
  const std::string good = tempPath("good.ply");
  savePly(m, good);
  const std::string data = readAll(good);

  const std::string missing = tempPath("does_not_exist.ply");
  EXPECT_NE(loadError(missing).find(missing), std::string::npos);

  const std::string trunc = tempPath("trunc.ply");
  writeAll(trunc, data.substr(0, data.size() - 100));
  const std::string e_trunc = loadError(trunc);
  EXPECT_NE(e_trunc.find(trunc), std::string::npos);
  EXPECT_NE(e_trunc.find("truncated"), std::string::npos) << e_trunc;

  // A header claiming 20 million vertices over a file of 10: refused from the file length, before the
  // 5 GB buffer would be allocated.
  const std::string liar = tempPath("liar.ply");
  std::string d20 = data;
  const std::string count = "element vertex 10\n";
  ASSERT_NE(d20.find(count), std::string::npos);
  d20.replace(d20.find(count), count.size(), "element vertex 20000000\n");
  writeAll(liar, d20);
  const std::string e_liar = loadError(liar);
  EXPECT_NE(e_liar.find("element vertex = 20000000"), std::string::npos) << e_liar;
  EXPECT_NE(e_liar.find("the file holds"), std::string::npos) << e_liar;

  auto replaced = [&](const std::string& from, const std::string& to, const std::string& name) {
    std::string d = data;
    const size_t at = d.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    d.replace(at, from.size(), to);
    const std::string p = tempPath(name);
    writeAll(p, d);
    return loadError(p);
  };
  // Missing property (same length so the data stays aligned).
  const std::string e_prop = replaced("property float rot_3\n", "property float rox_3\n", "noprop.ply");
  EXPECT_NE(e_prop.find("rot_3"), std::string::npos) << e_prop;
  EXPECT_NE(e_prop.find("noprop.ply"), std::string::npos) << e_prop;
  EXPECT_NE(replaced("binary_little_endian", "binary_big_endian", "be.ply").find("binary_little_endian"), std::string::npos);
  EXPECT_NE(replaced("ply\n", "plz\n", "magic.ply").find("not a PLY"), std::string::npos);
  EXPECT_NE(replaced("property float f_rest_44\n", "property float f_rest_99\n", "rest.ply").find("f_rest"), std::string::npos);
  EXPECT_NE(replaced("property float opacity\n", "property double opacity\n", "type.ply").find("opacity"), std::string::npos);
  EXPECT_NE(replaced("end_header\n", "end_headex\n", "noend.ply").find("end_header"), std::string::npos);

  // A NaN in the data names the vertex and the property.
  std::string d = data;
  const size_t body = d.find("end_header\n") + 11;
  const size_t stride = 62 * sizeof(float) + sizeof(int32_t);
  const float nan = std::nanf("");
  std::memcpy(&d[body + 3 * stride + 55 * sizeof(float)], &nan, sizeof(float));  // vertex 3, scale_0
  const std::string p_nan = tempPath("nan.ply");
  writeAll(p_nan, d);
  const std::string e_nan = loadError(p_nan);
  EXPECT_NE(e_nan.find("vertex 3"), std::string::npos) << e_nan;
  EXPECT_NE(e_nan.find("scale_0"), std::string::npos) << e_nan;
}

TEST(PlyIo, LoadsForeignPropertyOrderAndExtraProperties) {
  // A hand-written degree-0 file with properties in another order and an extra uchar property.
  const std::string path = tempPath("foreign.ply");
  std::ostringstream h;
  h << "ply\nformat binary_little_endian 1.0\ncomment written by another tool\nelement vertex 1\n";
  const char* props[] = {"opacity", "x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "scale_0", "scale_1", "scale_2",
                         "rot_0", "rot_1", "rot_2", "rot_3"};
  for (const char* p : props) h << "property float " << p << "\n";
  h << "property uchar red\nend_header\n";
  std::string data = h.str();
  const float vals[14] = {0.5f, 1, 2, 3, 0.1f, 0.2f, 0.3f, -3, -4, -5, 1, 0, 0, 0};
  data.append(reinterpret_cast<const char*>(vals), sizeof(vals));
  data.push_back(static_cast<char>(200));
  writeAll(path, data);
  const GaussianModel m = loadPly(path);
  ASSERT_EQ(m.size(), 1);
  EXPECT_EQ(m.maxShDegree(), 0);
  EXPECT_FLOAT_EQ(m.means()[0][2].item<float>(), 3.0f);
  EXPECT_FLOAT_EQ(m.opacityLogits()[0][0].item<float>(), 0.5f);
  EXPECT_FLOAT_EQ(m.logScales()[0][1].item<float>(), -4.0f);
}

}  // namespace

TEST(PlyIo, AVertexCountWhoseByteSizeWrapsIsRefused) {
  // 2^58 records of 16 floats (64 bytes) are 2^64 bytes, 0 in size_t arithmetic: the size check compared the
  // file's length with that wrapped product, accepted a file without any vertex data, and the gather then
  // read 2^58 records from a 1-byte buffer (tests/fuzz/regressions/ply_header/vertex_count_times_stride_wraps.ply).
  const std::string path = tempPath("wraps.ply");
  std::ostringstream h;
  h << "ply\nformat binary_little_endian 1.0\nelement vertex 288230376151711744\n";
  for (const char* p : {"x", "y", "z", "nx", "ny", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1",
                        "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"})
    h << "property float " << p << "\n";
  h << "end_header\n";
  writeAll(path, h.str());
  const std::string e = loadError(path);
  EXPECT_NE(e.find(path), std::string::npos) << e;
  EXPECT_NE(e.find("element vertex = 288230376151711744"), std::string::npos) << e;
  EXPECT_NE(e.find("x 64 bytes of vertex data, the file holds 0"), std::string::npos) << e;
}

}  // namespace geogs::mapper
