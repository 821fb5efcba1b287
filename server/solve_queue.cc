#include "solve_queue.h"

#include <algorithm>
#include <stdexcept>

namespace grasp::server {

SolveQueue::Ticket::Ticket(Ticket&& other) noexcept
    : queue_(other.queue_), outcome_(other.outcome_), waited_(other.waited_) {
  other.queue_ = nullptr;
}

SolveQueue::Ticket::~Ticket() {
  if (queue_ != nullptr) queue_->Release();
}

SolveQueue::SolveQueue(Config config) : config_(config) {
  if (config_.slots < 1 || config_.max_queued < 0 || config_.max_wait < Clock::duration::zero())
    throw std::invalid_argument("SolveQueue: slots ≥ 1, max_queued ≥ 0 and max_wait ≥ 0 expected");
}

SolveQueue::Ticket SolveQueue::Acquire(std::optional<Clock::time_point> deadline,
                                       const std::function<bool()>& cancelled) {
  const Clock::time_point arrived = Clock::now();
  std::unique_lock<std::mutex> lock(mutex_);
  if (busy_ < config_.slots && queue_.empty()) {
    ++busy_;
    return Ticket(this, Outcome::kAdmitted, Clock::duration::zero());
  }
  if (NoRoomToWait()) return Ticket(nullptr, Outcome::kQueueFull, Clock::duration::zero());
  Waiter self;
  queue_.push_back(&self);
  Changed();
  Clock::time_point until = arrived + config_.max_wait;
  if (deadline && *deadline < until) until = *deadline;
  for (;;) {
    if (queue_.front() == &self && busy_ < config_.slots) {
      queue_.pop_front();
      ++busy_;
      Changed();
      WakeFirst();  // with more than one slot free, the next in line may take one too
      return Ticket(this, Outcome::kAdmitted, Clock::now() - arrived);
    }
    const Clock::time_point now = Clock::now();
    Outcome left = Outcome::kAdmitted;
    if (cancelled && cancelled()) {
      left = Outcome::kCancelled;
    } else if (now >= until) {
      left = deadline && until == *deadline ? Outcome::kDeadline : Outcome::kWaitedTooLong;
    }
    if (left != Outcome::kAdmitted) {
      Leave(&self);
      return Ticket(nullptr, left, now - arrived);
    }
    self.wake.wait_until(lock, std::min(until, now + kPollPeriod));
  }
}

void SolveQueue::Leave(Waiter* waiter) {
  queue_.erase(std::find(queue_.begin(), queue_.end(), waiter));
  Changed();
  WakeFirst();  // the one behind may now be first
}

void SolveQueue::WakeFirst() {
  if (!queue_.empty() && busy_ < config_.slots) queue_.front()->wake.notify_one();
}

void SolveQueue::Changed() {
  if (config_.waiting_changed) config_.waiting_changed(static_cast<int>(queue_.size()));
}

void SolveQueue::Release() {
  const std::lock_guard<std::mutex> lock(mutex_);
  --busy_;
  WakeFirst();
}

bool SolveQueue::Full() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return busy_ >= config_.slots && NoRoomToWait();
}

bool SolveQueue::NoRoomToWait() const {
  return static_cast<int>(queue_.size()) >= config_.max_queued || config_.max_wait <= Clock::duration::zero();
}

int SolveQueue::busy() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return busy_;
}

int SolveQueue::waiting() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return static_cast<int>(queue_.size());
}

}  // namespace grasp::server
