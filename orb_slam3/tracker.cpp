#include "orb_slam3/tracker.h"

#include <algorithm>
#include <optional>
#include <chrono>
#include <cmath>
#include <ctime>
#include <fstream>
#include <iomanip>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "core/atomic_file.h"
#include "core/rgbd.h"
#include "core/trajectory_io.h"
#include "core/error.h"
#include "orb_slam3/local_mapping.h"

namespace geogs::orb {

const char* toString(TrackingState s) {
  switch (s) {
    case TrackingState::NotInitialized: return "NotInitialized";
    case TrackingState::Ok: return "Ok";
    case TrackingState::Lost: return "Lost";
  }
  return "?";
}

void TrackerOptions::Check() const {
  const char* S = "TrackerOptions";
  GEOGS_CHECK_OPTION(S, *this, min_init_features, min_init_features >= 10, ">= 10");
  GEOGS_CHECK_OPTION(S, *this, min_tracking_inliers, min_tracking_inliers >= 6, ">= 6 (a pose has 6 dof)");
  GEOGS_CHECK_OPTION(S, *this, min_reloc_inliers, min_reloc_inliers >= min_tracking_inliers, ">= min_tracking_inliers");
  GEOGS_CHECK_OPTION(S, *this, reset_if_lost_below_keyframes, reset_if_lost_below_keyframes >= 0, ">= 0");
  GEOGS_CHECK_OPTION(S, *this, max_points_new_keyframe, max_points_new_keyframe >= 0, ">= 0");
  GEOGS_CHECK_OPTION(S, *this, covisible_for_triangulation, covisible_for_triangulation >= 1, ">= 1");
  GEOGS_CHECK_OPTION(S, *this, vocabulary_train_keyframes, vocabulary_train_keyframes >= 1, ">= 1");
  GEOGS_CHECK_OPTION(S, *this, vocabulary_words, vocabulary_words >= 2, ">= 2");
  GEOGS_CHECK_OPTION(S, *this, loop_min_keyframe_gap, loop_min_keyframe_gap >= 1, ">= 1");
  GEOGS_CHECK_OPTION(S, *this, loop_min_matches, loop_min_matches >= 10, ">= 10");
  GEOGS_CHECK_OPTION(S, *this, loop_ransac_iterations, loop_ransac_iterations >= 1, ">= 1");
  GEOGS_CHECK_OPTION(S, *this, loop_consistency, loop_consistency >= 0, ">= 0");
  GEOGS_CHECK_OPTION(S, *this, keyframe_min_overlap, keyframe_min_overlap >= 0 && keyframe_min_overlap < 1, "in [0, 1)");
  optimizer.Check();
  matcher.Check();
  dense.Check();
}

OrbExtractorOptions extractorOptions(const CameraFileOptions& s) {
  OrbExtractorOptions o;
  o.n_features = s.n_features;
  o.scale_factor = s.scale_factor;
  o.n_levels = s.n_levels;
  o.ini_th_fast = s.ini_th_fast;
  o.min_th_fast = s.min_th_fast;
  return o;
}

namespace {
const CameraFileOptions& checked(const CameraFileOptions& s) {
  s.Check();
  return s;
}
TrackerOptions withSensorModel(TrackerOptions o, const CameraFileOptions& s) {
  // The depth noise model is a property of the sensor: the camera file's value wins.
  if (s.depth_noise_coeff > 0) o.optimizer.depth_sigma_coeff = s.depth_noise_coeff;
  if (s.dense_depth_weight > 0) o.dense.weight = s.dense_depth_weight;
  o.Check();
  return o;
}
}  // namespace

Tracker::Tracker(CameraFileOptions settings, TrackerOptions options, KeyframeListener* listener)
    : settings_(checked(settings)),
      options_(withSensorModel(options, settings_)),
      listener_(listener),
      extractor_(extractorOptions(settings_)),
      matcher_(options_.matcher),
      context_{options_,
               map_,
               matcher_,
               stats_,
               stats_mutex_,
               [this](KeyFrame* kf, const ImageRGB8& rgb, const ImageF& depth) { publishKeyFrame(kf, rgb, depth); },
               [this](const std::vector<KeyFrame*>& kfs, bool loop) { publishPoses(kfs, loop); }} {
  calib_ = FrameCalibration::create(settings_.camera, settings_.bf(), settings_.thDepthMetres(), extractor_);
  calib_->readout_seconds = settings_.rolling_shutter_readout;
  const bool threaded = options_.local_mapping_thread && !options_.deterministic;
  local_mapper_ = std::make_unique<LocalMapper>(context_, threaded);
}

Tracker::~Tracker() {
  try {
    shutdown();
  } catch (...) {
    // Destructors must not throw; shutdown() joined the threads before it rethrew their error.
  }
}

void Tracker::shutdown() {
  if (shut_down_.exchange(true)) return;
  if (rs_init_) {
    // A rolling-shutter first frame still waiting for its successor (the sequence ended): it makes the map
    // as a global-shutter frame, so that it is not missing from the trajectory.
    std::unique_ptr<PendingInit> p = std::move(rs_init_);
    std::lock_guard<std::mutex> lock(map_.mutex);
    initializeFromPending(std::move(*p));
  }
  if (local_mapper_) {
    local_mapper_->finish();
    local_mapper_->rethrowThreadError();
  }
}

namespace {
/// OpenCV's PnP result (Rodrigues vector, translation; the object-to-camera transform) as T_cam_object.
Eigen::Isometry3d poseFromRvecTvec(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Mat R;
  cv::Rodrigues(rvec, R);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int r = 0; r < 3; ++r) {
    for (int col = 0; col < 3; ++col) T.linear()(r, col) = R.at<double>(r, col);
    T.translation()(r) = tvec.at<double>(r);
  }
  return T;
}

double threadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}
}  // namespace

bool Tracker::initializeOrDefer(const ImageRGB8& rgb, const ImageF& depth, TrackResult* result) {
  bool track_now = state_ != TrackingState::NotInitialized;
  if (state_ == TrackingState::NotInitialized) {
    if (calib_->readout_seconds > 0 && !rs_init_) {
      // Rolling shutter: the first keyframe's keypoints need the camera's motion during that frame, which
      // only the next frame tells. Keep this frame; the next call estimates the step, compensates this
      // frame, initialises from it and tracks the new frame against it.
      rs_init_ = std::make_unique<PendingInit>(PendingInit{cur_, rgb, depth, cur_dense_});
    } else if (rs_init_) {
      std::unique_ptr<PendingInit> p = std::move(rs_init_);
      Frame next = std::move(cur_);
      const std::shared_ptr<const DepthImageModel> next_dense = cur_dense_;
      CameraTwist step;  // the same constant velocity holds over both frames
      if (estimateInitialMotion(p->frame, next, &step)) {
        p->frame.compensateRollingShutter(step);
        next.compensateRollingShutter(step);
      }
      if (initializeFromPending(std::move(*p))) {
        result->new_keyframe = true;
        last_ = cur_;
        track_now = true;
      }
      cur_ = std::move(next);
      cur_dense_ = next_dense;
      // The kept frame could not initialise: this one is kept instead (it waits for the next).
      if (!track_now) rs_init_ = std::make_unique<PendingInit>(PendingInit{cur_, rgb, depth, cur_dense_});
    } else {
      initialize(rgb, depth);
      if (state_ == TrackingState::Ok) result->new_keyframe = true;
    }
  }
  return track_now;
}

bool Tracker::trackAgainstMap(bool* from_relocalisation) {
  bool ok = false;
  *from_relocalisation = false;
  if (state_ == TrackingState::Ok) {
    updateLastFrame();
    if (!velocity_valid_ || cur_.id < last_reloc_frame_id_ + 2) {
      ok = trackReferenceKeyFrame();
    } else {
      ok = trackWithMotionModel();
      if (!ok) ok = trackReferenceKeyFrame();
    }
  } else {
    ok = relocalize();
    *from_relocalisation = ok;
  }
  if (ok) {
    cur_.ref_kf = ref_kf_;
    ok = trackLocalMap();
  }
  return ok;
}

bool Tracker::decideKeyframe(const ImageRGB8& rgb, const ImageF& depth) {
  velocity_ = cur_.T_cam_world * last_.T_cam_world.inverse();
  velocity_dt_ = cur_.timestamp - last_.timestamp;
  velocity_valid_ = true;
  // Temporary visual-odometry points are dropped again.
  for (size_t i = 0; i < cur_.size(); ++i)
    if (cur_.map_points[i] && cur_.map_points[i]->numObs() < 1) {
      cur_.map_points[i] = nullptr;
      cur_.outlier[i] = false;
    }
  temp_points_.clear();
  bool created = false;
  if (needNewKeyFrame()) {
    createNewKeyFrame(rgb, depth);
    created = true;
  }
  for (size_t i = 0; i < cur_.size(); ++i)
    if (cur_.map_points[i] && cur_.outlier[i]) cur_.map_points[i] = nullptr;
  return created;
}

bool Tracker::markLost() {
  velocity_valid_ = false;
  for (auto& mp : cur_.map_points) mp = nullptr;
  temp_points_.clear();
  if (static_cast<int>(map_.numKeyFrames()) <= options_.reset_if_lost_below_keyframes) return true;
  state_ = TrackingState::Lost;
  return false;
}

ExtractedFeatures extractFeatures(const OrbExtractor& extractor, const ImageRGB8& rgb) {
  const auto t0 = std::chrono::steady_clock::now();
  ExtractedFeatures f;
  f.width = rgb.width();
  f.height = rgb.height();
  cv::Mat gray;
  cv::cvtColor(cv::Mat(rgb.height(), rgb.width(), CV_8UC3, const_cast<uint8_t*>(rgb.data())), gray, cv::COLOR_RGB2GRAY);
  extractor.extract(gray, &f.keys, &f.descriptors);
  f.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return f;
}

ExtractedFeatures Tracker::extractFeatures(const ImageRGB8& rgb) const { return orb::extractFeatures(extractor_, rgb); }

TrackResult Tracker::track(const ImageRGB8& rgb, const ImageF& depth, double timestamp) {
  return trackFrame(rgb, depth, timestamp, nullptr);
}

TrackResult Tracker::track(const ImageRGB8& rgb, const ImageF& depth, double timestamp, ExtractedFeatures features) {
  if (features.width != rgb.width() || features.height != rgb.height())
    throwInputError("Tracker::track(t=" + std::to_string(timestamp) + ")", "extracted features' image size",
                    std::to_string(features.width) + "x" + std::to_string(features.height),
                    "must be the rgb image's " + std::to_string(rgb.width()) + "x" + std::to_string(rgb.height()));
  return trackFrame(rgb, depth, timestamp, &features);
}

TrackResult Tracker::trackFrame(const ImageRGB8& rgb, const ImageF& depth, double timestamp,
                                ExtractedFeatures* features) {
  const auto t0 = std::chrono::steady_clock::now();
  const double cpu0 = threadCpuSeconds();
  const std::string where = "Tracker::track(t=" + std::to_string(timestamp) + ")";
  if (shut_down_) throwInputError(where, "track() called after shutdown()");
  if (rgb.channels() != 3 || rgb.width() != settings_.camera.width || rgb.height() != settings_.camera.height)
    throwInputError(where, "rgb size", std::to_string(rgb.width()) + "x" + std::to_string(rgb.height()) + "x" +
                                            std::to_string(rgb.channels()),
                    "must be " + std::to_string(settings_.camera.width) + "x" + std::to_string(settings_.camera.height) +
                        "x3 (Camera.width/height)");
  if (depth.channels() != 1 || depth.width() != rgb.width() || depth.height() != rgb.height())
    throwInputError(where, "depth size", std::to_string(depth.width()) + "x" + std::to_string(depth.height()),
                    "must match the rgb image, 1 channel");
  if (!std::isfinite(timestamp) || timestamp <= last_timestamp_)
    throwInputError(where, "timestamp", timestamp, "must be finite and increase");
  last_timestamp_ = timestamp;

  cv::Mat depth_mat(depth.height(), depth.width(), CV_32F, const_cast<float*>(depth.data()));
  // Rolling shutter: the camera's motion during this frame is taken from the motion model (the last step's
  // velocity); without one (start, after a loss or relocalisation) the frame is treated as global-shutter.
  CameraTwist motion;
  const bool rs = calib_->readout_seconds > 0 && velocity_valid_ && velocity_dt_ > 0;
  if (rs) motion = twistFromStep(velocity_, velocity_dt_);
  ExtractedFeatures own;
  if (!features) {
    own = extractFeatures(rgb);
    features = &own;
  }
  cur_ = Frame(frame_counter_++, timestamp, std::move(features->keys), std::move(features->descriptors), depth_mat,
               calib_, rs ? &motion : nullptr);
  if (options_.dense.weight > 0) {
    if (!dense_rays_) dense_rays_ = std::make_shared<const RayTable>(settings_.camera);
    cur_dense_ = std::make_shared<const DepthImageModel>(dense_rays_, depth_mat, options_.dense);
  }
  const auto t1 = std::chrono::steady_clock::now();

  TrackResult result;
  result.extract_seconds = std::chrono::duration<double>(t1 - t0).count();
  bool reset_needed = false;
  {
    std::unique_lock<std::mutex> lock(map_.mutex);
    result.wait_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
    const bool track_now = initializeOrDefer(rgb, depth, &result);
    if (track_now) {
      bool from_relocalisation = false;
      const auto tm = std::chrono::steady_clock::now();
      const bool tracked = trackAgainstMap(&from_relocalisation);
      const auto tk = std::chrono::steady_clock::now();
      result.track_map_seconds = std::chrono::duration<double>(tk - tm).count();
      if (tracked) {
        state_ = TrackingState::Ok;
        result.relocalized = from_relocalisation;
        result.new_keyframe = decideKeyframe(rgb, depth) || result.new_keyframe;
        result.keyframe_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - tk).count();
      } else {
        reset_needed = markLost();
      }
    }
    if (!cur_.ref_kf) cur_.ref_kf = ref_kf_;
    result.state = reset_needed ? TrackingState::Lost : state_;
    result.T_cam_world = cur_.T_cam_world;
    result.inliers = matches_inliers_;
    {
      std::lock_guard<std::mutex> rl(records_mutex_);
      FrameRecord rec{timestamp, nullptr, Eigen::Isometry3d::Identity(), map_epoch_};
      if (state_ == TrackingState::Ok && !reset_needed && cur_.ref_kf) {
        rec.ref = cur_.ref_kf;
        rec.T_cam_ref = cur_.T_cam_world * cur_.ref_kf->T_world_cam();
      }
      records_.push_back(rec);
    }
    last_tracked_ = state_ == TrackingState::Ok && !reset_needed;
    last_ = cur_;
    last_big_change_ = map_.big_change.load();
  }
  if (reset_needed) {
    resetMap();
    result.map_reset = true;
  }
  if (options_.deterministic || !options_.local_mapping_thread) local_mapper_->processAll();
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  result.cpu_seconds = threadCpuSeconds() - cpu0;
  {
    std::lock_guard<std::mutex> rl(records_mutex_);
    times_.push_back(result.seconds);
  }
  return result;
}

bool Tracker::initializeFromPending(PendingInit&& p) {
  cur_ = std::move(p.frame);
  cur_dense_ = std::move(p.dense);
  initialize(p.rgb, p.depth);
  if (state_ != TrackingState::Ok) return false;
  std::lock_guard<std::mutex> rl(records_mutex_);
  for (FrameRecord& r : records_)  // the kept frame's record ("not initialised" so far): now the first keyframe
    if (r.timestamp == cur_.timestamp) r = FrameRecord{r.timestamp, cur_.ref_kf, Eigen::Isometry3d::Identity(), map_epoch_};
  return true;
}

int Tracker::minInitFeatures() const {
  // ORB-SLAM3's 500 keypoints are for 640x480 Kinect frames; a smaller image has proportionally fewer
  // corners for FAST to find (160x120 frames never reached 500 and so never initialised). Scaled down by
  // the pixel area, never up (Replica's 1200x680 keeps 500), and never below a floor at which a pose
  // from the keypoints with depth is still well constrained.
  constexpr double kReferencePixels = 640.0 * 480.0;
  constexpr int kFloor = 50;
  const double area = static_cast<double>(settings_.camera.width) * settings_.camera.height;
  const int scaled = static_cast<int>(std::lround(options_.min_init_features * std::min(1.0, area / kReferencePixels)));
  return std::min(options_.min_init_features, std::max(kFloor, scaled));
}

void Tracker::initialize(const ImageRGB8& rgb, const ImageF& depth) {
  const Features& f = *cur_.feat;
  int with_depth = 0;
  for (float d : f.depth) with_depth += d > 0;
  const int needed = minInitFeatures();
  if (static_cast<int>(f.size()) < needed || with_depth < needed / 2) return;
  cur_.T_cam_world = Eigen::Isometry3d::Identity();
  KeyFrame* kf = map_.createKeyFrame(cur_);
  for (size_t i = 0; i < f.size(); ++i)
    if (f.depth[i] > 0) cur_.map_points[i] = createPointFromDepth(kf, i, rgb);
  local_mapper_->insert({kf, rgb, depth});
  last_kf_ = ref_kf_ = kf;
  ref_dense_ = cur_dense_;
  cur_.ref_kf = kf;
  last_kf_frame_id_ = cur_.id;
  local_kfs_ = {kf};
  local_mps_ = map_.mapPoints();
  state_ = TrackingState::Ok;
  velocity_valid_ = false;
}

void Tracker::updateLastFrame() {
  // Re-anchor the last frame on its reference keyframe (which local BA / loop closing may have moved).
  if (last_.ref_kf) {
    std::lock_guard<std::mutex> rl(records_mutex_);
    if (!records_.empty() && records_.back().ref) {
      last_.T_cam_world = recordPose(records_.back());
    }
  }
  // ORB-SLAM3 RGB-D: if the last frame is not a keyframe, give its closest unmatched keypoints
  // temporary points from depth so that the motion-model search has enough correspondences.
  if (last_kf_ && last_kf_->frame_id == last_.id) return;
  const Features& f = *last_.feat;
  std::vector<std::pair<float, size_t>> by_depth;
  for (size_t i = 0; i < f.size(); ++i)
    if (f.depth[i] > 0) by_depth.emplace_back(f.depth[i], i);
  std::sort(by_depth.begin(), by_depth.end());
  const Eigen::Isometry3d T_wc = last_.T_cam_world.inverse();
  int n_points = 0;
  for (auto& [d, i] : by_depth) {
    MapPoint* mp = last_.map_points[i];
    if (!mp || mp->numObs() < 1) {
      auto tmp = std::make_unique<MapPoint>(UINT64_MAX, T_wc * f.unproject(i), nullptr, nullptr);
      tmp->setDescriptor(f.descriptors.row(static_cast<int>(i)));
      last_.map_points[i] = tmp.get();
      last_.outlier[i] = false;
      temp_points_.push_back(std::move(tmp));
    }
    ++n_points;
    if (static_cast<double>(d) > calib_->th_depth && n_points > options_.max_points_new_keyframe) break;
  }
}

bool Tracker::trackReferenceKeyFrame() {
  KeyFrame* ref = ref_kf_;
  std::vector<bool> mask(ref->feat->size());
  for (size_t i = 0; i < mask.size(); ++i) mask[i] = ref->mapPoint(i) && !ref->mapPoint(i)->isBad();
  // ORB-SLAM uses 0.7 for its BoW search here; ours is exhaustive, so the same ratio applies.
  auto matches = matcher_.matchBruteForce(*ref->feat, *cur_.feat, mask, {}, 0.7f);
  if (matches.size() < 15) return false;
  std::fill(cur_.map_points.begin(), cur_.map_points.end(), nullptr);
  for (auto& [i, j] : matches) cur_.map_points[j] = ref->mapPoint(i);
  cur_.T_cam_world = last_.T_cam_world;
  optimizePose(cur_, options_.optimizer);
  return discardOutliersAndCountMapMatches() >= 10;
}

int Tracker::discardOutliersAndCountMapMatches() {
  // After a pose optimisation: drop the matches it flagged as outliers (so the local-map search may
  // re-find them) and count the inliers that are real map points.
  int n_map = 0;
  for (size_t i = 0; i < cur_.size(); ++i) {
    MapPoint* mp = cur_.map_points[i];
    if (!mp) continue;
    if (cur_.outlier[i]) {
      cur_.map_points[i] = nullptr;
      cur_.outlier[i] = false;
      mp->track_in_view = false;
      mp->last_frame_seen = cur_.id;
    } else if (mp->numObs() > 0) {
      ++n_map;
    }
  }
  return n_map;
}

bool Tracker::trackWithMotionModel() {
  cur_.T_cam_world = velocity_ * last_.T_cam_world;
  std::fill(cur_.map_points.begin(), cur_.map_points.end(), nullptr);
  // RGB-D is not ORB-SLAM's "stereo" sensor, so its window is 15 px (7 for stereo).
  constexpr float kTh = 15;
  int n = matcher_.searchByProjection(cur_, last_, kTh);
  if (n < 20) {
    std::fill(cur_.map_points.begin(), cur_.map_points.end(), nullptr);
    n = matcher_.searchByProjection(cur_, last_, 2 * kTh);
  }
  if (n < 20) return false;
  optimizePose(cur_, options_.optimizer);
  return discardOutliersAndCountMapMatches() >= 10;
}

void Tracker::updateLocalMap() {
  // Keyframes that see the frame's points, plus their neighbours (ORB-SLAM's UpdateLocalKeyFrames).
  std::map<KeyFrame*, int, IdLess<KeyFrame>> counter;
  for (size_t i = 0; i < cur_.size(); ++i) {
    MapPoint* mp = cur_.map_points[i];
    if (!mp) continue;
    if (mp->isBad()) {
      cur_.map_points[i] = nullptr;
      continue;
    }
    for (auto& [kf, idx] : mp->observations()) counter[kf]++;
  }
  if (counter.empty()) return;
  local_kfs_.clear();
  KeyFrame* kf_max = nullptr;
  int max = 0;
  for (auto& [kf, n] : counter) {
    if (kf->isBad()) continue;
    if (n > max) {
      max = n;
      kf_max = kf;
    }
    local_kfs_.push_back(kf);
    kf->track_ref_for_frame = cur_.id;
  }
  constexpr size_t kMaxLocalKeyFrames = 80;  // ORB-SLAM's bound on the local window
  const size_t n_direct = local_kfs_.size();
  for (size_t k = 0; k < n_direct && local_kfs_.size() < kMaxLocalKeyFrames; ++k) {
    KeyFrame* kf = local_kfs_[k];
    for (KeyFrame* n : kf->bestCovisibles(10)) {
      if (!n->isBad() && n->track_ref_for_frame != cur_.id) {
        n->track_ref_for_frame = cur_.id;
        local_kfs_.push_back(n);
        break;
      }
    }
    for (KeyFrame* ch : kf->children()) {
      if (!ch->isBad() && ch->track_ref_for_frame != cur_.id) {
        ch->track_ref_for_frame = cur_.id;
        local_kfs_.push_back(ch);
        break;
      }
    }
    KeyFrame* p = kf->parent();
    if (p && !p->isBad() && p->track_ref_for_frame != cur_.id) {
      p->track_ref_for_frame = cur_.id;
      local_kfs_.push_back(p);
    }
  }
  if (kf_max) {
    ref_kf_ = kf_max;
    cur_.ref_kf = kf_max;
  }
  local_mps_.clear();
  for (KeyFrame* kf : local_kfs_)
    for (MapPoint* mp : kf->mapPoints()) {
      if (!mp || mp->isBad() || mp->track_ref_for_frame == cur_.id) continue;
      mp->track_ref_for_frame = cur_.id;
      local_mps_.push_back(mp);
    }
}

void Tracker::searchLocalPoints() {
  for (size_t i = 0; i < cur_.size(); ++i) {
    MapPoint* mp = cur_.map_points[i];
    if (!mp) continue;
    if (mp->isBad()) {
      cur_.map_points[i] = nullptr;
      continue;
    }
    mp->increaseVisible();
    mp->last_frame_seen = cur_.id;
    mp->track_in_view = false;
  }
  int n_to_match = 0;
  for (MapPoint* mp : local_mps_) {
    if (mp->last_frame_seen == cur_.id || mp->isBad()) continue;
    // Viewing angle within 60 degrees of the mean viewing direction (cos 0.5).
    if (cur_.isInFrustum(mp, 0.5f)) {
      mp->increaseVisible();
      ++n_to_match;
    }
  }
  if (n_to_match == 0) return;
  // RGB-D window 3 px (5 just after a relocalisation).
  const float th = (cur_.id < last_reloc_frame_id_ + 2) ? 5.0f : 3.0f;
  matcher_.searchByProjection(cur_, local_mps_, th);
}

bool Tracker::trackLocalMap() {
  updateLocalMap();
  searchLocalPoints();
  if (calib_->readout_seconds > 0 && last_tracked_ && cur_.timestamp > last_.timestamp) {
    // Rolling shutter, second pass: the keypoints were compensated with the last step's velocity (a frame
    // late); re-compensate them with this frame's own step from the last frame, then the final solve below.
    optimizePose(cur_, options_.optimizer);
    cur_.compensateRollingShutter(twistFromStep(cur_.T_cam_world * last_.T_cam_world.inverse(),
                                                cur_.timestamp - last_.timestamp));
  }
  if (options_.dense.weight > 0 && cur_dense_ && ref_dense_ && last_kf_ && !last_kf_->isBad()) {
    // Dense depth alignment against the last keyframe's depth, jointly with the features.
    DenseDepthTerm dense(ref_dense_, last_kf_->T_cam_world(), *cur_dense_, options_.dense);
    optimizePose(cur_, options_.optimizer, &dense);
  } else {
    optimizePose(cur_, options_.optimizer);
  }
  matches_inliers_ = 0;
  const Features& f = *cur_.feat;
  double chi2_sum = 0;
  size_t n_chi2 = 0;
  for (size_t i = 0; i < cur_.size(); ++i) {
    MapPoint* mp = cur_.map_points[i];
    if (!mp) continue;
    if (!cur_.outlier[i]) {
      const Eigen::Vector3d Pc = cur_.T_cam_world * mp->pos();
      if (Pc.z() > 0) {
        const double du = calib_->fx() * Pc.x() / Pc.z() + calib_->cx() - static_cast<double>(f.keys_un[i].pt.x);
        const double dv = calib_->fy() * Pc.y() / Pc.z() + calib_->cy() - static_cast<double>(f.keys_un[i].pt.y);
        chi2_sum += (du * du + dv * dv) * static_cast<double>(calib_->inv_level_sigma2[static_cast<size_t>(f.keys_un[i].octave)]);
        ++n_chi2;
      }
      mp->increaseFound();
      if (mp->numObs() > 0) ++matches_inliers_;
    } else {
      cur_.map_points[i] = nullptr;  // RGB-D: outliers are dropped right away
    }
  }
  {
    std::lock_guard<std::mutex> sl(stats_mutex_);
    stats_.track_chi2_sum += chi2_sum;
    stats_.track_inliers += n_chi2;
  }
  if (cur_.id < last_reloc_frame_id_ + static_cast<uint64_t>(settings_.fps) && last_reloc_frame_id_ > 0 &&
      matches_inliers_ < options_.min_reloc_inliers)
    return false;
  return matches_inliers_ >= options_.min_tracking_inliers;
}

bool Tracker::needNewKeyFrame() {
  const size_t n_kfs = map_.numKeyFrames();
  const uint64_t max_frames = static_cast<uint64_t>(settings_.fps);
  if (cur_.id < last_reloc_frame_id_ + max_frames && n_kfs > max_frames && last_reloc_frame_id_ > 0) return false;
  const int min_obs = n_kfs <= 2 ? 2 : 3;
  const int n_ref_matches = ref_kf_ ? ref_kf_->trackedMapPoints(min_obs) : 0;
  const bool lm_idle = local_mapper_->idle() && local_mapper_->queueSize() == 0;
  // Close points: tracked vs. not tracked (depth below ThDepth).
  int n_tracked_close = 0, n_non_tracked_close = 0;
  const Features& f = *cur_.feat;
  for (size_t i = 0; i < f.size(); ++i) {
    if (f.depth[i] > 0 && static_cast<double>(f.depth[i]) < calib_->th_depth) {
      if (cur_.map_points[i] && !cur_.outlier[i]) ++n_tracked_close;
      else ++n_non_tracked_close;
    }
  }
  const bool need_close = n_tracked_close < 100 && n_non_tracked_close > 70;
  const float th_ref_ratio = n_kfs < 2 ? 0.4f : 0.75f;
  const bool c1a = cur_.id >= last_kf_frame_id_ + max_frames;
  const bool c1b = cur_.id >= last_kf_frame_id_ && lm_idle;  // min frames = 0
  const bool c1c = matches_inliers_ < n_ref_matches * 0.25 || need_close;
  // Overlap with the reference keyframe over all of its map points (each has a metric depth
  // observation from its creation): see TrackerOptions::keyframe_min_overlap.
  const int n_ref_points = ref_kf_ ? ref_kf_->trackedMapPoints(0) : 0;
  const bool low_overlap = n_kfs >= 2 && matches_inliers_ < options_.keyframe_min_overlap * n_ref_points;
  const bool c2 = (matches_inliers_ < n_ref_matches * th_ref_ratio || need_close || low_overlap) && matches_inliers_ > 15;
  if ((c1a || c1b || c1c) && c2) {
    if (lm_idle) return true;
    local_mapper_->interruptBA();
    return local_mapper_->queueSize() < 3;
  }
  return false;
}

MapPoint* Tracker::createPointFromDepth(KeyFrame* kf, size_t i, const ImageRGB8& rgb) {
  const Features& f = *kf->feat;
  MapPoint* mp = map_.createMapPoint(kf->T_world_cam() * f.unproject(i), kf);
  mp->addObservation(kf, i);
  kf->addMapPoint(mp, i);
  mp->computeDistinctiveDescriptor();
  mp->updateNormalAndDepth();
  const int x = std::clamp(static_cast<int>(std::lround(f.keys[i].pt.x)), 0, rgb.width() - 1);
  const int y = std::clamp(static_cast<int>(std::lround(f.keys[i].pt.y)), 0, rgb.height() - 1);
  mp->color = Eigen::Vector3f(rgb.at(x, y, 0), rgb.at(x, y, 1), rgb.at(x, y, 2)) / 255.0f;
  mp->depth_in_first_kf = f.depth[i];
  return mp;
}

void Tracker::createNewKeyFrame(const ImageRGB8& rgb, const ImageF& depth) {
  KeyFrame* kf = map_.createKeyFrame(cur_);
  ref_kf_ = kf;
  cur_.ref_kf = kf;
  const Features& f = *cur_.feat;
  std::vector<std::pair<float, size_t>> by_depth;
  for (size_t i = 0; i < f.size(); ++i)
    if (f.depth[i] > 0) by_depth.emplace_back(f.depth[i], i);
  std::sort(by_depth.begin(), by_depth.end());
  int n_points = 0;
  for (auto& [d, i] : by_depth) {
    MapPoint* mp = cur_.map_points[i];
    if (!mp || mp->numObs() < 1 || cur_.outlier[i]) {
      cur_.map_points[i] = createPointFromDepth(kf, i, rgb);
      cur_.outlier[i] = false;
    }
    ++n_points;
    // All points closer than ThDepth, and at least max_points_new_keyframe of the closest.
    if (static_cast<double>(d) > calib_->th_depth && n_points > options_.max_points_new_keyframe) break;
  }
  // Points that were only matched keep their slot; local mapping adds their observations.
  for (size_t i = 0; i < f.size(); ++i) kf->addMapPoint(cur_.outlier[i] ? nullptr : cur_.map_points[i], i);
  local_mapper_->insert({kf, rgb, depth});
  last_kf_ = kf;
  ref_dense_ = cur_dense_;
  last_kf_frame_id_ = cur_.id;
}

bool Tracker::estimateInitialMotion(const Frame& first, const Frame& second, CameraTwist* motion) const {
  // Features of `first` with depth, matched by descriptor to `second`; PnP RANSAC gives T_second_first.
  const Features& a = *first.feat;
  const Features& b = *second.feat;
  std::vector<bool> mask(a.size());
  for (size_t i = 0; i < a.size(); ++i) mask[i] = a.depth[i] > 0;
  const auto matches = matcher_.matchBruteForce(a, b, mask, {}, 0.75f);
  if (matches.size() < 30 || !(second.timestamp > first.timestamp)) return false;
  std::vector<cv::Point3f> obj;
  std::vector<cv::Point2f> img;
  for (auto& [i, j] : matches) {
    const Eigen::Vector3d P = a.unproject(i);
    obj.emplace_back(static_cast<float>(P.x()), static_cast<float>(P.y()), static_cast<float>(P.z()));
    img.push_back(b.keys_un[j].pt);
  }
  const FrameCalibration& c = *calib_;
  cv::Mat K = (cv::Mat_<double>(3, 3) << c.fx(), 0, c.cx(), 0, c.fy(), c.cy(), 0, 0, 1);
  cv::Mat rvec, tvec;
  std::vector<int> inliers;
  // OpenCV's RANSAC seeds its own RNG with a constant: deterministic.
  if (!cv::solvePnPRansac(obj, img, K, cv::noArray(), rvec, tvec, false, 200, 2.0f, 0.99, inliers, cv::SOLVEPNP_EPNP) ||
      inliers.size() < 20)
    return false;
  *motion = twistFromStep(poseFromRvecTvec(rvec, tvec), second.timestamp - first.timestamp);
  return true;
}

bool Tracker::relocalize() {
  KeyFrameDatabase& db = local_mapper_->database();
  if (!db.trained()) return false;
  const BowVector bow = db.vocabulary().transform(cur_.feat->descriptors);
  // Query ids for frames live above every keyframe id (the scratch field is shared).
  auto candidates = db.detectRelocalizationCandidates(bow, (1ull << 40) + cur_.id);
  const FrameCalibration& c = *calib_;
  cv::Mat K = (cv::Mat_<double>(3, 3) << c.fx(), 0, c.cx(), 0, c.fy(), c.cy(), 0, 0, 1);
  for (KeyFrame* kf : candidates) {
    if (kf->isBad()) continue;
    std::vector<bool> mask(kf->feat->size());
    for (size_t i = 0; i < mask.size(); ++i) mask[i] = kf->mapPoint(i) && !kf->mapPoint(i)->isBad();
    auto matches = matcher_.matchBruteForce(*kf->feat, *cur_.feat, mask, {}, 0.75f);
    if (matches.size() < 15) continue;
    std::vector<cv::Point3f> obj;
    std::vector<cv::Point2f> img;
    for (auto& [i, j] : matches) {
      const Eigen::Vector3d P = kf->mapPoint(i)->pos();
      obj.emplace_back(static_cast<float>(P.x()), static_cast<float>(P.y()), static_cast<float>(P.z()));
      img.push_back(cur_.feat->keys_un[j].pt);
    }
    cv::Mat rvec, tvec;
    std::vector<int> inliers;
    // OpenCV's RANSAC seeds its own RNG with a constant, so this is deterministic.
    if (!cv::solvePnPRansac(obj, img, K, cv::noArray(), rvec, tvec, false, 300, 4.0f, 0.99, inliers,
                            cv::SOLVEPNP_EPNP) ||
        inliers.size() < 10)
      continue;
    cur_.T_cam_world = poseFromRvecTvec(rvec, tvec);
    std::fill(cur_.map_points.begin(), cur_.map_points.end(), nullptr);
    for (int k : inliers) cur_.map_points[matches[static_cast<size_t>(k)].second] = kf->mapPoint(matches[static_cast<size_t>(k)].first);
    int n_good = optimizePose(cur_, options_.optimizer);
    if (n_good < 10) continue;
    for (size_t i = 0; i < cur_.size(); ++i)
      if (cur_.outlier[i]) cur_.map_points[i] = nullptr;
    if (n_good < options_.min_reloc_inliers) {
      std::set<MapPoint*, IdLess<MapPoint>> found;
      for (MapPoint* mp : cur_.map_points)
        if (mp) found.insert(mp);
      const int extra = matcher_.searchByProjection(cur_, kf, found, 10, 100);
      if (extra + n_good >= options_.min_reloc_inliers) {
        n_good = optimizePose(cur_, options_.optimizer);
        for (size_t i = 0; i < cur_.size(); ++i)
          if (cur_.outlier[i]) cur_.map_points[i] = nullptr;
      }
    }
    if (n_good >= options_.min_reloc_inliers) {
      last_reloc_frame_id_ = cur_.id;
      ref_kf_ = kf;
      std::lock_guard<std::mutex> sl(stats_mutex_);
      stats_.relocalisations++;
      return true;
    }
  }
  return false;
}

void Tracker::resetMap() {
  local_mapper_->reset();
  {
    std::lock_guard<std::mutex> lock(map_.mutex);
    {
      // The old map's poses are resolved now, while its keyframes still exist, and kept (Atlas-style).
      std::lock_guard<std::mutex> rl(records_mutex_);
      MapSegment old;
      old.map_index = archived_maps_.size();
      old.camera = cameraTrajectoryLocked();
      old.keyframes = keyFrameTrajectoryLocked();
      archived_maps_.push_back(std::move(old));
    }
    map_.clear();
    map_.big_change++;
    state_ = TrackingState::NotInitialized;
    ref_kf_ = last_kf_ = nullptr;
    ref_dense_.reset();
    cur_.ref_kf = last_.ref_kf = nullptr;
    std::fill(last_.map_points.begin(), last_.map_points.end(), nullptr);
    local_kfs_.clear();
    local_mps_.clear();
    velocity_valid_ = false;
    {
      std::lock_guard<std::mutex> rl(records_mutex_);
      ++map_epoch_;
    }
    std::lock_guard<std::mutex> sl(stats_mutex_);
    stats_.map_resets++;
  }
  // After the old map's last publications (local mapping publishes under its process mutex, which reset()
  // waited for) and before the new map's first keyframe; outside the map mutex, like every publication.
  if (listener_) listener_->onMapReset();
}

void Tracker::publishKeyFrame(KeyFrame* kf, const ImageRGB8& rgb, const ImageF& depth) {
  if (!listener_) return;
  KeyframeMessage msg;
  {
    std::lock_guard<std::mutex> lock(map_.mutex);
    if (kf->isBad()) return;
    msg.id = kf->id;
    msg.timestamp = kf->timestamp;
    msg.T_cam_world = kf->T_cam_world();
    for (MapPoint* mp : kf->mapPoints()) {
      if (!mp || mp->isBad() || mp->first_kf_id != kf->id || mp->refKeyFrame() == nullptr) continue;
      MapPointSeed s;
      s.id = mp->id;
      s.point_in_world = mp->pos();
      s.color = mp->color;
      s.depth_in_keyframe = mp->depth_in_first_kf;
      msg.new_points.push_back(s);
    }
    msg.keypoints = mapperKeypoints(*kf->feat);
  }
  if (options_.publish_images) {
    // The same undistortion as the mapping-only feeder's (core/rgbd.h), with the mask of its border.
    msg.rgb = rgb;
    msg.depth = depth;
    msg.intrinsics = undistortRgbd(settings_.camera, msg.rgb, msg.depth, &msg.undistortion_mask);
  } else {
    msg.intrinsics = settings_.camera;
    msg.intrinsics.dist = {0, 0, 0, 0, 0};
  }
  listener_->onNewKeyframe(std::move(msg));
}

void Tracker::publishPoses(const std::vector<KeyFrame*>& kfs, bool loop) {
  if (!listener_ || kfs.empty()) return;
  KeyframePoseUpdate u;
  u.loop_closure = loop;
  for (KeyFrame* kf : kfs)
    if (!kf->isBad()) u.T_cam_world.emplace_back(kf->id, kf->T_cam_world());
  listener_->onKeyframePosesChanged(std::move(u));
}

Eigen::Isometry3d Tracker::recordPose(const FrameRecord& r) const {
  // A frame is stored relative to its reference keyframe; a culled reference hands it on to its parent.
  KeyFrame* ref = r.ref;
  Eigen::Isometry3d T = r.T_cam_ref;
  while (ref->isBad() && ref->parent()) {
    T = T * ref->T_cam_parent;
    ref = ref->parent();
  }
  return T * ref->T_cam_world();
}

std::vector<Eigen::Vector2f> Tracker::mapperKeypoints(const Features& f) {
  std::vector<Eigen::Vector2f> out;
  out.reserve(f.keys_un.size());
  for (const cv::KeyPoint& k : f.keys_un) out.emplace_back(k.pt.x, k.pt.y);
  return out;
}

std::vector<std::pair<double, Eigen::Isometry3d>> Tracker::cameraTrajectory() const {
  std::lock_guard<std::mutex> lock(map_.mutex);
  std::lock_guard<std::mutex> rl(records_mutex_);
  return cameraTrajectoryLocked();
}

std::vector<std::pair<double, Eigen::Isometry3d>> Tracker::cameraTrajectoryLocked() const {
  std::vector<std::pair<double, Eigen::Isometry3d>> out;
  for (const FrameRecord& r : records_) {
    if (!r.ref || r.map_epoch != map_epoch_) continue;
    out.emplace_back(r.timestamp, recordPose(r).inverse());
  }
  return out;
}

std::vector<std::pair<double, Eigen::Isometry3d>> Tracker::keyFrameTrajectory() const {
  std::lock_guard<std::mutex> lock(map_.mutex);
  return keyFrameTrajectoryLocked();
}

std::vector<std::pair<double, Eigen::Isometry3d>> Tracker::keyFrameTrajectoryLocked() const {
  std::vector<std::pair<double, Eigen::Isometry3d>> out;
  for (KeyFrame* kf : map_.keyFrames()) out.emplace_back(kf->timestamp, kf->T_world_cam());
  return out;
}

std::optional<KeyframeMessage> Tracker::lastFrameForMapping(const ImageRGB8& rgb, const ImageF& depth) const {
  std::lock_guard<std::mutex> lock(map_.mutex);
  std::lock_guard<std::mutex> rl(records_mutex_);
  if (records_.empty() || !records_.back().ref || records_.back().map_epoch != map_epoch_ || !last_.feat) return std::nullopt;
  const FrameRecord& r = records_.back();
  KeyframeMessage msg;
  msg.id = map_.numKeyFramesCreated();
  msg.timestamp = r.timestamp;
  msg.T_cam_world = recordPose(r);
  msg.keypoints = mapperKeypoints(*last_.feat);
  msg.rgb = rgb;
  msg.depth = depth;
  msg.intrinsics = undistortRgbd(settings_.camera, msg.rgb, msg.depth, &msg.undistortion_mask);
  return msg;
}

std::vector<MapSegment> Tracker::mapSegments() const {
  std::lock_guard<std::mutex> lock(map_.mutex);
  std::lock_guard<std::mutex> rl(records_mutex_);
  std::vector<MapSegment> out = archived_maps_;
  MapSegment current;
  current.map_index = archived_maps_.size();
  current.camera = cameraTrajectoryLocked();
  current.keyframes = keyFrameTrajectoryLocked();
  out.push_back(std::move(current));
  return out;
}

namespace {
void writeTUM(const std::string& path, const std::vector<std::pair<double, Eigen::Isometry3d>>& poses) {
  Trajectory t;
  t.reserve(poses.size());
  for (const auto& [ts, T] : poses) t.push_back({ts, T});
  writeTumTrajectory(path, t, TumWriteStyle::kOrbSlam3);
}
}  // namespace

void Tracker::saveCameraTrajectoryTUM(const std::string& path) const { writeTUM(path, cameraTrajectory()); }
void Tracker::saveKeyFrameTrajectoryTUM(const std::string& path) const { writeTUM(path, keyFrameTrajectory()); }

void Tracker::saveTrackingTimes(const std::string& path) const {
  std::vector<double> times;
  {
    std::lock_guard<std::mutex> rl(records_mutex_);
    times = times_;
  }
  writeFileAtomically(path, [&](std::ostream& out) {
    out << std::setprecision(9);
    for (double t : times) out << t << "\n";
  });
}

size_t Tracker::numKeyframes() const {
  std::lock_guard<std::mutex> lock(map_.mutex);
  return map_.numKeyFrames();
}

size_t Tracker::numMapPoints() const {
  std::lock_guard<std::mutex> lock(map_.mutex);
  return map_.numMapPoints();
}

std::vector<Eigen::Vector3d> Tracker::mapPointPositions() const {
  std::lock_guard<std::mutex> lock(map_.mutex);
  std::vector<Eigen::Vector3d> out;
  out.reserve(map_.numMapPoints());
  for (const MapPoint* mp : map_.mapPoints())
    if (!mp->isBad()) out.push_back(mp->pos());
  return out;
}

TrackerStats Tracker::stats() const {
  std::lock_guard<std::mutex> sl(stats_mutex_);
  return stats_;
}

}  // namespace geogs::orb
