// Which tiles of a Gaussian's bounding rectangle it reaches above rule 8's kAlphaMin (rasterizer.h): the CUDA
// forward leaves the others out of the tiles' lists. Plain C++ that nvcc also compiles for the device, so that
// the CPU tests check the same code against every pixel of a tile (tests/raster_cpu/test_tile_cull.cpp).
#pragma once

#include <cmath>

#include "cuda_rasterizer/rasterizer.h"

#if defined(__CUDACC__)
#define GEOGS_TILE_CULL_HD __host__ __device__ __forceinline__
#else
#define GEOGS_TILE_CULL_HD inline
#endif

namespace geogs::raster {

/// Smallest q(d) = A dx^2 + 2 B dx dy + C dy^2 (rule 8's power is -q / 2, d = mean - pixel) over dx in
/// [dx0, dx1], dy in [dy0, dy1], for a positive-definite conic, less a bound on rounding: 0 when the rectangle
/// holds d = 0, else the least of its four edges' minima (q is convex: its minimum over a rectangle not holding
/// the origin lies on the boundary; along an edge with one coordinate fixed at a, q is a parabola in the other,
/// least at -B a / (its own coefficient), clamped to the edge). Each edge's sum is taken less 1e-6 of its
/// terms' magnitudes (~16 float ulps: its own rounding and that of a pixel's evaluation of the same form): for a
/// thin Gaussian the terms cancel to ~1e-3 of their size, and the result must never exceed what a pixel computes.
GEOGS_TILE_CULL_HD float minQuadraticOverRect(float A, float B, float C, float dx0, float dx1, float dy0, float dy1) {
  if (dx0 <= 0.f && dx1 >= 0.f && dy0 <= 0.f && dy1 >= 0.f) return 0.f;
  // Edge dx = a: q = P a^2 + 2 B a t + Q t^2 with (P, Q) = (A, C), t = dy in [lo, hi]; edge dy = b: (C, A).
  auto edge = [B](float P, float Q, float a, float lo, float hi) {
    const float t = fminf(hi, fmaxf(lo, -B * a / Q));
    const float pa = P * a * a, cross = 2.f * B * a * t, qt = Q * t * t;
    return pa + cross + qt - 1e-6f * (fabsf(pa) + fabsf(cross) + fabsf(qt));
  };
  return fminf(fminf(edge(A, C, dx0, dy0, dy1), edge(A, C, dx1, dy0, dy1)),
               fminf(edge(C, A, dy0, dx0, dx1), edge(C, A, dy1, dx0, dx1)));
}

/// Whether a Gaussian with pixel mean (u, v), conic (A, B, C) and opacity stays below kAlphaMin at every pixel
/// (px, py) with px in [x0, x0 + size - 1], py in [y0, y0 + size - 1]: then every such pixel skips it (rule 8)
/// and leaving it out of that tile's list changes no output, only the work. Conservative: the continuous
/// maximum over the pixel square bounds the pixels' values, the quadratic is taken less its rounding bound,
/// and the 1e-3 margin (relative) covers the exponential's error (accurateExp's ~1e-6; expf's). A degenerate
/// or non-finite conic is never left out.
GEOGS_TILE_CULL_HD bool tileBelowAlphaMin(float u, float v, float A, float B, float C, float opacity, int x0, int y0,
                                          int size) {
  if (!(A > 0.f) || !(C > 0.f) || !(A * C - B * B > 0.f)) return false;
  const float fx0 = static_cast<float>(x0), fy0 = static_cast<float>(y0), last = static_cast<float>(size - 1);
  const float q = minQuadraticOverRect(A, B, C, u - (fx0 + last), u - fx0, v - (fy0 + last), v - fy0);
  return opacity * expf(-0.5f * q) < kAlphaMin * (1.f - 1e-3f);
}

}  // namespace geogs::raster

#undef GEOGS_TILE_CULL_HD
