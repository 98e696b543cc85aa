// bench_rasterizer: timings of the CUDA rasterizer and the fused mapping step.
//
// Scene: a seeded SLAM-like room (8 m x 3 m x 6 m box), N flat surface-aligned Gaussians on its
// walls, floor and ceiling (normal scale 5% of the in-plane scale, in-plane scale ~ the sample
// spacing, as a mapped surface has), SH degree 3, opacities 0.5..0.99, seen from an indoor camera
// inside the room looking at a corner. For each resolution (640x480 TUM-like fx 525, 1200x680
// Replica-like fx 600) and N in {50k, 200k, 1M}:
//   forward  = forwardCuda (incl. its one host sync for the pair count),
//   backward = backwardCuda,
//   step     = forward + (0.8 L1 + 0.2 D-SSIM) loss and gradient + backward + fused Adam over all
//              five parameter groups (with exp / sigmoid activations chained and re-applied),
// each timed with CUDA events, median and p90 over --iters (default 200) iterations after
// --warmup (default 20); with the wide camera too (makeWideCamera: most of the room in view) for 200k and 1M.
// Also the CPU reference at 320x240 with 20k Gaussians (forward, backward; host clock, median of --cpu-iters).
// Prints a table, then one JSON line. --export DIR also writes the scenes as 3DGS PLY files and every row's
// camera with our times (rows.json): the input of scripts/gsplat_side_by_side.py, which times gsplat's
// rasterizer on the same Gaussians and cameras.
//
//   bench_rasterizer [--iters N] [--warmup N] [--cpu-iters N] [--quick] [--export DIR]
#include <cuda_runtime_api.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/command_line.h"
#include "core/json.h"
#include "cuda_rasterizer/cuda_ops.h"
#include "cuda_rasterizer/rasterizer.h"

namespace {

using namespace geogs::raster;

void check(cudaError_t e, const char* what) {
  if (e != cudaSuccess) throw std::runtime_error(std::string(what) + ": " + cudaGetErrorString(e));
}

struct Buf {
  char* ptr = nullptr;
  size_t cap = 0;
  Buf() = default;
  Buf(const Buf&) = delete;
  Buf& operator=(const Buf&) = delete;
  ~Buf() {
    if (ptr) cudaFree(ptr);
  }
  char* grow(size_t bytes) {
    if (bytes > cap) {
      if (ptr) check(cudaFree(ptr), "cudaFree");
      // 25% headroom: the pair count varies a little between iterations of the full step.
      cap = bytes + bytes / 4;
      check(cudaMalloc(reinterpret_cast<void**>(&ptr), cap), "cudaMalloc");
    }
    return ptr;
  }
  template <typename T>
  T* as(size_t count) {
    return reinterpret_cast<T*>(grow(count * sizeof(T)));
  }
  BufferAlloc alloc() {
    return [this](size_t b) { return grow(b); };
  }
};

template <typename T>
void upload(Buf& b, const std::vector<T>& h) {
  check(cudaMemcpy(b.as<T>(h.size()), h.data(), h.size() * sizeof(T), cudaMemcpyHostToDevice), "upload");
}

struct RoomScene {
  int n = 0;
  // Raw (optimised) parameters: means, SH (N,16,3), log-scales, quaternions, opacity logits.
  std::vector<float> means, sh, log_scales, quats, logits;
};

/// Gaussians on the six faces of the box [-4, 4] x [-1.5, 1.5] x [-3, 3], area-proportional.
RoomScene makeRoom(int n, uint32_t seed) {
  RoomScene s;
  s.n = n;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> U(0.f, 1.f);
  std::normal_distribution<float> N01(0.f, 1.f);
  const float ext[3] = {4.f, 1.5f, 3.f};
  const float area[3] = {4 * ext[1] * ext[2], 4 * ext[0] * ext[2], 4 * ext[0] * ext[1]};  // faces normal to x, y, z
  const float total = 2 * (area[0] + area[1] + area[2]);
  const float spacing = std::sqrt(total / static_cast<float>(n));
  s.means.resize(3 * n);
  s.sh.resize(static_cast<size_t>(n) * 48);
  s.log_scales.resize(3 * n);
  s.quats.resize(4 * n);
  s.logits.resize(n);
  for (int i = 0; i < n; ++i) {
    float pick = U(rng) * (area[0] + area[1] + area[2]);
    int axis = 0;
    while (axis < 2 && pick > area[axis]) pick -= area[axis++];
    const float side = U(rng) < 0.5f ? -1.f : 1.f;
    float p[3];
    for (int k = 0; k < 3; ++k) p[k] = (2 * U(rng) - 1) * ext[k];
    p[axis] = side * ext[axis];
    for (int k = 0; k < 3; ++k) s.means[3 * i + k] = p[k];
    // Frame (t1, t2, n): n along the face normal, random in-plane angle.
    const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
    const float th = 6.2831853f * U(rng), c = std::cos(th), sn = std::sin(th);
    float R[9] = {0};  // columns t1, t2, n
    R[3 * a1 + 0] = c, R[3 * a2 + 0] = sn;
    R[3 * a1 + 1] = -sn, R[3 * a2 + 1] = c;
    R[3 * axis + 2] = 1.f;
    // Make it a proper rotation (det +1).
    const float det = R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6]) +
                      R[2] * (R[3] * R[7] - R[4] * R[6]);
    if (det < 0) R[2] = -R[2], R[5] = -R[5], R[8] = -R[8];
    // Rotation matrix -> quaternion (w, x, y, z), Shepperd's method.
    float q[4];
    const float tr = R[0] + R[4] + R[8];
    if (tr > 0) {
      const float S = std::sqrt(tr + 1.f) * 2.f;
      q[0] = 0.25f * S, q[1] = (R[7] - R[5]) / S, q[2] = (R[2] - R[6]) / S, q[3] = (R[3] - R[1]) / S;
    } else if (R[0] > R[4] && R[0] > R[8]) {
      const float S = std::sqrt(1.f + R[0] - R[4] - R[8]) * 2.f;
      q[0] = (R[7] - R[5]) / S, q[1] = 0.25f * S, q[2] = (R[1] + R[3]) / S, q[3] = (R[2] + R[6]) / S;
    } else if (R[4] > R[8]) {
      const float S = std::sqrt(1.f + R[4] - R[0] - R[8]) * 2.f;
      q[0] = (R[2] - R[6]) / S, q[1] = (R[1] + R[3]) / S, q[2] = 0.25f * S, q[3] = (R[5] + R[7]) / S;
    } else {
      const float S = std::sqrt(1.f + R[8] - R[0] - R[4]) * 2.f;
      q[0] = (R[3] - R[1]) / S, q[1] = (R[2] + R[6]) / S, q[2] = (R[5] + R[7]) / S, q[3] = 0.25f * S;
    }
    for (int k = 0; k < 4; ++k) s.quats[4 * i + k] = q[k];
    const float lateral = spacing * (0.5f + 0.5f * U(rng));
    s.log_scales[3 * i] = std::log(lateral * (0.7f + 0.6f * U(rng)));
    s.log_scales[3 * i + 1] = std::log(lateral * (0.7f + 0.6f * U(rng)));
    s.log_scales[3 * i + 2] = std::log(0.05f * lateral);
    const float o = 0.5f + 0.49f * U(rng);
    s.logits[i] = std::log(o / (1.f - o));
    float* f = &s.sh[static_cast<size_t>(i) * 48];
    // Smooth colour pattern (stripes on the walls) plus a little view dependence.
    for (int ch = 0; ch < 3; ++ch)
      f[ch] = (0.35f * std::sin(1.7f * p[0] + 2.1f * ch) + 0.25f * std::cos(2.3f * p[2] - ch) +
               0.1f * std::sin(3.1f * p[1])) / 0.2820948f;
    for (int k = 3; k < 48; ++k) f[k] = 0.05f * N01(rng);
  }
  return s;
}

CameraParams makeCamera(int w, int h, float f) {
  CameraParams cam;
  cam.width = w, cam.height = h;
  cam.fx = cam.fy = f;
  cam.cx = 0.5f * w - 0.5f, cam.cy = 0.5f * h - 0.5f;
  // Camera at (0.5, 0.2, -1.0) in the room, yawed 30 deg and pitched 10 deg towards a corner.
  const float yaw = 0.5236f, pitch = 0.1745f;
  const float cyw = std::cos(yaw), syw = std::sin(yaw), cp = std::cos(pitch), sp = std::sin(pitch);
  // R_world_cam = Ry(yaw) Rx(pitch); R_cam_world = its transpose.
  const float Rwc[9] = {cyw, syw * sp, syw * cp, 0, cp, -sp, -syw, cyw * sp, cyw * cp};
  const float C[3] = {0.5f, 0.2f, -1.0f};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) cam.T_cam_world[4 * r + c] = Rwc[3 * c + r];
    cam.T_cam_world[4 * r + 3] = -(Rwc[r] * C[0] + Rwc[3 + r] * C[1] + Rwc[6 + r] * C[2]);
  }
  return cam;
}

/// A camera that sees most of the room: in the corner (3.7, 1.3, -2.8), looking at the opposite corner, 90
/// degrees horizontal field of view (f = w / 2). The corner camera above sees 14 % of the Gaussians; this one
/// is the comparison where the visible count, not the camera, sets the cost.
CameraParams makeWideCamera(int w, int h) {
  CameraParams cam;
  cam.width = w, cam.height = h;
  cam.fx = cam.fy = 0.5f * static_cast<float>(w);
  cam.cx = 0.5f * w - 0.5f, cam.cy = 0.5f * h - 0.5f;
  const float C[3] = {3.7f, 1.3f, -2.8f}, target[3] = {-4.f, -1.5f, 3.f};
  // Look-at, OpenCV axes: z forward, x right, y down (world y is up here: the ceiling is at +1.5).
  float z[3], x[3], y[3];
  for (int k = 0; k < 3; ++k) z[k] = target[k] - C[k];
  auto normalize = [](float* v) {
    const float l = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    for (int k = 0; k < 3; ++k) v[k] /= l;
  };
  normalize(z);
  const float down[3] = {0.f, -1.f, 0.f};
  // x = down x z (right-handed with y = z x x pointing down).
  x[0] = down[1] * z[2] - down[2] * z[1], x[1] = down[2] * z[0] - down[0] * z[2], x[2] = down[0] * z[1] - down[1] * z[0];
  normalize(x);
  y[0] = z[1] * x[2] - z[2] * x[1], y[1] = z[2] * x[0] - z[0] * x[2], y[2] = z[0] * x[1] - z[1] * x[0];
  const float* rows[3] = {x, y, z};  // R_cam_world rows: the camera axes in world coordinates
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) cam.T_cam_world[4 * r + c] = rows[r][c];
    cam.T_cam_world[4 * r + 3] = -(rows[r][0] * C[0] + rows[r][1] * C[1] + rows[r][2] * C[2]);
  }
  return cam;
}

/// The scene as a standard 3DGS PLY (x y z nx ny nz f_dc_0..2 f_rest_0..44 opacity scale_0..2 rot_0..3, binary
/// little endian; f_rest channel-major as 3DGS writes it), for another rasterizer to render the same Gaussians.
void writeScenePly(const RoomScene& s, const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) throw std::runtime_error("cannot write " + path);
  std::string header = "ply\nformat binary_little_endian 1.0\nelement vertex " + std::to_string(s.n) + "\n";
  std::vector<std::string> names = {"x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"};
  for (int k = 0; k < 45; ++k) names.push_back("f_rest_" + std::to_string(k));
  for (const char* n : {"opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"}) names.push_back(n);
  for (const std::string& n : names) header += "property float " + n + "\n";
  header += "end_header\n";
  std::fwrite(header.data(), 1, header.size(), f);
  std::vector<float> row(names.size());
  for (int i = 0; i < s.n; ++i) {
    size_t k = 0;
    for (int c = 0; c < 3; ++c) row[k++] = s.means[3 * i + c];
    for (int c = 0; c < 3; ++c) row[k++] = 0.f;
    const float* sh = &s.sh[static_cast<size_t>(i) * 48];  // (16, 3): coefficient-major
    for (int c = 0; c < 3; ++c) row[k++] = sh[c];
    for (int c = 0; c < 3; ++c)
      for (int j = 1; j < 16; ++j) row[k++] = sh[3 * j + c];
    row[k++] = s.logits[i];
    for (int c = 0; c < 3; ++c) row[k++] = s.log_scales[3 * i + c];
    for (int c = 0; c < 4; ++c) row[k++] = s.quats[4 * i + c];
    std::fwrite(row.data(), sizeof(float), row.size(), f);
  }
  if (std::fclose(f) != 0) throw std::runtime_error("write error on " + path);
}

struct Stats {
  double median = 0, p90 = 0;
};

Stats stats(std::vector<float> v) {
  std::sort(v.begin(), v.end());
  Stats s;
  if (v.empty()) return s;
  s.median = v[v.size() / 2];
  s.p90 = v[std::min(v.size() - 1, static_cast<size_t>(0.9 * static_cast<double>(v.size())))];
  return s;
}

struct Row {
  std::string camera;  // "corner" (the default) or "wide"
  int w, h, n;
  int visible, pairs;
  Stats fwd, bwd, step;
};

/// Device copy of a RoomScene plus everything the mapping step needs.
struct GpuScene {
  int n, K = 16;
  Buf means, sh, log_scales, quats, logits;   // raw parameters
  Buf scales, opacities;                      // activations (rasterizer inputs)
  Buf g_means, g_sh, g_scales, g_quats, g_opac, g_m2d;
  Buf m[5], v[5];
  Buf color, depth, alpha, radii, target, dcolor, loss, loss_ws;
  Buf geom, bin, img;
  explicit GpuScene(const RoomScene& s) : n(s.n) {
    upload(means, s.means);
    upload(sh, s.sh);
    upload(log_scales, s.log_scales);
    upload(quats, s.quats);
    upload(logits, s.logits);
    std::vector<float> sc(s.log_scales.size()), op(s.logits.size());
    for (size_t i = 0; i < sc.size(); ++i) sc[i] = std::exp(s.log_scales[i]);
    for (size_t i = 0; i < op.size(); ++i) op[i] = 1.f / (1.f + std::exp(-s.logits[i]));
    upload(scales, sc);
    upload(opacities, op);
    const size_t sizes[5] = {3u * n, 48u * n, 3u * n, 4u * n, 1u * n};
    for (int k = 0; k < 5; ++k) {
      check(cudaMemset(m[k].as<float>(sizes[k]), 0, sizes[k] * 4), "memset");
      check(cudaMemset(v[k].as<float>(sizes[k]), 0, sizes[k] * 4), "memset");
    }
    g_means.as<float>(3u * n), g_sh.as<float>(48u * n), g_scales.as<float>(3u * n);
    g_quats.as<float>(4u * n), g_opac.as<float>(n), g_m2d.as<float>(2u * n);
  }
  GaussianInputs<float> inputs() {
    GaussianInputs<float> in;
    in.num_gaussians = n;
    in.means = means.as<float>(0), in.scales = scales.as<float>(0), in.rotations = quats.as<float>(0);
    in.opacities = opacities.as<float>(0), in.sh = sh.as<float>(0);
    return in;
  }
  GaussianGrads<float> grads() {
    return {g_means.as<float>(0), g_scales.as<float>(0), g_quats.as<float>(0),
            g_opac.as<float>(0),  g_sh.as<float>(0),     g_m2d.as<float>(0)};
  }
};

Row benchConfig(int w, int h, float f, int n, bool wide, int warmup, int iters) {
  const CameraParams cam = wide ? makeWideCamera(w, h) : makeCamera(w, h, f);
  RasterSettings settings;
  settings.sh_degree = 3, settings.sh_coeffs = 16;
  const RoomScene room = makeRoom(n, 1234u + static_cast<uint32_t>(n));
  GpuScene g(room);
  const size_t hw = static_cast<size_t>(w) * h;
  float* color = g.color.as<float>(3 * hw);
  float* depth = g.depth.as<float>(hw);
  float* alpha = g.alpha.as<float>(hw);
  int32_t* radii = g.radii.as<int32_t>(n);
  float* target = g.target.as<float>(3 * hw);
  float* dcolor = g.dcolor.as<float>(3 * hw);
  float* loss = g.loss.as<float>(1);
  void* ws = g.loss_ws.grow(l1DssimWorkspaceBytes(3, h, w));
  cudaStream_t stream = nullptr;
  const RenderOutputs<float> out{color, depth, alpha, radii};
  L1DssimOptions lopt;
  AdamOptions aopt;

  // Target: the initial render with a seeded perturbation (a fixed "observed" frame).
  CudaForwardState st = forwardCuda(cam, settings, g.inputs(), out, g.geom.alloc(), g.bin.alloc(), g.img.alloc(), stream);
  {
    std::vector<float> img(3 * hw);
    check(cudaMemcpy(img.data(), color, img.size() * 4, cudaMemcpyDeviceToHost), "d2h");
    std::mt19937 rng(7);
    std::normal_distribution<float> N01(0.f, 1.f);
    for (float& x : img) x = std::min(1.f, std::max(0.f, x + 0.05f * N01(rng)));
    check(cudaMemcpy(target, img.data(), img.size() * 4, cudaMemcpyHostToDevice), "h2d");
  }
  l1DssimLossCuda(color, target, 3, h, w, lopt, loss, dcolor, ws, stream);
  const OutputGrads<float> dout{dcolor, nullptr, nullptr};

  Row row{wide ? "wide" : "corner", w, h, n, 0, st.num_rendered, {}, {}, {}};
  {
    std::vector<int32_t> r(n);
    check(cudaMemcpy(r.data(), radii, n * 4, cudaMemcpyDeviceToHost), "d2h");
    for (int x : r) row.visible += x > 0;
  }
  cudaEvent_t e0, e1;
  check(cudaEventCreate(&e0), "event");
  check(cudaEventCreate(&e1), "event");
  auto timeIt = [&](auto&& fn) {
    std::vector<float> ms;
    for (int it = 0; it < warmup + iters; ++it) {
      check(cudaEventRecord(e0, stream), "record");
      fn();
      check(cudaEventRecord(e1, stream), "record");
      check(cudaEventSynchronize(e1), "sync");
      float t = 0;
      check(cudaEventElapsedTime(&t, e0, e1), "elapsed");
      if (it >= warmup) ms.push_back(t);
    }
    return stats(ms);
  };
  row.fwd = timeIt([&] {
    st = forwardCuda(cam, settings, g.inputs(), out, g.geom.alloc(), g.bin.alloc(), g.img.alloc(), stream);
  });
  row.bwd = timeIt([&] { backwardCuda(cam, settings, g.inputs(), st, dout, g.grads(), stream); });
  // Learning rates of the 3DGS / Photo-SLAM mapping optimiser.
  const float lr[5] = {1.6e-4f, 2.5e-3f / 20.f, 5e-3f, 1e-3f, 0.05f};
  const size_t sizes[5] = {3u * n, 48u * n, 3u * n, 4u * n, 1u * n};
  int step = 0;
  row.step = timeIt([&] {
    st = forwardCuda(cam, settings, g.inputs(), out, g.geom.alloc(), g.bin.alloc(), g.img.alloc(), stream);
    l1DssimLossCuda(color, target, 3, h, w, lopt, loss, dcolor, ws, stream);
    backwardCuda(cam, settings, g.inputs(), st, dout, g.grads(), stream);
    ++step;
    adamStepCuda(g.means.as<float>(0), g.g_means.as<float>(0), g.m[0].as<float>(0), g.v[0].as<float>(0), sizes[0],
                 lr[0], step, Activation::kIdentity, nullptr, aopt, stream);
    adamStepCuda(g.sh.as<float>(0), g.g_sh.as<float>(0), g.m[1].as<float>(0), g.v[1].as<float>(0), sizes[1], lr[1],
                 step, Activation::kIdentity, nullptr, aopt, stream);
    adamStepCuda(g.log_scales.as<float>(0), g.g_scales.as<float>(0), g.m[2].as<float>(0), g.v[2].as<float>(0),
                 sizes[2], lr[2], step, Activation::kExp, g.scales.as<float>(0), aopt, stream);
    adamStepCuda(g.quats.as<float>(0), g.g_quats.as<float>(0), g.m[3].as<float>(0), g.v[3].as<float>(0), sizes[3],
                 lr[3], step, Activation::kIdentity, nullptr, aopt, stream);
    adamStepCuda(g.logits.as<float>(0), g.g_opac.as<float>(0), g.m[4].as<float>(0), g.v[4].as<float>(0), sizes[4],
                 lr[4], step, Activation::kSigmoid, g.opacities.as<float>(0), aopt, stream);
  });
  float final_loss = 0;
  check(cudaMemcpy(&final_loss, loss, 4, cudaMemcpyDeviceToHost), "d2h");
  if (!std::isfinite(final_loss)) throw std::runtime_error("full step diverged: loss is not finite");
  cudaEventDestroy(e0);
  cudaEventDestroy(e1);
  return row;
}

struct CpuRow {
  int w, h, n;
  double fwd_ms, bwd_ms;
};

CpuRow benchCpu(int iters) {
  const int w = 320, h = 240, n = 20000;
  const CameraParams cam = makeCamera(w, h, 262.5f);
  RasterSettings settings;
  settings.sh_degree = 3, settings.sh_coeffs = 16;
  const RoomScene room = makeRoom(n, 99);
  std::vector<float> scales(room.log_scales.size()), opac(room.logits.size());
  for (size_t i = 0; i < scales.size(); ++i) scales[i] = std::exp(room.log_scales[i]);
  for (size_t i = 0; i < opac.size(); ++i) opac[i] = 1.f / (1.f + std::exp(-room.logits[i]));
  GaussianInputs<float> in{n, room.means.data(), scales.data(), room.quats.data(), opac.data(), room.sh.data()};
  const size_t hw = static_cast<size_t>(w) * h;
  std::vector<float> color(3 * hw), depth(hw), alpha(hw), dcolor(3 * hw, 1e-3f);
  std::vector<int32_t> radii(n);
  std::vector<float> gm(3 * n), gs(3 * n), gr(4 * n), go(n), gsh(48u * n), g2(2 * n);
  RenderOutputs<float> out{color.data(), depth.data(), alpha.data(), radii.data()};
  OutputGrads<float> dout{dcolor.data(), nullptr, nullptr};
  GaussianGrads<float> grads{gm.data(), gs.data(), gr.data(), go.data(), gsh.data(), g2.data()};
  std::vector<float> tf, tb;
  for (int it = 0; it < iters + 1; ++it) {
    const auto t0 = std::chrono::steady_clock::now();
    forwardCpu<float>(cam, settings, in, out);
    const auto t1 = std::chrono::steady_clock::now();
    backwardCpu<float>(cam, settings, in, dout, grads);
    const auto t2 = std::chrono::steady_clock::now();
    if (it == 0) continue;  // warm-up
    tf.push_back(std::chrono::duration<float, std::milli>(t1 - t0).count());
    tb.push_back(std::chrono::duration<float, std::milli>(t2 - t1).count());
  }
  return {w, h, n, stats(tf).median, stats(tb).median};
}

}  // namespace

int main(int argc, char** argv) {
  int iters = 200, warmup = 20, cpu_iters = 5;
  bool quick = false;
  std::string export_dir;
  CLI::App app{"Timings of the CUDA rasterizer and the fused mapping step on seeded rooms (50k / 200k / 1M Gaussians, "
               "640x480 and 1200x680), and of the CPU reference; a table and a final JSON line"};
  app.add_option("--iters", iters, "timed iterations per row (median / p90)")->capture_default_str();
  app.add_option("--warmup", warmup, "untimed iterations first")->capture_default_str();
  app.add_option("--cpu-iters", cpu_iters, "CPU reference iterations (median)")->capture_default_str();
  app.add_flag("--quick", quick, "only the 50k and 200k rows");
  app.add_option("--export", export_dir,
                 "also write the scenes as 3DGS PLY files and every row's camera with our times (rows.json) here");
  if (const auto rc = geogs::parseCommandLine(app, argc, argv)) return *rc;
  if (iters < 1 || warmup < 0 || cpu_iters < 1) {
    std::fprintf(stderr, "bench_rasterizer: --iters and --cpu-iters must be >= 1, --warmup >= 0\n");
    return 2;
  }
  try {
    std::vector<Row> rows;
    std::string device = "none";
    if (cudaKernelsAvailable()) {
      cudaDeviceProp prop{};
      check(cudaGetDeviceProperties(&prop, 0), "props");
      device = prop.name;
      const int ns[3] = {50000, 200000, 1000000};
      const struct { int w, h; float f; } res[2] = {{640, 480, 525.f}, {1200, 680, 600.f}};
      for (const bool wide : {false, true})
        for (const auto& r : res)
          for (int n : ns) {
            // The wide camera: the 200k and 1M scenes (the side-by-side comparison's rows).
            if ((quick && n > 200000) || (wide && n < 200000)) continue;
            rows.push_back(benchConfig(r.w, r.h, r.f, n, wide, warmup, iters));
            const Row& x = rows.back();
            std::fprintf(stderr, "done %s %dx%d N=%d\n", x.camera.c_str(), x.w, x.h, x.n);
          }
    } else {
      std::printf("no CUDA device: GPU rows skipped\n");
      // --export without a GPU still writes the scenes and cameras (our times null).
      if (!export_dir.empty())
        for (const bool wide : {false, true})
          for (const auto& [w, h] : {std::pair{640, 480}, std::pair{1200, 680}})
            for (int n : {50000, 200000, 1000000})
              if (!(quick && n > 200000) && !(wide && n < 200000)) rows.push_back({wide ? "wide" : "corner", w, h, n, -1, 0, {}, {}, {}});
    }
    const CpuRow cpu = benchCpu(cpu_iters);

    std::printf("\nRasterizer benchmark on %s (iters %d after %d warm-up; ms, CUDA events)\n", device.c_str(), iters,
                warmup);
    std::printf("%-7s %-10s %8s %8s %10s | %8s %8s | %8s %8s | %8s %8s\n", "camera", "res", "N", "visible", "pairs",
                "fwd med", "fwd p90", "bwd med", "bwd p90", "step med", "step p90");
    std::vector<Row> timed;  // (an export without a GPU has rows without times)
    for (const Row& r : rows)
      if (r.visible >= 0) timed.push_back(r);
    for (const Row& r : timed)
      std::printf("%-7s %4dx%-5d %8d %8d %10d | %8.3f %8.3f | %8.3f %8.3f | %8.3f %8.3f\n", r.camera.c_str(), r.w,
                  r.h, r.n, r.visible, r.pairs, r.fwd.median, r.fwd.p90, r.bwd.median, r.bwd.p90, r.step.median,
                  r.step.p90);
    std::printf("CPU reference %dx%d N=%d: forward %.1f ms, backward %.1f ms (median of %d)\n", cpu.w, cpu.h, cpu.n,
                cpu.fwd_ms, cpu.bwd_ms, cpu_iters);

    using geogs::jsonRounded;
    geogs::Json gpu_rows = geogs::Json::array();
    for (const Row& r : timed)
      gpu_rows.push_back({{"camera", r.camera},
                          {"w", r.w},
                          {"h", r.h},
                          {"n", r.n},
                          {"visible", r.visible},
                          {"pairs", r.pairs},
                          {"fwd_ms", jsonRounded(r.fwd.median, 4)},
                          {"fwd_p90_ms", jsonRounded(r.fwd.p90, 4)},
                          {"bwd_ms", jsonRounded(r.bwd.median, 4)},
                          {"bwd_p90_ms", jsonRounded(r.bwd.p90, 4)},
                          {"step_ms", jsonRounded(r.step.median, 4)},
                          {"step_p90_ms", jsonRounded(r.step.p90, 4)}});
    const geogs::Json line = {{"bench", "rasterizer"},
                              {"device", device},
                              {"iters", iters},
                              {"gpu", std::move(gpu_rows)},
                              {"cpu",
                               {{"w", cpu.w},
                                {"h", cpu.h},
                                {"n", cpu.n},
                                {"fwd_ms", jsonRounded(cpu.fwd_ms, 2)},
                                {"bwd_ms", jsonRounded(cpu.bwd_ms, 2)}}}};
    std::printf("%s\n", geogs::jsonLine(line).c_str());
    if (!export_dir.empty()) {
      // For scripts/gsplat_side_by_side.py: the scenes of the rows as PLY, every row's camera and our times.
      geogs::Json export_rows = geogs::Json::array();
      std::vector<int> written;
      for (const Row& r : rows) {
        if (std::find(written.begin(), written.end(), r.n) == written.end()) {
          writeScenePly(makeRoom(r.n, 1234u + static_cast<uint32_t>(r.n)), export_dir + "/room_" + std::to_string(r.n) + ".ply");
          written.push_back(r.n);
        }
        const CameraParams c = r.camera == "wide" ? makeWideCamera(r.w, r.h)
                                                  : makeCamera(r.w, r.h, r.w == 640 ? 525.f : 600.f);
        geogs::Json T = geogs::Json::array();
        for (int k = 0; k < 16; ++k) T.push_back(k < 12 ? geogs::jsonFloat(c.T_cam_world[k]) : (k == 15 ? 1.0 : 0.0));
        // Without a GPU (an export for another machine) our times are null.
        auto ms = [&](double t) { return r.visible < 0 ? geogs::Json(nullptr) : geogs::Json(t); };
        export_rows.push_back({{"camera", r.camera},
                               {"w", r.w},
                               {"h", r.h},
                               {"n", r.n},
                               {"ply", "room_" + std::to_string(r.n) + ".ply"},
                               {"fx", geogs::jsonFloat(c.fx)},
                               {"fy", geogs::jsonFloat(c.fy)},
                               {"cx", geogs::jsonFloat(c.cx)},
                               {"cy", geogs::jsonFloat(c.cy)},
                               {"visible", r.visible},
                               {"ours_fwd_ms", ms(r.fwd.median)},
                               {"ours_bwd_ms", ms(r.bwd.median)},
                               {"ours_step_ms", ms(r.step.median)},
                               {"T_cam_world", std::move(T)}});
      }
      const std::string cams = geogs::jsonLine(geogs::Json{{"rows", std::move(export_rows)}}) + "\n";
      std::FILE* f = std::fopen((export_dir + "/rows.json").c_str(), "w");
      if (!f || std::fputs(cams.c_str(), f) < 0 || std::fclose(f) != 0)
        throw std::runtime_error("cannot write " + export_dir + "/rows.json");
      std::printf("exported %zu scenes and %zu rows to %s\n", written.size(), rows.size(), export_dir.c_str());
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_rasterizer: %s\n", e.what());
    return 1;
  }
  return 0;
}
