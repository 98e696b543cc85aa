// A lock-protected multi-producer / multi-consumer FIFO with close() for clean shutdown.
// The tracker-to-mapper hand-off uses it (system/), as do tests.
#pragma once

#include <chrono>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <optional>

namespace geogs {

template <typename T>
class BlockingQueue {
 public:
  /// Appends an item; returns false (and drops it) if the queue was closed.
  bool push(T item) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (closed_) return false;
      items_.push_back(std::move(item));
    }
    cv_.notify_one();
    return true;
  }
  /// Waits until an item is available or the queue is closed and drained (then nullopt).
  std::optional<T> pop() {
    std::unique_lock<std::mutex> lock(mutex_);
    cv_.wait(lock, [&] { return closed_ || !items_.empty(); });
    return takeLocked();
  }
  /// Like pop() but gives up after `timeout` (nullopt).
  template <typename Rep, typename Period>
  std::optional<T> popFor(std::chrono::duration<Rep, Period> timeout) {
    std::unique_lock<std::mutex> lock(mutex_);
    cv_.wait_for(lock, timeout, [&] { return closed_ || !items_.empty(); });
    return takeLocked();
  }
  /// Non-blocking.
  std::optional<T> tryPop() {
    std::lock_guard<std::mutex> lock(mutex_);
    return takeLocked();
  }
  /// After close(), push() fails and pop() returns the remaining items, then nullopt.
  void close() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      closed_ = true;
    }
    cv_.notify_all();
  }
  bool closed() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return closed_;
  }
  size_t size() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return items_.size();
  }

 private:
  std::optional<T> takeLocked() {
    if (items_.empty()) return std::nullopt;
    T item = std::move(items_.front());
    items_.pop_front();
    return item;
  }
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<T> items_;
  bool closed_ = false;
};

}  // namespace geogs
