#include "frame_mailbox.h"

#include <algorithm>

namespace grasp::server {

namespace {
constexpr double kMinFrameBudget = 0.002, kMaxFrameBudget = 0.050;
}  // namespace

std::chrono::steady_clock::duration FrameBudget(double interval_s) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(std::clamp(0.5 * interval_s, kMinFrameBudget, kMaxFrameBudget)));
}

bool FrameStopToken::StopRequested() const {
  if (call_.StopRequested()) return true;
  const std::int64_t at = stop_at_ns_.load(std::memory_order_relaxed);
  return at != kNever && Clock::now().time_since_epoch().count() >= at;
}

std::optional<FrameStopToken::Clock::time_point> FrameStopToken::stop_at() const {
  const std::int64_t at = stop_at_ns_.load(std::memory_order_relaxed);
  if (at == kNever) return std::nullopt;
  return Clock::time_point(Clock::duration(at));
}

bool FrameMailbox::Offer(graspplan::v1::PlanGraspRequest frame) {
  const std::lock_guard<std::mutex> lock(mutex_);
  if (stop_reading_) return false;
  const Clock::time_point now = now_();
  if (last_arrival_) {
    const double gap = std::chrono::duration<double>(now - *last_arrival_).count();
    interval_s_ = interval_s_ > 0.0 ? 0.8 * interval_s_ + 0.2 * gap : gap;
  }
  last_arrival_ = now;
  if (planning_ || pending_) paced_ = true;
  if (unbudgeted_since_) stop_.StopAt(*unbudgeted_since_ + FrameBudget(interval_s_));
  if (pending_) ++skipped_;
  pending_ = std::move(frame);
  pending_index_ = received_++;
  arrived_.notify_one();
  return true;
}

void FrameMailbox::Close() {
  const std::lock_guard<std::mutex> lock(mutex_);
  closed_ = true;
  arrived_.notify_all();
}

FrameMailbox::Taken FrameMailbox::Take(const std::function<bool()>& draining,
                                       const std::function<bool()>& cancelled) {
  Taken taken;
  std::unique_lock<std::mutex> lock(mutex_);
  while (!pending_ && !closed_ && !draining() && !cancelled()) arrived_.wait_for(lock, kPollPeriod);
  // Draining ends the stream between frames, whether or not more are waiting.
  if (draining()) {
    taken.outcome = Outcome::kDraining;
    return taken;
  }
  if (!pending_ && closed_) {
    taken.outcome = Outcome::kClosed;
    return taken;
  }
  if (cancelled()) {
    taken.outcome = Outcome::kCancelled;
    return taken;
  }
  taken.outcome = Outcome::kFrame;
  taken.frame = std::move(*pending_);
  pending_.reset();
  taken.index = pending_index_;
  planning_ = true;  // the frame stop was cleared when the frame before was planned
  if (!taken.frame.options().has_time_budget()) {
    if (paced_) {
      taken.budget = FrameBudget(interval_s_);
    } else {
      unbudgeted_since_ = now_();
    }
  }
  taken.skipped = skipped_;
  skipped_ = 0;
  return taken;
}

bool FrameMailbox::Finished() {
  const std::lock_guard<std::mutex> lock(mutex_);
  planning_ = false;  // before the answer is written: a lock-step client's next frame finds it so
  const bool unbudgeted = unbudgeted_since_.has_value();
  unbudgeted_since_.reset();
  stop_.Clear();
  return unbudgeted;
}

void FrameMailbox::StopReading() {
  const std::lock_guard<std::mutex> lock(mutex_);
  stop_reading_ = true;
}

bool FrameMailbox::WaitClosed(Clock::duration timeout) {
  std::unique_lock<std::mutex> lock(mutex_);
  return arrived_.wait_for(lock, timeout, [&] { return closed_; });
}

std::uint64_t FrameMailbox::received() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return received_;
}

}  // namespace grasp::server
