#pragma once

// StreamPlanGrasp's hand-over from its reader thread to the thread that plans: a reader thread
// keeps only the newest unanswered frame (newest wins; the ones it replaces are counted as
// skipped); the planning thread takes frames one at a time.
//
// Frames without options.time_budget: a stream whose client sends each frame once the previous
// one is answered (lock step) plans them like unary calls (no budget). Once a frame arrives while
// another is being planned, the stream is paced by its sender, not by graspd: from then on such a
// frame gets FrameBudget(arrival interval), and the frame being planned when that happened stops
// at the same budget from its start (its answer says so), so the stream keeps up with its sender.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <limits>
#include <mutex>
#include <optional>

#include "grasp/stop_token.h"
#include "graspplan/v1/grasp_planner.pb.h"

namespace grasp::server {

/// The budget of a frame of a paced stream that sets none: half the frames' arrival interval, so its
/// answer is out before the next frame is due, within 2-50 ms (the fast path's cold search of a
/// 3-finger hand takes ~1-3 ms; a longer budget buys a sender slower than 10 Hz nothing it would see).
[[nodiscard]] std::chrono::steady_clock::duration FrameBudget(double interval_s);

/// A stream frame's stop: its call's, or a time set while it is planned (a newer frame arrived
/// at a stream that set no budget: see FrameMailbox).
class FrameStopToken final : public StopToken {
 public:
  using Clock = std::chrono::steady_clock;

  explicit FrameStopToken(const StopToken& call) : call_(call) {}
  [[nodiscard]] bool StopRequested() const override;
  void StopAt(Clock::time_point at) {
    stop_at_ns_.store(at.time_since_epoch().count(), std::memory_order_relaxed);
  }
  void Clear() { stop_at_ns_.store(kNever, std::memory_order_relaxed); }
  /// The time set by StopAt, if any (since the last Clear).
  [[nodiscard]] std::optional<Clock::time_point> stop_at() const;

 private:
  static constexpr std::int64_t kNever = std::numeric_limits<std::int64_t>::max();
  const StopToken& call_;
  std::atomic<std::int64_t> stop_at_ns_{kNever};
};

/// The pending frame of a stream, the pacing, and the reader's state. Offer and Close are the
/// reader thread's; Take, Finished, StopReading and WaitClosed the planning thread's.
class FrameMailbox {
 public:
  using Clock = std::chrono::steady_clock;

  /// How often Take looks at `draining` and `cancelled` while no frame comes.
  static constexpr std::chrono::milliseconds kPollPeriod{50};

  /// `stop` is the frames' stop (the one the planning thread solves with); `now` the clock.
  explicit FrameMailbox(FrameStopToken& stop, std::function<Clock::time_point()> now = Clock::now)
      : stop_(stop), now_(std::move(now)) {}

  /// A frame the client sent: the pending one from now on (replacing, and counting as skipped, the
  /// one not taken yet). False, the frame dropped, once StopReading was called: the reader returns.
  bool Offer(graspplan::v1::PlanGraspRequest frame);
  /// The reader has returned (the client half-closed, or left).
  void Close();

  enum class Outcome {
    kFrame,      ///< `frame` is the next to plan
    kDraining,   ///< the server is draining (whether or not a frame is waiting)
    kClosed,     ///< the reader has returned and every frame was taken
    kCancelled,  ///< the client has gone
  };
  struct Taken {
    Outcome outcome = Outcome::kClosed;
    graspplan::v1::PlanGraspRequest frame;
    std::uint64_t index = 0;    ///< the frame's place in the stream, from 0
    std::uint32_t skipped = 0;  ///< the frames replaced since the last one taken
    /// Set for a frame without options.time_budget of a paced stream: plan it with this budget.
    std::optional<Clock::duration> budget;
  };
  /// Waits for a frame, the reader's return, `draining` or `cancelled` (both asked every
  /// kPollPeriod while waiting, and in that order once woken). A frame taken is being planned until
  /// Finished.
  Taken Take(const std::function<bool()>& draining, const std::function<bool()>& cancelled);
  /// The frame taken last has been planned (its frame stop cleared). True when it was planned
  /// without a budget (a stop set by a newer frame, if its answer was cancelled, was graspd's).
  bool Finished();

  /// The stream is ending: the reader returns after its current Read (Offer says so).
  void StopReading();
  /// Waits up to `timeout` for Close; false if it did not come.
  bool WaitClosed(Clock::duration timeout);

  /// Frames offered so far (StopReading's dropped one not counted).
  [[nodiscard]] std::uint64_t received() const;

 private:
  FrameStopToken& stop_;
  const std::function<Clock::time_point()> now_;
  mutable std::mutex mutex_;
  std::condition_variable arrived_;
  // Everything below is guarded by mutex_.
  std::optional<graspplan::v1::PlanGraspRequest> pending_;
  std::uint64_t received_ = 0, pending_index_ = 0;
  std::uint32_t skipped_ = 0;
  bool closed_ = false;        // the reader has returned
  bool stop_reading_ = false;  // the stream is ending
  // Pacing: the frames' arrival interval (a moving average), whether a frame has arrived while
  // another was planned, and the frame being planned without a budget, if any.
  std::optional<Clock::time_point> last_arrival_;
  double interval_s_ = 0.0;
  bool planning_ = false, paced_ = false;
  std::optional<Clock::time_point> unbudgeted_since_;
};

}  // namespace grasp::server
