// SolveQueue (server/solve_queue.h) on its own: at most `slots` admitted at once, waiters served in
// arrival order, and every bound (queue length, wait, deadline, departure) decided without a clock
// race: each case arranges its queue before it looks.

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <thread>
#include <vector>

#include "solve_queue.h"

namespace grasp::server {
namespace {

using Clock = SolveQueue::Clock;
using std::chrono::seconds;

SolveQueue::Config Config(int slots, int max_queued, Clock::duration max_wait) {
  SolveQueue::Config c;
  c.slots = slots;
  c.max_queued = max_queued;
  c.max_wait = max_wait;
  return c;
}

// Spins (bounded) until the queue holds `n` waiters.
bool AwaitWaiting(const SolveQueue& q, int n) {
  for (int i = 0; i < 100000; ++i) {
    if (q.waiting() == n) return true;
    std::this_thread::sleep_for(std::chrono::microseconds(100));
  }
  return false;
}

TEST(SolveQueue, AdmitsAtMostItsSlotsAndServesEveryWaiterInArrivalOrder) {
  SolveQueue q(Config(1, 8, seconds(60)));
  std::optional<SolveQueue::Ticket> holder(q.Acquire(std::nullopt, {}));
  ASSERT_TRUE(holder->admitted());
  EXPECT_EQ(holder->waited(), Clock::duration::zero());
  std::vector<int> order;
  std::mutex order_mutex;
  std::vector<std::thread> waiters;
  for (int i = 0; i < 6; ++i) {
    waiters.emplace_back([&, i] {
      const SolveQueue::Ticket t = q.Acquire(std::nullopt, {});
      ASSERT_TRUE(t.admitted());
      EXPECT_GT(t.waited(), Clock::duration::zero());
      const std::lock_guard<std::mutex> lock(order_mutex);
      order.push_back(i);
      EXPECT_EQ(q.busy(), 1);
    });
    ASSERT_TRUE(AwaitWaiting(q, i + 1));  // in the queue before the next arrives
  }
  EXPECT_EQ(q.busy(), 1);
  holder.reset();  // the slot frees: the six follow one another
  for (std::thread& t : waiters) t.join();
  EXPECT_EQ(order, (std::vector<int>{0, 1, 2, 3, 4, 5}));
  EXPECT_EQ(q.busy(), 0);
  EXPECT_EQ(q.waiting(), 0);
}

TEST(SolveQueue, ManyCallersNeverExceedTheSlots) {
  SolveQueue q(Config(2, 64, seconds(60)));
  std::atomic<int> inside{0}, most{0}, admitted{0};
  std::vector<std::thread> callers;
  for (int c = 0; c < 16; ++c) {
    callers.emplace_back([&] {
      for (int k = 0; k < 200; ++k) {
        const SolveQueue::Ticket t = q.Acquire(std::nullopt, {});
        if (!t.admitted()) continue;
        ++admitted;
        const int now = ++inside;
        int seen = most.load();
        while (now > seen && !most.compare_exchange_weak(seen, now)) {
        }
        std::this_thread::yield();
        --inside;
      }
    });
  }
  for (std::thread& t : callers) t.join();
  EXPECT_EQ(admitted.load(), 16 * 200);  // 16 callers never fill a queue of 64
  EXPECT_LE(most.load(), 2);
  EXPECT_EQ(q.busy(), 0);
}

TEST(SolveQueue, AFullQueueRefusesAtOnce) {
  SolveQueue q(Config(1, 1, seconds(60)));
  std::optional<SolveQueue::Ticket> holder(q.Acquire(std::nullopt, {}));
  EXPECT_FALSE(q.Full());
  std::thread waiter([&] { EXPECT_TRUE(q.Acquire(std::nullopt, {}).admitted()); });
  ASSERT_TRUE(AwaitWaiting(q, 1));
  EXPECT_TRUE(q.Full());
  const SolveQueue::Ticket refused = q.Acquire(std::nullopt, {});
  EXPECT_EQ(refused.outcome(), SolveQueue::Outcome::kQueueFull);
  EXPECT_EQ(refused.waited(), Clock::duration::zero());
  holder.reset();
  waiter.join();
}

TEST(SolveQueue, NoQueueMeansRefusedWhenEverySlotIsBusy) {
  SolveQueue q(Config(2, 0, seconds(1)));
  const SolveQueue::Ticket a = q.Acquire(std::nullopt, {}), b = q.Acquire(std::nullopt, {});
  EXPECT_TRUE(a.admitted() && b.admitted());
  EXPECT_TRUE(q.Full());
  EXPECT_EQ(q.Acquire(std::nullopt, {}).outcome(), SolveQueue::Outcome::kQueueFull);
}

TEST(SolveQueue, AWaitEndsAtTheQueueWaitTheDeadlineOrTheCallersDeparture) {
  SolveQueue q(Config(1, 4, std::chrono::milliseconds(50)));
  const SolveQueue::Ticket holder = q.Acquire(std::nullopt, {});
  ASSERT_TRUE(holder.admitted());
  const SolveQueue::Ticket waited = q.Acquire(std::nullopt, {});
  EXPECT_EQ(waited.outcome(), SolveQueue::Outcome::kWaitedTooLong);
  EXPECT_GE(waited.waited(), std::chrono::milliseconds(50));
  // A deadline before the queue wait ends it first (one already past ends it at once).
  EXPECT_EQ(q.Acquire(Clock::now() - seconds(1), {}).outcome(), SolveQueue::Outcome::kDeadline);
  EXPECT_EQ(q.Acquire(Clock::now() + std::chrono::milliseconds(5), {}).outcome(), SolveQueue::Outcome::kDeadline);
  // A caller that has gone is noticed at the next poll.
  EXPECT_EQ(q.Acquire(std::nullopt, [] { return true; }).outcome(), SolveQueue::Outcome::kCancelled);
  EXPECT_EQ(q.waiting(), 0);  // each left the queue
  EXPECT_EQ(q.busy(), 1);
}

TEST(SolveQueue, WhoLeavesTheQueueLetsTheNextOneUp) {
  SolveQueue q(Config(1, 4, seconds(60)));
  std::optional<SolveQueue::Ticket> holder(q.Acquire(std::nullopt, {}));
  std::atomic<bool> gone{false};
  std::thread first([&] {
    EXPECT_EQ(q.Acquire(std::nullopt, [&] { return gone.load(); }).outcome(), SolveQueue::Outcome::kCancelled);
  });
  ASSERT_TRUE(AwaitWaiting(q, 1));
  std::thread second([&] { EXPECT_TRUE(q.Acquire(std::nullopt, {}).admitted()); });
  ASSERT_TRUE(AwaitWaiting(q, 2));
  gone = true;
  first.join();
  ASSERT_TRUE(AwaitWaiting(q, 1));
  holder.reset();
  second.join();
  EXPECT_EQ(q.waiting(), 0);
}

TEST(SolveQueue, RejectsANonsenseConfig) {
  EXPECT_THROW(SolveQueue(Config(0, 1, seconds(1))), std::invalid_argument);
  EXPECT_THROW(SolveQueue(Config(1, -1, seconds(1))), std::invalid_argument);
  EXPECT_THROW(SolveQueue(Config(1, 1, -seconds(1))), std::invalid_argument);
}

// Fairness across callers: caller A holds the one slot and has four calls waiting; B's call,
// arriving last, is admitted next (B holds no slot), then A's in their own arrival order.
TEST(SolveQueue, AFreedSlotGoesToTheCallerHoldingFewest) {
  SolveQueue q(Config(1, 8, seconds(60)));
  std::optional<SolveQueue::Ticket> holder(q.Acquire(std::nullopt, {}, "A"));
  std::mutex mutex;
  std::vector<std::string> order;
  std::vector<std::thread> threads;
  const auto wait_as = [&](const std::string& caller, const std::string& name) {
    threads.emplace_back([&, caller, name] {
      const SolveQueue::Ticket t = q.Acquire(std::nullopt, {}, caller);
      EXPECT_TRUE(t.admitted()) << name;
      const std::lock_guard<std::mutex> lock(mutex);
      order.push_back(name);
    });
  };
  for (int i = 0; i < 4; ++i) {
    wait_as("A", "A" + std::to_string(i));
    ASSERT_TRUE(AwaitWaiting(q, i + 1));
  }
  wait_as("B", "B");
  ASSERT_TRUE(AwaitWaiting(q, 5));
  holder.reset();  // each admitted call releases at once, so the slot passes down the line
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(order, (std::vector<std::string>{"B", "A0", "A1", "A2", "A3"}));
}

// A full queue does not refuse a caller with fewer waiting: its call takes the place of the
// newest call of the caller with most waiting (refused, kQueueFull); a caller as heavy is refused.
TEST(SolveQueue, AFullQueueMakesRoomForACallerWithFewerWaiting) {
  SolveQueue q(Config(1, 3, seconds(60)));
  std::optional<SolveQueue::Ticket> holder(q.Acquire(std::nullopt, {}, "A"));
  std::vector<std::atomic<int>> a(3);  // A's calls' outcomes, -1 until decided
  for (auto& o : a) o = -1;
  std::atomic<int> b{-1}, c{-1};
  std::vector<std::thread> threads;
  const auto decided = [](const std::atomic<int>& o) {  // bounded wait for an outcome
    for (int i = 0; i < 100000 && o.load() < 0; ++i) std::this_thread::sleep_for(std::chrono::microseconds(100));
    return static_cast<SolveQueue::Outcome>(o.load());
  };
  for (int i = 0; i < 3; ++i) {
    threads.emplace_back([&, i] { a[i] = static_cast<int>(q.Acquire(std::nullopt, {}, "A").outcome()); });
    ASSERT_TRUE(AwaitWaiting(q, i + 1));
  }
  // A has 3 waiting, B none: B's call displaces A's newest.
  threads.emplace_back([&] { b = static_cast<int>(q.Acquire(std::nullopt, {}, "B").outcome()); });
  EXPECT_EQ(decided(a[2]), SolveQueue::Outcome::kQueueFull);
  ASSERT_TRUE(AwaitWaiting(q, 3));
  // Now A has 2, B 1: C (none) displaces A's newest again; then A 1, B 1, C 1: D is refused, and
  // so is A.
  threads.emplace_back([&] { c = static_cast<int>(q.Acquire(std::nullopt, {}, "C").outcome()); });
  EXPECT_EQ(decided(a[1]), SolveQueue::Outcome::kQueueFull);
  ASSERT_TRUE(AwaitWaiting(q, 3));
  EXPECT_EQ(q.Acquire(std::nullopt, {}, "D").outcome(), SolveQueue::Outcome::kQueueFull);
  EXPECT_EQ(q.Acquire(std::nullopt, {}, "A").outcome(), SolveQueue::Outcome::kQueueFull);
  EXPECT_TRUE(q.Full("D"));
  holder.reset();
  EXPECT_EQ(decided(a[0]), SolveQueue::Outcome::kAdmitted);
  EXPECT_EQ(decided(b), SolveQueue::Outcome::kAdmitted);
  EXPECT_EQ(decided(c), SolveQueue::Outcome::kAdmitted);
  for (std::thread& t : threads) t.join();
}

}  // namespace
}  // namespace grasp::server
