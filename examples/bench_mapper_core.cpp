// Mapper-core benchmark: the per-iteration pieces of Gaussian mapping on one device (CPU, or CUDA
// when built with GEOGS_MAPPER_CUDA and --device cuda), on a seeded indoor-like scene (Gaussians on
// a back wall and a floor in front of the camera). Median and p90 over --iters after --warmup.
// Prints a table and, as its last line, one JSON object.
//
//   bench_mapper_core [--width 320] [--height 240] [--gaussians 20000] [--iters 20] [--warmup 3]
//                     [--threads 0 (= torch default)] [--seed 1] [--device cpu|cuda] [--viewer WxH]
//                     [--capacity MAX [--memory-limit-gib G]]
// --viewer WxH adds the live viewer's row: a copy of the map under a lock that a training thread holds for each
// of its iterations, a no-grad render of the copy at WxH and the image's copy to the host.
// --capacity MAX measures memory instead of time: the largest map that still trains on the device. From
// --gaussians, doubling up to MAX, then bisecting between the last size that fit and the first that did not:
// one training iteration (render + loss + backward + dense Adam step) and one worst-case density step (every
// Gaussian with a gradient clones or splits, TPD) on a fresh scene of that size, the caching allocator's peak
// of each; a size fits when both complete. The mapper's own peak per Gaussian is lower (its density steps
// touch the few Gaussians over the gradient threshold), so the largest fit is a floor for what a run can hold.
// --memory-limit-gib G caps the caching allocator at G GiB first, so that a larger card answers for a smaller
// one (an H200 for the 78 GiB of an H100); the context lies outside the cap, as it lies outside a card's free memory.
#include <torch/torch.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <atomic>
#include <functional>
#include <mutex>
#include <random>
#include <thread>
#include <string>
#include <tuple>
#include <vector>

#include "core/command_line.h"
#include "core/error.h"
#include "core/json.h"
#include "gaussian_mapper/adam.h"
#include "gaussian_mapper/density_control.h"
#include "gaussian_mapper/gaussian_model.h"
#include "gaussian_mapper/initialization.h"
#include "gaussian_mapper/losses.h"
#include "gaussian_mapper/mapper_outputs.h"
#include "gaussian_mapper/ply_io.h"
#include "gaussian_mapper/rasterize_function.h"

namespace {

using namespace geogs::mapper;

struct BenchOptions {
  int width = 320;        // the CPU path's resolution
  int height = 240;
  int gaussians = 20000;  // the CPU path's scene size
  int iters = 20;         // timed repetitions per row (median / p90)
  int warmup = 3;         // untimed repetitions (allocator, thread pool start-up)
  int threads = 0;        // torch intra-op threads; 0 = torch default
  int seed = 1;
  std::string device = "cpu";
  int viewer_width = 0, viewer_height = 0;  // --viewer WxH: the live viewer's render while training runs
  int64_t capacity = 0;  // --capacity MAX: the memory rows up to MAX Gaussians instead of the timed ones (0 = off)
  double memory_limit_gib = 0;  // --memory-limit-gib: the caching allocator's cap for --capacity (0 = the card's)
  void Check() const {
    GEOGS_CHECK_OPTION("bench_mapper_core", *this, width, width >= 16 && width <= 8192, "in [16, 8192]");
    GEOGS_CHECK_OPTION("bench_mapper_core", *this, height, height >= 16 && height <= 8192, "in [16, 8192]");
    GEOGS_CHECK_OPTION("bench_mapper_core", *this, gaussians, gaussians >= 1, ">= 1");
    GEOGS_CHECK_OPTION("bench_mapper_core", *this, iters, iters >= 1, ">= 1");
    GEOGS_CHECK_OPTION("bench_mapper_core", *this, warmup, warmup >= 0, ">= 0");
    GEOGS_CHECK_OPTION("bench_mapper_core", *this, threads, threads >= 0, ">= 0");
    GEOGS_CHECK_OPTION("bench_mapper_core", *this, device, device == "cpu" || device == "cuda", "cpu or cuda");
    GEOGS_CHECK_OPTION("bench_mapper_core", *this, capacity, capacity == 0 || capacity >= gaussians,
                       "0 (off) or >= --gaussians");
    GEOGS_CHECK_OPTION("bench_mapper_core", *this, memory_limit_gib,
                       memory_limit_gib == 0 || (memory_limit_gib > 0 && capacity > 0 && device == "cuda"),
                       "0 (off), or > 0 with --capacity on --device cuda");
  }
};

void sync(const torch::Device& d) {
  if (d.is_cuda()) torch::cuda::synchronize();
}

struct Row {
  std::string name;
  double median_ms = 0, p90_ms = 0;
};

// Times `body` (after `prepare`, which is not timed) over warmup + iters repetitions.
Row timeIt(const std::string& name, const BenchOptions& o, const torch::Device& dev, const std::function<void()>& prepare,
           const std::function<void()>& body) {
  std::vector<double> ms;
  for (int i = 0; i < o.warmup + o.iters; ++i) {
    prepare();
    sync(dev);
    const auto t0 = std::chrono::steady_clock::now();
    body();
    sync(dev);
    const double t = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (i >= o.warmup) ms.push_back(t);
  }
  std::sort(ms.begin(), ms.end());
  const size_t p90 = std::min(ms.size() - 1, static_cast<size_t>(0.9 * static_cast<double>(ms.size())));
  return {name, ms[ms.size() / 2], ms[p90]};
}

// Gaussians on a back wall (z = 4) and a floor (y = 1.2) in front of an identity camera, with
// colours, small surface-aligned-ish scales (thin along the surface normal) and moderate opacity.
GaussianModel makeScene(const BenchOptions& o, const torch::Device& dev, int64_t n) {
  torch::manual_seed(static_cast<uint64_t>(o.seed));
  const int64_t n_wall = n / 2, n_floor = n - n_wall;
  const torch::Tensor wall = torch::stack({(torch::rand({n_wall}) * 2 - 1) * 3.0, (torch::rand({n_wall}) * 2 - 1) * 1.2,
                                           torch::full({n_wall}, 4.0)}, 1);
  const torch::Tensor floor = torch::stack({(torch::rand({n_floor}) * 2 - 1) * 3.0, torch::full({n_floor}, 1.2),
                                            0.5 + torch::rand({n_floor}) * 3.5}, 1);
  const torch::Tensor means = torch::cat({wall, floor}, 0);
  torch::Tensor scales = 0.01 + 0.03 * torch::rand({n, 3});
  scales.narrow(0, 0, n_wall).select(1, 2).fill_(0.002);   // thin along the wall normal (z)
  scales.narrow(0, n_wall, n_floor).select(1, 1).fill_(0.002);  // thin along the floor normal (y)
  GaussianModel m(3, dev, torch::kFloat32);
  m.add(means, torch::rand({n, 3}), scales, 0.2 + 0.6 * torch::rand({n}), 0);
  m.setActiveShDegree(3);
  return m;
}

/// The worst-case density step of both modes: every Gaussian with a gradient clones or splits, with TPD.
DensityControlOptions worstCaseDensityOptions() {
  DensityControlOptions d;
  d.tpd = true;
  d.grad_threshold = 1e-12;
  return d;
}

/// Whether an exception is the device running out of memory: the caching allocator's error, a CUDA call's
/// (cudaErrorMemoryAllocation reads "out of memory"), or cuBLAS failing to allocate its workspace.
bool isOutOfMemory(const std::exception& e) {
  std::string what = e.what();
  std::transform(what.begin(), what.end(), what.begin(), [](unsigned char c) { return std::tolower(c); });
  return what.find("out of memory") != std::string::npos || what.find("alloc_failed") != std::string::npos;
}

struct CapacityRow {
  int64_t gaussians = 0;
  int64_t peak_iteration_bytes = 0;  // allocator peak over the scene and one training iteration
  int64_t peak_density_bytes = 0;    // ... and the worst-case density step after it (0 if not reached)
  int64_t after_density = 0;         // Gaussians after that step
  bool fits = false;
  std::string failed_in;             // "scene", "iteration" or "density step" when it did not fit
};

/// One size of the --capacity rows: a fresh scene of n Gaussians, one training iteration, one worst-case density
/// step; an out-of-memory error ends the row (everything it allocated is freed when the scope unwinds).
CapacityRow capacityRow(const BenchOptions& o, const torch::Device& dev, const geogs::raster::CameraParams& cam,
                        const torch::Tensor& target, int64_t n) {
  CapacityRow row;
  row.gaussians = n;
  // The peak is of allocated bytes, so the previous size's cached blocks do not count; and before it reports
  // out of memory the caching allocator returns its cached blocks to the driver and tries again itself.
  resetPeakCudaBytes(dev);
  const char* stage = "scene";
  try {
    GaussianModel model = makeScene(o, dev, n);
    Adam adam = model.makeOptimizer(GaussianLearningRates{}, 4.0);
    stage = "iteration";
    RenderResult r = model.render(cam);
    photometricLoss(r.color, target).backward();
    adam.step();
    sync(dev);
    row.peak_iteration_bytes = peakCudaBytes(dev);
    stage = "density step";
    model.addDensificationStats(r);
    r = RenderResult{};
    row.after_density = densifyAndPrune(model, &adam, worstCaseDensityOptions(), 4.0, 7).after;
    sync(dev);
    row.peak_density_bytes = peakCudaBytes(dev);
    row.fits = true;
  } catch (const std::exception& e) {
    if (!isOutOfMemory(e)) throw;
    row.failed_in = stage;
  }
  return row;
}

/// One line per size as it completes (the table comes at the end; an error other than out of memory ends the
/// program before it).
void printProgress(const CapacityRow& r) {
  std::printf("  %lld Gaussians: %s (peak iteration %.1f MB, density step %.1f MB)\n", static_cast<long long>(r.gaussians),
              r.fits ? "fits" : ("does not fit, out of memory in the " + r.failed_in).c_str(),
              r.peak_iteration_bytes / 1e6, r.peak_density_bytes / 1e6);
  std::fflush(stdout);
}

/// The --capacity rows: doubling from o.gaussians while sizes fit (up to o.capacity), then bisecting the last
/// interval to 1/16 of its lower end.
int runCapacity(const BenchOptions& o, const torch::Device& dev, const geogs::raster::CameraParams& cam,
                const torch::Tensor& target) {
  std::vector<CapacityRow> rows;
  int64_t fit = 0, fail = 0;
  const auto measure = [&](int64_t n) {  // true when n fits
    rows.push_back(capacityRow(o, dev, cam, target, n));
    printProgress(rows.back());
    (rows.back().fits ? fit : fail) = n;
    return rows.back().fits;
  };
  for (int64_t n = o.gaussians; measure(n) && n < o.capacity;) n = std::min(o.capacity, 2 * n);
  while (fit > 0 && fail > 0 && fail - fit > fit / 16) measure(fit + (fail - fit) / 2);
  std::sort(rows.begin(), rows.end(), [](const CapacityRow& a, const CapacityRow& b) { return a.gaussians < b.gaussians; });
  std::printf("bench_mapper_core --capacity: device %s, %dx%d, one training iteration + one worst-case density step\n",
              o.device.c_str(), o.width, o.height);
  if (!dev.is_cuda()) std::printf("(CPU: the peaks are the CUDA allocator's, 0 here; the rows only run the sizes)\n");
  std::printf("%14s %18s %18s %14s %14s  %s\n", "Gaussians", "peak iteration MB", "peak density MB", "after density",
              "B / Gaussian", "fits");
  geogs::Json list = geogs::Json::array();
  for (const CapacityRow& r : rows) {
    const double per = r.fits ? static_cast<double>(r.peak_density_bytes) / static_cast<double>(r.gaussians) : 0.0;
    std::printf("%14lld %18.1f %18.1f %14lld %14.1f  %s\n", static_cast<long long>(r.gaussians),
                r.peak_iteration_bytes / 1e6, r.peak_density_bytes / 1e6, static_cast<long long>(r.after_density), per,
                r.fits ? "yes" : ("no (" + r.failed_in + ")").c_str());
    list.push_back({{"gaussians", r.gaussians}, {"fits", r.fits}, {"peak_iteration_bytes", r.peak_iteration_bytes},
                    {"peak_density_bytes", r.peak_density_bytes}, {"after_density", r.after_density},
                    {"failed_in", r.failed_in}});
  }
  geogs::Json line = {{"bench", "mapper_capacity"}, {"device", o.device}, {"width", o.width}, {"height", o.height},
                      {"largest_fit", fit}, {"smallest_failure", fail}, {"rows", list}};
  std::printf("%s\n", geogs::jsonLine(line).c_str());
  return 0;
}

GaussianModel deepCopy(const GaussianModel& src) {
  GaussianModel m(src.maxShDegree(), src.device(), src.dtype());
  m.append(src.rows(torch::arange(src.size(), torch::TensorOptions().device(src.device()))));
  m.setActiveShDegree(src.activeShDegree());
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  BenchOptions o;
  std::string viewer;
  CLI::App app{"Mapper-core benchmark: the per-iteration pieces of Gaussian mapping on one device, on a seeded "
               "indoor-like scene; a table and a final JSON line"};
  app.add_option("--width", o.width, "image width")->capture_default_str();
  app.add_option("--height", o.height, "image height")->capture_default_str();
  app.add_option("--gaussians", o.gaussians, "Gaussians in the scene")->capture_default_str();
  app.add_option("--iters", o.iters, "timed repetitions per row (median / p90)")->capture_default_str();
  app.add_option("--warmup", o.warmup, "untimed repetitions first")->capture_default_str();
  app.add_option("--threads", o.threads, "torch intra-op threads (0: torch's default)")->capture_default_str();
  app.add_option("--seed", o.seed, "scene seed")->capture_default_str();
  app.add_option("--device", o.device, "cpu or cuda")->capture_default_str();
  app.add_option("--capacity", o.capacity,
                 "MAX: memory rows instead of timed ones, the largest map (<= MAX) that trains on the device")
      ->capture_default_str();
  app.add_option("--memory-limit-gib", o.memory_limit_gib,
                 "G: with --capacity, cap the CUDA caching allocator at G GiB (a smaller card on a larger one)")
      ->capture_default_str();
  app.add_option("--viewer", viewer, "WxH: add the live viewer's render row at that size while training runs");
  if (const auto rc = geogs::parseCommandLine(app, argc, argv)) return *rc;
  try {
    if (!viewer.empty()) {
      std::tie(o.viewer_width, o.viewer_height) = geogs::parseWxH("--viewer", viewer);
      if (o.viewer_width <= 0 || o.viewer_height <= 0)
        geogs::throwInputError("command line", "--viewer", viewer, "must be WxH with W, H > 0");
    }
    o.Check();
    if (o.threads > 0) torch::set_num_threads(o.threads);
    if (o.device == "cuda" && !torch::cuda::is_available())
      geogs::throwInputError("bench_mapper_core", "--device", "cuda", "needs a CUDA libtorch build and a GPU");
    const torch::Device dev = o.device == "cuda" ? torch::Device(torch::kCUDA) : torch::Device(torch::kCPU);
    geogs::PinholeIntrinsics k;
    k.width = o.width;
    k.height = o.height;
    k.fx = k.fy = 0.8 * o.width;  // ~64 degree horizontal field of view, an indoor RGB-D camera
    k.cx = 0.5 * o.width - 0.5;
    k.cy = 0.5 * o.height - 0.5;
    const geogs::raster::CameraParams cam = makeCameraParams(k, Eigen::Isometry3d::Identity());
    const auto makeTarget = [&] {
      torch::manual_seed(static_cast<uint64_t>(o.seed) + 1);
      return torch::rand({3, o.height, o.width}, torch::TensorOptions().device(dev));
    };
    if (o.memory_limit_gib > 0) {
      const auto cap = static_cast<int64_t>(o.memory_limit_gib * 1024.0 * 1024.0 * 1024.0);
      const int64_t total = geogs::mapper::limitCudaMemory(dev, cap);
      std::printf("caching allocator capped at %.2f GiB of the card's %.2f GiB\n", o.memory_limit_gib,
                  static_cast<double>(total) / (1024.0 * 1024.0 * 1024.0));
    }
    if (o.capacity > 0) return runCapacity(o, dev, cam, makeTarget());
    GaussianModel model = makeScene(o, dev, o.gaussians);
    const torch::Tensor target = makeTarget();
    AdamOptions ao;
    Adam adam = model.makeOptimizer(GaussianLearningRates{}, 4.0, ao);
    AdamOptions so;
    so.sparse_visibility = true;
    Adam sparse = model.makeOptimizer(GaussianLearningRates{}, 4.0, so);
    const std::function<void()> none = [] {};

    std::vector<Row> rows;
    RenderResult last;
    rows.push_back(timeIt("render forward (no grad)", o, dev, none, [&] {
      torch::NoGradGuard ng;
      last = model.render(cam);
    }));
    const double visible = last.visibility.to(torch::kFloat64).mean().item<double>();
    rows.push_back(timeIt("render fwd + loss + backward", o, dev, [&] { adam.zeroGrad(); }, [&] {
      RenderResult r = model.render(cam);
      photometricLoss(r.color, target).backward();
      last = r;
    }));
    rows.push_back(timeIt("photometric loss fwd + bwd", o, dev, none, [&] {
      torch::Tensor img = target.flip({2}).clone().requires_grad_(true);
      photometricLoss(img, target).backward();
    }));
    // Gradients for the optimizer rows (from the last backward).
    rows.push_back(timeIt("adam step (dense)", o, dev, none, [&] { adam.step(); }));
    rows.push_back(timeIt("adam step (sparse, visibility)", o, dev, none, [&] { sparse.step(last.visibility); }));
    rows.push_back(timeIt("addDensificationStats", o, dev, none, [&] { model.addDensificationStats(last); }));
    GaussianModel work = model;
    Adam work_adam = adam;
    DensifySummary ds;
    const DensityControlOptions dopt = worstCaseDensityOptions();
    rows.push_back(timeIt("densifyAndPrune (tpd, all grads)", o, dev, [&] {
      work = deepCopy(model);
      work_adam = work.makeOptimizer(GaussianLearningRates{}, 4.0);
      work.addDensificationStats(last);
    }, [&] { ds = densifyAndPrune(work, &work_adam, dopt, 4.0, 7); }));
    const std::string ply = (std::filesystem::temp_directory_path() / "bench_mapper_core.ply").string();
    rows.push_back(timeIt("savePly", o, dev, none, [&] { savePly(model, ply); }));
    rows.push_back(timeIt("loadPly", o, dev, none, [&] { (void)loadPly(ply, dev); }));
    std::filesystem::remove(ply);
    {
      // The coverage rule's footprint: a 2D k-NN (k = 3) among the pixels one ED step draws (~50k at 640x480,
      // a fraction of the candidate pixels, integers), on the host: the k-d tree vs the grid search.
      std::mt19937 rng(3);
      std::uniform_int_distribution<int> X(0, o.width - 1), Y(0, o.height - 1);
      std::vector<float> px;
      const int m = static_cast<int>(0.16 * o.width * o.height);
      for (int i = 0; i < m; ++i) px.insert(px.end(), {static_cast<float>(X(rng)), static_cast<float>(Y(rng))});
      rows.push_back(timeIt("footprint 3-NN, 16% of the pixels (k-d tree)", o, dev, none, [&] {
        (void)geogs::mapper::detail::meanSquaredKnnDistances2dKdTree(px.data(), px.size() / 2, 3);
      }));
      rows.push_back(timeIt("footprint 3-NN, 16% of the pixels (grid)", o, dev, none, [&] {
        (void)geogs::mapper::detail::meanSquaredKnnDistances2dGrid(px.data(), px.size() / 2, 3);
      }));
      if (dev.is_cuda()) {  // the mapper's path for CUDA seeds: the brute-force kernel on the device
        const torch::Tensor t = torch::from_blob(px.data(), {static_cast<int64_t>(px.size() / 2), 2}, torch::kFloat32).to(dev);
        rows.push_back(timeIt("footprint 3-NN, 16% of the pixels (CUDA kernel)", o, dev, none,
                              [&] { (void)geogs::mapper::detail::meanSquaredKnnDistancesOf(t, 3); }));
      }
    }
    {
      // The seeding k-NN (k = 3, 3DGS's rule): ~10 keyframes of depth at the keypoints, points on the surfaces
      // of a room (floor, back wall, side wall, a table top) with 1 cm of noise and one far point.
      std::mt19937 rng(4);
      std::uniform_real_distribution<float> U(-2.f, 2.f), D(0.5f, 4.f);
      std::normal_distribution<float> N(0.f, 0.01f);
      std::vector<float> xyz;
      for (int i = 0; i < 6000; ++i) xyz.insert(xyz.end(), {U(rng), 1.2f + N(rng), D(rng)});
      for (int i = 0; i < 6000; ++i) xyz.insert(xyz.end(), {U(rng), 0.6f * U(rng), 4.f + N(rng)});
      for (int i = 0; i < 5000; ++i) xyz.insert(xyz.end(), {-2.f + N(rng), 0.6f * U(rng), D(rng)});
      for (int i = 0; i < 3000; ++i) xyz.insert(xyz.end(), {0.3f * U(rng), 0.4f + N(rng), 2.f + 0.2f * U(rng)});
      xyz.insert(xyz.end(), {30.f, -5.f, 39.f});
      rows.push_back(timeIt("seed 3-NN, 20k surface points (k-d tree)", o, dev, none, [&] {
        (void)geogs::mapper::detail::meanSquaredKnnDistances3dKdTree(xyz.data(), xyz.size() / 3, 3);
      }));
      rows.push_back(timeIt("seed 3-NN, 20k surface points (grid)", o, dev, none, [&] {
        (void)geogs::mapper::detail::meanSquaredKnnDistances3dGrid(xyz.data(), xyz.size() / 3, 3);
      }));
      if (dev.is_cuda()) {
        const torch::Tensor t = torch::from_blob(xyz.data(), {static_cast<int64_t>(xyz.size() / 3), 3}, torch::kFloat32).to(dev);
        rows.push_back(timeIt("seed 3-NN, 20k surface points (CUDA kernel)", o, dev, none,
                              [&] { (void)geogs::mapper::detail::meanSquaredKnnDistancesOf(t, 3); }));
      }
    }

    if (o.viewer_width > 0) {
      // The live viewer's path while training runs on another thread (the mapper's): a copy of the map under
      // the model lock (GaussianMapper::snapshotModel), a no-grad render of the copy at the window's size and
      // the image's copy to the host (system::renderMap). The trainer holds the lock for each iteration, as the
      // mapper does; the reader takes it between two iterations.
      geogs::PinholeIntrinsics vk;
      vk.width = o.viewer_width;
      vk.height = o.viewer_height;
      vk.fx = vk.fy = 0.8 * o.viewer_width;
      vk.cx = 0.5 * o.viewer_width - 0.5;
      vk.cy = 0.5 * o.viewer_height - 0.5;
      const geogs::raster::CameraParams vcam = makeCameraParams(vk, Eigen::Isometry3d::Identity());
      std::mutex model_mutex;
      std::atomic<bool> stop{false};
      std::atomic<int> waiting{0};
      std::atomic<int64_t> train_iters{0};
      std::thread trainer([&] {
        while (!stop) {
          while (waiting.load() > 0) std::this_thread::yield();
          std::lock_guard<std::mutex> lock(model_mutex);
          adam.zeroGrad();
          RenderResult r = model.render(cam);
          photometricLoss(r.color, target).backward();
          adam.step();
          sync(dev);
          ++train_iters;
        }
      });
      const auto t0 = std::chrono::steady_clock::now();
      char name[96];
      std::snprintf(name, sizeof(name), "viewer: copy + render %dx%d + to host (training)", vk.width, vk.height);
      rows.push_back(timeIt(name, o, dev, none, [&] {
        GaussianModel copy;
        {
          waiting.fetch_add(1);
          std::lock_guard<std::mutex> lock(model_mutex);
          waiting.fetch_sub(1);
          copy = deepCopy(model);
        }
        torch::NoGradGuard ng;
        const RenderResult r = copy.render(vcam);
        const torch::Tensor host = r.color.clamp(0.0, 1.0).permute({1, 2, 0}).contiguous().to(torch::kCPU);
        (void)host;
      }));
      stop = true;
      trainer.join();
      const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::printf("training during the viewer rows: %lld iterations in %.2f s (%.1f it/s)\n",
                  static_cast<long long>(train_iters.load()), secs, train_iters.load() / secs);
    }
    std::printf("bench_mapper_core: device %s, %dx%d, N = %d (%.1f%% visible), threads %d, iters %d\n", o.device.c_str(),
                o.width, o.height, o.gaussians, 100.0 * visible, torch::get_num_threads(), o.iters);
    std::printf("densify worst case: cloned %lld, split %lld, pruned %lld, %lld -> %lld\n",
                static_cast<long long>(ds.cloned), static_cast<long long>(ds.split), static_cast<long long>(ds.pruned),
                static_cast<long long>(ds.before), static_cast<long long>(ds.after));
    std::printf("%-36s %12s %12s\n", "operation", "median ms", "p90 ms");
    for (const Row& r : rows) std::printf("%-36s %12.3f %12.3f\n", r.name.c_str(), r.median_ms, r.p90_ms);
    geogs::Json line = {{"bench", "mapper_core"},
                        {"device", o.device},
                        {"width", o.width},
                        {"height", o.height},
                        {"gaussians", o.gaussians},
                        {"threads", torch::get_num_threads()}};
    for (const Row& r : rows) {
      std::string key = r.name;
      for (char& c : key)
        if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
      line[key + "_median_ms"] = geogs::jsonRounded(r.median_ms, 4);
      line[key + "_p90_ms"] = geogs::jsonRounded(r.p90_ms, 4);
    }
    std::printf("%s\n", geogs::jsonLine(line).c_str());
    return 0;
  } catch (const geogs::InputError& e) {
    std::fprintf(stderr, "bench_mapper_core: %s\n", e.what());
    return 2;  // bad input, as every program of the project
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_mapper_core: %s\n", e.what());
    return 1;
  }
}
