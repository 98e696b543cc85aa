// The Gaussian mapping thread (Photo-SLAM's decoupled mapper with the paper's TPD, CS and ED switches).
//
// The tracker (or a mapping-only feeder that replays ground-truth poses) pushes keyframes and pose updates
// through a geogs::BlockingQueue, the lock-protected hand-off; the mapper thread drains it between
// optimisation steps. One iteration trains on one keyframe chosen by Photo-SLAM's times-of-use schedule
// (keyframe_store.h), coarse-to-fine for a keyframe's first uses, with loss (1 - l) L1 + l (1 - SSIM),
// Adam with 3DGS learning rates, SH degree +1 every 1000 iterations, density control every 100 iterations
// inside [densify_from_iter, densify_until_iter], and, when enabled, ED every K_ED iterations.
// Those structural steps (density control, opacity reset, ED) are scheduled by the iteration that ends,
// but run when the map is next used: before the next iteration, or before a new keyframe's seeds are
// inserted. A step that no training follows (the last iteration of a fixed budget is always a multiple
// of densification_interval and of K_ED) is dropped, so the saved and evaluated map is never one whose
// last change no optimisation has seen: unoptimised split children and ED seeds, or a big-point prune
// with no iteration to refill the holes (BENCHMARKS.md, "Structural steps at the end of the budget").
// With optimization.pose_refinement each training render also steps its keyframe's pose correction
// (pose_refinement.h; on CUDA the step is applied after the next forward pass, whose host sync has brought
// its gradient back, so the loop gains no synchronisation).
//
// Two ways to drive it:
//  * threaded: start(); push...; finish() (drain, run the remaining budget, join) or requestStop();
//  * synchronous (deterministic mode, tests): push...; processQueuedMessages(); trainIterations(n) /
//    runRemainingBudget(). With training.deterministic, a fixed budget and seeded sampling make two runs on
//    the same device produce the same map.
//
// Thread safety: push*, requestStop, stats, save and render may be called from any thread while the
// mapper thread runs; model access is serialised by an internal mutex.
#pragma once

#include <torch/torch.h>

#include <Eigen/Geometry>
#include <atomic>
#include <exception>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "core/atomic_file.h"
#include "core/blocking_queue.h"
#include "core/camera.h"
#include "core/image.h"
#include "core/keyframe_messages.h"
#include "core/trajectory_eval.h"
#include "gaussian_mapper/adam.h"
#include "gaussian_mapper/gaussian_model.h"
#include "gaussian_mapper/initialization.h"
#include "gaussian_mapper/keyframe_store.h"
#include "gaussian_mapper/mapper_options.h"
#include "gaussian_mapper/stage_profile.h"
#include "gaussian_mapper/training_schedule.h"

namespace geogs::mapper {

struct MapperStats {
  size_t keyframes = 0;
  int64_t gaussians = 0;
  int64_t iterations = 0;
  double last_loss = 0.0;       ///< loss of the last iteration (at that iteration's pyramid level)
  double ema_loss = 0.0;        ///< Photo-SLAM's 0.4 / 0.6 exponential moving average of the loss
  bool training_started = false;
  int64_t budget = 0;           ///< iterations the budget currently allows
  int64_t ed_steps = 0;         ///< ED steps run
  int64_t ed_spawned = 0;       ///< Gaussians added by ED
  int64_t ed_guard_steps = 0;   ///< ED steps cut short by error_guided.max_total_gaussians
  /// Gaussians seeded from the keyframes' map-point batches / from depth (at keypoints, map-point projections
  /// or the depth grid), counted when a keyframe is seeded (a batch below min_map_points_per_batch is not).
  int64_t map_point_seeds = 0, depth_seeds = 0;
  /// optimization.pose_refinement: pose steps taken, and the corrections' size over the keyframes at save()
  /// (translation in metres, rotation angle in degrees; the first keyframe's zero included).
  int64_t pose_steps = 0;
  double pose_correction_mean_m = 0, pose_correction_max_m = 0;
  double pose_correction_mean_deg = 0, pose_correction_max_deg = 0;
  int64_t densify_steps = 0;
  int64_t cloned = 0, split = 0, pruned = 0;
  int64_t rejected_messages = 0;  ///< keyframes/updates dropped by the thread because they were invalid
  int64_t map_resets = 0;         ///< tracker map resets handled (each dropped the map built so far)
  /// Keyframes/updates pushed after requestStop() (Ctrl-C while the tracker drains its threads): dropped.
  int64_t dropped_after_stop = 0;
  int64_t peak_gpu_memory_bytes = 0;  ///< CUDA caching allocator peak (0 on CPU)
  int64_t peak_rss_bytes = 0;         ///< process peak resident set size
  double training_seconds = 0.0;      ///< wall time spent in training iterations (busy time)
  /// Wall time from the first training iteration's start to the last one's end (busy + idle + messages).
  double training_wall_seconds = 0.0;
  /// Time the mapper thread spent in its CUDA warm-up before the first message (training.cuda_warm_up;
  /// 0 when it did not run). Neither busy nor training wall time.
  double warm_up_seconds = 0.0;
  StageProfile profile;               ///< per-stage times when output.profile_stages (else all zero)
};

/// One row of training_log.csv.
struct TrainingLogRow {
  int64_t iteration = 0;
  double loss = 0.0;
  double l1 = 0.0;
  int64_t gaussians = 0;
  double time_s = 0.0;  ///< wall seconds since the first training iteration
  uint64_t keyframe_id = 0;
  int level = 0;        ///< pyramid level of the iteration
};

class GaussianMapper {
 public:
  GaussianMapper(GaussianMapperOptions options, torch::Device device);
  ~GaussianMapper();  // requests a stop and joins if the thread still runs
  GaussianMapper(const GaussianMapper&) = delete;
  GaussianMapper& operator=(const GaussianMapper&) = delete;

  // ---- hand-off (thread-safe) ---------------------------------------------------------------
  /// After requestStop() a push is dropped and counted (stats().dropped_after_stop): the tracker's local
  /// mapping and loop closing still publish while they shut down, and a stopping run must not fail on that.
  /// A push after finish() without a stop is a caller error (InputError).
  void pushKeyframe(KeyframeMessage keyframe);
  void pushPoseUpdate(KeyframePoseUpdate update);
  /// The tracker started a new map (KeyframeListener::onMapReset): in queue order, the keyframes, seeds and
  /// Gaussians received so far are dropped and the training schedule starts again at iteration 0.
  void pushMapReset();

  // ---- threaded mode --------------------------------------------------------------------------
  void start();
  /// Closes the queue, lets the thread drain it and run the remaining budget, then joins. An invalid
  /// message is dropped by the thread (reported on stderr, counted in stats().rejected_messages); any other
  /// error that ended the thread is rethrown here.
  void finish();
  /// Fast shutdown (Ctrl-C): the thread stops after the current iteration; call save() afterwards.
  void requestStop();
  bool running() const { return thread_.joinable(); }

  // ---- synchronous step API (deterministic mode, tests; do not mix with start()) ----------------
  /// Handles every queued message now; returns how many.
  size_t processQueuedMessages();
  /// Runs up to n iterations (fewer if training has not started); returns how many ran.
  int64_t trainIterations(int64_t n);
  /// Runs until the budget is spent (fixed budget) or the Photo-SLAM tail is done (continuous).
  int64_t runRemainingBudget();
  /// Starts training with the keyframes received so far even if fewer than min_num_initial_map_kfs.
  void forceInitialMapping();
  /// Inserts the depth seeds still waiting in the depth cache (Photo-SLAM inserts them only every
  /// depth_cache_keyframes keyframes). finish() calls it before its final training (continuous tail or the
  /// rest of the fixed budget); step-API users call it before their last runRemainingBudget().
  void flushPendingSeeds();

  // ---- results (thread-safe) ----------------------------------------------------------------------
  /// A snapshot published at the end of every iteration and message: never waits for the training loop.
  MapperStats stats() const;
  std::vector<TrainingLogRow> trainingLog() const;
  /// Writes map.ply, cameras.json, renders/<keyframe id>.png, training_log.csv, mapper_stats.json, each
  /// atomically and each attempted even when another failed. With `failures`, failed outputs are recorded
  /// there; without, save() throws OutputError listing them after trying all.
  void save(const std::string& out_dir, OutputFailures* failures = nullptr) const;
  /// Renders the current map (no gradients). `depth` (optional) receives the alpha-normalised depth
  /// sum_i z_i w_i / alpha in metres, 0 where alpha < 0.01. Background-only image before training starts.
  ImageRGB8 render(const Eigen::Isometry3d& T_cam_world, const PinholeIntrinsics& intrinsics,
                   ImageF* depth = nullptr) const;
  /// A deep copy of the map for a viewer, taken under the model lock (a copy, never a render; thread-safe while
  /// the mapper runs): the raw parameters, the active SH degree and, with the 3D smoothing filter, the variance
  /// training last rendered with, folded into scales and opacities after the lock is released.
  GaussianModel snapshotModel() const;
  /// optimization.pose_refinement: every keyframe's correction as a motion of the world, W with
  /// T_cam_world_mapped = T_cam_world * W (identity for keyframes without one), by keyframe id with its
  /// timestamp. A frame near keyframe k is rendered at T_cam_world_frame * W_k (applyKeyframeCorrections).
  std::map<uint64_t, KeyframeCorrection> poseCorrections() const;
  /// PSNR (dB) of the current map against an RGB image at a pose (evaluation helper, training-free).
  double psnrAt(const Eigen::Isometry3d& T_cam_world, const PinholeIntrinsics& intrinsics,
                const ImageRGB8& rgb) const;

  // ---- inspection (call only when the thread is not running) ---------------------------------------
  const GaussianModel& model() const { return model_; }
  const KeyframeStore& keyframeStore() const { return store_; }
  const GaussianMapperOptions& options() const { return options_; }
  double sceneExtent() const { return scene_extent_; }
  int64_t iteration() const { return iteration_; }

 private:
  /// One queued item: exactly one of the two is set. (Heap-held so that the queue moves pointers, not
  /// images, under its lock.)
  struct Message {
    std::unique_ptr<KeyframeMessage> keyframe;
    std::unique_ptr<KeyframePoseUpdate> pose_update;
    bool map_reset = false;
  };

  /// Queues m; after requestStop() drops and counts it; after finish() throws InputError (where, what).
  void enqueue(Message&& m, const char* where, const char* what);
  void threadMain();
  void threadLoop();
  void handleMessageInThread(Message&& m);
  void handleMessage(Message&& m);
  void handleKeyframe(KeyframeMessage&& kf);
  void handlePoseUpdate(const KeyframePoseUpdate& update);
  void handleMapReset();
  void initialMapping();
  /// scene_extent_ from the keyframes in the store (Photo-SLAM's rule; see initialMapping).
  void updateSceneExtent();
  void addSeeds(const GaussianSeeds& seeds, const torch::Tensor& scales, double opacity,
                GaussianModel::InsertCheck check = GaussianModel::InsertCheck::kValues);
  void flushDepthCache(bool force);
  void trainOneIteration();
  /// Runs the structural steps the last iteration scheduled (see the file comment). Caller holds mutex_.
  void applyPendingStructuralSteps(StageTimer* timer = nullptr);
  /// `timer` (may be null) is lapped at the ED sub-stages.
  void runErrorGuided(const MapperKeyframe& kf, StageTimer* timer);
  /// training.smoothing_filter_3d: recomputes model_'s filter when the Gaussian count changed or
  /// smoothing_filter_interval iterations have passed. Caller holds mutex_.
  void refreshSmoothingFilter();
  /// The filter variance of model_'s Gaussians over the stored keyframes (smoothing_filter.h).
  torch::Tensor smoothingVariance() const;
  /// model_ with a filter computed now (a shallow copy; model_ itself when the filter is off). Caller
  /// holds mutex_.
  GaussianModel modelForRendering() const;
  bool budgetLeft() const;
  void updateMemoryStats();
  /// optimization.pose_refinement: the pose step of the render just trained on `kf` (gradients of the render
  /// on the means and raw rotations). CPU: applied now; CUDA: the gradient's (9) sums are copied asynchronously and
  /// applied by applyPendingPoseStep after the next forward's host sync. Caller holds mutex_.
  void queuePoseStep(MapperKeyframe& kf, const Eigen::Isometry3d& T_used, const torch::Tensor& dL_dmeans,
                     const torch::Tensor& dL_drotations);
  /// Applies a pose step still in flight; `synchronize`: wait for the device first (otherwise the caller
  /// knows the copy has landed). Caller holds mutex_.
  void applyPendingPoseStep(bool synchronize);
  /// A new keyframe's correction: its predecessor's (the latest keyframe in time) as a motion of the world.
  void initialisePoseCorrection(MapperKeyframe& kf);
  /// Locks mutex_ and, before releasing it, publishes the stats snapshot that stats() reads. Every
  /// member function that changes the map or the counters takes this lock instead of a plain one.
  class StatsPublishingLock {
   public:
    explicit StatsPublishingLock(GaussianMapper& m) : mapper_(m), lock_(m.mutex_) {}
    ~StatsPublishingLock() { mapper_.publishStats(); }
    StatsPublishingLock(const StatsPublishingLock&) = delete;
    StatsPublishingLock& operator=(const StatsPublishingLock&) = delete;

   private:
    GaussianMapper& mapper_;
    std::lock_guard<std::mutex> lock_;
  };
  /// Copies stats_ (with the current keyframe and Gaussian counts) into published_. Caller holds mutex_.
  void publishStats();
  /// The profile to charge (null when output.profile_stages is off).
  StageProfile* profile() { return options_.output.profile_stages ? &stats_.profile : nullptr; }
  /// CUDA: the loss values are read back without a host synchronisation (see trainOneIteration); this
  /// fills in the pending training-log row once its asynchronous copy is known to be complete.
  void takeCompletedLogRead();
  /// stats_ with the device-side loss values read (a host sync on CUDA). Caller holds mutex_.
  MapperStats statsWithLosses() const;
  /// log_ with a row still in flight filled in (a host sync on CUDA). Caller holds mutex_.
  std::vector<TrainingLogRow> logWithLosses() const;

  GaussianMapperOptions options_;
  SeedingOptions seeding_;  ///< effectiveSeedingOptions(options_): what every seeding step (depth, map points, ED) uses
  torch::Device device_;
  TrainingSchedule schedule_;

  BlockingQueue<Message> queue_;
  std::thread thread_;
  std::atomic<bool> stop_requested_{false};
  std::atomic<int64_t> dropped_after_stop_{0};  ///< pushes refused after requestStop()
  std::exception_ptr thread_error_;

  mutable std::mutex mutex_;  // guards everything below
  KeyframeStore store_;
  GaussianModel model_;
  std::unique_ptr<Adam> adam_;
  GaussianSeeds pending_seeds_;      // seeds of keyframes received before training started
  GaussianSeeds depth_cache_;        // Photo-SLAM depth cache (depth-at-keypoint seeds)
  int depth_cache_count_ = 0;
  bool initialized_ = false;
  double scene_extent_ = 1.0;
  int64_t iteration_ = 0;
  int64_t smoothing_iteration_ = -1;  ///< iteration of the last smoothing-filter update
  int64_t tail_stop_iteration_ = -1;
  /// Structural steps scheduled by iteration `iteration` and not yet run (applyPendingStructuralSteps).
  struct PendingStructuralSteps {
    int64_t iteration = 0;
    bool densify = false, reset_opacity = false, error_guided = false;
    uint64_t error_guided_keyframe = 0;  ///< the keyframe that iteration trained on (ED renders it)
    bool any() const { return densify || reset_opacity || error_guided; }
  };
  PendingStructuralSteps pending_steps_;
  MapperStats stats_;
  std::vector<TrainingLogRow> log_;
  // CUDA only: the last loss and its moving average stay on the device (float32 scalars); a log row's (l1, loss) pair is copied asynchronously into a pinned buffer and
  // filled in after the next forward pass, whose own host sync guarantees the copy has landed.
  torch::Tensor loss_device_, ema_device_;
  torch::Tensor log_read_host_;               ///< (2,) float64, pinned
  std::optional<size_t> pending_log_row_;     ///< index into log_ whose values are in flight
  std::optional<std::chrono::steady_clock::time_point> train_start_;
  torch::Tensor pose_grad_host_;              ///< (9,) float64 gradient sums, pinned (CUDA pose step in flight)
  Eigen::Isometry3d pending_pose_T_used_ = Eigen::Isometry3d::Identity();  ///< the pose that render used
  std::optional<uint64_t> pending_pose_keyframe_;  ///< the keyframe whose pose step is in flight

  struct Published {
    MapperStats stats;
    torch::Tensor loss, ema;  ///< CUDA: device-side last loss and moving average (undefined on the CPU)
  };
  /// Readers (snapshotModel) waiting for mutex_: the training loop lets them in before its next iteration.
  mutable std::atomic<int> waiting_readers_{0};
  mutable std::mutex published_mutex_;  // guards published_ only; never held while waiting for mutex_
  Published published_;
};

/// Adapter: a KeyframeListener (what the tracker publishes to) that forwards into a GaussianMapper.
class GaussianMapperListener : public KeyframeListener {
 public:
  explicit GaussianMapperListener(GaussianMapper& mapper) : mapper_(mapper) {}
  void onNewKeyframe(KeyframeMessage kf) override { mapper_.pushKeyframe(std::move(kf)); }
  void onKeyframePosesChanged(KeyframePoseUpdate update) override { mapper_.pushPoseUpdate(std::move(update)); }
  void onMapReset() override { mapper_.pushMapReset(); }

 private:
  GaussianMapper& mapper_;
};

}  // namespace geogs::mapper
