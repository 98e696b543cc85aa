// CUDA rasterizer against the CPU reference (geogs_raster_cpu, float) on seeded random scenes.
// Criteria: colour/alpha max abs difference <= 1e-4 (depth: 1e-4 relative to the
// largest depth), every gradient's cosine similarity >= 0.9999 and relative norm difference
// | |g_cuda| - |g_cpu| | / |g_cpu| <= 1e-3. Measured figures are printed.
#include <algorithm>
#include <cstdio>

#include "tests/raster_gpu/gpu_test_util.h"

namespace geogs::raster::test {
namespace {

struct Rendered {
  std::vector<float> color, depth, alpha;
  std::vector<int32_t> radii;
  std::vector<float> d_means, d_scales, d_rot, d_opac, d_sh, d_means2d;
};

struct Upstream {
  std::vector<float> dcolor, ddepth, dalpha;
};

Upstream makeUpstream(int w, int h, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> N01(0.f, 1.f);
  Upstream u;
  const size_t hw = static_cast<size_t>(w) * h;
  u.dcolor.resize(3 * hw);
  u.ddepth.resize(hw);
  u.dalpha.resize(hw);
  for (float& x : u.dcolor) x = N01(rng);
  for (float& x : u.ddepth) x = 0.1f * N01(rng);
  for (float& x : u.dalpha) x = 0.5f * N01(rng);
  return u;
}

Rendered runCpu(const HostScene& s, const Upstream& up) {
  Rendered r;
  const size_t hw = static_cast<size_t>(s.cam.width) * s.cam.height;
  r.color.resize(3 * hw);
  r.depth.resize(hw);
  r.alpha.resize(hw);
  r.radii.resize(s.n);
  RenderOutputs<float> out{r.color.data(), r.depth.data(), r.alpha.data(), r.radii.data()};
  forwardCpu<float>(s.cam, s.settings, hostInputs(s), out);
  r.d_means.resize(3 * s.n);
  r.d_scales.resize(3 * s.n);
  r.d_rot.resize(4 * s.n);
  r.d_opac.resize(s.n);
  r.d_sh.resize(s.sh.size());
  r.d_means2d.resize(2 * s.n);
  OutputGrads<float> dout{up.dcolor.data(), up.ddepth.data(), up.dalpha.data()};
  GaussianGrads<float> g{r.d_means.data(), r.d_scales.data(), r.d_rot.data(),
                         r.d_opac.data(),  r.d_sh.data(),     r.d_means2d.data()};
  backwardCpu<float>(s.cam, s.settings, hostInputs(s), dout, g);
  return r;
}

Rendered runCuda(const HostScene& s, const Upstream& up, int backward_runs = 1) {
  const int n = s.n;
  const size_t hw = static_cast<size_t>(s.cam.width) * s.cam.height;
  DeviceScene ds(s);
  DeviceBuffer<float> color(3 * hw), depth(hw), alpha(hw);
  DeviceBuffer<int32_t> radii(n);
  for (auto* b : {&color, &depth, &alpha}) b->poison();
  radii.poison();
  DeviceBuffer<char> geom, bin, img;
  RenderOutputs<float> out{color.get(), depth.get(), alpha.get(), radii.get()};
  const GaussianInputs<float> in = ds.inputs(n);
  const CudaForwardState state =
      forwardCuda(s.cam, s.settings, in, out, growingAlloc(geom), growingAlloc(bin), growingAlloc(img), nullptr);
  DeviceBuffer<float> dcolor(up.dcolor), ddepth(up.ddepth), dalpha(up.dalpha);
  DeviceBuffer<float> g_means(3 * n), g_scales(3 * n), g_rot(4 * n), g_opac(n), g_sh(s.sh.size()), g_m2d(2 * n);
  for (int run = 0; run < backward_runs; ++run) {
    // Poisoned (NaN), not zeroed: backwardCuda must write every element.
    for (auto* b : {&g_means, &g_scales, &g_rot, &g_opac, &g_sh, &g_m2d}) b->poison();
    OutputGrads<float> dout{dcolor.get(), ddepth.get(), dalpha.get()};
    GaussianGrads<float> g{g_means.get(), g_scales.get(), g_rot.get(), g_opac.get(), g_sh.get(), g_m2d.get()};
    backwardCuda(s.cam, s.settings, in, state, dout, g, nullptr);
  }
  cudaCheck(cudaDeviceSynchronize(), "sync");
  Rendered r;
  r.color = color.download();
  r.depth = depth.download();
  r.alpha = alpha.download();
  r.radii = radii.download();
  r.d_means = g_means.download();
  r.d_scales = g_scales.download();
  r.d_rot = g_rot.download();
  r.d_opac = g_opac.download();
  r.d_sh = g_sh.download();
  r.d_means2d = g_m2d.download();
  return r;
}

struct ImageDiff {
  double max_abs = 0;
  size_t over = 0;  // elements above the tolerance
  bool finite = true;
};

ImageDiff imageDiff(const std::vector<float>& a, const std::vector<float>& b, double tol) {
  ImageDiff d;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!std::isfinite(a[i])) d.finite = false;
    const double e = std::abs(static_cast<double>(a[i]) - static_cast<double>(b[i]));
    d.max_abs = std::max(d.max_abs, e);
    if (e > tol) ++d.over;
  }
  return d;
}

/// Returns the fraction of pixels whose accumulated alpha exceeds 0.999 (near early termination).
double expectParityOn(const HostScene& s, uint32_t seed) {
  const int width = s.cam.width, height = s.cam.height, n = s.n;
  const Upstream up = makeUpstream(width, height, seed + 1);
  const Rendered cpu = runCpu(s, up);
  const Rendered gpu = runCuda(s, up);

  int rendered = 0, radius_mismatch = 0;
  for (int i = 0; i < n; ++i) {
    rendered += cpu.radii[i] > 0;
    radius_mismatch += cpu.radii[i] != gpu.radii[i];
  }
  double max_depth = 1.0;
  for (float z : cpu.depth) max_depth = std::max(max_depth, static_cast<double>(z));
  const double kImageTol = 1e-4;
  const ImageDiff dc = imageDiff(gpu.color, cpu.color, kImageTol);
  const ImageDiff da = imageDiff(gpu.alpha, cpu.alpha, kImageTol);
  const ImageDiff dd = imageDiff(gpu.depth, cpu.depth, kImageTol * max_depth);
  size_t saturated = 0;
  for (float a : cpu.alpha) saturated += a > 0.999f;
  const double saturated_frac = static_cast<double>(saturated) / static_cast<double>(cpu.alpha.size());
  std::printf("[parity %dx%d N=%d seed=%u sh=%d] rendered %d/%d, radius mismatches %d, alpha>0.999: %.1f%%\n",
              width, height, n, seed, s.settings.sh_degree, rendered, n, radius_mismatch, 100.0 * saturated_frac);
  std::printf("  color max|d| %.3e (>1e-4: %zu)  alpha max|d| %.3e (%zu)  depth max|d| %.3e (tol %.1e, %zu)\n",
              dc.max_abs, dc.over, da.max_abs, da.over, dd.max_abs, kImageTol * max_depth, dd.over);
  // About 40% land on screen (means spread over 1.6x the image per axis, 3% behind the camera).
  EXPECT_GT(rendered, n / 4) << "scene generator should put many Gaussians on screen";
  // A radius is ceil() of a float expression; CPU and GPU roundings may straddle an integer
  // only for a vanishing fraction of Gaussians.
  EXPECT_LE(radius_mismatch, std::max(1, n / 1000));
  EXPECT_TRUE(dc.finite && da.finite && dd.finite) << "an output pixel was not written (NaN poison left)";
  EXPECT_LE(dc.max_abs, kImageTol);
  EXPECT_LE(da.max_abs, kImageTol);
  EXPECT_LE(dd.max_abs, kImageTol * max_depth);

  const std::pair<const char*, std::pair<const std::vector<float>*, const std::vector<float>*>> grads[] = {
      {"means", {&gpu.d_means, &cpu.d_means}},       {"scales", {&gpu.d_scales, &cpu.d_scales}},
      {"rotations", {&gpu.d_rot, &cpu.d_rot}},       {"opacities", {&gpu.d_opac, &cpu.d_opac}},
      {"sh", {&gpu.d_sh, &cpu.d_sh}},                {"means2d", {&gpu.d_means2d, &cpu.d_means2d}}};
  for (const auto& [name, ab] : grads) {
    const VecCompare c = compareVectors(*ab.first, *ab.second);
    std::printf("  dL/d%-9s cos %.8f  rel-norm-diff %.2e  rel-L2-err %.2e\n", name, c.cosine, c.rel_norm_diff,
                c.rel_l2_err);
    EXPECT_TRUE(c.finite) << name << ": a gradient element was not written (NaN poison left)";
    EXPECT_GE(c.cosine, 0.9999) << name;
    EXPECT_LE(c.rel_norm_diff, 1e-3) << name;
  }
  return saturated_frac;
}

double expectParity(int width, int height, float f, int n, uint32_t seed, const SceneKnobs& knobs = SceneKnobs()) {
  return expectParityOn(makeRandomScene(width, height, f, n, seed, knobs), seed);
}

bool haveGpu() { return cudaKernelsAvailable(); }

TEST(RasterGpuParity, Vga640x480) {
  if (!haveGpu()) GTEST_SKIP() << "no CUDA device";
  expectParity(640, 480, 525.f, 6000, 11);
}

TEST(RasterGpuParity, Replica1200x680) {
  if (!haveGpu()) GTEST_SKIP() << "no CUDA device";
  expectParity(1200, 680, 600.f, 14000, 23);
}

TEST(RasterGpuParity, Vga640x480SecondSeed) {
  if (!haveGpu()) GTEST_SKIP() << "no CUDA device";
  expectParity(640, 480, 525.f, 6000, 97);
}

TEST(RasterGpuParity, Replica1200x680SecondSeed) {
  if (!haveGpu()) GTEST_SKIP() << "no CUDA device";
  expectParity(1200, 680, 600.f, 14000, 57);
}

// Dense, nearly opaque and large: most pixels terminate early (T < 1e-4), many evaluations hit the
// 0.99 alpha clamp (masked gradients), large splats span dozens of tiles.
TEST(RasterGpuParity, DenseOpaqueSaturated640x480) {
  SceneKnobs k;
  k.opacity_hi = 0.9995;
  k.sigma_px_lo = 2.0;
  k.sigma_px_ratio = 20.0;
  if (!haveGpu()) GTEST_SKIP() << "no CUDA device";
  const double saturated = expectParity(640, 480, 525.f, 20000, 131, k);
  EXPECT_GT(saturated, 0.2) << "scene meant to drive most pixels to early termination";
}

// Exact depth ties: the second half of the Gaussians repeats the first half's means, scales and rotations
// (so the same depth bits and tiles) with their own colours and opacities. Blending order among equals is
// the index (rule 7): swapping a pair changes a pixel by ~a1 a2 |c1 - c2|, far above the tolerance.
TEST(RasterGpuParity, EqualDepthsBlendInIndexOrder) {
  if (!haveGpu()) GTEST_SKIP() << "no CUDA device";
  HostScene s = makeRandomScene(640, 480, 525.f, 6000, 301);
  const int half = s.n / 2;
  for (int i = half; i < s.n; ++i) {
    const int j = i - half;
    std::copy_n(s.means.begin() + 3 * j, 3, s.means.begin() + 3 * i);
    std::copy_n(s.scales.begin() + 3 * j, 3, s.scales.begin() + 3 * i);
    std::copy_n(s.rotations.begin() + 4 * j, 4, s.rotations.begin() + 4 * i);
  }
  expectParityOn(s, 301);
}

// Lower SH degrees with K = 16 stored rows (unused rows must get zero gradient); odd image size
// with partial tiles on both axes.
TEST(RasterGpuParity, ShDegrees0To2OddSize) {
  if (!haveGpu()) GTEST_SKIP() << "no CUDA device";
  for (int deg = 0; deg <= 2; ++deg) {
    SceneKnobs k;
    k.sh_degree = deg;
    expectParity(333, 217, 300.f, 3000, 200 + static_cast<uint32_t>(deg), k);
  }
}

// RasterSettings::abs_means2d_grad: dL_dmeans2d is the per-pixel absolute sum (rule 12) on both paths, every other
// gradient unchanged; the CPU side is checked against one backward per pixel in raster_cpu_tests.
TEST(RasterGpuParity, AbsMeans2dGradient640x480) {
  if (!haveGpu()) GTEST_SKIP() << "no CUDA device";
  HostScene s = makeRandomScene(640, 480, 525.f, 6000, 401);
  s.settings.abs_means2d_grad = true;
  expectParityOn(s, 401);
}

TEST(RasterGpu, EmptySceneRendersBackground) {
  if (!cudaKernelsAvailable()) GTEST_SKIP() << "no CUDA device";
  HostScene s = makeRandomScene(50, 37, 40.f, 0, 1);  // odd size: partial tiles
  const Upstream up = makeUpstream(50, 37, 2);
  const Rendered gpu = runCuda(s, up);
  const size_t hw = 50 * 37;
  for (size_t p = 0; p < hw; ++p) {
    for (int c = 0; c < 3; ++c) ASSERT_EQ(gpu.color[c * hw + p], s.settings.background[c]);
    ASSERT_EQ(gpu.alpha[p], 0.f);
    ASSERT_EQ(gpu.depth[p], 0.f);
  }
}

TEST(RasterGpu, HostSyncCountIsOnePerForwardWithGaussians) {
  // The count the mapper's profile adds to libtorch's: the forward's pair-count read, nothing for an empty
  // scene, nothing in the backward.
  if (!cudaKernelsAvailable()) GTEST_SKIP() << "no CUDA device";
  const HostScene empty = makeRandomScene(50, 37, 40.f, 0, 1);
  const HostScene full = makeRandomScene(160, 120, 150.f, 500, 3);
  const int64_t c0 = cudaHostSyncCount();
  (void)runCuda(empty, makeUpstream(50, 37, 2));
  EXPECT_EQ(cudaHostSyncCount() - c0, 0);
  (void)runCuda(full, makeUpstream(160, 120, 4), /*backward_runs=*/2);
  EXPECT_EQ(cudaHostSyncCount() - c0, 1);
}

TEST(RasterGpu, CulledGaussiansGetZeroGradients) {
  if (!cudaKernelsAvailable()) GTEST_SKIP() << "no CUDA device";
  HostScene s = makeRandomScene(64, 48, 50.f, 200, 5);
  // Move every Gaussian behind the camera: z_cam < 0 for all (rule 2).
  const float* T = s.cam.T_cam_world;
  for (int i = 0; i < s.n; ++i) {
    const float pc[3] = {0.1f * (i % 7), 0.05f * (i % 5), -1.f - 0.01f * i};
    for (int r = 0; r < 3; ++r)
      s.means[3 * i + r] = T[r] * (pc[0] - T[3]) + T[4 + r] * (pc[1] - T[7]) + T[8 + r] * (pc[2] - T[11]);
  }
  const Rendered gpu = runCuda(s, makeUpstream(64, 48, 6));
  for (int i = 0; i < s.n; ++i) ASSERT_EQ(gpu.radii[i], 0);
  for (const auto* g : {&gpu.d_means, &gpu.d_scales, &gpu.d_rot, &gpu.d_opac, &gpu.d_sh, &gpu.d_means2d})
    for (float x : *g) ASSERT_EQ(x, 0.f);
  for (size_t p = 0; p < gpu.alpha.size(); ++p) ASSERT_EQ(gpu.alpha[p], 0.f);
}

TEST(RasterGpu, BackwardIsRepeatableOnOneForwardState) {
  if (!cudaKernelsAvailable()) GTEST_SKIP() << "no CUDA device";
  // backwardCuda reuses scratch space in the geometry buffer; a second call on the same state must
  // give the same gradients (up to the order of float atomics).
  const HostScene s = makeRandomScene(320, 240, 260.f, 3000, 41);
  const Upstream up = makeUpstream(320, 240, 42);
  const Rendered once = runCuda(s, up, 1);
  const Rendered twice = runCuda(s, up, 2);
  for (const auto& [a, b] : {std::pair{&once.d_means, &twice.d_means}, std::pair{&once.d_sh, &twice.d_sh},
                             std::pair{&once.d_opac, &twice.d_opac}}) {
    const VecCompare c = compareVectors(*b, *a);
    EXPECT_GE(c.cosine, 1.0 - 1e-9);
    EXPECT_LE(c.rel_l2_err, 1e-5);
  }
}

TEST(RasterGpu, RejectsBadInputWithFieldNames) {
  if (!cudaKernelsAvailable()) GTEST_SKIP() << "no CUDA device";
  HostScene s = makeRandomScene(64, 48, 50.f, 10, 7);
  DeviceScene ds(s);
  DeviceBuffer<float> color(3 * 64 * 48);
  DeviceBuffer<char> a, b, c;
  RenderOutputs<float> out{color.get(), nullptr, nullptr, nullptr};
  s.cam.fx = -1.f;
  try {
    forwardCuda(s.cam, s.settings, ds.inputs(s.n), out, growingAlloc(a), growingAlloc(b), growingAlloc(c), nullptr);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("fx"), std::string::npos) << e.what();
  }
  s.cam.fx = 50.f;
  GaussianInputs<float> in = ds.inputs(s.n);
  in.sh = nullptr;
  EXPECT_THROW(forwardCuda(s.cam, s.settings, in, out, growingAlloc(a), growingAlloc(b), growingAlloc(c), nullptr),
               InputError);
  s.settings.sh_coeffs = 4;  // degree 3 needs 16 rows
  EXPECT_THROW(forwardCuda(s.cam, s.settings, ds.inputs(s.n), out, growingAlloc(a), growingAlloc(b),
                           growingAlloc(c), nullptr),
               InputError);
}

}  // namespace
}  // namespace geogs::raster::test
