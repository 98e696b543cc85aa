// Local mapping (ORB-SLAM's LocalMapping for RGB-D): inserts keyframes into the covisibility graph,
// culls recent points that are rarely found, creates points by triangulation / depth with the
// covisible keyframes, fuses duplicates with the neighbours, runs local BA and culls redundant
// keyframes. Runs in its own thread, or in step with tracking (deterministic mode).
#pragma once

#include <atomic>
#include <exception>
#include <condition_variable>
#include <deque>
#include <list>
#include <mutex>
#include <thread>

#include "core/image.h"
#include "orb_slam3/loop_closing.h"
#include "orb_slam3/map.h"
#include "orb_slam3/tracking_context.h"

namespace geogs::orb {

/// A keyframe waiting for local mapping, with the images that are published with it.
struct KeyFrameJob {
  KeyFrame* kf = nullptr;
  ImageRGB8 rgb;
  ImageF depth;
};

class LocalMapper {
 public:
  LocalMapper(TrackingContext& context, bool threaded);
  ~LocalMapper();
  void insert(KeyFrameJob job);
  /// Deterministic / in-step mode: processes every queued keyframe now (and the loop closer).
  void processAll();
  bool idle() const { return idle_.load(); }
  size_t queueSize() const;
  void interruptBA() { abort_ba_ = true; }
  /// Drains the queue and joins the threads. Does not throw: an error raised in the threads is kept for
  /// rethrowThreadError().
  void finish();
  /// Rethrows the first exception raised in the local-mapping, loop-closing or global-BA thread (a
  /// keyframe listener that threw, say). The threads log it and go on with the next keyframe.
  void rethrowThreadError();
  /// Drops queued keyframes and state (map reset). Caller must NOT hold the map mutex.
  void reset();
  LoopCloser& loopCloser() { return loop_closer_; }
  KeyFrameDatabase& database() { return db_; }

 private:
  void run();
  void processJob(KeyFrameJob& job);
  void processNewKeyFrame(KeyFrame* kf);
  void mapPointCulling(KeyFrame* kf);
  void createNewMapPoints(KeyFrame* kf, const ImageRGB8& rgb);
  void searchInNeighbors(KeyFrame* kf);
  void keyFrameCulling(KeyFrame* kf);
  void loopRun();

  TrackingContext& ctx_;
  bool threaded_;
  KeyFrameDatabase db_;
  LoopCloser loop_closer_;
  std::list<MapPoint*> recent_points_;

  mutable std::mutex queue_mutex_;
  std::condition_variable queue_cv_;
  std::deque<KeyFrameJob> queue_;
  bool finish_ = false;
  std::atomic<bool> idle_{true};
  std::atomic<bool> abort_ba_{false};
  std::thread thread_;

  std::mutex loop_mutex_;
  std::condition_variable loop_cv_;
  std::deque<KeyFrame*> loop_queue_;
  bool loop_finish_ = false;
  std::thread loop_thread_;
  std::mutex process_mutex_;  ///< serialises processJob with reset()
  std::mutex error_mutex_;
  std::exception_ptr thread_error_;  ///< first exception of run() / loopRun()
  void keepThreadError(const char* thread_name);
};

}  // namespace geogs::orb
