#include "solve_queue.h"

#include <algorithm>
#include <stdexcept>

namespace grasp::server {

SolveQueue::Ticket::Ticket(Ticket&& other) noexcept
    : queue_(other.queue_), outcome_(other.outcome_), waited_(other.waited_), caller_(std::move(other.caller_)) {
  other.queue_ = nullptr;
}

SolveQueue::Ticket::~Ticket() {
  if (queue_ != nullptr) queue_->Release(caller_);
}

SolveQueue::SolveQueue(Config config) : config_(config) {
  if (config_.slots < 1 || config_.max_queued < 0 || config_.max_wait < Clock::duration::zero())
    throw std::invalid_argument("SolveQueue: slots ≥ 1, max_queued ≥ 0 and max_wait ≥ 0 expected");
}

SolveQueue::Ticket SolveQueue::Acquire(std::optional<Clock::time_point> deadline,
                                       const std::function<bool()>& cancelled, const std::string& caller) {
  const Clock::time_point arrived = Clock::now();
  std::unique_lock<std::mutex> lock(mutex_);
  if (busy_ < config_.slots && queue_.empty()) {
    Admit(caller);
    return Ticket(this, Outcome::kAdmitted, Clock::duration::zero(), caller);
  }
  if (NoQueue()) return Ticket(nullptr, Outcome::kQueueFull, Clock::duration::zero());
  if (NoRoomToWait()) {
    // A full queue: this call takes the place of the newest of the caller with most waiting, if
    // that caller has more waiting than this one; else it is refused.
    Waiter* const displaced = Displaceable(caller);
    if (displaced == nullptr) return Ticket(nullptr, Outcome::kQueueFull, Clock::duration::zero());
    displaced->displaced = true;
    queue_.erase(std::find(queue_.begin(), queue_.end(), displaced));
    --callers_[displaced->caller].waiting;
    displaced->wake.notify_one();
  }
  Waiter self;
  self.caller = caller;
  queue_.push_back(&self);
  ++callers_[caller].waiting;
  Changed();
  WakeNext();  // this call may be the next in line where a slot is free
  Clock::time_point until = arrived + config_.max_wait;
  if (deadline && *deadline < until) until = *deadline;
  for (;;) {
    if (self.displaced) {  // already out of the queue (and not counted as waiting)
      Forget(caller);
      Changed();
      return Ticket(nullptr, Outcome::kQueueFull, Clock::now() - arrived);
    }
    if (busy_ < config_.slots && Next() == &self) {
      queue_.erase(std::find(queue_.begin(), queue_.end(), &self));
      --callers_[caller].waiting;
      Admit(caller);
      Changed();
      WakeNext();  // with more than one slot free, the next in line may take one too
      return Ticket(this, Outcome::kAdmitted, Clock::now() - arrived, caller);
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

void SolveQueue::Admit(const std::string& caller) {
  ++busy_;
  CallerState& state = callers_[caller];
  ++state.held;
  state.last_admitted = ++admissions_;
}

void SolveQueue::Forget(const std::string& caller) {
  const auto it = callers_.find(caller);
  if (it != callers_.end() && it->second.held <= 0 && it->second.waiting <= 0) callers_.erase(it);
}

SolveQueue::Waiter* SolveQueue::Next() const {
  Waiter* best = nullptr;
  const CallerState* best_state = nullptr;
  for (Waiter* w : queue_) {  // oldest first: within a caller (and among equals) the oldest wins
    const CallerState& state = callers_.at(w->caller);
    if (best == nullptr || state.held < best_state->held ||
        (state.held == best_state->held && state.last_admitted < best_state->last_admitted)) {
      best = w;
      best_state = &state;
    }
  }
  return best;
}

SolveQueue::Waiter* SolveQueue::Displaceable(const std::string& caller) const {
  const std::string* heaviest = nullptr;
  int most = 0;
  for (const auto& [who, state] : callers_) {
    if (state.waiting > most) {
      most = state.waiting;
      heaviest = &who;
    }
  }
  const auto mine = callers_.find(caller);
  const int own = mine == callers_.end() ? 0 : mine->second.waiting;
  if (heaviest == nullptr || *heaviest == caller || most < own + 2) return nullptr;
  for (auto it = queue_.rbegin(); it != queue_.rend(); ++it)
    if ((*it)->caller == *heaviest) return *it;
  return nullptr;
}

void SolveQueue::Leave(Waiter* waiter) {
  queue_.erase(std::find(queue_.begin(), queue_.end(), waiter));
  --callers_[waiter->caller].waiting;
  Forget(waiter->caller);
  Changed();
  WakeNext();  // the one it was ahead of may now be next
}

void SolveQueue::WakeNext() {
  if (busy_ >= config_.slots) return;
  if (Waiter* next = Next()) next->wake.notify_one();
}

void SolveQueue::Changed() {
  if (config_.waiting_changed) config_.waiting_changed(static_cast<int>(queue_.size()));
}

void SolveQueue::Release(const std::string& caller) {
  const std::lock_guard<std::mutex> lock(mutex_);
  --busy_;
  --callers_[caller].held;
  Forget(caller);
  WakeNext();
}

bool SolveQueue::Full(const std::string& caller) const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return busy_ >= config_.slots && NoRoomToWait() && (NoQueue() || Displaceable(caller) == nullptr);
}

bool SolveQueue::NoQueue() const { return config_.max_queued == 0 || config_.max_wait <= Clock::duration::zero(); }

bool SolveQueue::NoRoomToWait() const { return NoQueue() || static_cast<int>(queue_.size()) >= config_.max_queued; }

int SolveQueue::busy() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return busy_;
}

int SolveQueue::waiting() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return static_cast<int>(queue_.size());
}

}  // namespace grasp::server
