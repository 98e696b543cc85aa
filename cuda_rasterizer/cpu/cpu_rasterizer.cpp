// CPU reference rasterizer (the oracle of the CUDA kernels and the rasterizer of CPU-only runs).
// Pipeline (rules of rasterizer.h): per-Gaussian projection (raster_math.h) -> tile pairs ->
// global (z, index) sort + stable distribution to tiles -> per-tile front-to-back blending,
// Gaussian-outer over exact ellipse spans. OpenMP across Gaussians (projection, validation,
// reduction) and across tiles (blending), each only when the problem is big enough.
//
// Backward recomputes projection, binning and the forward blending (recording every blended
// (Gaussian, pixel) pair with its alpha and transmittance), then walks the records in reverse,
// which visits each pixel's contributors back to front. Per-(tile, Gaussian) pair gradients are
// written to a slot owned by that pair (no races, no atomics) and summed per Gaussian afterwards
// in a fixed order, so the result is bitwise independent of the thread count.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <string>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "core/error.h"
#include "cuda_rasterizer/cpu/raster_math.h"
#include "cuda_rasterizer/rasterizer.h"

namespace geogs::raster {
namespace {

using detail::CameraT;
using detail::GaussianView;
using detail::Projected;
using detail::ProjectedGrad;

// Work below which a loop runs on the calling thread: an OpenMP fork/join costs ~10 us on idle
// cores and up to a scheduler time slice (ms) on an oversubscribed machine, which would dominate
// small renders (tests, thumbnails). Results do not depend on the choice (see the header comment).
constexpr int kMinGaussiansForThreads = 4096;
constexpr int64_t kMinPairsForThreads = 2048;

template <typename T>
inline bool isFinite(T x) {
  return std::isfinite(x);
}

/// Validates camera, settings and every Gaussian value; names the offending index and field.
template <typename T>
void checkInputs(const char* where, const CameraParams& cam, const RasterSettings& settings,
                 const GaussianInputs<T>& in) {
  cam.Check();
  settings.Check();
  if (in.num_gaussians < 0) throwInputError(where, "in.num_gaussians", in.num_gaussians, "must be >= 0");
  if (in.raw_parameters)
    throwInputError(where, "in.raw_parameters", "true", "must be false: the CPU reference takes activated values");
  if (in.num_gaussians == 0) return;
  if (!in.means || !in.scales || !in.rotations || !in.opacities || !in.sh)
    throwInputError(where, "GaussianInputs: means, scales, rotations, opacities and sh must all be non-null");
  const int N = in.num_gaussians, K = settings.sh_coeffs;
  // First bad Gaussian (parallel scan, then a serial look at that one for the message).
  auto bad = [&](int i) {
    for (int k = 0; k < 3; ++k)
      if (!isFinite(in.means[3 * i + k]) || !isFinite(in.scales[3 * i + k]) || !(in.scales[3 * i + k] >= 0))
        return true;
    T qq = 0;
    for (int k = 0; k < 4; ++k) {
      if (!isFinite(in.rotations[4 * i + k])) return true;
      qq += in.rotations[4 * i + k] * in.rotations[4 * i + k];
    }
    if (!(qq > 0)) return true;
    if (!(in.opacities[i] >= 0 && in.opacities[i] <= 1)) return true;
    const T* sh = in.sh + static_cast<size_t>(i) * K * 3;
    for (int k = 0; k < 3 * K; ++k)
      if (!isFinite(sh[k])) return true;
    return false;
  };
  int first_bad = N;
#pragma omp parallel for reduction(min : first_bad) schedule(static) if (N >= kMinGaussiansForThreads)
  for (int i = 0; i < N; ++i)
    if (i < first_bad && bad(i)) first_bad = i;
  if (first_bad == N) return;
  const int i = first_bad;
  const std::string g = std::string(where) + ": Gaussian " + std::to_string(i);
  for (int k = 0; k < 3; ++k) {
    if (!isFinite(in.means[3 * i + k]))
      throwInputError(g, "means[" + std::to_string(k) + "]", in.means[3 * i + k], "must be finite");
    if (!isFinite(in.scales[3 * i + k]) || !(in.scales[3 * i + k] >= 0))
      throwInputError(g, "scales[" + std::to_string(k) + "]", in.scales[3 * i + k],
                      "must be finite and >= 0 (activated scale)");
  }
  for (int k = 0; k < 4; ++k)
    if (!isFinite(in.rotations[4 * i + k]))
      throwInputError(g, "rotations[" + std::to_string(k) + "]", in.rotations[4 * i + k], "must be finite");
  if (!(in.opacities[i] >= 0 && in.opacities[i] <= 1))
    throwInputError(g, "opacities", in.opacities[i], "must be in [0, 1] (activated opacity)");
  const T* sh = in.sh + static_cast<size_t>(i) * K * 3;
  for (int k = 0; k < 3 * K; ++k)
    if (!isFinite(sh[k]))
      throwInputError(g, "sh[" + std::to_string(k / 3) + "][" + std::to_string(k % 3) + "]", sh[k],
                      "must be finite");
  throwInputError(g, "rotations: quaternion (w, x, y, z) has zero norm");
}

/// Projection and binning of one frame: everything up to (but excluding) blending.
template <typename T>
struct Frame {
  int W = 0, H = 0, grid_x = 0, grid_y = 0;
  std::vector<Projected<T>> proj;          // per Gaussian
  std::vector<int64_t> pair_offset;        // per Gaussian: first pair index (size N + 1)
  std::vector<int> pair_gaussian;          // per pair (Gaussian-major order): the Gaussian
  std::vector<int64_t> tile_offset;        // per tile: first entry in tile_pairs (size tiles + 1)
  std::vector<int64_t> tile_pairs;         // per tile, pair indices; sorted by (z, index) per tile
};

template <typename T>
void prepareFrame(const CameraT<T>& cam, const RasterSettings& settings, const GaussianInputs<T>& in, Frame<T>* f) {
  const int N = in.num_gaussians, K = settings.sh_coeffs;
  f->W = cam.width;
  f->H = cam.height;
  f->grid_x = (cam.width + kTileSize - 1) / kTileSize;
  f->grid_y = (cam.height + kTileSize - 1) / kTileSize;
  const int num_tiles = f->grid_x * f->grid_y;
  f->proj.assign(static_cast<size_t>(N), Projected<T>());
  f->pair_offset.assign(static_cast<size_t>(N) + 1, 0);
#pragma omp parallel for schedule(static) if (N >= kMinGaussiansForThreads)
  for (int i = 0; i < N; ++i) {
    const GaussianView<T> g(in, K, i);
    const Projected<T> p = detail::projectGaussian(cam, settings.sh_degree, g, f->grid_x, f->grid_y);
    f->proj[i] = p;
    f->pair_offset[i + 1] =
        p.radius > 0 ? int64_t(p.tile_x1 - p.tile_x0) * int64_t(p.tile_y1 - p.tile_y0) : int64_t(0);
  }
  std::partial_sum(f->pair_offset.begin(), f->pair_offset.end(), f->pair_offset.begin());
  const int64_t num_pairs = f->pair_offset[N];
  f->pair_gaussian.resize(static_cast<size_t>(num_pairs));
  std::vector<int> pair_tile(static_cast<size_t>(num_pairs));
#pragma omp parallel for schedule(static) if (N >= kMinGaussiansForThreads)
  for (int i = 0; i < N; ++i) {
    const Projected<T>& p = f->proj[i];
    if (p.radius <= 0) continue;
    int64_t k = f->pair_offset[i];
    for (int ty = p.tile_y0; ty < p.tile_y1; ++ty)
      for (int tx = p.tile_x0; tx < p.tile_x1; ++tx, ++k) {
        f->pair_gaussian[k] = i;
        pair_tile[k] = ty * f->grid_x + tx;
      }
  }
  // Rule 7 as one global sort plus a stable counting sort: order the rendered Gaussians by
  // (z, index), then distribute their pairs to the tiles in that order, so every tile list comes
  // out sorted by (z, index) - the (tile | depth) key order of a stable radix sort.
  std::vector<int> order;
  order.reserve(static_cast<size_t>(N));
  for (int i = 0; i < N; ++i)
    if (f->proj[i].radius > 0) order.push_back(i);
  std::sort(order.begin(), order.end(), [f](int a, int b) {
    const T za = f->proj[a].z, zb = f->proj[b].z;
    return za < zb || (za == zb && a < b);
  });
  f->tile_offset.assign(static_cast<size_t>(num_tiles) + 1, 0);
  for (int64_t k = 0; k < num_pairs; ++k) ++f->tile_offset[pair_tile[k] + 1];
  std::partial_sum(f->tile_offset.begin(), f->tile_offset.end(), f->tile_offset.begin());
  f->tile_pairs.resize(static_cast<size_t>(num_pairs));
  std::vector<int64_t> fill(f->tile_offset.begin(), f->tile_offset.end() - 1);
  for (int i : order)
    for (int64_t k = f->pair_offset[i]; k < f->pair_offset[i + 1]; ++k) f->tile_pairs[fill[pair_tile[k]]++] = k;
}

/// The per-tile Gaussian data in structure-of-arrays form (cache-friendly blending loops).
template <typename T>
struct TileData {
  std::vector<T> u, v, A, B, C, opacity, z, r, g, b, power_cut;
  void gather(const Frame<T>& f, int tile) {
    const int64_t begin = f.tile_offset[tile], n = f.tile_offset[tile + 1] - begin;
    for (auto* vec : {&u, &v, &A, &B, &C, &opacity, &z, &r, &g, &b, &power_cut}) vec->resize(static_cast<size_t>(n));
    for (int64_t j = 0; j < n; ++j) {
      const Projected<T>& p = f.proj[f.pair_gaussian[f.tile_pairs[begin + j]]];
      u[j] = p.u, v[j] = p.v, A[j] = p.conic_a, B[j] = p.conic_b, C[j] = p.conic_c;
      opacity[j] = p.opacity, z[j] = p.z, r[j] = p.color[0], g[j] = p.color[1], b[j] = p.color[2];
      power_cut[j] = p.power_cut;
    }
  }
  int size() const { return static_cast<int>(u.size()); }
};

/// floor(x) clamped to [lo, hi], and ceil(x) clamped to [lo, hi], for the span bounds. Clamping in
/// floating point first keeps the int conversion defined for huge or NaN x (NaN -> lo); truncation
/// plus a correction replaces the libm floor/ceil calls, which dominate span set-up on CPUs
/// without SSE4.1 rounding instructions in the baseline ISA.
template <typename T>
inline int clampedFloor(T x, int lo, int hi) {
  if (!(x > T(lo))) return lo;
  if (x >= T(hi)) return hi;
  const int i = static_cast<int>(x);
  return i - (T(i) > x ? 1 : 0);
}
template <typename T>
inline int clampedCeil(T x, int lo, int hi) {
  if (!(x > T(lo))) return lo;
  if (x >= T(hi)) return hi;
  const int i = static_cast<int>(x);
  return i + (T(i) < x ? 1 : 0);
}

/// Pixel rectangle of a tile.
struct TileRect {
  int x0, y0, x1, y1;
  int width() const { return x1 - x0; }
  int pixels() const { return (x1 - x0) * (y1 - y0); }
};

/// Rule 8 for all pixels of a tile. Equivalent to running the per-pixel loop of rule 8 for every
/// pixel (each pixel still sees the tile's Gaussians front to back, and its sums are formed in
/// the same order), but Gaussian-outer: Gaussian j visits only the pixels of each row inside its
/// ellipse q(d) = A dx^2 + 2 B dx dy + C dy^2 <= power_cut (a superset of the pixels where its
/// alpha can reach kAlphaMin), and pixels that terminated are skipped.
/// Calls blend(j, pixel, alpha, G, T_before, dx, dy, clamped) per blended (Gaussian, pixel);
/// trans[pixel] (tile-local, row-major) ends as the final transmittance.
template <typename T, typename Blend>
void blendTile(const TileData<T>& td, const TileRect& rect, std::vector<T>* trans_buf, std::vector<char>* done_buf,
               Blend&& blend) {
  const int npix = rect.pixels(), tw = rect.width();
  trans_buf->assign(static_cast<size_t>(npix), T(1));
  done_buf->assign(static_cast<size_t>(npix), 0);
  T* trans = trans_buf->data();
  char* done = done_buf->data();
  int num_done = 0;
  const int n = td.size();
  const T kSlack = T(1e-2);  // px, absorbs rounding of the span bounds below
  for (int j = 0; j < n && num_done < npix; ++j) {
    const T A = td.A[j], B = td.B[j], C = td.C[j], k = td.power_cut[j], opacity = td.opacity[j];
    if (!(k > 0)) continue;
    const T u = td.u[j], v = td.v[j];
    // Rows: q >= (AC - B^2) dy^2 / A for every dx, so |dy| <= sqrt(A k / (AC - B^2)).
    const T det_conic = A * C - B * B;
    if (!(det_conic > 0)) continue;
    const T dy_max = std::sqrt(A * k / det_conic) + kSlack;
    const int py_lo = clampedCeil(v - dy_max, rect.y0, rect.y1);
    const int py_hi = clampedFloor(v + dy_max, rect.y0 - 1, rect.y1 - 1);
    for (int py = py_lo; py <= py_hi; ++py) {
      const T dy = v - T(py);
      // q(dx) <= k  <=>  dx in [(-B dy - s) / A, (-B dy + s) / A],  s^2 = A k - det_conic dy^2.
      const T disc = A * k - det_conic * dy * dy;
      if (disc < 0) continue;
      const T sq = std::sqrt(disc);
      const T dx_lo = (-B * dy - sq) / A, dx_hi = (-B * dy + sq) / A;
      // dx = u - px  =>  px in [u - dx_hi, u - dx_lo].
      const int px_lo = clampedCeil(u - dx_hi - kSlack, rect.x0, rect.x1);
      const int px_hi = clampedFloor(u - dx_lo + kSlack, rect.x0 - 1, rect.x1 - 1);
      const int row = (py - rect.y0) * tw - rect.x0;
      for (int px = px_lo; px <= px_hi; ++px) {
        const int pix = row + px;
        if (done[pix]) continue;
        const T dx = u - T(px);
        const T power = T(-0.5) * (A * dx * dx + C * dy * dy) - B * dx * dy;
        if (power > 0) continue;
        const T G = std::exp(power);
        const T raw = opacity * G;
        const bool clamped = raw > T(kAlphaMax);
        const T alpha = clamped ? T(kAlphaMax) : raw;
        if (alpha < T(kAlphaMin)) continue;
        const T test_T = trans[pix] * (T(1) - alpha);
        if (test_T < T(kTransmittanceMin)) {  // this Gaussian is not blended; the pixel stops
          done[pix] = 1;
          ++num_done;
          continue;
        }
        blend(j, pix, alpha, G, trans[pix], dx, dy, clamped);
        trans[pix] = test_T;
      }
    }
  }
}

/// One blended (Gaussian, pixel) pair, recorded by backward's forward pass.
template <typename T>
struct Contribution {
  int j;           // index into the tile list
  int pix;         // tile-local pixel
  T alpha, G, T_before, dx, dy;
  bool clamped;    // opacity * G > kAlphaMax
};

TileRect tileRect(int t, int grid_x, int W, int H) {
  TileRect r;
  r.x0 = (t % grid_x) * kTileSize, r.y0 = (t / grid_x) * kTileSize;
  r.x1 = std::min(r.x0 + kTileSize, W), r.y1 = std::min(r.y0 + kTileSize, H);
  return r;
}

template <typename T>
void checkFrameBuffersForward(const RenderOutputs<T>& out) {
  if (!out.color) throwInputError("forwardCpu", "RenderOutputs.color must be non-null");
}

}  // namespace

template <typename T>
void forwardCpu(const CameraParams& cam_params, const RasterSettings& settings, const GaussianInputs<T>& in,
                const RenderOutputs<T>& out) {
  checkInputs("forwardCpu", cam_params, settings, in);
  checkFrameBuffersForward(out);
  const CameraT<T> cam(cam_params);
  Frame<T> f;
  prepareFrame(cam, settings, in, &f);
  const int W = f.W, H = f.H;
  const size_t HW = static_cast<size_t>(W) * static_cast<size_t>(H);
  if (out.radii)
    for (int i = 0; i < in.num_gaussians; ++i) out.radii[i] = f.proj[i].radius;
  const T bg[3] = {T(settings.background[0]), T(settings.background[1]), T(settings.background[2])};
  const int num_tiles = f.grid_x * f.grid_y;
#pragma omp parallel if (static_cast<int64_t>(f.pair_gaussian.size()) >= kMinPairsForThreads)
  {
    TileData<T> td;
    std::vector<T> trans, acc;
    std::vector<char> done;
#pragma omp for schedule(dynamic, 1)
    for (int t = 0; t < num_tiles; ++t) {
      td.gather(f, t);
      const TileRect rect = tileRect(t, f.grid_x, W, H);
      const int npix = rect.pixels();
      acc.assign(static_cast<size_t>(4) * npix, T(0));  // r, g, b, depth planes
      T* acc_r = acc.data();
      T* acc_g = acc_r + npix;
      T* acc_b = acc_g + npix;
      T* acc_d = acc_b + npix;
      const T* col_r = td.r.data();
      const T* col_g = td.g.data();
      const T* col_b = td.b.data();
      const T* depth_z = td.z.data();
      blendTile(td, rect, &trans, &done, [&](int j, int pix, T alpha, T, T T_before, T, T, bool) {
        const T w = alpha * T_before;
        acc_r[pix] += col_r[j] * w, acc_g[pix] += col_g[j] * w, acc_b[pix] += col_b[j] * w;
        acc_d[pix] += depth_z[j] * w;
      });
      for (int py = rect.y0; py < rect.y1; ++py)
        for (int px = rect.x0; px < rect.x1; ++px) {
          const int lp = (py - rect.y0) * rect.width() + (px - rect.x0);
          const size_t pix = static_cast<size_t>(py) * W + px;
          out.color[pix] = acc_r[lp] + trans[lp] * bg[0];
          out.color[HW + pix] = acc_g[lp] + trans[lp] * bg[1];
          out.color[2 * HW + pix] = acc_b[lp] + trans[lp] * bg[2];
          if (out.depth) out.depth[pix] = acc_d[lp];
          if (out.alpha) out.alpha[pix] = T(1) - trans[lp];
        }
    }
  }
}

template <typename T>
void backwardCpu(const CameraParams& cam_params, const RasterSettings& settings, const GaussianInputs<T>& in,
                 const OutputGrads<T>& dout, const GaussianGrads<T>& grads) {
  checkInputs("backwardCpu", cam_params, settings, in);
  if (!dout.dL_dcolor) throwInputError("backwardCpu", "OutputGrads.dL_dcolor must be non-null");
  const int N = in.num_gaussians, K = settings.sh_coeffs;
  if (N > 0 && (!grads.dL_dmeans || !grads.dL_dscales || !grads.dL_drotations || !grads.dL_dopacities ||
                !grads.dL_dsh))
    throwInputError("backwardCpu",
                    "GaussianGrads: dL_dmeans, dL_dscales, dL_drotations, dL_dopacities and dL_dsh must be "
                    "non-null (only dL_dmeans2d may be null)");
  const CameraT<T> cam(cam_params);
  Frame<T> f;
  prepareFrame(cam, settings, in, &f);
  const int W = f.W, H = f.H;
  const size_t HW = static_cast<size_t>(W) * static_cast<size_t>(H);
  const T bg[3] = {T(settings.background[0]), T(settings.background[1]), T(settings.background[2])};
  const int num_tiles = f.grid_x * f.grid_y;

  // Per pair: dL/d(u, v, A, B, C, opacity, r, g, b, z).
  // Per (tile, Gaussian): d/d(u, v, conic a, b, c, opacity, r, g, b, z), then sum |d/du|, |d/dv| over the
  // pixels (rule 12's absolute variant; accumulated only with settings.abs_means2d_grad).
  constexpr int kPairGrad = 12;
  std::vector<T> pair_grad(static_cast<size_t>(f.pair_gaussian.size()) * kPairGrad, T(0));
#pragma omp parallel if (static_cast<int64_t>(f.pair_gaussian.size()) >= kMinPairsForThreads)
  {
    TileData<T> td;
    std::vector<T> tile_grad, trans, pix_grad, suffix;
    std::vector<char> done;
    std::vector<Contribution<T>> contrib;
#pragma omp for schedule(dynamic, 1)
    for (int t = 0; t < num_tiles; ++t) {
      td.gather(f, t);
      const int n = td.size();
      if (n == 0) continue;
      const TileRect rect = tileRect(t, f.grid_x, W, H);
      const int npix = rect.pixels(), tw = rect.width();
      contrib.clear();
      blendTile(td, rect, &trans, &done, [&](int j, int pix, T alpha, T G, T T_before, T dx, T dy, bool clamped) {
        contrib.push_back({j, pix, alpha, G, T_before, dx, dy, clamped});
      });
      // Per pixel: dL/d(r, g, b, depth, alpha) and the background term T_final * <bg, dL/dC>.
      pix_grad.resize(static_cast<size_t>(6) * npix);
      for (int py = rect.y0; py < rect.y1; ++py)
        for (int px = rect.x0; px < rect.x1; ++px) {
          const int lp = (py - rect.y0) * tw + (px - rect.x0);
          const size_t pix = static_cast<size_t>(py) * W + px;
          T* pg = &pix_grad[static_cast<size_t>(6) * lp];
          pg[0] = dout.dL_dcolor[pix], pg[1] = dout.dL_dcolor[HW + pix], pg[2] = dout.dL_dcolor[2 * HW + pix];
          pg[3] = dout.dL_ddepth ? dout.dL_ddepth[pix] : T(0);
          pg[4] = dout.dL_dalpha ? dout.dL_dalpha[pix] : T(0);
          pg[5] = trans[lp] * (bg[0] * pg[0] + bg[1] * pg[1] + bg[2] * pg[2]);
        }
      // Suffix sums per pixel over later contributors of c_j w_j (3) and z_j w_j (1).
      suffix.assign(static_cast<size_t>(4) * npix, T(0));
      tile_grad.assign(static_cast<size_t>(n) * kPairGrad, T(0));
      // Contributions are Gaussian-major in front-to-back order; walking them backwards visits
      // every pixel's contributors back to front.
      for (auto it = contrib.rbegin(); it != contrib.rend(); ++it) {
        const Contribution<T>& cb = *it;
        const int j = cb.j, lp = cb.pix;
        T* gr = &tile_grad[static_cast<size_t>(j) * kPairGrad];
        const T* pg = &pix_grad[static_cast<size_t>(6) * lp];
        T* suf = &suffix[static_cast<size_t>(4) * lp];
        const T T_final = trans[lp];
        const T w = cb.alpha * cb.T_before;
        const T col[3] = {td.r[j], td.g[j], td.b[j]};
        gr[6] += w * pg[0], gr[7] += w * pg[1], gr[8] += w * pg[2];
        gr[9] += w * pg[3];
        // dC/dalpha_i = c_i T_i - (sum_{j>i} c_j w_j + T_final bg) / (1 - alpha_i); same for
        // depth (bg = 0); d(1 - T_final)/dalpha_i = T_final / (1 - alpha_i).
        const T inv_1ma = T(1) / (T(1) - cb.alpha);
        T g_alpha = (pg[0] * col[0] + pg[1] * col[1] + pg[2] * col[2] + pg[3] * td.z[j]) * cb.T_before;
        g_alpha -= (pg[0] * suf[0] + pg[1] * suf[1] + pg[2] * suf[2] + pg[3] * suf[3] + pg[5]) * inv_1ma;
        g_alpha += pg[4] * T_final * inv_1ma;
        suf[0] += col[0] * w, suf[1] += col[1] * w, suf[2] += col[2] * w, suf[3] += td.z[j] * w;
        if (cb.clamped) continue;  // alpha = kAlphaMax is constant (rule 11)
        // alpha = opacity * G, G = exp(power).
        gr[5] += cb.G * g_alpha;
        const T g_power = td.opacity[j] * g_alpha * cb.G;
        const T dx = cb.dx, dy = cb.dy;
        const T du = -g_power * (td.A[j] * dx + td.B[j] * dy), dv = -g_power * (td.C[j] * dy + td.B[j] * dx);
        gr[0] += du;
        gr[1] += dv;
        if (settings.abs_means2d_grad) {
          gr[10] += std::abs(du);
          gr[11] += std::abs(dv);
        }
        gr[2] += T(-0.5) * g_power * dx * dx;
        gr[3] += -g_power * dx * dy;
        gr[4] += T(-0.5) * g_power * dy * dy;
      }
      const int64_t begin = f.tile_offset[t];
      for (int j = 0; j < n; ++j)
        std::memcpy(&pair_grad[static_cast<size_t>(f.tile_pairs[begin + j]) * kPairGrad],
                    &tile_grad[static_cast<size_t>(j) * kPairGrad], sizeof(T) * kPairGrad);
    }
  }

  // Reduce per Gaussian (its pairs are contiguous) and chain to the inputs.
#pragma omp parallel for schedule(static) if (N >= kMinGaussiansForThreads)
  for (int i = 0; i < N; ++i) {
    const Projected<T>& p = f.proj[i];
    T* dsh = grads.dL_dsh + static_cast<size_t>(i) * K * 3;
    auto zero_all = [&]() {
      for (int k = 0; k < 3; ++k) grads.dL_dmeans[3 * i + k] = grads.dL_dscales[3 * i + k] = 0;
      for (int k = 0; k < 4; ++k) grads.dL_drotations[4 * i + k] = 0;
      grads.dL_dopacities[i] = 0;
      for (int k = 0; k < 3 * K; ++k) dsh[k] = 0;
      if (grads.dL_dmeans2d) grads.dL_dmeans2d[2 * i] = grads.dL_dmeans2d[2 * i + 1] = 0;
    };
    if (p.radius <= 0) {
      zero_all();
      continue;
    }
    T acc[kPairGrad] = {};
    for (int64_t k = f.pair_offset[i]; k < f.pair_offset[i + 1]; ++k)
      for (int c = 0; c < kPairGrad; ++c) acc[c] += pair_grad[static_cast<size_t>(k) * kPairGrad + c];
    ProjectedGrad<T> pg;
    pg.u = acc[0], pg.v = acc[1], pg.conic_a = acc[2], pg.conic_b = acc[3], pg.conic_c = acc[4];
    pg.opacity = acc[5], pg.color[0] = acc[6], pg.color[1] = acc[7], pg.color[2] = acc[8], pg.z = acc[9];
    const GaussianView<T> g(in, K, i);
    const detail::InputGrad<T> ig = detail::projectGaussianBackward(cam, settings.sh_degree, K, g, p, pg, dsh);
    for (int k = 0; k < 3; ++k) {
      grads.dL_dmeans[3 * i + k] = ig.mean[k];
      grads.dL_dscales[3 * i + k] = ig.scale[k];
    }
    for (int k = 0; k < 4; ++k) grads.dL_drotations[4 * i + k] = ig.quat[k];
    grads.dL_dopacities[i] = ig.opacity;
    if (grads.dL_dmeans2d) {  // rule 12: du/du_ndc = W / 2
      grads.dL_dmeans2d[2 * i] = (settings.abs_means2d_grad ? acc[10] : pg.u) * T(0.5) * T(W);
      grads.dL_dmeans2d[2 * i + 1] = (settings.abs_means2d_grad ? acc[11] : pg.v) * T(0.5) * T(H);
    }
  }
}

template void forwardCpu<float>(const CameraParams&, const RasterSettings&, const GaussianInputs<float>&,
                                const RenderOutputs<float>&);
template void forwardCpu<double>(const CameraParams&, const RasterSettings&, const GaussianInputs<double>&,
                                 const RenderOutputs<double>&);
template void backwardCpu<float>(const CameraParams&, const RasterSettings&, const GaussianInputs<float>&,
                                 const OutputGrads<float>&, const GaussianGrads<float>&);
template void backwardCpu<double>(const CameraParams&, const RasterSettings&, const GaussianInputs<double>&,
                                  const OutputGrads<double>&, const GaussianGrads<double>&);

}  // namespace geogs::raster
