#include "system/pacing.h"

#include <thread>

namespace geogs::system {

RealtimePacer::RealtimePacer(std::function<void(Clock::time_point)> sleep_until)
    : sleep_until_(std::move(sleep_until)) {
  if (!sleep_until_) sleep_until_ = [](Clock::time_point t) { std::this_thread::sleep_until(t); };
}

RealtimePacer::Clock::time_point RealtimePacer::waitFor(double timestamp, Clock::time_point now) {
  if (!t0_ || timestamp < last_ts_) {
    t0_ = timestamp;
    wall0_ = now;
  }
  last_ts_ = timestamp;
  const auto offset = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(timestamp - *t0_));
  const Clock::time_point due = wall0_ + offset;
  if (due > now) {
    sleep_until_(due);
  } else if (due < now) {
    ++late_frames_;
  }
  return due;
}

}  // namespace geogs::system
