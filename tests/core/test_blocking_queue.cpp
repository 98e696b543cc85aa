// The lock-protected queue between the tracker's listener and the mapper thread: every item pushed before
// close() is popped exactly once, in order per producer, by however many consumers; close() wakes waiting
// consumers and refuses later pushes. Also run under ThreadSanitizer by scripts/tsan.sh.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>
#include <vector>

#include "core/blocking_queue.h"

using geogs::BlockingQueue;

TEST(BlockingQueue, EveryItemOnceAndInProducerOrderAcrossThreads) {
  BlockingQueue<std::pair<int, int>> q;  // (producer, sequence number)
  constexpr int kProducers = 4, kConsumers = 3, kPerProducer = 5000;
  std::vector<std::thread> producers, consumers;
  std::vector<std::vector<std::pair<int, int>>> seen(kConsumers);
  for (int c = 0; c < kConsumers; ++c)
    consumers.emplace_back([&q, &seen, c] {
      while (auto item = q.pop()) seen[c].push_back(*item);
    });
  for (int p = 0; p < kProducers; ++p)
    producers.emplace_back([&q, p] {
      for (int i = 0; i < kPerProducer; ++i) ASSERT_TRUE(q.push({p, i}));
    });
  for (auto& t : producers) t.join();
  q.close();  // consumers drain what is left, then pop() returns nullopt
  for (auto& t : consumers) t.join();
  std::vector<std::vector<int>> count(kProducers, std::vector<int>(kPerProducer, 0));
  for (int c = 0; c < kConsumers; ++c) {
    std::vector<int> last(kProducers, -1);
    for (const auto& [p, i] : seen[c]) {
      ++count[p][i];
      // One consumer sees each producer's items in the order they were pushed (FIFO).
      EXPECT_GT(i, last[p]);
      last[p] = i;
    }
  }
  for (int p = 0; p < kProducers; ++p)
    for (int i = 0; i < kPerProducer; ++i) ASSERT_EQ(count[p][i], 1) << "producer " << p << " item " << i;
  EXPECT_EQ(q.size(), 0u);
}

TEST(BlockingQueue, CloseWakesWaitingConsumersAndRefusesPushes) {
  BlockingQueue<int> q;
  std::atomic<int> woke{0};
  std::vector<std::thread> waiting;
  for (int i = 0; i < 3; ++i)
    waiting.emplace_back([&] {
      if (!q.pop()) ++woke;  // blocks until close()
    });
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_EQ(woke.load(), 0);
  q.close();
  for (auto& t : waiting) t.join();
  EXPECT_EQ(woke.load(), 3);
  EXPECT_TRUE(q.closed());
  EXPECT_FALSE(q.push(7));
  EXPECT_FALSE(q.tryPop());
  // popFor gives up after its timeout when nothing comes (on an open queue).
  BlockingQueue<int> open;
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(open.popFor(std::chrono::milliseconds(30)));
  EXPECT_GE(std::chrono::steady_clock::now() - t0, std::chrono::milliseconds(29));
  ASSERT_TRUE(open.push(1));
  EXPECT_EQ(open.popFor(std::chrono::milliseconds(30)).value_or(-1), 1);
}
