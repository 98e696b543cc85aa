#include "gaussian_mapper/gaussian_mapper.h"

#include <thread>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <stdexcept>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/image_io.h"
#include "gaussian_mapper/density_control.h"
#include "gaussian_mapper/error_guided_densification.h"
#include "gaussian_mapper/losses.h"
#include "gaussian_mapper/mapper_outputs.h"
#include "gaussian_mapper/ply_io.h"
#include "gaussian_mapper/rasterize_function.h"
#include "gaussian_mapper/smoothing_filter.h"
#include "gaussian_mapper/warm_up.h"

namespace geogs::mapper {

namespace {

constexpr double kEmaNew = 0.4;  // Photo-SLAM: ema = 0.4 * loss + 0.6 * ema
/// Pixels with accumulated alpha below this have no surface to report a depth for.
constexpr float kDepthAlphaMin = 0.01f;

std::array<float, 3> background(const GaussianMapperOptions& o) {
  const float b = o.training.white_background ? 1.0f : 0.0f;
  return {b, b, b};
}

}  // namespace

GaussianMapper::GaussianMapper(GaussianMapperOptions options, torch::Device device)
    : options_(std::move(options)),
      seeding_(effectiveSeedingOptions(options_)),
      device_(device),
      schedule_(options_),
      store_(options_.keyframes, options_.training.resolution_scale, device, options_.training.seed),
      model_(options_.optimization.sh_degree, device, torch::kFloat32) {
  // options_ was checked by schedule_'s constructor, before anything else was built from it.
  // The structs the schedule derives are checked now, not at the first keyframe or densification step.
  schedule_.learningRates().Check();
  schedule_.densityControl(0).Check();
  schedule_.densityControl(std::numeric_limits<int64_t>::max() / 2).Check();  // with big-point pruning on
  if (options_.training.deterministic) torch::manual_seed(options_.training.seed);
}

GaussianMapper::~GaussianMapper() {
  if (thread_.joinable()) {
    requestStop();
    queue_.close();
    thread_.join();
  }
}

void GaussianMapper::enqueue(Message&& m, const char* where, const char* what) {
  // requestStop() sets the flag before it closes the queue, so a push refused by a stop is seen here.
  if (!stop_requested_ && queue_.push(std::move(m))) return;
  if (stop_requested_) {
    dropped_after_stop_.fetch_add(1);
    return;
  }
  throwInputError(where, std::string("the mapper was finished; ") + what + " dropped");
}

void GaussianMapper::pushKeyframe(KeyframeMessage keyframe) {
  Message m;
  m.keyframe = std::make_unique<KeyframeMessage>(std::move(keyframe));
  enqueue(std::move(m), "GaussianMapper::pushKeyframe", "keyframe");
}

void GaussianMapper::pushPoseUpdate(KeyframePoseUpdate update) {
  Message m;
  m.pose_update = std::make_unique<KeyframePoseUpdate>(std::move(update));
  enqueue(std::move(m), "GaussianMapper::pushPoseUpdate", "pose update");
}

void GaussianMapper::pushMapReset() {
  Message m;
  m.map_reset = true;
  enqueue(std::move(m), "GaussianMapper::pushMapReset", "map reset");
}

// ------------------------------------------------------------------------------------------------
// Messages
// ------------------------------------------------------------------------------------------------
size_t GaussianMapper::processQueuedMessages() {
  size_t n = 0;
  while (auto m = queue_.tryPop()) {
    handleMessage(std::move(*m));
    ++n;
  }
  return n;
}

void GaussianMapper::handleMessage(Message&& m) {
  if (m.keyframe) handleKeyframe(std::move(*m.keyframe));
  if (m.pose_update) handlePoseUpdate(*m.pose_update);
  if (m.map_reset) handleMapReset();
}

void GaussianMapper::handleMapReset() {
  StatsPublishingLock lock(*this);
  // The new map has its own world frame: nothing of the old one may be trained together with it.
  store_.clear();
  model_ = GaussianModel(options_.optimization.sh_degree, device_, torch::kFloat32);
  adam_.reset();
  pending_seeds_ = GaussianSeeds();
  depth_cache_ = GaussianSeeds();
  depth_cache_count_ = 0;
  initialized_ = false;
  scene_extent_ = 1.0;
  iteration_ = 0;  // a fresh map: the schedule (SH degree, densification window, lr decay) starts again
  smoothing_iteration_ = -1;
  tail_stop_iteration_ = -1;
  pending_steps_ = PendingStructuralSteps();
  pending_pose_keyframe_.reset();
  stats_.training_started = false;
  stats_.keyframes = 0;
  stats_.gaussians = 0;
  stats_.budget = 0;
  ++stats_.map_resets;
}

void GaussianMapper::handleKeyframe(KeyframeMessage&& msg) {
  StatsPublishingLock lock(*this);
  StageTimer timer(profile(), device_);
  // A new keyframe grants new iterations: the previous iteration's structural steps run first, before
  // its seeds join (so that they see the map that iteration left, and new seeds are not pruned untrained).
  applyPendingStructuralSteps(&timer);
  MapperKeyframe& kf = store_.add(msg, iteration_);
  if (options_.optimization.pose_refinement && options_.optimization.pose_init_from_previous) initialisePoseCorrection(kf);
  timer.lap(MapperStage::kKeyframeStore);
  const SeedingOptions& so = seeding_;

  // Map points (Photo-SLAM increasePcd: a batch is used only if it has >= 30 points).
  GaussianSeeds map_seeds = seedsFromMapPoints(msg.new_points, kf.T_cam_world, kf.intrinsics, kf.id, so, device_);
  const bool use_map_seeds =
      so.from_map_points && map_seeds.size() >= so.min_map_points_per_batch && !map_seeds.empty();
  // Depth at keypoints (Photo-SLAM RGB-D inactive geometric densification), or at a pixel grid when the
  // keyframe carries no map point at all (mapping-only from ground-truth poses).
  // A keyframe with keypoints but no map point (the system's closing keyframe) seeds at its keypoints too.
  torch::Tensor pixels;
  if (so.from_depth_at_keypoints && !so.depth_at_map_point_projections && !msg.keypoints.empty()) {
    pixels = keypointPixels(msg.keypoints, msg.intrinsics, kf.intrinsics, device_);
  } else if (so.from_depth_at_keypoints && !map_seeds.empty()) {
    pixels = projectToPixels(map_seeds.points_in_world, kf.T_cam_world, kf.intrinsics);
  } else if (map_seeds.empty() && so.depth_grid_stride > 0) {
    pixels = gridPixels(kf.intrinsics.width, kf.intrinsics.height, so.depth_grid_stride, device_);
  }
  // Photo-SLAM's initial map holds the first keyframes' map points only.
  if (!initialized_ && !map_seeds.empty() && !so.depth_seeds_before_initial_mapping) pixels = torch::Tensor();
  GaussianSeeds depth_seeds;
  if (pixels.defined() && pixels.numel() > 0)
    depth_seeds = seedsFromDepthAtPixels(kf.depth, kf.image, pixels, kf.intrinsics, kf.T_world_cam(), kf.id, so);
  // Both sets land in this keyframe's view: the coverage rule measures their footprint together.
  if (so.scale_rule == ScaleInitRule::kCameraAware && so.cs_lambda_rule == CsLambdaRule::kCoverage) {
    std::vector<GaussianSeeds*> sets;
    if (use_map_seeds) sets.push_back(&map_seeds);
    sets.push_back(&depth_seeds);
    setFootprintSpacing(sets, kf.T_cam_world, kf.intrinsics, so.knn_k);
  }
  // With a pose correction the map lives in the corrected world: a point p seen by this keyframe belongs at
  // W^-1 p there (T_cam_world_mapped W^-1 p = T_cam_world p).
  if (kf.corrected) {
    const Eigen::Isometry3d W_inv = kf.W_world_correction().inverse();
    for (GaussianSeeds* s : {&map_seeds, &depth_seeds})
      if (!s->empty()) s->points_in_world = transformPoints(W_inv, s->points_in_world);
  }
  timer.lap(MapperStage::kSeeding);
  if (use_map_seeds) stats_.map_point_seeds += map_seeds.size();
  stats_.depth_seeds += depth_seeds.size();
  if (use_map_seeds) {
    if (initialized_) addSeeds(map_seeds, initialScales(map_seeds, so), so.initial_opacity);
    else pending_seeds_.append(map_seeds);
  }
  if (!depth_seeds.empty()) {
    if (initialized_) {
      depth_cache_.append(depth_seeds);
      ++depth_cache_count_;
      flushDepthCache(false);
    } else {
      pending_seeds_.append(depth_seeds);
    }
  }
  kf.seeded = true;
  const KeyframeScheduleOptions& ko = options_.keyframes;
  const size_t start_kfs = static_cast<size_t>(ko.training_start_kfs > 0 ? ko.training_start_kfs : ko.min_num_initial_map_kfs);
  if (!initialized_ && store_.size() >= start_kfs) initialMapping();
  else if (initialized_ && ko.training_start_kfs > 0 && store_.size() <= static_cast<size_t>(ko.min_num_initial_map_kfs))
    updateSceneExtent();  // an early start: the extent follows the keyframes up to Photo-SLAM's count
  stats_.keyframes = store_.size();
  stats_.budget = schedule_.budget(store_.size());
  timer.lap(MapperStage::kSeedInsert);
}

void GaussianMapper::handlePoseUpdate(const KeyframePoseUpdate& update) {
  StatsPublishingLock lock(*this);
  StageTimer timer(profile(), device_);
  for (const auto& [id, T_cam_world_new] : update.T_cam_world) {
    if (!store_.contains(id)) continue;  // e.g. a keyframe the tracker culled before it reached the mapper
    MapperKeyframe& kf = store_.at(id);
    if (update.loop_closure) {
      // Gaussians created by this keyframe keep their position relative to it:
      // point_new = T_world_cam_new * T_cam_world_old * point_old.
      const Eigen::Isometry3d T_new_old = T_cam_world_new.inverse() * kf.T_cam_world;
      if (model_.size() > 0) {
        const torch::Tensor mask = model_.keyframeIds() == static_cast<int64_t>(id);
        model_.transformGaussians(mask, T_new_old);
      }
      for (GaussianSeeds* s : {&pending_seeds_, &depth_cache_}) {
        if (s->empty()) continue;
        const torch::Tensor mask = s->source_keyframe == static_cast<int64_t>(id);
        const torch::Tensor moved = transformPoints(T_new_old, s->points_in_world);
        s->points_in_world = torch::where(mask.unsqueeze(1), moved, s->points_in_world);
      }
      store_.increaseTimesOfUse(id, options_.keyframes.loop_closure_increased_times_of_use);
    } else {
      store_.increaseTimesOfUse(id, options_.keyframes.local_ba_increased_times_of_use);
    }
    store_.setPose(id, T_cam_world_new);
  }
  timer.lap(MapperStage::kPoseUpdate);
}

void GaussianMapper::initialisePoseCorrection(MapperKeyframe& kf) {
  // The latest other keyframe in time; none: kf is the first, the map's frame, never corrected.
  const MapperKeyframe* previous = nullptr;
  for (const auto& [id, other] : store_.keyframes())
    if (id != kf.id && other.timestamp <= kf.timestamp && (!previous || other.timestamp >= previous->timestamp))
      previous = &other;
  if (!previous || !previous->corrected) return;
  // Its correction as a motion of the world, expressed in kf's camera: T_correction = T_cam_world W T_cam_world^-1.
  kf.T_correction = kf.T_cam_world * previous->W_world_correction() * kf.T_cam_world.inverse();
  kf.corrected = true;
}

void GaussianMapper::queuePoseStep(MapperKeyframe& kf, const Eigen::Isometry3d& T_used, const torch::Tensor& dL_dmeans,
                                   const torch::Tensor& dL_drotations) {
  // The first keyframe holds the map's frame (the gauge a photometric loss leaves free).
  if (store_.empty() || kf.id == store_.keyframes().begin()->first) return;
  if (!dL_dmeans.defined() || !dL_drotations.defined()) return;
  if (kf.times_used <= options_.optimization.pose_refinement_after_uses) return;
  const torch::Tensor sums = poseGradientSums(model_.means(), model_.rawRotations(), dL_dmeans, dL_drotations);
  if (pending_pose_keyframe_) applyPendingPoseStep(/*synchronize=*/true);  // not reached: each forward takes it
  if (!pose_grad_host_.defined())
    pose_grad_host_ = torch::empty({9}, torch::TensorOptions().dtype(torch::kFloat64).pinned_memory(device_.is_cuda()));
  pose_grad_host_.copy_(sums, /*non_blocking=*/device_.is_cuda());
  pending_pose_keyframe_ = kf.id;
  pending_pose_T_used_ = T_used;
  if (!device_.is_cuda()) applyPendingPoseStep(/*synchronize=*/false);
}

void GaussianMapper::applyPendingPoseStep(bool synchronize) {
  if (!pending_pose_keyframe_) return;
  const uint64_t id = *pending_pose_keyframe_;
  pending_pose_keyframe_.reset();
  if (synchronize && device_.is_cuda()) torch::cuda::synchronize(device_.index() < 0 ? -1 : device_.index());
  if (!store_.contains(id)) return;
  Eigen::Matrix<double, 9, 1> sums;
  std::memcpy(sums.data(), pose_grad_host_.data_ptr<double>(), 9 * sizeof(double));
  MapperKeyframe& kf = store_.at(id);
  const Vector6d gradient = poseTwistGradientFromSums(sums, pending_pose_T_used_);
  const MapperOptimizationOptions& o = options_.optimization;
  if (poseAdamStep(kf.pose_adam, gradient, o.pose_rotation_lr, o.pose_translation_lr, kf.T_correction)) {
    kf.corrected = true;
    ++stats_.pose_steps;
  }
}

std::map<uint64_t, KeyframeCorrection> GaussianMapper::poseCorrections() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::map<uint64_t, KeyframeCorrection> out;
  for (const auto& [id, kf] : store_.keyframes()) out[id] = {kf.timestamp, kf.W_world_correction()};
  return out;
}

void GaussianMapper::addSeeds(const GaussianSeeds& seeds, const torch::Tensor& scales, double opacity,
                              GaussianModel::InsertCheck check) {
  if (seeds.empty()) return;
  const int64_t n = seeds.size();
  const torch::Tensor s3 = scales.reshape({n, 1}).expand({n, 3}).contiguous();
  const torch::Tensor op = torch::full({n, 1}, opacity, torch::TensorOptions().dtype(torch::kFloat32).device(device_));
  model_.add(seeds.points_in_world, seeds.colors, s3, op, seeds.source_keyframe, adam_.get(), check);
  // Photo-SLAM: any insertion restarts the density statistics of every Gaussian (densification_postfix).
  if (!options_.densification.keep_stats_on_insertion) model_.resetDensificationStats();
}

void GaussianMapper::flushDepthCache(bool force) {
  if (depth_cache_.empty()) return;
  if (!force && depth_cache_count_ < seeding_.depth_cache_keyframes) return;
  addSeeds(depth_cache_, initialScales(depth_cache_, seeding_), seeding_.initial_opacity);
  depth_cache_ = GaussianSeeds();
  depth_cache_count_ = 0;
}

void GaussianMapper::updateSceneExtent() {
  // Scene extent (3DGS getNerfppNorm): 1.1 x the largest distance of a camera centre from their mean.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& kv : store_.keyframes()) mean += kv.second.T_world_cam().translation();
  mean /= static_cast<double>(std::max<size_t>(1, store_.size()));
  double radius = 0;
  for (const auto& kv : store_.keyframes())
    radius = std::max(radius, (kv.second.T_world_cam().translation() - mean).norm());
  // A positive extent is needed by the learning rate and the clone/split rule; only a degenerate start
  // (every first keyframe at one centre, no floor) reaches the numerical guard.
  constexpr double kMinExtent = 1e-6;
  scene_extent_ = std::max({1.1 * radius, options_.training.min_scene_extent, kMinExtent});
}

void GaussianMapper::initialMapping() {
  updateSceneExtent();
  addSeeds(pending_seeds_, initialScales(pending_seeds_, seeding_), seeding_.initial_opacity);
  pending_seeds_ = GaussianSeeds();
  adam_ = std::make_unique<Adam>(model_.makeOptimizer(schedule_.learningRates(), scene_extent_));
  initialized_ = true;
  stats_.training_started = true;
}

void GaussianMapper::flushPendingSeeds() {
  StatsPublishingLock lock(*this);
  if (!initialized_) return;
  if (budgetLeft()) applyPendingStructuralSteps();  // training follows: keep the order of an ongoing run
  flushDepthCache(true);
}

void GaussianMapper::forceInitialMapping() {
  StatsPublishingLock lock(*this);
  if (!initialized_ && !store_.empty()) initialMapping();
}

// ------------------------------------------------------------------------------------------------
// Training
// ------------------------------------------------------------------------------------------------
bool GaussianMapper::budgetLeft() const {
  if (!initialized_) return false;
  return iteration_ < schedule_.budget(store_.size());
}

void GaussianMapper::trainOneIteration() {
  // training.max_iterations_per_second: iteration i + 1 starts no earlier than train_start + i / cap. Only this
  // thread writes iteration_ and train_start_, so they are read here without the lock.
  if (options_.training.max_iterations_per_second > 0.0 && train_start_) {
    const std::chrono::duration<double> offset(static_cast<double>(iteration_) / options_.training.max_iterations_per_second);
    std::this_thread::sleep_until(*train_start_ + std::chrono::duration_cast<std::chrono::steady_clock::duration>(offset));
  }
  // A reader waiting for the model lock (a viewer's snapshot) gets it before the next iteration: std::mutex is
  // not fair, and this loop re-takes the lock right after releasing it, so a reader could otherwise wait for
  // many iterations. It only waits for the reader to take the lock (a copy), never for a render.
  while (waiting_readers_.load(std::memory_order_acquire) > 0) std::this_thread::yield();
  StatsPublishingLock lock(*this);
  if (!initialized_) return;
  if (!train_start_) train_start_ = std::chrono::steady_clock::now();
  const auto t0 = std::chrono::steady_clock::now();
  StageTimer timer(profile(), device_);
  applyPendingStructuralSteps(&timer);
  ++iteration_;
  MapperKeyframe* kf = store_.useNextKeyframe();
  const TrainingView view = options_.keyframes.pyramid_enabled ? store_.takeTrainingView(*kf)
                                                                : KeyframeStore::fullView(*kf);
  timer.lap(MapperStage::kPick);
  model_.setActiveShDegree(schedule_.shDegree(iteration_));
  if (options_.training.smoothing_filter_3d) refreshSmoothingFilter();
  // Photo-SLAM: the position-lr step is the chosen keyframe's use count (capped at max_steps).
  GaussianModel::updateLearningRate(*adam_, schedule_.learningRates(), schedule_.positionLrStep(kf->times_used),
                                    scene_extent_);
  timer.lap(MapperStage::kSchedule);

  const bool log_row = iteration_ % options_.output.log_interval == 0 || iteration_ == 1;
  // On the CPU a read of a loss value costs nothing; on CUDA it would wait for the whole iteration. There
  // the values stay on the device and only log rows copy them, asynchronously (see the header).
  const bool defer_reads = device_.is_cuda();
  double loss_value = 0, l1_value = 0;
  torch::Tensor log_pair;  // CUDA log row: (l1, loss) on the device
  if (model_.size() > 0) {
    const Eigen::Isometry3d T_used = kf->T_cam_world_mapped();
    const raster::CameraParams cam = makeCameraParams(view.intrinsics, T_used, static_cast<float>(options_.training.z_near),
                                                      static_cast<float>(options_.training.z_far));
    PhotometricLossOptions lo;
    lo.lambda_dssim = options_.optimization.lambda_dssim;
    // The depth term (optimization.depth_l1_weight; 0 = Photo-SLAM's photometric loss alone).
    const double depth_weight = options_.optimization.depth_l1_weight;
    torch::Tensor loss, rendered, means2d_grad, radii, visibility;
    if (model_.trainsWithoutAutograd()) {
      // CUDA: the graph is always render -> (mask) -> loss, so its backward runs directly (RawRenderPass): no
      // autograd nodes, no hand-off to the engine's device thread, the gradients assigned, not accumulated.
      torch::NoGradGuard no_grad;
      const RawRenderPass pass = model_.renderPass(cam, background(options_), options_.densification.abs_gradient);
      timer.lap(MapperStage::kForward);
      if (defer_reads) takeCompletedLogRead();  // the forward's one host sync has passed
      applyPendingPoseStep(/*synchronize=*/false);  // so has the previous pose gradient's copy
      // The black border an undistorted image has is no surface: the render is masked there (Photo-SLAM).
      rendered = view.mask.defined() ? pass.color * view.mask : pass.color;
      // trainsWithoutAutograd() implies the fused loss applies (CUDA float32 images, the default SSIM window).
      auto [value, d_rendered] = photometricLossAndGradient(rendered, view.image, lo);
      if (!value.defined())
        throwInputError("GaussianMapper::trainOneIteration", "view.image", view.image.dtype(),
                        "must be a float32 (C,H,W) CUDA image for the fused loss");
      loss = value;
      torch::Tensor d_depth;  // undefined: the loss reads no depth
      if (depth_weight > 0.0) {
        auto [depth_value, d_depth_unit] = depthL1LossAndGradient(pass.depth, view.depth, view.mask);
        loss = loss + depth_weight * depth_value;
        d_depth = d_depth_unit * depth_weight;
      }
      timer.lap(MapperStage::kLoss);
      const std::array<torch::Tensor, 7> grads =
          pass.backward(view.mask.defined() ? d_rendered * view.mask : d_rendered, d_depth);
      model_.setGradients(grads);
      if (options_.optimization.pose_refinement) queuePoseStep(*kf, T_used, grads[0], grads[2]);
      means2d_grad = grads[6];
      radii = pass.radii;
      visibility = pass.visibility;
      timer.lap(MapperStage::kBackward);
    } else {
      RenderResult r =
          model_.render(cam, model_.renderSettings(background(options_), options_.densification.abs_gradient));
      timer.lap(MapperStage::kForward);
      // The CUDA forward synchronises its stream once (it sizes the sort buffer), so the copy the previous
      // log row queued on that stream has landed.
      if (defer_reads) takeCompletedLogRead();
      applyPendingPoseStep(/*synchronize=*/false);
      rendered = view.mask.defined() ? r.color * view.mask : r.color;
      loss = photometricLoss(rendered, view.image, lo);
      if (depth_weight > 0.0) loss = loss + depth_weight * depthL1Loss(r.depth, view.depth, view.mask);
      timer.lap(MapperStage::kLoss);
      loss.backward();
      if (options_.optimization.pose_refinement)
        queuePoseStep(*kf, T_used, model_.means().grad(), model_.rawRotations().grad());
      timer.lap(MapperStage::kBackward);
      means2d_grad = r.means2d.grad();
      radii = r.radii;
      visibility = r.visibility;
    }
    {
      torch::NoGradGuard no_grad;
      if (!defer_reads) {
        l1_value = l1Loss(rendered.detach(), view.image).item<double>();
        loss_value = loss.item<double>();
      } else {
        // One launch per iteration: the loss stays the kernel's float32 scalar (no copy) and the moving
        // average is one lerp, ema + kEmaNew (loss - ema) = kEmaNew loss + (1 - kEmaNew) ema.
        loss_device_ = loss.detach();
        ema_device_ = iteration_ == 1 || !ema_device_.defined() ? loss_device_
                                                                : torch::lerp(ema_device_, loss_device_, kEmaNew);
        if (log_row)
          log_pair = torch::stack({l1Loss(rendered.detach(), view.image), loss_device_}).to(torch::kFloat64);
      }
      timer.lap(MapperStage::kReadback);
      if (schedule_.gatherDensificationStats(iteration_)) model_.addDensificationStats(means2d_grad, radii, visibility);
      timer.lap(MapperStage::kDensityStats);
      // Photo-SLAM densifies before this iteration's step and its densified tensors carry no gradient, so a
      // density-control iteration takes no step (densification.step_on_densify_iteration false). Ours
      // takes the step; either way the density control itself runs before the next iteration.
      if (options_.densification.step_on_densify_iteration || !schedule_.densify(iteration_))
        adam_->step(visibility);
      adam_->zeroGrad();
      timer.lap(MapperStage::kOptimizer);
    }
  } else if (defer_reads) {
    loss_device_ = torch::zeros({}, torch::TensorOptions().dtype(torch::kFloat32).device(device_));
    ema_device_ = iteration_ == 1 || !ema_device_.defined() ? loss_device_ : ema_device_ * (1 - kEmaNew);
  }
  pending_steps_.iteration = iteration_;
  pending_steps_.densify = schedule_.densify(iteration_);
  pending_steps_.reset_opacity = schedule_.resetOpacity(iteration_);
  pending_steps_.error_guided = schedule_.errorGuided(iteration_);
  pending_steps_.error_guided_keyframe = kf->id;

  const auto t1 = std::chrono::steady_clock::now();
  stats_.training_seconds += std::chrono::duration<double>(t1 - t0).count();
  stats_.training_wall_seconds = std::chrono::duration<double>(t1 - *train_start_).count();
  stats_.iterations = iteration_;
  if (!defer_reads) {
    stats_.last_loss = loss_value;
    stats_.ema_loss = iteration_ == 1 ? loss_value : kEmaNew * loss_value + (1 - kEmaNew) * stats_.ema_loss;
  }
  stats_.gaussians = model_.size();
  if (log_row) {
    TrainingLogRow row;
    row.iteration = iteration_;
    row.loss = loss_value;
    row.l1 = l1_value;
    row.gaussians = model_.size();
    row.time_s = std::chrono::duration<double>(t1 - *train_start_).count();
    row.keyframe_id = kf->id;
    row.level = view.level;
    log_.push_back(row);
    if (log_pair.defined()) {
      if (pending_log_row_) takeCompletedLogRead();  // not reached: every forward in between resolves it
      if (!log_read_host_.defined())
        log_read_host_ = torch::empty({2}, torch::TensorOptions().dtype(torch::kFloat64).pinned_memory(true));
      log_read_host_.copy_(log_pair, /*non_blocking=*/true);
      pending_log_row_ = log_.size() - 1;
    }
    updateMemoryStats();
  }
}

void GaussianMapper::takeCompletedLogRead() {
  if (!pending_log_row_) return;
  TrainingLogRow& row = log_[*pending_log_row_];
  const double* v = log_read_host_.data_ptr<double>();
  row.l1 = v[0];
  row.loss = v[1];
  pending_log_row_.reset();
}

MapperStats GaussianMapper::statsWithLosses() const {
  MapperStats s = stats_;
  if (loss_device_.defined()) {
    s.last_loss = loss_device_.item<double>();  // a synchronous read: also completes any pending copy
    s.ema_loss = ema_device_.item<double>();
  }
  return s;
}

std::vector<TrainingLogRow> GaussianMapper::logWithLosses() const {
  std::vector<TrainingLogRow> rows = log_;
  if (pending_log_row_) {
    // The pinned copy was queued on the device's current stream; a blocking read on that stream orders
    // after it.
    if (loss_device_.defined()) (void)loss_device_.item<double>();
    const double* v = log_read_host_.data_ptr<double>();
    rows[*pending_log_row_].l1 = v[0];
    rows[*pending_log_row_].loss = v[1];
  }
  return rows;
}

torch::Tensor GaussianMapper::smoothingVariance() const {
  std::vector<SmoothingView> views;
  views.reserve(store_.size());
  for (const auto& [id, kf] : store_.keyframes()) views.push_back({kf.T_cam_world_mapped(), kf.intrinsics});
  return smoothingFilterVariance(model_.means(), views, options_.training.smoothing_filter_variance,
                                 options_.training.z_near);
}

void GaussianMapper::refreshSmoothingFilter() {
  const torch::Tensor& var = model_.smoothingVariance();
  if (var.defined() && var.size(0) == model_.size() &&
      iteration_ - smoothing_iteration_ < options_.training.smoothing_filter_interval)
    return;
  model_.setSmoothingVariance(smoothingVariance());
  smoothing_iteration_ = iteration_;
}

GaussianModel GaussianMapper::modelForRendering() const {
  if (!options_.training.smoothing_filter_3d) return model_;
  GaussianModel m = model_;
  m.setSmoothingVariance(smoothingVariance());
  return m;
}

void GaussianMapper::applyPendingStructuralSteps(StageTimer* timer) {
  if (!pending_steps_.any()) return;
  const PendingStructuralSteps p = pending_steps_;
  pending_steps_ = PendingStructuralSteps();
  // Only training iterations change iteration_, so the step runs with the iteration that scheduled it
  // (its seeds and the big-point rule depend on it).
  if (p.iteration != iteration_)  // a programming error, not bad input
    throw std::logic_error("GaussianMapper: structural steps of iteration " + std::to_string(p.iteration) +
                           " pending at iteration " + std::to_string(iteration_));
  torch::NoGradGuard no_grad;
  if (p.densify && model_.size() > 0) {
    const int64_t seed =
        options_.training.deterministic ? static_cast<int64_t>(options_.training.seed) + p.iteration : -1;
    const DensifySummary s =
        densifyAndPrune(model_, adam_.get(), schedule_.densityControl(p.iteration), scene_extent_, seed, timer);
    ++stats_.densify_steps;
    stats_.cloned += s.cloned;
    stats_.split += s.split;
    stats_.pruned += s.pruned;
    if (timer) timer->lap(MapperStage::kDensifyRebuild);
  }
  if (p.reset_opacity && model_.size() > 0) {
    resetOpacity(model_, adam_.get());
    if (timer) timer->lap(MapperStage::kOpacityReset);
  }
  if (p.error_guided && store_.contains(p.error_guided_keyframe)) {
    runErrorGuided(store_.at(p.error_guided_keyframe), timer);
  }
  stats_.gaussians = model_.size();
}

void GaussianMapper::runErrorGuided(const MapperKeyframe& kf, StageTimer* timer) {
  const TrainingView full = KeyframeStore::fullView(kf);
  const EdView view = edWorkingView(full.image, kf.depth, full.mask, full.intrinsics, effectiveEdMaxFocalPx(options_));
  torch::Tensor rendered;
  if (options_.training.smoothing_filter_3d) refreshSmoothingFilter();
  if (model_.size() > 0) {
    const raster::CameraParams cam =
        makeCameraParams(view.intrinsics, kf.T_cam_world_mapped(), static_cast<float>(options_.training.z_near),
                         static_cast<float>(options_.training.z_far));
    rendered = model_.render(cam, background(options_)).color.detach();
    if (view.mask.defined()) rendered = rendered * view.mask;  // no residual in the undistortion border
  } else {
    const auto bg = background(options_);
    rendered = torch::full_like(view.image, bg[0]);
  }
  if (timer) timer->lap(MapperStage::kEdRender);
  // Per-step seed: the run seed mixed with the iteration (golden-ratio increment, as splitmix64 does).
  const uint64_t seed = options_.training.seed ^ (static_cast<uint64_t>(iteration_) * 0x9E3779B97F4A7C15ull);
  EdStepResult ed = errorGuidedSeeds(rendered, view.image, view.depth, view.intrinsics, kf.T_cam_world_mapped().inverse(), kf.id,
                                     options_.error_guided, seeding_, seed, timer);
  if (timer) timer->lap(MapperStage::kEdSample);
  const int64_t guard = options_.error_guided.max_total_gaussians;
  if (guard > 0 && model_.size() + ed.seeds.size() > guard) {
    const int64_t room = std::max<int64_t>(0, guard - model_.size());
    if (stats_.ed_guard_steps++ == 0)
      std::fprintf(stderr, "[GaussianMapper] ED: the map reached error_guided.max_total_gaussians = %lld at iteration %lld; "
                   "ED steps now spawn only up to it\n", static_cast<long long>(guard), static_cast<long long>(iteration_));
    ed.seeds = ed.seeds.head(room);
    ed.pixels_uv = ed.pixels_uv.narrow(0, 0, ed.seeds.size());
  }
  // ED Gaussians: camera-aware scale lambda * d / f (paper Eq. cone), opacity alpha_0.
  const double alpha0 = options_.error_guided.initial_opacity;
  if (seeding_.cs_lambda_rule == CsLambdaRule::kCoverage) {
    setFootprintSpacingAtPixels(ed.seeds, ed.pixels_uv, seeding_.knn_k);
    if (timer) timer->lap(MapperStage::kEdFootprint);
  }
  // Built finite and in range: depth in (min_depth, max_depth) at the drawn pixels (the candidate mask),
  // colours of an 8-bit image, a finite pose (checked when the keyframe or its update came in), scale
  // lambda d / f > 0 and alpha_0 in (0, 1) (checked options): the insertion skips its value read.
  addSeeds(ed.seeds, cameraAwareScales(ed.seeds, seeding_, alpha0), alpha0,
           GaussianModel::InsertCheck::kShapesOnly);
  ++stats_.ed_steps;
  stats_.ed_spawned += ed.seeds.size();
  if (timer) timer->lap(MapperStage::kEdInsert);
}

int64_t GaussianMapper::trainIterations(int64_t n) {
  int64_t done = 0;
  for (; done < n && !stop_requested_; ++done) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!initialized_) break;
    }
    trainOneIteration();
  }
  StatsPublishingLock lock(*this);
  applyPendingPoseStep(/*synchronize=*/true);
  return done;
}

int64_t GaussianMapper::runRemainingBudget() {
  const int64_t start = iteration_;
  if (options_.training.budget == IterationBudget::kFixedPerKeyframe) {
    while (!stop_requested_) {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (!budgetLeft()) break;
      }
      trainOneIteration();
    }
  } else {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!initialized_) return 0;
      tail_stop_iteration_ = iteration_;
    }
    while (!stop_requested_ && schedule_.continueTail(iteration_, tail_stop_iteration_)) trainOneIteration();
  }
  {
    StatsPublishingLock lock(*this);
    applyPendingPoseStep(/*synchronize=*/true);
    stats_.gaussians = model_.size();
    updateMemoryStats();
  }
  return iteration_ - start;
}

// ------------------------------------------------------------------------------------------------
// Thread
// ------------------------------------------------------------------------------------------------
void GaussianMapper::start() {
  if (thread_.joinable()) throwInputError("GaussianMapper::start", "the mapper thread is already running");
  thread_ = std::thread([this] { threadMain(); });
}

void GaussianMapper::threadMain() {
  try {
    if (device_.is_cuda() && options_.training.cuda_warm_up && !options_.training.deterministic) {
      double seconds = 0.0;
      try {
        seconds = warmUpMapperKernels(options_, device_).seconds;
      } catch (const std::exception& e) {
        // Only a head start: the loop itself runs (and reports its own errors) either way.
        std::fprintf(stderr, "[GaussianMapper] CUDA warm-up failed (the loop pays its one-time costs): %s\n", e.what());
      }
      StatsPublishingLock lock(*this);
      stats_.warm_up_seconds = seconds;
    }
    threadLoop();
  } catch (...) {
    thread_error_ = std::current_exception();
  }
}

void GaussianMapper::handleMessageInThread(Message&& m) {
  try {
    handleMessage(std::move(m));
  } catch (const InputError& e) {
    // A bad keyframe must not take the mapping thread down: drop it, say why.
    std::fprintf(stderr, "[GaussianMapper] dropped an invalid message: %s\n", e.what());
    StatsPublishingLock lock(*this);
    ++stats_.rejected_messages;
  }
}

void GaussianMapper::threadLoop() {
  if (options_.training.deterministic) {
    // Deterministic mode: each message is handled and its budget spent before the next one is taken, so the
    // map does not depend on how the producer's pushes interleave with training (same as the step API).
    while (!stop_requested_) {
      auto m = queue_.pop();  // blocks; nullopt once finish() closed the queue and it is drained
      if (!m) break;
      handleMessageInThread(std::move(*m));
      while (!stop_requested_) {
        {
          std::lock_guard<std::mutex> lock(mutex_);
          if (!budgetLeft()) break;
        }
        trainOneIteration();
      }
    }
    if (stop_requested_) return;
    forceInitialMapping();
    flushPendingSeeds();
    runRemainingBudget();
    return;
  }
  while (!stop_requested_) {
    bool can_train;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      can_train = budgetLeft();
    }
    if (can_train) {
      while (auto m = queue_.tryPop()) handleMessageInThread(std::move(*m));
      if (queue_.closed() && queue_.size() == 0) break;  // finish(): the tail below takes over
      trainOneIteration();
    } else {
      // Nothing to train (not started, or the budget is spent): wait for the producer.
      auto m = queue_.popFor(std::chrono::milliseconds(20));
      if (m) handleMessageInThread(std::move(*m));
      else if (queue_.closed()) break;
    }
  }
  if (stop_requested_) return;
  while (auto m = queue_.tryPop()) handleMessageInThread(std::move(*m));
  forceInitialMapping();  // a short run with fewer than min_num_initial_map_kfs keyframes still gets mapped
  flushPendingSeeds();
  runRemainingBudget();
}

void GaussianMapper::finish() {
  queue_.close();
  if (thread_.joinable()) thread_.join();
  if (thread_error_) {
    std::exception_ptr e = thread_error_;
    thread_error_ = nullptr;
    std::rethrow_exception(e);
  }
}

void GaussianMapper::requestStop() {
  stop_requested_ = true;
  queue_.close();
}

// ------------------------------------------------------------------------------------------------
// Results
// ------------------------------------------------------------------------------------------------
void GaussianMapper::updateMemoryStats() {
  stats_.peak_rss_bytes = peakRssBytes();
  stats_.peak_gpu_memory_bytes = std::max(stats_.peak_gpu_memory_bytes, peakCudaBytes(device_));
}

void GaussianMapper::publishStats() {
  std::lock_guard<std::mutex> lock(published_mutex_);
  published_.stats = stats_;
  published_.stats.keyframes = store_.size();
  published_.stats.gaussians = model_.size();
  published_.loss = loss_device_;
  published_.ema = ema_device_;
}

MapperStats GaussianMapper::stats() const {
  // From the snapshot, not under mutex_: the training loop re-takes mutex_ right after releasing it, and
  // a reader waiting for it could starve for seconds (a stop request forwarded by a polling monitor was).
  Published p;
  {
    std::lock_guard<std::mutex> lock(published_mutex_);
    p = published_;
  }
  MapperStats s = p.stats;
  if (p.loss.defined()) {  // CUDA: the values are on the device (a read waits for the work queued so far)
    s.last_loss = p.loss.item<double>();
    s.ema_loss = p.ema.item<double>();
  }
  s.peak_rss_bytes = peakRssBytes();
  s.dropped_after_stop = dropped_after_stop_.load();
  return s;
}

std::vector<TrainingLogRow> GaussianMapper::trainingLog() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return logWithLosses();
}

ImageRGB8 GaussianMapper::render(const Eigen::Isometry3d& T_cam_world, const PinholeIntrinsics& intrinsics,
                                 ImageF* depth) const {
  intrinsics.check("GaussianMapper::render intrinsics");
  std::lock_guard<std::mutex> lock(mutex_);
  const auto bg = background(options_);
  if (model_.size() == 0) {
    if (depth) *depth = ImageF(intrinsics.width, intrinsics.height, 1, 0.0f);
    return ImageRGB8(intrinsics.width, intrinsics.height, 3, static_cast<uint8_t>(std::lround(bg[0] * 255)));
  }
  torch::NoGradGuard no_grad;
  const raster::CameraParams cam =
      makeCameraParams(intrinsics, T_cam_world, static_cast<float>(options_.training.z_near),
                       static_cast<float>(options_.training.z_far));
  const RenderResult r = modelForRendering().render(cam, bg);
  if (depth) {
    const torch::Tensor a = r.alpha.detach();
    *depth = tensorToImageF(torch::where(a >= kDepthAlphaMin, r.depth.detach() / a.clamp_min(kDepthAlphaMin),
                                         torch::zeros_like(a)));
  }
  return tensorToRgb8(r.color);
}

GaussianModel GaussianMapper::snapshotModel() const {
  torch::NoGradGuard no_grad;
  GaussianModel copy(model_.maxShDegree(), model_.device(), model_.dtype());
  {
    waiting_readers_.fetch_add(1, std::memory_order_acq_rel);
    std::unique_lock<std::mutex> lock(mutex_);
    waiting_readers_.fetch_sub(1, std::memory_order_acq_rel);
    if (model_.size() > 0) {
      // append() concatenates onto the empty copy: one new tensor per parameter, made here under the lock.
      copy.append(model_.allRows());
      const torch::Tensor& var = model_.smoothingVariance();
      if (options_.training.smoothing_filter_3d && var.defined() && var.size(0) == model_.size())
        copy.setSmoothingVariance(var.clone());
    }
    copy.setActiveShDegree(model_.activeShDegree());
  }
  return copy.withSmoothingBaked();
}

double GaussianMapper::psnrAt(const Eigen::Isometry3d& T_cam_world, const PinholeIntrinsics& intrinsics,
                              const ImageRGB8& rgb) const {
  const ImageRGB8 img = render(T_cam_world, intrinsics);
  // Both as 8-bit images, so the figure is what a saved PNG would score.
  return psnr(rgbToTensor(img, torch::kCPU), rgbToTensor(rgb, torch::kCPU));
}

void GaussianMapper::save(const std::string& out_dir, OutputFailures* failures) const {
  namespace fs = std::filesystem;
  OutputFailures local;
  OutputFailures& f = failures ? *failures : local;
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) throwInputError(out_dir, "cannot create output directory: " + ec.message());
  const fs::path dir(out_dir);
  // Each output is attempted even when an earlier one failed (a full disk may still take a small file).
  {
    std::lock_guard<std::mutex> lock(mutex_);
    // With the smoothing filter, the PLY holds the filtered scales and opacities (what was rendered).
    const std::string ply = (dir / "map.ply").string();
    f.attempt(ply, [&] { savePly(modelForRendering().withSmoothingBaked(), ply); });
    const std::string cams = (dir / "cameras.json").string();
    f.attempt(cams, [&] { writeCamerasJson(cams, store_); });
    const std::string csv = (dir / "training_log.csv").string();
    f.attempt(csv, [&] { writeTrainingLogCsv(csv, logWithLosses()); });
    MapperStats s = statsWithLosses();
    s.keyframes = store_.size();
    s.gaussians = model_.size();
    s.peak_rss_bytes = peakRssBytes();
    s.peak_gpu_memory_bytes = std::max(s.peak_gpu_memory_bytes, peakCudaBytes(device_));
    for (const auto& [id, kf] : store_.keyframes()) {
      const double m = kf.T_correction.translation().norm();
      const double deg = Eigen::AngleAxisd(kf.T_correction.linear()).angle() * 180.0 / M_PI;
      s.pose_correction_mean_m += m / static_cast<double>(store_.size());
      s.pose_correction_mean_deg += deg / static_cast<double>(store_.size());
      s.pose_correction_max_m = std::max(s.pose_correction_max_m, m);
      s.pose_correction_max_deg = std::max(s.pose_correction_max_deg, deg);
    }
    const std::string stats = (dir / "mapper_stats.json").string();
    f.attempt(stats, [&] { writeMapperStatsJson(stats, s, options_.output.profile_stages); });
  }
  if (options_.output.save_keyframe_renders) {
    fs::create_directories(dir / "renders", ec);
    if (ec) {
      f.add({(dir / "renders").string(), (dir / "renders").string() + ": cannot create directory: " + ec.message()});
    } else {
      std::vector<std::pair<uint64_t, std::pair<Eigen::Isometry3d, PinholeIntrinsics>>> views;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        for (const auto& [id, kf] : store_.keyframes()) views.push_back({id, {kf.T_cam_world_mapped(), kf.intrinsics}});
      }
      for (const auto& view : views) {
        // (Not a structured binding: C++17 lambdas cannot capture those, and clang refuses it.)
        const auto& pose_and_intrinsics = view.second;
        const std::string png = (dir / "renders" / ("kf_" + std::to_string(view.first) + ".png")).string();
        f.attempt(png, [&] { writePNG(png, render(pose_and_intrinsics.first, pose_and_intrinsics.second)); });
      }
    }
  }
  if (!failures) local.throwIfAny();
}

}  // namespace geogs::mapper
