// FrameMailbox (server/frame_mailbox.h) on its own, without gRPC: the newest frame wins and the
// replaced ones are counted, the pacing, the budget from the arrival interval, the frame stop of
// the frame planned without a budget, closing and waiting. Its clock is the test's: every time is
// set by hand, and no case waits for time to pass.

#include <gtest/gtest.h>

#include <chrono>
#include <thread>

#include "frame_mailbox.h"

namespace grasp::server {
namespace {

using Clock = FrameMailbox::Clock;
using std::chrono::milliseconds;
namespace v1 = ::graspplan::v1;

// The mailbox's clock: reads `t`.
struct TestClock {
  Clock::time_point t{std::chrono::hours(1)};
  std::function<Clock::time_point()> Now() {
    return [this] { return t; };
  }
};

v1::PlanGraspRequest Frame(const std::string& hand, bool with_budget = false) {
  v1::PlanGraspRequest frame;
  frame.mutable_hand()->set_hand_id(hand);
  if (with_budget) frame.mutable_options()->mutable_time_budget()->set_nanos(7000000);
  return frame;
}

bool Never() { return false; }
bool Always() { return true; }

class FrameMailboxTest : public ::testing::Test {
 protected:
  StopToken call;
  FrameStopToken stop{call};
  TestClock clock;
  FrameMailbox mailbox{stop, clock.Now()};

  FrameMailbox::Taken Take() { return mailbox.Take(Never, Never); }
};

TEST_F(FrameMailboxTest, TheNewestFrameWinsAndTheReplacedOnesAreCounted) {
  ASSERT_TRUE(mailbox.Offer(Frame("a")));
  ASSERT_TRUE(mailbox.Offer(Frame("b")));
  ASSERT_TRUE(mailbox.Offer(Frame("c")));
  FrameMailbox::Taken t = Take();
  ASSERT_EQ(t.outcome, FrameMailbox::Outcome::kFrame);
  EXPECT_EQ(t.frame.hand().hand_id(), "c");
  EXPECT_EQ(t.index, 2u);
  EXPECT_EQ(t.skipped, 2u);
  mailbox.Finished();
  ASSERT_TRUE(mailbox.Offer(Frame("d")));
  t = Take();
  EXPECT_EQ(t.frame.hand().hand_id(), "d");
  EXPECT_EQ(t.index, 3u);
  EXPECT_EQ(t.skipped, 0u);  // counted once, with the frame taken after them
  EXPECT_EQ(mailbox.received(), 4u);
}

TEST_F(FrameMailboxTest, ALockStepStreamIsNotPacedAndItsFramesGetNoBudget) {
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(mailbox.Offer(Frame("a")));
    const FrameMailbox::Taken t = Take();
    EXPECT_FALSE(t.budget) << i;
    clock.t += milliseconds(10);
    EXPECT_TRUE(mailbox.Finished()) << i;  // planned without a budget
    EXPECT_FALSE(stop.stop_at()) << i;
  }
}

TEST_F(FrameMailboxTest, AFrameArrivingWhileOneIsPlannedPacesTheStream) {
  ASSERT_TRUE(mailbox.Offer(Frame("a")));
  const Clock::time_point started = clock.t;
  ASSERT_FALSE(Take().budget);  // not paced yet: no budget, its start remembered
  EXPECT_FALSE(stop.stop_at());
  clock.t += milliseconds(30);
  ASSERT_TRUE(mailbox.Offer(Frame("b")));  // while "a" is planned: the stream is paced from now on
  // "a" stops at the budget of the interval (30 ms: 15 ms) from its start.
  ASSERT_TRUE(stop.stop_at());
  EXPECT_EQ(*stop.stop_at(), started + milliseconds(15));
  EXPECT_TRUE(mailbox.Finished());  // "a" was planned without a budget: the stop was graspd's
  EXPECT_FALSE(stop.stop_at());     // cleared for the next frame
  const FrameMailbox::Taken t = Take();
  ASSERT_TRUE(t.budget);
  EXPECT_EQ(*t.budget, milliseconds(15));
  EXPECT_FALSE(mailbox.Finished());  // "b" had a budget
}

// The budget a frame is taken with, in µs (none: -1).
std::int64_t BudgetMicros(const FrameMailbox::Taken& t) {
  return t.budget ? std::chrono::round<std::chrono::microseconds>(*t.budget).count() : -1;
}

TEST_F(FrameMailboxTest, TheBudgetIsHalfTheMovingAverageOfTheArrivalIntervalWithinItsBounds) {
  ASSERT_TRUE(mailbox.Offer(Frame("a")));
  ASSERT_TRUE(mailbox.Offer(Frame("b")));  // at once: a gap of 0, and paced (a frame was pending)
  EXPECT_EQ(BudgetMicros(Take()), 2000);   // the least budget
  mailbox.Finished();
  clock.t += milliseconds(10);
  ASSERT_TRUE(mailbox.Offer(Frame("c")));  // no average yet: 10 ms → 5 ms
  EXPECT_EQ(BudgetMicros(Take()), 5000);
  mailbox.Finished();
  clock.t += milliseconds(40);
  ASSERT_TRUE(mailbox.Offer(Frame("d")));  // 0.8·10 + 0.2·40 = 16 ms → 8 ms
  EXPECT_EQ(BudgetMicros(Take()), 8000);
  mailbox.Finished();
  clock.t += std::chrono::seconds(2);
  ASSERT_TRUE(mailbox.Offer(Frame("e")));  // 0.8·16 ms + 0.2·2 s = 412.8 ms → the most, 50 ms
  EXPECT_EQ(BudgetMicros(Take()), 50000);
}

TEST_F(FrameMailboxTest, AFrameWithItsOwnBudgetKeepsItAndSetsNoFrameStop) {
  ASSERT_TRUE(mailbox.Offer(Frame("a", true)));
  ASSERT_TRUE(mailbox.Offer(Frame("b", true)));
  FrameMailbox::Taken t = Take();
  EXPECT_FALSE(t.budget);
  EXPECT_EQ(t.frame.options().time_budget().nanos(), 7000000);
  clock.t += milliseconds(20);
  ASSERT_TRUE(mailbox.Offer(Frame("c")));
  EXPECT_FALSE(stop.stop_at());
  EXPECT_FALSE(mailbox.Finished());
}

TEST_F(FrameMailboxTest, TheFrameStopStopsTheFrameAtItsTime) {
  // The token reads the real clock: the times are an hour from it either way.
  clock.t = Clock::now() - std::chrono::hours(1);
  ASSERT_TRUE(mailbox.Offer(Frame("a")));
  ASSERT_FALSE(Take().budget);
  EXPECT_FALSE(stop.StopRequested());
  clock.t += milliseconds(10);
  ASSERT_TRUE(mailbox.Offer(Frame("b")));
  EXPECT_TRUE(stop.StopRequested());  // an hour ago
  mailbox.Finished();
  EXPECT_FALSE(stop.StopRequested());
  call.RequestStop();
  EXPECT_TRUE(stop.StopRequested());  // the call's stop is the frame's too
}

TEST_F(FrameMailboxTest, TakeEndsForDrainingFirstThenTheClosedReaderThenCancellation) {
  ASSERT_TRUE(mailbox.Offer(Frame("a")));
  EXPECT_EQ(mailbox.Take(Always, Always).outcome, FrameMailbox::Outcome::kDraining);  // a frame waiting
  EXPECT_EQ(mailbox.Take(Never, Always).outcome, FrameMailbox::Outcome::kCancelled);  // a frame waiting
  mailbox.Close();
  ASSERT_EQ(Take().outcome, FrameMailbox::Outcome::kFrame);  // the frames sent before the close
  mailbox.Finished();
  EXPECT_EQ(Take().outcome, FrameMailbox::Outcome::kClosed);
  EXPECT_EQ(mailbox.Take(Never, Always).outcome, FrameMailbox::Outcome::kClosed);
  EXPECT_EQ(mailbox.Take(Always, Never).outcome, FrameMailbox::Outcome::kDraining);
}

TEST_F(FrameMailboxTest, TakeWaitsForAFrameOrTheClose) {
  std::thread reader([&] {
    mailbox.Offer(Frame("a"));
    mailbox.Close();
  });
  FrameMailbox::Taken t = Take();  // waits for "a" if it has not come yet
  if (t.outcome == FrameMailbox::Outcome::kFrame) {
    EXPECT_EQ(t.frame.hand().hand_id(), "a");
    mailbox.Finished();
    t = Take();
  }
  EXPECT_EQ(t.outcome, FrameMailbox::Outcome::kClosed);
  reader.join();
  EXPECT_EQ(mailbox.received(), 1u);
}

TEST_F(FrameMailboxTest, OnceReadingStopsOffersAreRefusedAndTheCloseIsAwaited) {
  ASSERT_TRUE(mailbox.Offer(Frame("a")));
  EXPECT_FALSE(mailbox.WaitClosed(Clock::duration::zero()));
  mailbox.StopReading();
  EXPECT_FALSE(mailbox.Offer(Frame("b")));
  EXPECT_EQ(mailbox.received(), 1u);
  std::thread reader([&] { mailbox.Close(); });
  EXPECT_TRUE(mailbox.WaitClosed(std::chrono::hours(1)));
  reader.join();
  EXPECT_TRUE(mailbox.WaitClosed(Clock::duration::zero()));
}

}  // namespace
}  // namespace grasp::server
