// --realtime: feeds frames at the rate they were recorded. Frame i is due at
// wall_start + (timestamp_i - timestamp_0); the driver sleeps until then. A frame that is already
// late (tracking slower than the camera) is processed at once and counted; frames are never
// skipped, so realtime runs see the same frames as offline runs.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>

namespace geogs::system {

class RealtimePacer {
 public:
  using Clock = std::chrono::steady_clock;
  /// `sleep_until` is injectable so that tests run without real sleeping.
  explicit RealtimePacer(std::function<void(Clock::time_point)> sleep_until = nullptr);

  /// Blocks until the frame with `timestamp` (seconds, sensor clock) is due. Returns the time it
  /// was due. Timestamps must not decrease; a decreasing one restarts the schedule.
  Clock::time_point waitFor(double timestamp, Clock::time_point now = Clock::now());

  int64_t lateFrames() const { return late_frames_; }

 private:
  std::function<void(Clock::time_point)> sleep_until_;
  std::optional<double> t0_;
  double last_ts_ = 0;
  Clock::time_point wall0_;
  int64_t late_frames_ = 0;
};

}  // namespace geogs::system
