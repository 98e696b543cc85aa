// CPU reference rasterizer benchmark (float): forward and backward on a seeded SLAM-like scene,
// surface-aligned Gaussians on the walls / floor / ceiling of a room seen by an indoor camera.
// Prints a table and, as its last line, one JSON object.
//
//   bench_raster_cpu [--width 320] [--height 240] [--gaussians 20000] [--iters 50] [--warmup 5]
//                    [--sh-degree 3] [--threads 0 (= OpenMP default)] [--seed 1]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "core/command_line.h"
#include "core/error.h"
#include "core/json.h"
#include "cuda_rasterizer/rasterizer.h"

namespace {

using geogs::raster::CameraParams;
using geogs::raster::GaussianGrads;
using geogs::raster::GaussianInputs;
using geogs::raster::OutputGrads;
using geogs::raster::RasterSettings;
using geogs::raster::RenderOutputs;

struct BenchOptions {
  int width = 320;         // the CPU path trains at 320x240
  int height = 240;
  int gaussians = 20000;   // 20k Gaussians on the CPU path
  int iters = 50;          // timed iterations (median / p90 over these)
  int warmup = 5;          // untimed iterations (page faults, caches, thread pool start-up)
  int sh_degree = 3;       // trained maps reach degree 3
  int threads = 0;         // 0 = OpenMP default (OMP_NUM_THREADS or all cores)
  unsigned seed = 1;

  void Check() const {
    const char* w = "BenchOptions";
    GEOGS_CHECK_OPTION(w, *this, width, width >= 16 && width <= 8192, "in [16, 8192]");
    GEOGS_CHECK_OPTION(w, *this, height, height >= 16 && height <= 8192, "in [16, 8192]");
    GEOGS_CHECK_OPTION(w, *this, gaussians, gaussians >= 1, ">= 1");
    GEOGS_CHECK_OPTION(w, *this, iters, iters >= 1, ">= 1");
    GEOGS_CHECK_OPTION(w, *this, warmup, warmup >= 0, ">= 0");
    GEOGS_CHECK_OPTION(w, *this, sh_degree, sh_degree >= 0 && sh_degree <= 3, "in [0, 3]");
    GEOGS_CHECK_OPTION(w, *this, threads, threads >= 0, ">= 0");
  }
};

struct Scene {
  std::vector<float> means, scales, rotations, opacities, sh;
};

/// Room [-2, 2] x [-1.5, 1.5] x [-1, 4] (metres, camera frame = world frame, camera at the
/// origin looking down +z at the far wall 4 m away). Each Gaussian sits where a random pixel ray
/// hits the room, flattened along the surface normal, with a footprint of about 1.5 px at that
/// depth (like camera-aware scale initialisation), and random opacity / SH.
Scene makeRoom(const BenchOptions& o, const CameraParams& cam) {
  std::mt19937 rng(o.seed);
  std::uniform_real_distribution<float> U(0.f, 1.f);
  const int K = (o.sh_degree + 1) * (o.sh_degree + 1);
  Scene s;
  const Eigen::Vector3f lo(-2.f, -1.5f, -1.f), hi(2.f, 1.5f, 4.f);
  for (int i = 0; i < o.gaussians; ++i) {
    const float u = U(rng) * static_cast<float>(cam.width), v = U(rng) * static_cast<float>(cam.height);
    const Eigen::Vector3f ray = Eigen::Vector3f((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.f).normalized();
    // Exit distance of the ray from the box (camera inside) and the face it hits.
    float t_best = 1e9f;
    int axis = 2;
    for (int a = 0; a < 3; ++a) {
      if (ray[a] == 0.f) continue;
      const float t = ((ray[a] > 0 ? hi[a] : lo[a])) / ray[a];
      if (t > 0 && t < t_best) t_best = t, axis = a;
    }
    const Eigen::Vector3f p = ray * t_best;
    Eigen::Vector3f normal = Eigen::Vector3f::Zero();
    normal[axis] = 1.f;
    const float footprint = 1.5f * p.z() / cam.fx;  // metres per 1.5 px at depth z
    const Eigen::Quaternionf q = Eigen::Quaternionf::FromTwoVectors(Eigen::Vector3f::UnitZ(), normal);
    s.means.insert(s.means.end(), {p.x(), p.y(), p.z()});
    s.scales.insert(s.scales.end(), {footprint * (0.7f + 0.6f * U(rng)), footprint * (0.7f + 0.6f * U(rng)),
                                     0.1f * footprint});  // local z = normal: thin
    s.rotations.insert(s.rotations.end(), {q.w(), q.x(), q.y(), q.z()});
    s.opacities.push_back(0.3f + 0.69f * U(rng));
    for (int k = 0; k < K; ++k)
      for (int ch = 0; ch < 3; ++ch) s.sh.push_back(k == 0 ? 2.f * U(rng) - 1.f : 0.2f * (2.f * U(rng) - 1.f));
  }
  return s;
}

/// Process CPU time (all threads) in ms. Wall time on a shared machine measures the other
/// tenants too; CPU time / threads is what the same work takes on idle cores.
double cpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

double percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const size_t i = static_cast<size_t>(pos);
  const double f = pos - static_cast<double>(i);
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}

}  // namespace

int main(int argc, char** argv) {
  BenchOptions o;
  CLI::App app{"CPU reference rasterizer benchmark (float): forward and backward on a seeded room scene; a table and "
               "a final JSON line"};
  app.add_option("--width", o.width, "image width")->capture_default_str();
  app.add_option("--height", o.height, "image height")->capture_default_str();
  app.add_option("--gaussians", o.gaussians, "Gaussians in the scene")->capture_default_str();
  app.add_option("--iters", o.iters, "timed iterations (median / p90 over these)")->capture_default_str();
  app.add_option("--warmup", o.warmup, "untimed iterations first")->capture_default_str();
  app.add_option("--sh-degree", o.sh_degree, "spherical-harmonics degree")->capture_default_str();
  app.add_option("--threads", o.threads, "OpenMP threads (0: OMP_NUM_THREADS or all cores)")->capture_default_str();
  app.add_option("--seed", o.seed, "scene seed")->capture_default_str();
  if (const auto rc = geogs::parseCommandLine(app, argc, argv)) return *rc;
  try {
    o.Check();
#ifdef _OPENMP
    if (o.threads > 0) omp_set_num_threads(o.threads);
    const int threads = omp_get_max_threads();
#else
    const int threads = 1;
#endif
    CameraParams cam;
    cam.width = o.width, cam.height = o.height;
    // TUM-like intrinsics scaled to the width (525 px at 640): a 62 degree horizontal FoV.
    cam.fx = cam.fy = 525.f * static_cast<float>(o.width) / 640.f;
    cam.cx = 0.5f * static_cast<float>(o.width) - 0.5f, cam.cy = 0.5f * static_cast<float>(o.height) - 0.5f;
    RasterSettings st;
    st.sh_degree = o.sh_degree;
    st.sh_coeffs = (o.sh_degree + 1) * (o.sh_degree + 1);
    const Scene s = makeRoom(o, cam);
    const int N = o.gaussians, K = st.sh_coeffs;
    GaussianInputs<float> in;
    in.num_gaussians = N, in.means = s.means.data(), in.scales = s.scales.data();
    in.rotations = s.rotations.data(), in.opacities = s.opacities.data(), in.sh = s.sh.data();

    const size_t HW = static_cast<size_t>(o.width) * o.height;
    std::vector<float> color(3 * HW), depth(HW), alpha(HW);
    std::vector<int32_t> radii(N);
    RenderOutputs<float> out{color.data(), depth.data(), alpha.data(), radii.data()};
    std::mt19937 rng(o.seed + 1);
    std::uniform_real_distribution<float> U(-1.f, 1.f);
    std::vector<float> gc(3 * HW), gd(HW), ga(HW);
    for (float& x : gc) x = U(rng) / static_cast<float>(HW);  // scale of an L1 loss gradient
    for (float& x : gd) x = U(rng) / static_cast<float>(HW);
    for (float& x : ga) x = U(rng) / static_cast<float>(HW);
    std::vector<float> dm(3 * N), ds(3 * N), dr(4 * N), dop(N), dsh(static_cast<size_t>(N) * K * 3), dm2(2 * N);
    OutputGrads<float> dout{gc.data(), gd.data(), ga.data()};
    GaussianGrads<float> grads{dm.data(), ds.data(), dr.data(), dop.data(), dsh.data(), dm2.data()};

    using Clock = std::chrono::steady_clock;
    std::vector<double> t_fwd, t_bwd, c_fwd, c_bwd;
    for (int it = 0; it < o.warmup + o.iters; ++it) {
      const auto t0 = Clock::now();
      const double c0 = cpuMs();
      geogs::raster::forwardCpu<float>(cam, st, in, out);
      const auto t1 = Clock::now();
      const double c1 = cpuMs();
      geogs::raster::backwardCpu<float>(cam, st, in, dout, grads);
      const auto t2 = Clock::now();
      const double c2 = cpuMs();
      if (it >= o.warmup) {
        t_fwd.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
        t_bwd.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
        c_fwd.push_back(c1 - c0);
        c_bwd.push_back(c2 - c1);
      }
    }
    int visible = 0;
    long long footprint_px = 0;
    for (int r : radii) visible += r > 0, footprint_px += static_cast<long long>(r) * r;
    double mean_alpha = 0;
    for (float a : alpha) mean_alpha += static_cast<double>(a);
    mean_alpha /= static_cast<double>(HW);
    std::vector<double> t_step(t_fwd.size()), c_step(t_fwd.size());
    for (size_t k = 0; k < t_fwd.size(); ++k) t_step[k] = t_fwd[k] + t_bwd[k], c_step[k] = c_fwd[k] + c_bwd[k];

    std::printf("CPU rasterizer (float), %dx%d, N=%d (visible %d, mean radius^2 %.1f px^2), SH degree %d, "
                "%d threads, %d iterations after %d warm-up, mean alpha %.3f\n",
                o.width, o.height, N, visible, visible ? static_cast<double>(footprint_px) / visible : 0.0,
                o.sh_degree, threads, o.iters, o.warmup, mean_alpha);
    std::printf("%-18s %12s %12s %14s %18s\n", "stage", "wall med ms", "wall p90 ms", "CPU med ms",
                "CPU/threads med");
    const std::pair<const char*, std::pair<const std::vector<double>*, const std::vector<double>*>> rows[] = {
        {"forward", {&t_fwd, &c_fwd}}, {"backward", {&t_bwd, &c_bwd}}, {"forward+backward", {&t_step, &c_step}}};
    for (const auto& [name, tc] : rows)
      std::printf("%-18s %12.2f %12.2f %14.2f %18.2f\n", name, percentile(*tc.first, 0.5), percentile(*tc.first, 0.9),
                  percentile(*tc.second, 0.5), percentile(*tc.second, 0.5) / threads);
    auto ms = [](double v) { return geogs::jsonRounded(v, 3); };
    const geogs::Json line = {{"bench", "raster_cpu"},
                              {"width", o.width},
                              {"height", o.height},
                              {"gaussians", N},
                              {"visible", visible},
                              {"sh_degree", o.sh_degree},
                              {"threads", threads},
                              {"iters", o.iters},
                              {"forward_median_ms", ms(percentile(t_fwd, 0.5))},
                              {"forward_p90_ms", ms(percentile(t_fwd, 0.9))},
                              {"backward_median_ms", ms(percentile(t_bwd, 0.5))},
                              {"backward_p90_ms", ms(percentile(t_bwd, 0.9))},
                              {"step_median_ms", ms(percentile(t_step, 0.5))},
                              {"step_p90_ms", ms(percentile(t_step, 0.9))},
                              {"forward_cpu_median_ms", ms(percentile(c_fwd, 0.5))},
                              {"backward_cpu_median_ms", ms(percentile(c_bwd, 0.5))}};
    std::printf("%s\n", geogs::jsonLine(line).c_str());
    return 0;
  } catch (const geogs::InputError& e) {
    std::fprintf(stderr, "bench_raster_cpu: %s\n", e.what());
    return 2;
  }
}
