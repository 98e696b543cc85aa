// What tracking shares with local mapping and loop closing, handed to LocalMapper and LoopCloser explicitly:
// the map (with its mutex, the lock every map change holds), the options, the matcher, the run's counters, and
// the publication of keyframes and pose updates to the keyframe listener. The Tracker owns every part; the two
// hold a reference to this context and nothing else of the Tracker.
#pragma once

#include <functional>
#include <mutex>
#include <vector>

#include "core/image.h"
#include "orb_slam3/map.h"
#include "orb_slam3/matcher.h"
#include "orb_slam3/tracker_options.h"

namespace geogs::orb {

struct TrackingContext {
  const TrackerOptions& options;
  Map& map;
  const Matcher& matcher;
  TrackerStats& stats;      ///< guarded by stats_mutex
  std::mutex& stats_mutex;
  /// Hands a keyframe that local mapping has inserted (with its images) to the listener; called without the map
  /// mutex.
  std::function<void(KeyFrame* kf, const ImageRGB8& rgb, const ImageF& depth)> publish_keyframe;
  /// Hands keyframes whose poses changed (local BA; a loop correction or global BA when `loop`) to the listener;
  /// the caller holds the map mutex.
  std::function<void(const std::vector<KeyFrame*>& kfs, bool loop)> publish_poses;
};

}  // namespace geogs::orb
