// Host-side check (no GPU needed; runs in CI wherever nvcc builds the kernels): the CUDA
// projection helpers (cuda/raster_common.cuh, compiled here for the host, where mulRn & co. are
// the plain IEEE operators that the device's __fmul_rn & co. equal bit for bit) reproduce the CPU
// reference's projected mean, conic, radius and tile rectangle BIT FOR BIT. The GPU parity tests'
// 1e-4 image tolerance relies on it: a one-ulp change of u moves the alpha >= 1/255 decision of
// rule 8. If this fails, the CPU reference changed its evaluation order; mirror it in
// raster_common.cuh (projectGaussian / screenRadius).
#include <gtest/gtest.h>

#include <cstring>

#include "cuda_rasterizer/cpu/raster_math.h"
#include "cuda_rasterizer/cuda/raster_common.cuh"
#include "tests/raster_gpu/gpu_test_util.h"

namespace geogs::raster::test {
namespace {

bool sameBits(float a, float b) { return std::memcmp(&a, &b, sizeof(float)) == 0; }

void expectBitIdentical(const HostScene& s) {
  const cuda_detail::DeviceCamera dcam = cuda_detail::makeDeviceCamera(s.cam);
  const detail::CameraT<float> ccam(s.cam);
  const GaussianInputs<float> in = hostInputs(s);
  int rendered = 0, bad = 0;
  for (int i = 0; i < s.n; ++i) {
    const detail::GaussianView<float> view(in, s.settings.sh_coeffs, i);
    const detail::Projected<float> ref =
        detail::projectGaussian<float>(ccam, s.settings.sh_degree, view, dcam.grid_x, dcam.grid_y);
    cuda_detail::Projected p;
    int radius = 0;
    int2 rmin{0, 0}, rmax{0, 0};
    if (cuda_detail::projectGaussian(dcam, &s.means[3 * i], &s.scales[3 * i], &s.rotations[4 * i], p))
      radius = cuda_detail::screenRadius(dcam, p, s.opacities[i], p.u, p.v, rmin, rmax);
    bool ok = radius == ref.radius;
    if (ok && ref.radius > 0) {
      ++rendered;
      ok = sameBits(p.u, ref.u) && sameBits(p.v, ref.v) && sameBits(p.tc[2], ref.z) && sameBits(p.A, ref.conic_a) &&
           sameBits(p.B, ref.conic_b) && sameBits(p.C, ref.conic_c) && rmin.x == ref.tile_x0 &&
           rmax.x == ref.tile_x1 && rmin.y == ref.tile_y0 && rmax.y == ref.tile_y1;
    }
    if (!ok && ++bad <= 5)
      ADD_FAILURE() << "Gaussian " << i << ": radius cuda " << radius << " cpu " << ref.radius << ", u " << p.u
                    << " vs " << ref.u << ", A " << p.A << " vs " << ref.conic_a;
  }
  EXPECT_EQ(bad, 0);
  EXPECT_GT(rendered, s.n / 4);
}

TEST(RasterCudaHost, ProjectionBitIdenticalToCpuReference) {
  expectBitIdentical(makeRandomScene(640, 480, 525.f, 6000, 11));
  expectBitIdentical(makeRandomScene(1200, 680, 600.f, 14000, 23));
  SceneKnobs dense;
  dense.opacity_hi = 0.9995;
  dense.sigma_px_lo = 2.0;
  dense.sigma_px_ratio = 20.0;
  expectBitIdentical(makeRandomScene(640, 480, 525.f, 20000, 131, dense));
}

}  // namespace
}  // namespace geogs::raster::test
