// Fuzz target: the whole of loadPly, libtorch included (gaussian_mapper/ply_io.cpp: the header reader of
// fuzz_ply_header, then the gather into tensors with index_select over a from_blob view, the non-finite check and
// the model's construction). Its properties for every input loadPly accepts: the model's tensors have the shapes
// of its size and SH degree, every value is finite, and savePly then loadPly gives the same tensors bit for bit
// (the file this project writes is one it reads back exactly).
//
// Replayed in the normal build over the ply_header corpus and regressions (ctest fuzz_replay_ply_load); with
// GEOGS_FUZZ it links libtorch into a libFuzzer binary, so scripts/fuzz.sh runs it only when named
// (--targets ply_load): its build compiles the mapper with the sanitizers.
#include <torch/torch.h>

#include <string>

#include "core/error.h"
#include "gaussian_mapper/ply_io.h"
#include "tests/fuzz/fuzz_util.h"

namespace {
bool sameBits(const torch::Tensor& a, const torch::Tensor& b) {
  return a.sizes() == b.sizes() && a.scalar_type() == b.scalar_type() &&
         (a.numel() == 0 || torch::equal(a.contiguous().view(torch::kInt32), b.contiguous().view(torch::kInt32)));
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace geogs;
  static const std::string in_path = fuzz::scratchPath("load.ply"), out_path = fuzz::scratchPath("resaved.ply");
  fuzz::writeBytes(in_path, data, size);
  mapper::GaussianModel m(0, torch::kCPU, torch::kFloat32);
  try {
    m = mapper::loadPly(in_path, torch::kCPU);
  } catch (const InputError&) {
    return 0;
  }
  const int64_t n = m.size();
  const int d = m.maxShDegree();
  if (d < 0 || d > 3) fuzz::fuzzFail("an SH degree outside 0..3");
  const int64_t rest = (d + 1) * (d + 1) - 1;
  if (m.means().sizes() != torch::IntArrayRef({n, 3}) || m.logScales().sizes() != torch::IntArrayRef({n, 3}) ||
      m.rawRotations().sizes() != torch::IntArrayRef({n, 4}) || m.featuresDc().size(0) != n ||
      m.featuresDc().numel() != 3 * n || m.featuresRest().numel() != 3 * rest * n || m.opacityLogits().numel() != n ||
      m.keyframeIds().numel() != n)
    fuzz::fuzzFail("tensor shapes do not match the model's size and SH degree");
  for (const torch::Tensor& t : {m.means(), m.featuresDc(), m.featuresRest(), m.logScales(), m.rawRotations(),
                                 m.opacityLogits()})
    if (t.numel() > 0 && !torch::isfinite(t).all().item<bool>()) fuzz::fuzzFail("a non-finite value was accepted");
  mapper::savePly(m, out_path);
  const mapper::GaussianModel back = mapper::loadPly(out_path, torch::kCPU);
  if (back.size() != n || back.maxShDegree() != d || !sameBits(back.means(), m.means()) ||
      !sameBits(back.featuresDc(), m.featuresDc()) || !sameBits(back.featuresRest(), m.featuresRest()) ||
      !sameBits(back.logScales(), m.logScales()) || !sameBits(back.rawRotations(), m.rawRotations()) ||
      !sameBits(back.opacityLogits(), m.opacityLogits()) || !torch::equal(back.keyframeIds(), m.keyframeIds()))
    fuzz::fuzzFail("savePly then loadPly does not give the loaded model back");
  return 0;
}
