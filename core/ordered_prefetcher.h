// Work ahead of a sequential consumer: produce(i) runs for the next few indices on worker threads while the
// consumer handles index i, and the results come back strictly in index order. The drivers' frame pipeline
// (read a frame, extract its ORB features) uses it so that on a many-core machine the frame rate is set by
// the tracker alone, not by the tracker plus the decoding and extraction of each frame.
#pragma once

#include <algorithm>
#include <cstdint>
#include <deque>
#include <functional>
#include <future>
#include <stdexcept>
#include <thread>
#include <utility>

namespace geogs {

/// Tasks in flight for a frame pipeline on this machine: one per 4 hardware threads, 1 to 4. Reading and
/// extracting a frame takes about twice as long as tracking it on one core, and the tracker, local mapping
/// and the mapper need their own cores; beyond 4 the queue only holds more decoded frames in memory.
inline int framePipelineDepth() {
  return std::clamp(static_cast<int>(std::thread::hardware_concurrency() / 4), 1, 4);
}

template <class T>
class OrderedPrefetcher {
 public:
  /// Produces indices [first, end) with at most `depth` (>= 1) of them in flight at once. produce must be
  /// safe to call concurrently with itself and with whatever the consumer does between next() calls.
  OrderedPrefetcher(std::function<T(int64_t)> produce, int64_t first, int64_t end, int depth)
      : produce_(std::move(produce)), next_index_(first), end_(end), depth_(depth) {
    if (depth_ < 1) throw std::invalid_argument("OrderedPrefetcher: depth must be >= 1");
    fill();
  }
  /// Waits for every task in flight (their results and errors are dropped).
  ~OrderedPrefetcher() {
    for (auto& f : in_flight_)
      if (f.valid()) f.wait();
  }
  OrderedPrefetcher(const OrderedPrefetcher&) = delete;
  OrderedPrefetcher& operator=(const OrderedPrefetcher&) = delete;

  /// True when every index has been handed out.
  bool done() const { return in_flight_.empty(); }

  /// The next index's result (waiting for it if needed); then starts the index `depth` ahead, so that
  /// `depth` tasks run while the caller works on this one. Rethrows what produce threw for that index (and
  /// starts nothing more). Must not be called when done().
  T next() {
    if (in_flight_.empty()) throw std::logic_error("OrderedPrefetcher::next() after the last index");
    std::future<T> f = std::move(in_flight_.front());
    in_flight_.pop_front();
    T result = f.get();
    fill();
    return result;
  }

 private:
  void fill() {
    while (static_cast<int>(in_flight_.size()) < depth_ && next_index_ < end_)
      in_flight_.push_back(std::async(std::launch::async, produce_, next_index_++));
  }

  std::function<T(int64_t)> produce_;
  int64_t next_index_, end_;
  int depth_;
  std::deque<std::future<T>> in_flight_;
};

}  // namespace geogs
