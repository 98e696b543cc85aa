// The mapping thread: pose updates (keyframes and their Gaussians), determinism, threaded hand-off and
// outputs, and CPU end-to-end mapping on a synthetic sequence evaluated on held-out (non-keyframe) views.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "datasets/synthetic_dataset.h"
#include "datasets/synthetic_motion.h"
#include "datasets/synthetic_scene.h"
#include "gaussian_mapper/gaussian_mapper.h"
#include "gaussian_mapper/warm_up.h"
#include "gaussian_mapper/losses.h"
#include "gaussian_mapper/mapper_outputs.h"
#include "gaussian_mapper/ply_io.h"
#include "gaussian_mapper/pose_refinement.h"
#include "gaussian_mapper/rasterize_function.h"

using namespace geogs;
using namespace geogs::mapper;

namespace {

/// Held-out PSNR every variant must reach on the synthetic sequence (measured values are printed).
/// Measured on CPU (libtorch 1.13, 2 cores, commit dfb6ce0): baseline 36.6, +TPD+CS 38.5, +TPD+CS+ED 38.5 dB, from
/// 6.7-10.2 dB after the first iteration.
constexpr double kStatedPsnr = 30.0;

/// A short synthetic RGB-D sequence rendered in memory from datasets/' procedural room (exact depth,
/// Lambertian shading: every view of a point agrees, so held-out PSNR measures the map, not noise).
struct SyntheticFrames {
  PinholeIntrinsics K;
  std::vector<Eigen::Isometry3d> T_world_cam;
  std::vector<ImageRGB8> rgb;
  std::vector<ImageF> depth;
};

SyntheticFrames makeFrames(int frames, int width, int height, double fps) {
  SyntheticOptions so;
  so.width = width;
  so.height = height;
  so.frames = frames;
  so.motion.fps = fps;
  SyntheticRoom room(so.room, so.seed);
  SyntheticFrames f;
  f.K = syntheticIntrinsics(so);
  f.T_world_cam = generateMotion(so.motion, frames, so.room.size, so.seed);
  std::vector<Eigen::Vector3d> centres;
  for (const auto& T : f.T_world_cam) centres.push_back(T.translation());
  room.clearAround(centres, so.clearance);
  for (int i = 0; i < frames; ++i) {
    ImageRGB8 rgb;
    ImageF depth, cosi;
    renderView(room, f.K, f.T_world_cam[static_cast<size_t>(i)], 1, &rgb, &depth, &cosi);
    f.rgb.push_back(std::move(rgb));
    f.depth.push_back(std::move(depth));
  }
  return f;
}

const SyntheticFrames& sharedFrames() {
  // 48 frames at 96x72 (trained at 48x36), 10 fps: about 4.8 s of the generator's hand-held sweep.
  static const SyntheticFrames frames = makeFrames(48, 96, 72, 10.0);
  return frames;
}

KeyframeMessage keyframeOf(const SyntheticFrames& f, int i) {
  KeyframeMessage m;
  m.id = static_cast<uint64_t>(i);
  m.timestamp = i / 10.0;
  m.T_cam_world = f.T_world_cam[static_cast<size_t>(i)].inverse();
  m.intrinsics = f.K;
  m.rgb = f.rgb[static_cast<size_t>(i)];
  m.depth = f.depth[static_cast<size_t>(i)];
  return m;  // no map points: mapping-only mode seeds from the depth grid
}

GaussianMapperOptions testOptions(bool tpd_cs, bool ed) {
  GaussianMapperOptions o;
  o.keyframes.min_num_initial_map_kfs = 2;
  o.keyframes.new_keyframe_times_of_use = 8;
  o.keyframes.pyramid_num_sub_levels = 1;
  o.keyframes.pyramid_sub_level_times_of_use = 4;
  o.training.budget = IterationBudget::kFixedPerKeyframe;
  o.training.iterations_per_keyframe = 60;
  o.training.resolution_scale = 0.5;
  o.training.deterministic = true;
  o.training.seed = 3;
  o.seeding.depth_grid_stride = 3;
  o.seeding.depth_cache_keyframes = 1;
  o.densification.densify_from_iter = 100;
  o.densification.densify_until_iter = 100000;
  // Big-point pruning off, as Photo-SLAM effectively ran (its 30000 never fell inside the densification
  // window). With it on after iteration 300, the world-size rule (0.1 x extent = 0.1 m here) removes the
  // baseline's k-NN-sized Gaussians of this sparse 48x36 seeding wholesale: held-out 16.2 dB baseline vs
  // 37.4 dB +TPD+CS (measured), a pruning artefact rather than the effect under test.
  o.densification.prune_big_point_after_iter = 100000;
  o.densification.densify_grad_threshold = 0.0005;
  o.densification.transmittance_preserving = tpd_cs;
  o.seeding.scale_rule = tpd_cs ? ScaleInitRule::kCameraAware : ScaleInitRule::kKnn;
  o.error_guided.enabled = ed;
  o.output.log_interval = 1;
  return o;
}

/// Held-out PSNR: mean over frames that were NOT keyframes, rendered at the training resolution against
/// the ground-truth image box-downsampled the same way the mapper downsamples its keyframes.
double heldOutPsnr(const GaussianMapper& mapper, const SyntheticFrames& f, int keyframe_every) {
  const int factor = mapper.keyframeStore().downsampleFactor();
  const PinholeIntrinsics K = downsampleIntrinsics(f.K, factor);
  double sum = 0;
  int n = 0;
  for (size_t i = 0; i < f.rgb.size(); ++i) {
    if (static_cast<int>(i) % keyframe_every == 0) continue;
    const ImageRGB8 gt = tensorToRgb8(downsampleImage(rgbToTensor(f.rgb[i], torch::kCPU), factor));
    sum += mapper.psnrAt(f.T_world_cam[i].inverse(), K, gt);
    ++n;
  }
  return sum / n;
}

struct RunResult {
  double psnr_first = 0, psnr_final = 0;
  int64_t gaussians = 0, iterations = 0, ed_spawned = 0;
};

/// Mapping-only: every `every`-th frame a keyframe, pushed one at a time; after each, the mapper handles
/// the queue and spends that keyframe's fixed budget (the deterministic synchronous mode).
RunResult runMappingOnly(const GaussianMapperOptions& o, int every, const std::string& name) {
  const SyntheticFrames& f = sharedFrames();
  GaussianMapper mapper(o, torch::kCPU);
  RunResult r;
  bool first = true;
  for (int i = 0; i < static_cast<int>(f.rgb.size()); i += every) {
    mapper.pushKeyframe(keyframeOf(f, i));
    mapper.processQueuedMessages();
    if (first && mapper.stats().training_started) {
      mapper.trainIterations(1);
      r.psnr_first = heldOutPsnr(mapper, f, every);
      first = false;
    }
    mapper.runRemainingBudget();
  }
  r.psnr_final = heldOutPsnr(mapper, f, every);
  // Optional inspection: GEOGS_MAPPER_TEST_OUT=<dir> saves each variant's map, renders and training log.
  if (const char* dir = std::getenv("GEOGS_MAPPER_TEST_OUT")) mapper.save(std::string(dir) + "/" + name);
  const MapperStats s = mapper.stats();
  r.gaussians = s.gaussians;
  r.iterations = s.iterations;
  r.ed_spawned = s.ed_spawned;
  return r;
}

/// Deterministic synchronous mapping of frames 0, step, ... < end of the shared sequence, each keyframe's
/// budget spent before the next arrives.
void mapKeyframes(GaussianMapper& mapper, int end, int step) {
  const SyntheticFrames& f = sharedFrames();
  for (int i = 0; i < end; i += step) {
    mapper.pushKeyframe(keyframeOf(f, i));
    mapper.processQueuedMessages();
    mapper.runRemainingBudget();
  }
}

GaussianMapperOptions smallOptions() {
  GaussianMapperOptions o = testOptions(false, false);
  o.keyframes.min_num_initial_map_kfs = 1;
  o.training.iterations_per_keyframe = 5;
  return o;
}

}  // namespace

TEST(GaussianMapper, LoopClosureMovesKeyframeAndItsGaussiansRigidly) {
  const SyntheticFrames& f = sharedFrames();
  GaussianMapper mapper(smallOptions(), torch::kCPU);
  mapper.pushKeyframe(keyframeOf(f, 0));
  mapper.pushKeyframe(keyframeOf(f, 8));
  mapper.processQueuedMessages();
  ASSERT_TRUE(mapper.stats().training_started);
  const torch::Tensor ids = mapper.model().keyframeIds().clone();
  const torch::Tensor means0 = mapper.model().means().detach().clone();
  const torch::Tensor of8 = ids == 8;
  ASSERT_GT(of8.sum().item<int64_t>(), 0);
  ASSERT_GT((ids == 0).sum().item<int64_t>(), 0);

  // Local-BA style update (not a loop closure): the keyframe moves, the Gaussians stay.
  Eigen::Isometry3d T_small = mapper.keyframeStore().at(8).T_cam_world;
  T_small.translation() += Eigen::Vector3d(0.01, 0, 0);
  KeyframePoseUpdate ba;
  ba.T_cam_world.push_back({8, T_small});
  mapper.pushPoseUpdate(ba);
  mapper.processQueuedMessages();
  EXPECT_TRUE(mapper.keyframeStore().at(8).T_cam_world.isApprox(T_small));
  EXPECT_TRUE(torch::equal(mapper.model().means().detach(), means0));

  // Loop closure: keyframe 8 is corrected; its Gaussians follow T_world_cam_new * T_cam_world_old.
  const Eigen::Isometry3d T_old = mapper.keyframeStore().at(8).T_cam_world;
  Eigen::Isometry3d T_new = T_old;
  T_new.linear() = (Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitY()) * T_old.linear()).eval();
  T_new.translation() += Eigen::Vector3d(0.3, -0.1, 0.05);
  KeyframePoseUpdate loop;
  loop.loop_closure = true;
  loop.T_cam_world.push_back({8, T_new});
  mapper.pushPoseUpdate(loop);
  mapper.processQueuedMessages();
  EXPECT_TRUE(mapper.keyframeStore().at(8).T_cam_world.isApprox(T_new));
  const torch::Tensor means1 = mapper.model().means().detach();
  const Eigen::Isometry3d T_move = T_new.inverse() * T_old;
  auto a0 = means0.accessor<float, 2>();
  auto a1 = means1.accessor<float, 2>();
  auto id = ids.accessor<int64_t, 1>();
  int moved = 0;
  for (int64_t i = 0; i < means0.size(0); ++i) {
    const Eigen::Vector3d p0(a0[i][0], a0[i][1], a0[i][2]);
    const Eigen::Vector3d p1(a1[i][0], a1[i][1], a1[i][2]);
    if (id[i] == 8) {
      ASSERT_LT((p1 - T_move * p0).norm(), 1e-4) << i;
      // Its position relative to the corrected keyframe is what it was relative to the old pose.
      ASSERT_LT((T_new * p1 - T_old * p0).norm(), 1e-4) << i;
      ++moved;
    } else {
      ASSERT_EQ(p1, p0) << "a Gaussian of another keyframe moved: " << i;
    }
  }
  EXPECT_EQ(moved, of8.sum().item<int64_t>());
  // Unknown keyframe ids are ignored (e.g. culled by the tracker before reaching the mapper).
  KeyframePoseUpdate unknown;
  unknown.T_cam_world.push_back({12345, T_new});
  mapper.pushPoseUpdate(unknown);
  EXPECT_NO_THROW(mapper.processQueuedMessages());
}

TEST(GaussianMapper, DeterministicModeGivesIdenticalMaps) {
  auto run = [] {
    GaussianMapperOptions o = testOptions(true, true);
    o.training.iterations_per_keyframe = 30;
    o.error_guided.period = 20;
    o.densification.densify_from_iter = 30;
    o.densification.densification_interval = 25;
    GaussianMapper mapper(o, torch::kCPU);
    mapKeyframes(mapper, 24, 8);
    EXPECT_GT(mapper.stats().ed_spawned, 0);
    EXPECT_GT(mapper.stats().densify_steps, 0);
    return std::make_pair(mapper.model().means().detach().clone(), mapper.model().opacityLogits().detach().clone());
  };
  const auto a = run();
  const auto b = run();
  ASSERT_EQ(a.first.size(0), b.first.size(0));
  EXPECT_TRUE(torch::equal(a.first, b.first));
  EXPECT_TRUE(torch::equal(a.second, b.second));
  // The threaded mode in deterministic mode gives the same map as the step API, however the pushes
  // interleave with training.
  {
    const SyntheticFrames& f = sharedFrames();
    GaussianMapperOptions o = testOptions(true, true);
    o.training.iterations_per_keyframe = 30;
    o.error_guided.period = 20;
    o.densification.densify_from_iter = 30;
    o.densification.densification_interval = 25;
    GaussianMapper mapper(o, torch::kCPU);
    mapper.start();
    for (int i = 0; i < 24; i += 8) mapper.pushKeyframe(keyframeOf(f, i));
    mapper.finish();
    ASSERT_EQ(mapper.model().size(), a.first.size(0));
    EXPECT_TRUE(torch::equal(mapper.model().means().detach(), a.first));
  }
}

TEST(GaussianMapper, StructuralStepsOfTheLastIterationWaitForTraining) {
  // A fixed budget ends on a multiple of the densification interval and of K_ED. The density control
  // and ED step that iteration schedules must not change the map unless training follows: they run
  // before the next iteration or before a new keyframe's seeds, and never at the end of a run.
  GaussianMapperOptions o = testOptions(true, true);
  o.keyframes.min_num_initial_map_kfs = 1;
  o.training.iterations_per_keyframe = 30;
  o.densification.densify_from_iter = 0;
  o.densification.densification_interval = 30;
  o.error_guided.period = 30;
  const SyntheticFrames& f = sharedFrames();
  for (const bool by_keyframe : {false, true}) {
    SCOPED_TRACE(by_keyframe ? "pending steps run before a new keyframe" : "pending steps run before an iteration");
    GaussianMapper mapper(o, torch::kCPU);
    mapper.pushKeyframe(keyframeOf(f, 0));
    mapper.processQueuedMessages();
    mapper.runRemainingBudget();
    MapperStats s = mapper.stats();
    ASSERT_EQ(s.iterations, 30);
    EXPECT_EQ(s.densify_steps, 0);  // scheduled by iteration 30, nothing trained after it
    EXPECT_EQ(s.ed_steps, 0);
    const int64_t size_at_end = mapper.model().size();
    const std::filesystem::path out = std::filesystem::path(GEOGS_BINARY_DIR) / "test_mapper_pending_out";
    std::filesystem::remove_all(out);
    mapper.save(out.string());  // saving is not training: the map stays as the last iteration left it
    EXPECT_EQ(loadPly((out / "map.ply").string()).size(), size_at_end);
    EXPECT_EQ(mapper.model().size(), size_at_end);
    if (by_keyframe) {
      mapper.pushKeyframe(keyframeOf(f, 8));
      mapper.processQueuedMessages();
      s = mapper.stats();
      EXPECT_EQ(s.iterations, 30);  // the steps ran before any new iteration ...
    } else {
      ASSERT_EQ(mapper.trainIterations(1), 1);
      s = mapper.stats();
      EXPECT_EQ(s.iterations, 31);
    }
    EXPECT_EQ(s.densify_steps, 1);  // ... exactly once
    EXPECT_EQ(s.ed_steps, 1);
    EXPECT_GT(s.ed_spawned, 0);
    EXPECT_GT(mapper.model().size(), size_at_end);
  }
}

TEST(GaussianMapper, ThreadedRunDrainsQueueSpendsBudgetAndSaves) {
  const SyntheticFrames& f = sharedFrames();
  GaussianMapperOptions o = smallOptions();
  o.training.deterministic = false;
  GaussianMapper mapper(o, torch::kCPU);
  mapper.start();
  int pushed = 0;
  for (int i = 0; i < 24; i += 6, ++pushed) mapper.pushKeyframe(keyframeOf(f, i));
  mapper.finish();
  const MapperStats s = mapper.stats();
  EXPECT_EQ(s.keyframes, static_cast<size_t>(pushed));
  EXPECT_EQ(s.iterations, static_cast<int64_t>(pushed) * o.training.iterations_per_keyframe);
  EXPECT_GT(s.gaussians, 0);
  EXPECT_GT(s.peak_rss_bytes, 0);
  EXPECT_THROW(mapper.pushKeyframe(keyframeOf(f, 30)), InputError);  // finished: the hand-off is closed

  const std::filesystem::path out = std::filesystem::path(GEOGS_BINARY_DIR) / "test_mapper_out";
  std::filesystem::remove_all(out);
  mapper.save(out.string());
  for (const char* name : {"map.ply", "cameras.json", "training_log.csv", "mapper_stats.json"})
    EXPECT_TRUE(std::filesystem::exists(out / name)) << name;
  for (int i = 0; i < 24; i += 6)
    EXPECT_TRUE(std::filesystem::exists(out / "renders" / ("kf_" + std::to_string(i) + ".png"))) << i;
  std::ifstream csv(out / "training_log.csv");
  std::string line;
  int rows = -1;  // header
  while (std::getline(csv, line)) ++rows;
  EXPECT_EQ(rows, s.iterations);  // log_interval 1
}

TEST(GaussianMapper, IterationRateCapSpacesTheIterations) {
  // training.max_iterations_per_second = 100: iteration i + 1 starts no earlier than start + i / 100 s, so 31
  // iterations take >= 0.3 s of wall time (a lower bound: the cap only ever waits), and the map is the one
  // the uncapped run makes (the waits change no arithmetic; deterministic mode).
  const SyntheticFrames& f = sharedFrames();
  GaussianMapperOptions o = smallOptions();
  o.training.iterations_per_keyframe = 31;
  auto run = [&](double cap, double* wall) {
    GaussianMapperOptions oc = o;
    oc.training.max_iterations_per_second = cap;
    GaussianMapper m(oc, torch::kCPU);
    m.pushKeyframe(keyframeOf(f, 0));
    m.processQueuedMessages();
    const auto t0 = std::chrono::steady_clock::now();
    m.runRemainingBudget();
    *wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(m.stats().iterations, 31);
    return m.snapshotModel();
  };
  double wall_capped = 0, wall_free = 0;
  const GaussianModel capped = run(100.0, &wall_capped), uncapped = run(0.0, &wall_free);
  EXPECT_GE(wall_capped, 0.30);
  EXPECT_TRUE(torch::equal(capped.means(), uncapped.means()));
  EXPECT_TRUE(torch::equal(capped.opacities(), uncapped.opacities()));
}

TEST(GaussianMapper, SmoothingFilterIsBakedIntoTheSavedMap) {
  // training.smoothing_filter_3d: the saved PLY must render what the mapper renders (the filter folded
  // into scales and opacities), and the filter must change the render (else the check proves nothing).
  const SyntheticFrames& f = sharedFrames();
  GaussianMapperOptions o = smallOptions();
  o.training.smoothing_filter_3d = true;
  o.training.smoothing_filter_variance = 4.0;  // 2 training pixels std: a visible blur at this tiny size
  o.training.iterations_per_keyframe = 20;
  GaussianMapper mapper(o, torch::kCPU);
  mapKeyframes(mapper, 24, 6);
  ASSERT_GT(mapper.stats().gaussians, 0);
  const std::filesystem::path out = std::filesystem::path(GEOGS_BINARY_DIR) / "test_mapper_filter_out";
  std::filesystem::remove_all(out);
  mapper.save(out.string());
  const GaussianModel loaded = loadPly((out / "map.ply").string());
  EXPECT_FALSE(loaded.smoothingVariance().defined());
  const Eigen::Isometry3d T_cam_world = f.T_world_cam[3].inverse();  // a frame between keyframes
  const ImageRGB8 ref = mapper.render(T_cam_world, f.K);
  torch::NoGradGuard no_grad;
  const raster::CameraParams cam = makeCameraParams(f.K, T_cam_world, static_cast<float>(o.training.z_near),
                                                    static_cast<float>(o.training.z_far));
  const ImageRGB8 from_ply = tensorToRgb8(loaded.render(cam).color);
  GaussianModel raw = mapper.model();
  raw.setSmoothingVariance(torch::Tensor());
  const ImageRGB8 unfiltered = tensorToRgb8(raw.render(cam).color);
  int max_ply = 0, max_raw = 0;
  for (int y = 0; y < ref.height(); ++y)
    for (int x = 0; x < ref.width(); ++x)
      for (int c = 0; c < 3; ++c) {
        max_ply = std::max(max_ply, std::abs(int(ref.at(x, y, c)) - int(from_ply.at(x, y, c))));
        max_raw = std::max(max_raw, std::abs(int(ref.at(x, y, c)) - int(unfiltered.at(x, y, c))));
      }
  EXPECT_LE(max_ply, 1);  // 8-bit rounding of float renders of the same Gaussians
  EXPECT_GT(max_raw, 3);
}

TEST(GaussianMapper, RequestStopEndsQuickly) {
  const SyntheticFrames& f = sharedFrames();
  GaussianMapperOptions o = smallOptions();
  o.training.deterministic = false;
  o.training.budget = IterationBudget::kContinuous;
  o.training.max_num_iterations = 1000000;
  GaussianMapper mapper(o, torch::kCPU);
  mapper.start();
  mapper.pushKeyframe(keyframeOf(f, 0));
  while (mapper.stats().iterations < 3) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  const int64_t at_stop = mapper.stats().iterations;
  mapper.requestStop();
  // The tracker's threads still publish while they shut down (Ctrl-C): dropped and counted, never thrown.
  EXPECT_NO_THROW(mapper.pushKeyframe(keyframeOf(f, 6)));
  EXPECT_NO_THROW(mapper.pushPoseUpdate(KeyframePoseUpdate{}));
  mapper.finish();
  EXPECT_FALSE(mapper.running());
  // At most the iteration in flight when the stop came, and none of the continuous tail.
  EXPECT_LE(mapper.stats().iterations, at_stop + 1);
  EXPECT_EQ(mapper.stats().dropped_after_stop, 2);
  EXPECT_EQ(mapper.stats().keyframes, 1u);
}

TEST(GaussianMapper, PushAfterFinishWithoutStopIsAnError) {
  const SyntheticFrames& f = sharedFrames();
  GaussianMapperOptions o = smallOptions();
  o.training.deterministic = false;
  GaussianMapper mapper(o, torch::kCPU);
  mapper.start();
  mapper.pushKeyframe(keyframeOf(f, 0));
  mapper.finish();
  EXPECT_THROW(mapper.pushKeyframe(keyframeOf(f, 6)), InputError);
  EXPECT_EQ(mapper.stats().dropped_after_stop, 0);
}

TEST(GaussianMapper, EndToEndHeldOutPsnrBaselineTpdCsEd) {
  // Mapping-only on the synthetic sequence: every 4th frame a keyframe (12 keyframes x 60 iterations),
  // PSNR on the 36 frames that were never trained on.
  const int every = 4;
  const RunResult base = runMappingOnly(testOptions(false, false), every, "baseline");
  const RunResult tc = runMappingOnly(testOptions(true, false), every, "tpd_cs");
  const RunResult ted = runMappingOnly(testOptions(true, true), every, "tpd_cs_ed");
  std::printf("held-out PSNR (dB)  first-iteration -> final, Gaussians, iterations\n");
  std::printf("  baseline   %6.2f -> %6.2f  %7lld %5lld\n", base.psnr_first, base.psnr_final,
              static_cast<long long>(base.gaussians), static_cast<long long>(base.iterations));
  std::printf("  tpd_cs     %6.2f -> %6.2f  %7lld %5lld\n", tc.psnr_first, tc.psnr_final,
              static_cast<long long>(tc.gaussians), static_cast<long long>(tc.iterations));
  std::printf("  tpd_cs_ed  %6.2f -> %6.2f  %7lld %5lld (ED spawned %lld)\n", ted.psnr_first, ted.psnr_final,
              static_cast<long long>(ted.gaussians), static_cast<long long>(ted.iterations),
              static_cast<long long>(ted.ed_spawned));
  for (const RunResult* r : {&base, &tc, &ted}) {
    EXPECT_EQ(r->iterations, 12 * 60);
    EXPECT_GT(r->psnr_final, kStatedPsnr);
    EXPECT_GT(r->psnr_final, r->psnr_first + 5.0);
  }
  EXPECT_GT(ted.ed_spawned, 0);
}

// A tracker map reset (new world frame): what came before is dropped in queue order; the map built from the
// keyframes after it equals the map of a mapper that only ever saw those (deterministic step API).
TEST(GaussianMapper, MapResetDropsTheOldMap) {
  const SyntheticFrames& f = sharedFrames();
  GaussianMapperOptions o = smallOptions();
  o.keyframes.min_num_initial_map_kfs = 1;
  GaussianMapper reset_run(o, torch::kCPU), fresh(o, torch::kCPU);
  for (int i : {0, 6}) reset_run.pushKeyframe(keyframeOf(f, i));
  reset_run.processQueuedMessages();
  reset_run.runRemainingBudget();
  ASSERT_GT(reset_run.stats().gaussians, 0);
  reset_run.pushMapReset();
  for (GaussianMapper* m : {&reset_run, &fresh})
    for (int i : {12, 18}) {
      KeyframeMessage kf = keyframeOf(f, i);
      kf.id += 100;  // the new map's keyframes
      m->pushKeyframe(kf);
    }
  for (GaussianMapper* m : {&reset_run, &fresh}) {
    m->processQueuedMessages();
    m->runRemainingBudget();
  }
  const MapperStats a = reset_run.stats(), b = fresh.stats();
  EXPECT_EQ(a.map_resets, 1);
  EXPECT_EQ(a.keyframes, 2u);
  EXPECT_EQ(a.iterations, b.iterations);
  EXPECT_EQ(a.gaussians, b.gaussians);
  EXPECT_TRUE(torch::equal(reset_run.model().means(), fresh.model().means()));
}

TEST(GaussianMapper, InvalidKeyframeIsRejectedNotFatal) {
  const SyntheticFrames& f = sharedFrames();
  GaussianMapperOptions o = smallOptions();
  o.training.deterministic = false;
  // Synchronous API: the error reaches the caller, naming the keyframe and the field.
  {
    GaussianMapper mapper(o, torch::kCPU);
    KeyframeMessage bad = keyframeOf(f, 0);
    bad.depth = ImageF(10, 10, 1, 1.0f);
    mapper.pushKeyframe(bad);
    try {
      mapper.processQueuedMessages();
      ADD_FAILURE() << "invalid keyframe accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("keyframe 0"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("depth size"), std::string::npos) << e.what();
    }
  }
  // Thread: the bad keyframe is dropped and counted, the good ones are mapped.
  GaussianMapper mapper(o, torch::kCPU);
  mapper.start();
  KeyframeMessage bad = keyframeOf(f, 0);
  bad.rgb = ImageRGB8(96, 72, 1);
  mapper.pushKeyframe(bad);
  mapper.pushKeyframe(keyframeOf(f, 6));
  mapper.pushKeyframe(keyframeOf(f, 12));
  EXPECT_NO_THROW(mapper.finish());
  const MapperStats s = mapper.stats();
  EXPECT_EQ(s.rejected_messages, 1);
  EXPECT_EQ(s.keyframes, 2u);
  EXPECT_EQ(s.iterations, 2 * o.training.iterations_per_keyframe);
}

// Measurement, not a unit test (DISABLED; run with --gtest_also_run_disabled_tests): the paper's iteration
// ablation (50 / 100 / 200 / 300 iterations per keyframe) on the synthetic sequence, baseline vs +TPD+CS,
// held-out PSNR. Prints a table and a final JSON line.
TEST(GaussianMapper, DISABLED_IterationAblationSynthetic) {
  std::string json = "{\"ablation\": [";
  std::printf("| iterations/kf | baseline dB | +TPD+CS dB | gain dB |\n|---|---|---|---|\n");
  for (int per_kf : {50, 100, 200, 300}) {
    GaussianMapperOptions b = testOptions(false, false), t = testOptions(true, false);
    b.training.iterations_per_keyframe = t.training.iterations_per_keyframe = per_kf;
    const RunResult rb = runMappingOnly(b, 4, "ablation_baseline_" + std::to_string(per_kf));
    const RunResult rt = runMappingOnly(t, 4, "ablation_tpd_cs_" + std::to_string(per_kf));
    std::printf("| %d | %.2f | %.2f | %+.2f |\n", per_kf, rb.psnr_final, rt.psnr_final, rt.psnr_final - rb.psnr_final);
    char buf[160];
    std::snprintf(buf, sizeof(buf), "%s{\"iterations_per_keyframe\": %d, \"baseline\": %.3f, \"tpd_cs\": %.3f}",
                  per_kf == 50 ? "" : ", ", per_kf, rb.psnr_final, rt.psnr_final);
    json += buf;
  }
  std::printf("%s]}\n", json.c_str());
}

TEST(GaussianMapper, StageProfileChargesEachStageAndLeavesTheMapUnchanged) {
  // output.profile_stages only adds clocks (and device syncs on CUDA): the map must be bit-identical, and
  // every stage must have been charged once per time it ran.
  auto run = [](bool profile) {
    GaussianMapperOptions o = testOptions(true, true);
    o.training.iterations_per_keyframe = 30;
    o.error_guided.period = 20;
    o.densification.densify_from_iter = 30;
    o.densification.densification_interval = 25;
    o.output.profile_stages = profile;
    auto mapper = std::make_unique<GaussianMapper>(o, torch::kCPU);
    mapKeyframes(*mapper, 24, 8);
    return mapper;
  };
  const auto plain = run(false);
  const auto profiled = run(true);
  ASSERT_EQ(plain->model().size(), profiled->model().size());
  EXPECT_TRUE(torch::equal(plain->model().means().detach(), profiled->model().means().detach()));
  EXPECT_TRUE(torch::equal(plain->model().opacityLogits().detach(), profiled->model().opacityLogits().detach()));

  const MapperStats off = plain->stats();
  EXPECT_EQ(off.profile.total(), 0.0);
  for (int64_t c : off.profile.calls) EXPECT_EQ(c, 0);

  StageProfile p = profiled->stats().profile;
  const MapperStats s = profiled->stats();
  ASSERT_GT(s.iterations, 0);
  for (MapperStage st : {MapperStage::kPick, MapperStage::kSchedule, MapperStage::kForward, MapperStage::kLoss,
                         MapperStage::kBackward, MapperStage::kReadback, MapperStage::kDensityStats,
                         MapperStage::kOptimizer})
    EXPECT_EQ(p.callsOf(st), s.iterations) << toString(st);  // the map is never empty once training starts
  for (MapperStage st : {MapperStage::kKeyframeStore, MapperStage::kSeeding, MapperStage::kSeedInsert})
    EXPECT_EQ(p.callsOf(st), 3) << toString(st);  // keyframes 0, 8, 16
  for (MapperStage st : {MapperStage::kDensifyDecide, MapperStage::kDensifyBuild, MapperStage::kDensifyRebuild})
    EXPECT_EQ(p.callsOf(st), s.densify_steps) << toString(st);
  for (MapperStage st : {MapperStage::kEdRender, MapperStage::kEdCandidates, MapperStage::kEdSample, MapperStage::kEdInsert})
    EXPECT_EQ(p.callsOf(st), s.ed_steps) << toString(st);
  EXPECT_EQ(p.callsOf(MapperStage::kEdFootprint), 0);  // the fixed lambda rule: no footprint
  EXPECT_EQ(p.callsOf(MapperStage::kPoseUpdate), 0);
  // The per-iteration stages partition (most of) the time inside trainOneIteration; structural steps
  // may also run inside a keyframe's handling, outside training_seconds.
  double in_iteration = 0;
  for (MapperStage st : {MapperStage::kPick, MapperStage::kSchedule, MapperStage::kForward, MapperStage::kLoss,
                         MapperStage::kBackward, MapperStage::kReadback, MapperStage::kDensityStats,
                         MapperStage::kOptimizer})
    in_iteration += p.secondsOf(st);
  EXPECT_LE(in_iteration, s.training_seconds);
  EXPECT_GE(in_iteration, 0.8 * (s.training_seconds - p.secondsOf(MapperStage::kDensifyDecide) -
                                 p.secondsOf(MapperStage::kDensifyBuild) - p.secondsOf(MapperStage::kDensifyRebuild) -
                                 p.secondsOf(MapperStage::kEdRender) - p.secondsOf(MapperStage::kEdCandidates) -
                                 p.secondsOf(MapperStage::kEdSample) -
                                 p.secondsOf(MapperStage::kEdInsert) - p.secondsOf(MapperStage::kOpacityReset)));
  EXPECT_GE(s.training_wall_seconds, s.training_seconds * 0.999);
  // The first call's time is one of the calls that make up the stage's total.
  for (int i = 0; i < static_cast<int>(MapperStage::kCount); ++i) {
    EXPECT_GE(p.first_seconds[i], 0.0);
    EXPECT_LE(p.first_seconds[i], p.seconds[i]);
    if (p.calls[i] == 0) {
      EXPECT_EQ(p.first_seconds[i], 0.0);
    } else if (p.calls[i] == 1) {
      EXPECT_EQ(p.first_seconds[i], p.seconds[i]);
    }
  }
  std::printf("profile (CPU, %lld iterations): %s\n", static_cast<long long>(s.iterations), p.toJson().c_str());
}

// The warm-up goes through every path it exists for (training iterations, density control with splits and
// clones, ED, seeding from map points and keypoint depth), and it leaves the caller's mapping untouched: the
// same deterministic run with and without a warm-up in between gives the same map, bit for bit.
TEST(GaussianMapper, WarmUpRunsTheLoopsPathsAndLeavesTheCallersMapUnchanged) {
  GaussianMapperOptions o = testOptions(true, true);
  o.training.iterations_per_keyframe = 30;
  o.densification.densify_from_iter = 30;
  o.densification.densification_interval = 25;
  o.error_guided.period = 20;
  const WarmUpSummary w = warmUpMapperKernels(o, torch::kCPU);
  EXPECT_GT(w.seconds, 0.0);
  ASSERT_EQ(w.passes.size(), 2u);
  for (const MapperStats& p : w.passes) {
    std::printf("warm-up pass (CPU): %lld Gaussians, %lld densify steps (%lld split, %lld cloned), %lld ED steps\n",
                static_cast<long long>(p.gaussians), static_cast<long long>(p.densify_steps),
                static_cast<long long>(p.split), static_cast<long long>(p.cloned), static_cast<long long>(p.ed_steps));
    EXPECT_EQ(p.keyframes, 3u);
    EXPECT_EQ(p.iterations, 18);
    EXPECT_EQ(p.densify_steps, 3);
    EXPECT_GT(p.ed_steps, 0);
    EXPECT_GT(p.gaussians, 3 * 300);  // more than the map points alone: depth seeds, ED, clones or splits
  }
  EXPECT_GT(w.passes[0].cloned, 0);
  EXPECT_EQ(w.passes[0].split, 0);
  EXPECT_GT(w.passes[1].split, 0);
  EXPECT_EQ(w.passes[1].cloned, 0);

  auto run = [&](bool warm_up) {
    auto mapper = std::make_unique<GaussianMapper>(o, torch::kCPU);
    if (warm_up) (void)warmUpMapperKernels(o, torch::kCPU);
    mapKeyframes(*mapper, 24, 8);
    return mapper;
  };
  const auto plain = run(false);
  const auto warmed = run(true);
  ASSERT_EQ(plain->model().size(), warmed->model().size());
  EXPECT_TRUE(torch::equal(plain->model().means().detach(), warmed->model().means().detach()));
  EXPECT_TRUE(torch::equal(plain->model().opacityLogits().detach(), warmed->model().opacityLogits().detach()));
  EXPECT_TRUE(torch::equal(plain->model().scales().detach(), warmed->model().scales().detach()));
}

TEST(GaussianMapper, EdTotalCountGuardBindsAndIsCounted) {
  // ED without a per-step cap (the paper), bounded only by error_guided.max_total_gaussians.
  GaussianMapperOptions o = testOptions(true, true);
  o.training.iterations_per_keyframe = 30;
  o.error_guided.period = 20;
  GaussianMapper free_run(o, torch::kCPU);
  mapKeyframes(free_run, 24, 8);
  ASSERT_GT(free_run.stats().ed_spawned, 0);
  EXPECT_EQ(free_run.stats().ed_guard_steps, 0);
  const int64_t seeded_only = free_run.model().size() - free_run.stats().ed_spawned;
  o.error_guided.max_total_gaussians = seeded_only + 10;  // room for 10 ED Gaussians in all
  GaussianMapper guarded(o, torch::kCPU);
  mapKeyframes(guarded, 24, 8);
  EXPECT_GE(guarded.stats().ed_guard_steps, 1);
  EXPECT_LE(guarded.stats().ed_spawned, free_run.stats().ed_spawned);
  EXPECT_LT(guarded.stats().ed_spawned, free_run.stats().ed_spawned);
}

TEST(GaussianMapper, EdAtABoundedFocalLengthSpawnsAsAtThatTrainingResolution) {
  // error_guided.max_focal_px: training at full size with ED bounded to half the focal length spawns about
  // what training at half size spawns, and about a quarter of what full-size ED spawns (per-pixel draws).
  const SyntheticFrames& f = sharedFrames();
  const double focal = 0.5 * (f.K.fx + f.K.fy);
  auto spawned = [&](double scale, double max_focal) {
    GaussianMapperOptions o = testOptions(true, true);
    o.training.resolution_scale = scale;
    o.training.iterations_per_keyframe = 30;
    o.error_guided.period = 20;
    o.error_guided.max_focal_px = max_focal;
    GaussianMapper mapper(o, torch::kCPU);
    mapKeyframes(mapper, 24, 8);
    EXPECT_GT(mapper.stats().ed_steps, 0);
    return static_cast<double>(mapper.stats().ed_spawned);
  };
  const double full = spawned(1.0, 0.0);
  const double bounded = spawned(1.0, focal / 2);
  const double half = spawned(0.5, 0.0);
  std::printf("ED spawned: full size %.0f, full size bounded to f/2 %.0f, half size %.0f\n", full, bounded, half);
  ASSERT_GT(bounded, 0);
  EXPECT_NEAR(full / bounded, 4.0, 0.6);  // measured 3.65
  EXPECT_NEAR(bounded / half, 1.0, 0.15);  // measured 1.06

  // error_guided.max_focal_px_continuous is the bound under the continuous budget only: the same mapper driven
  // for the same iterations (trainIterations, not the clock) bounds ED by it there and ignores it under a fixed
  // budget (above: max_focal_px 0 with it unset spawned `full`).
  auto spawnedContinuous = [&](double max_focal, double max_focal_continuous) {
    GaussianMapperOptions o = testOptions(true, true);
    o.training.budget = IterationBudget::kContinuous;
    o.training.deterministic = false;
    o.training.resolution_scale = 1.0;
    o.error_guided.period = 20;
    o.error_guided.max_focal_px = max_focal;
    o.error_guided.max_focal_px_continuous = max_focal_continuous;
    GaussianMapper mapper(o, torch::kCPU);
    for (int i = 0; i < 24; i += 8) {
      mapper.pushKeyframe(keyframeOf(f, i));
      mapper.processQueuedMessages();
      mapper.trainIterations(30);
    }
    EXPECT_GT(mapper.stats().ed_steps, 0);
    return static_cast<double>(mapper.stats().ed_spawned);
  };
  const double cont_full = spawnedContinuous(0.0, 0.0);
  const double cont_bounded = spawnedContinuous(0.0, focal / 2);
  const double cont_ignored = spawnedContinuous(focal / 2, 0.0);  // 0: max_focal_px under this budget too
  std::printf("ED spawned, continuous budget: unbounded %.0f, max_focal_px_continuous f/2 %.0f, max_focal_px f/2 %.0f\n",
              cont_full, cont_bounded, cont_ignored);
  ASSERT_GT(cont_bounded, 0);
  EXPECT_NEAR(cont_full / cont_bounded, 4.0, 0.6);  // measured 4.41
  EXPECT_NEAR(cont_ignored / cont_bounded, 1.0, 0.15);  // measured 1.00
}

TEST(GaussianMapper, ContinuousBudgetSeedsAtItsOwnCoverage) {
  // seeding.cs_coverage_continuous replaces cs_coverage under the continuous budget only, for every seed the
  // mapper places. The coverage rule's lambda is s sqrt(-ln(1 - c) / (2 pi o0)), so the same seeds at c1 and
  // c2 differ in log scale by exactly 0.5 ln(ln(1 - c1) / ln(1 - c2)) on every axis.
  const SyntheticFrames& f = sharedFrames();
  auto seededLogScales = [&](IterationBudget budget, double coverage, double coverage_continuous) {
    GaussianMapperOptions o = testOptions(true, false);
    o.seeding.cs_lambda_rule = CsLambdaRule::kCoverage;
    o.seeding.cs_coverage = coverage;
    o.seeding.cs_coverage_continuous = coverage_continuous;
    o.training.budget = budget;
    o.training.deterministic = budget == IterationBudget::kFixedPerKeyframe;
    GaussianMapper mapper(o, torch::kCPU);
    EXPECT_DOUBLE_EQ(mapper.options().seeding.cs_coverage, coverage);  // the options as given stay visible
    for (int i = 0; i < 2; ++i) mapper.pushKeyframe(keyframeOf(f, 8 * i));
    mapper.processQueuedMessages();  // the initial map: seeds, no training yet
    EXPECT_EQ(mapper.stats().iterations, 0);
    return mapper.model().logScales().clone();
  };
  const torch::Tensor fixed = seededLogScales(IterationBudget::kFixedPerKeyframe, 0.95, 0.4665);
  const torch::Tensor continuous = seededLogScales(IterationBudget::kContinuous, 0.95, 0.4665);
  const torch::Tensor reference = seededLogScales(IterationBudget::kFixedPerKeyframe, 0.4665, 0.0);
  const torch::Tensor unset = seededLogScales(IterationBudget::kContinuous, 0.95, 0.0);
  ASSERT_GT(fixed.size(0), 100);
  ASSERT_TRUE(fixed.sizes() == continuous.sizes() && continuous.sizes() == reference.sizes());
  EXPECT_TRUE(torch::equal(continuous, reference));  // continuous at 0.4665 = any budget at cs_coverage 0.4665
  EXPECT_TRUE(torch::equal(unset, fixed));             // 0 = cs_coverage under the continuous budget too
  const double expected = 0.5 * std::log(std::log(1.0 - 0.4665) / std::log(1.0 - 0.95));
  const torch::Tensor diff = continuous - fixed;
  EXPECT_NEAR(diff.min().item<double>(), expected, 1e-5);
  EXPECT_NEAR(diff.max().item<double>(), expected, 1e-5);
}

namespace {
double rotationDeg(const Eigen::Isometry3d& A, const Eigen::Isometry3d& B) {
  return Eigen::AngleAxisd((A.linear() * B.linear().transpose())).angle() * 180.0 / M_PI;
}
}  // namespace

TEST(GaussianMapper, DepthTermBringsTheRenderedDepthToTheSensorsOnHeldOutViews) {
  // optimization.depth_l1_weight: the same keyframes and budget with and without the depth term; on the views
  // that were not keyframes the map's (alpha-normalised) depth must be nearer the exact synthetic depth with it,
  // and the colours must not pay much for it.
  const SyntheticFrames& f = sharedFrames();
  auto run = [&](double weight, double* depth_err_cm, double* psnr) {
    GaussianMapperOptions o = testOptions(true, false);
    o.optimization.depth_l1_weight = weight;
    GaussianMapper mapper(o, torch::kCPU);
    for (int i = 0; i < 48; i += 4) {
      mapper.pushKeyframe(keyframeOf(f, i));
      mapper.processQueuedMessages();
      mapper.runRemainingBudget();
    }
    const int factor = mapper.keyframeStore().downsampleFactor();
    const PinholeIntrinsics K = downsampleIntrinsics(f.K, factor);
    double sum = 0;
    int64_t n = 0;
    for (size_t i = 2; i < f.rgb.size(); i += 4) {  // half-way between keyframes
      ImageF depth;
      mapper.render(f.T_world_cam[i].inverse(), K, &depth);
      const torch::Tensor sensor = downsampleDepth(depthToTensor(f.depth[i], torch::kCPU), factor);
      const torch::Tensor rendered = torch::from_blob(depth.data(), {depth.height(), depth.width()}, torch::kFloat32);
      const torch::Tensor valid = (sensor > 0) & (rendered > 0);
      sum += (rendered - sensor).abs().masked_select(valid).sum().item<double>();
      n += valid.sum().item<int64_t>();
    }
    *depth_err_cm = 100.0 * sum / static_cast<double>(n);
    *psnr = heldOutPsnr(mapper, f, 4);
  };
  double err0 = 0, err1 = 0, psnr0 = 0, psnr1 = 0;
  run(0.0, &err0, &psnr0);
  run(0.5, &err1, &psnr1);
  std::printf("held-out depth error %.2f cm without, %.2f cm with the depth term; PSNR %.2f / %.2f dB\n", err0, err1,
              psnr0, psnr1);
  EXPECT_LT(err1, 0.3 * err0);  // measured 13.5 -> 1.9 cm (PSNR 36.37 -> 36.13)
  EXPECT_GT(psnr1, psnr0 - 0.5);
}

TEST(GaussianMapper, PoseRefinementMovesPerturbedKeyframesTowardsTheTruth) {
  // Every keyframe but the first (the map's frame) is handed over with its camera moved by a random 2 cm /
  // 1 degree error; the exact-depth synthetic views agree only at the true poses, so the refined poses must
  // end nearer to them, and the map must render the keyframes better than one trained at the wrong poses.
  const SyntheticFrames& f = sharedFrames();
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<Eigen::Isometry3d> T_err;
  for (int i = 0; i < 48; i += 4) {
    Vector6d d;
    for (int k = 0; k < 6; ++k) d[k] = n01(rng);
    d.head<3>() *= 0.02 / d.head<3>().norm();
    d.tail<3>() *= (1.0 * M_PI / 180.0) / d.tail<3>().norm();
    T_err.push_back(i == 0 ? Eigen::Isometry3d::Identity() : twistMotion(d));
  }
  auto run = [&](bool refine, double* psnr_at_truth) {
    GaussianMapperOptions o = testOptions(true, false);
    o.optimization.pose_refinement = refine;
    o.optimization.pose_rotation_lr = 0.003;  // the defaults (MonoGS's), as the geo files run them
    o.optimization.pose_translation_lr = 0.001;
    // As the geo files: from the first use at full training resolution (this pyramid: 1 coarse level x 4 uses).
    o.optimization.pose_refinement_after_uses =
        o.keyframes.pyramid_num_sub_levels * o.keyframes.pyramid_sub_level_times_of_use;
    auto mapper = std::make_unique<GaussianMapper>(o, torch::kCPU);
    for (int i = 0, k = 0; i < 48; i += 4, ++k) {
      KeyframeMessage m = keyframeOf(f, i);
      m.T_cam_world = T_err[static_cast<size_t>(k)] * m.T_cam_world;
      mapper->pushKeyframe(std::move(m));
      mapper->processQueuedMessages();
      mapper->runRemainingBudget();
    }
    // The map rendered at each keyframe's TRUE pose moved into the map's frame (the first keyframe's, which is
    // the true frame): with refinement the map is registered to the truth, without it to the errors.
    const int factor = mapper->keyframeStore().downsampleFactor();
    const PinholeIntrinsics K = downsampleIntrinsics(f.K, factor);
    double sum = 0;
    for (int i = 0; i < 48; i += 4) {
      const ImageRGB8 gt = tensorToRgb8(downsampleImage(rgbToTensor(f.rgb[static_cast<size_t>(i)], torch::kCPU), factor));
      sum += mapper->psnrAt(f.T_world_cam[static_cast<size_t>(i)].inverse(), K, gt) / 12.0;
    }
    *psnr_at_truth = sum;
    return mapper;
  };
  double psnr_plain = 0, psnr_refined = 0;
  const auto plain = run(false, &psnr_plain);
  const auto refined = run(true, &psnr_refined);
  double err_in_cm = 0, err_out_cm = 0, err_in_deg = 0, err_out_deg = 0;
  for (const auto& [id, kf] : refined->keyframeStore().keyframes()) {
    const Eigen::Isometry3d T_true = f.T_world_cam[id].inverse();
    err_in_cm += 100.0 * (kf.T_cam_world.inverse().translation() - T_true.inverse().translation()).norm() / 11.0;
    err_out_cm += 100.0 * (kf.T_cam_world_mapped().inverse().translation() - T_true.inverse().translation()).norm() / 11.0;
    err_in_deg += rotationDeg(kf.T_cam_world, T_true) / 11.0;
    err_out_deg += rotationDeg(kf.T_cam_world_mapped(), T_true) / 11.0;
  }
  std::printf("keyframe pose error: %.2f cm / %.3f deg handed over, %.2f cm / %.3f deg refined; PSNR at the true "
              "poses %.2f dB without, %.2f dB with refinement; %lld pose steps\n",
              err_in_cm, err_in_deg, err_out_cm, err_out_deg, psnr_plain, psnr_refined,
              static_cast<long long>(refined->stats().pose_steps));
  EXPECT_TRUE(refined->keyframeStore().keyframes().begin()->second.T_cam_world_mapped().isApprox(
      refined->keyframeStore().keyframes().begin()->second.T_cam_world, 0));  // the first one is held
  // Measured (CPU, deterministic): 2.00 cm / 1.000 deg -> 1.61 cm / 0.362 deg, 33.15 -> 36.57 dB. Rotation is
  // what 48x36 training views resolve best (1 degree ~ 0.7 px); 2 cm at 2 m is ~0.4 px.
  EXPECT_LT(err_out_deg, 0.5 * err_in_deg);
  EXPECT_LT(err_out_cm, 0.95 * err_in_cm);
  EXPECT_GT(psnr_refined, psnr_plain + 2.5);
  EXPECT_EQ(plain->stats().pose_steps, 0);
}

TEST(GaussianMapper, PoseCorrectionOfANewKeyframeStartsFromItsPredecessorsWhenAsked) {
  for (const bool from_previous : {false, true}) {
    GaussianMapperOptions o = smallOptions();
    o.optimization.pose_refinement = true;
    o.optimization.pose_init_from_previous = from_previous;
    GaussianMapper mapper(o, torch::kCPU);
    mapKeyframes(mapper, 9, 4);  // keyframes 0, 4, 8: 4 and 8 trained with refinement
    const Eigen::Isometry3d W8 = mapper.keyframeStore().at(8).W_world_correction();
    ASSERT_GT(Eigen::AngleAxisd(W8.linear()).angle() + W8.translation().norm(), 0.0);
    mapper.pushKeyframe(keyframeOf(sharedFrames(), 12));
    mapper.processQueuedMessages();  // added, not trained
    const MapperKeyframe& kf = mapper.keyframeStore().at(12);
    if (from_previous) {
      EXPECT_TRUE(kf.W_world_correction().isApprox(W8, 1e-9));
    } else {
      EXPECT_FALSE(kf.corrected);
    }
    // The first keyframe is the map's frame: never corrected.
    EXPECT_FALSE(mapper.keyframeStore().at(0).corrected);
    const auto corrections = mapper.poseCorrections();
    ASSERT_EQ(corrections.size(), 4u);
    EXPECT_TRUE(corrections.at(8).W.isApprox(W8, 1e-12));
    EXPECT_DOUBLE_EQ(corrections.at(8).timestamp, 0.8);
  }
}

TEST(GaussianMapper, PoseRefinementWaitsForItsUses) {
  GaussianMapperOptions o = smallOptions();
  o.optimization.pose_refinement = true;
  o.optimization.pose_refinement_after_uses = 1000;  // more uses than the run grants any keyframe
  GaussianMapper mapper(o, torch::kCPU);
  mapKeyframes(mapper, 13, 4);
  EXPECT_EQ(mapper.stats().pose_steps, 0);
  for (const auto& [id, kf] : mapper.keyframeStore().keyframes()) EXPECT_FALSE(kf.corrected) << id;
}
