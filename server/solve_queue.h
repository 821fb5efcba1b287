#pragma once

// Admission to the solve slots (--max-concurrent-solves) with a bounded wait queue: a call that
// finds every slot busy waits, first come first served, for one to free, behind at most
// --max-queued others and for at most --max-queue-wait (never past its deadline, and not once its
// caller has gone). Beyond either bound it is refused: a serving system that refuses the moment
// every slot is busy wastes the capacity freed a moment later and pushes retries onto every client;
// one that queues without bound only turns overload into latency and memory.

#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <optional>

namespace grasp::server {

class SolveQueue {
 public:
  using Clock = std::chrono::steady_clock;

  struct Config {
    int slots = 1;       ///< solves at once (--max-concurrent-solves), ≥ 1
    int max_queued = 0;  ///< calls waiting at most (--max-queued); 0 = no queue
    Clock::duration max_wait{0};  ///< the longest a call waits (--max-queue-wait)
    /// Told the number of calls waiting whenever it changes (under the queue's lock; keep it short).
    std::function<void(int)> waiting_changed;
  };

  enum class Outcome {
    kAdmitted,      ///< holds a slot until the Ticket is destroyed
    kQueueFull,     ///< every slot busy and max_queued calls waiting: refused at once
    kWaitedTooLong, ///< waited max_wait without a slot
    kDeadline,      ///< the call's deadline came while it waited
    kCancelled,     ///< its caller left while it waited
  };

  /// A call's place: a slot while admitted (released on destruction), and how long it waited.
  class Ticket {
   public:
    Ticket(Ticket&& other) noexcept;
    Ticket(const Ticket&) = delete;
    Ticket& operator=(const Ticket&) = delete;
    Ticket& operator=(Ticket&&) = delete;
    ~Ticket();
    [[nodiscard]] bool admitted() const { return outcome_ == Outcome::kAdmitted; }
    [[nodiscard]] Outcome outcome() const { return outcome_; }
    [[nodiscard]] Clock::duration waited() const { return waited_; }

   private:
    friend class SolveQueue;
    Ticket(SolveQueue* queue, Outcome outcome, Clock::duration waited)
        : queue_(queue), outcome_(outcome), waited_(waited) {}
    SolveQueue* queue_;  // null once moved from, or when not admitted
    Outcome outcome_;
    Clock::duration waited_;
  };

  explicit SolveQueue(Config config);

  /// Waits for a slot as the config allows. `cancelled` (may be empty) is polled every
  /// kPollPeriod while waiting: the synchronous gRPC API tells of a departed caller only when asked.
  [[nodiscard]] Ticket Acquire(std::optional<Clock::time_point> deadline, const std::function<bool()>& cancelled);

  /// True when a call arriving now would be refused at once (kQueueFull): for a refusal that costs
  /// nothing, before the request is even validated. A hint: the queue may change before Acquire.
  [[nodiscard]] bool Full() const;

  [[nodiscard]] const Config& config() const { return config_; }
  [[nodiscard]] int busy() const;
  [[nodiscard]] int waiting() const;

  static constexpr std::chrono::milliseconds kPollPeriod{20};

 private:
  // One waiting call; only the first in line is woken when a slot frees (no thundering herd).
  struct Waiter {
    std::condition_variable wake;
  };
  void Release();
  void Leave(Waiter* waiter);  // lock held
  void WakeFirst();            // lock held: the first in line may take a free slot
  void Changed();              // lock held: the queue's length changed
  [[nodiscard]] bool NoRoomToWait() const;  // lock held: the queue is full, or there is none

  const Config config_;
  mutable std::mutex mutex_;
  int busy_ = 0;               // guarded by mutex_
  std::deque<Waiter*> queue_;  // the waiting calls, oldest first; guarded by mutex_
};

}  // namespace grasp::server
