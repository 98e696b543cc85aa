// OrderedPrefetcher: results in index order whatever order the workers finish in, never more than `depth`
// tasks at once, a task's error handed to the consumer at that index, and no task left running at destruction.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <stdexcept>
#include <thread>
#include <vector>

#include "core/ordered_prefetcher.h"

using geogs::OrderedPrefetcher;

TEST(OrderedPrefetcher, ResultsComeInIndexOrderWithAtMostDepthInFlight) {
  std::atomic<int> running{0}, most{0};
  auto produce = [&](int64_t i) {
    const int now = ++running;
    int seen = most.load();
    while (now > seen && !most.compare_exchange_weak(seen, now)) {
    }
    // Later indices finish first: the order must come from the prefetcher, not from the timing.
    std::this_thread::sleep_for(std::chrono::milliseconds(1 + (7 - i % 8)));
    --running;
    return i * i;
  };
  for (int depth : {1, 3}) {
    most = 0;
    OrderedPrefetcher<int64_t> p(produce, 5, 29, depth);
    std::vector<int64_t> got;
    while (!p.done()) got.push_back(p.next());
    ASSERT_EQ(got.size(), 24u) << depth;
    for (size_t k = 0; k < got.size(); ++k) EXPECT_EQ(got[k], static_cast<int64_t>((k + 5) * (k + 5))) << depth;
    EXPECT_LE(most.load(), depth);
    if (depth == 3) EXPECT_GE(most.load(), 2);  // it does work ahead
    EXPECT_THROW(p.next(), std::logic_error);
  }
  EXPECT_THROW(OrderedPrefetcher<int64_t>(produce, 0, 1, 0), std::invalid_argument);
}

TEST(OrderedPrefetcher, AnErrorReachesTheConsumerAtItsIndexAndTheRestStillRuns) {
  std::atomic<int> finished{0};
  {
    OrderedPrefetcher<int> p(
        [&](int64_t i) {
          std::this_thread::sleep_for(std::chrono::milliseconds(2));
          ++finished;
          if (i == 2) throw std::runtime_error("frame 2 is corrupt");
          return static_cast<int>(i);
        },
        0, 6, 2);
    EXPECT_EQ(p.next(), 0);
    EXPECT_EQ(p.next(), 1);
    try {
      (void)p.next();
      ADD_FAILURE() << "expected the task's error";
    } catch (const std::runtime_error& e) {
      EXPECT_STREQ(e.what(), "frame 2 is corrupt");
    }
    // The consumer stops here (as the drivers do after a bad frame): the destructor waits for the task still
    // in flight (index 3), so nothing outlives the objects it uses; nothing is started after the error.
  }
  EXPECT_EQ(finished.load(), 4);
}
