#pragma once

// Admission to the solve slots (--max-concurrent-solves) with a bounded wait queue: a call that
// finds every slot busy waits for one to free, behind at most --max-queued others and for at most
// --max-queue-wait (never past its deadline, and not once its caller has gone). Beyond either bound
// it is refused: a serving system that refuses the moment every slot is busy wastes the capacity
// freed a moment later and pushes retries onto every client; one that queues without bound only
// turns overload into latency and memory.
//
// Fair across callers (each call names its caller: an authenticated identity or a peer address):
// a freed slot goes to the waiting call whose caller holds the fewest slots, among those the
// caller admitted least recently, and within a caller the oldest call (first come first served);
// a caller that neither holds nor waits is forgotten (so the bookkeeping is bounded by the calls
// in the server). And a call arriving at a
// full queue takes the place of the newest call of the caller with the most waiting, when that
// caller has at least two more waiting than its own (that call is refused, kQueueFull). So one
// client's flood delays the others by no more than their fair share and does not refuse them.

#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>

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
    kQueueFull,     ///< every slot busy and max_queued calls waiting: refused at once (or its place was
                    ///< given to a caller with fewer waiting)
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
    Ticket(SolveQueue* queue, Outcome outcome, Clock::duration waited, std::string caller = {})
        : queue_(queue), outcome_(outcome), waited_(waited), caller_(std::move(caller)) {}
    SolveQueue* queue_;  // null once moved from, or when not admitted
    Outcome outcome_;
    Clock::duration waited_;
    std::string caller_;
  };

  explicit SolveQueue(Config config);

  /// Waits for a slot as the config allows, for `caller` (the key fairness goes by; every call
  /// with the same key is one caller's). `cancelled` (may be empty) is polled every kPollPeriod
  /// while waiting: the synchronous gRPC API tells of a departed caller only when asked.
  [[nodiscard]] Ticket Acquire(std::optional<Clock::time_point> deadline, const std::function<bool()>& cancelled,
                               const std::string& caller = {});

  /// True when a call of `caller` arriving now would be refused at once (kQueueFull: every slot
  /// busy, the queue full and no place it could take): for a refusal that costs nothing, before
  /// the request is even validated. A hint: the queue may change before Acquire.
  [[nodiscard]] bool Full(const std::string& caller = {}) const;

  [[nodiscard]] const Config& config() const { return config_; }
  [[nodiscard]] int busy() const;
  [[nodiscard]] int waiting() const;

  static constexpr std::chrono::milliseconds kPollPeriod{20};

 private:
  // One waiting call; only the next in line is woken when a slot frees (no thundering herd).
  struct Waiter {
    std::string caller;
    bool displaced = false;  // its place was given to another caller's call: refused
    std::condition_variable wake;
  };
  void Release(const std::string& caller);
  void Leave(Waiter* waiter);  // lock held
  void WakeNext();             // lock held: the next in line may take a free slot
  void Changed();              // lock held: the queue's length changed
  [[nodiscard]] bool NoQueue() const;       // no queue configured (--max-queued 0 or --max-queue-wait 0)
  [[nodiscard]] bool NoRoomToWait() const;  // lock held: the queue is full, or there is none
  // Lock held: the call a freed slot goes to (fewest slots held by its caller, then the oldest);
  // null with none waiting.
  [[nodiscard]] Waiter* Next() const;
  // Lock held: the newest waiting call of the caller with the most waiting, if that caller has
  // more waiting than `caller` (whose call would take its place); else null.
  [[nodiscard]] Waiter* Displaceable(const std::string& caller) const;

  const Config config_;
  mutable std::mutex mutex_;
  int busy_ = 0;               // guarded by mutex_
  std::deque<Waiter*> queue_;  // the waiting calls, oldest first; guarded by mutex_
  // Per caller that holds a slot or waits: slots held, calls waiting, when last admitted (a count
  // of admissions; 0: not since it was last forgotten). Guarded by mutex_.
  struct CallerState {
    int held = 0, waiting = 0;
    unsigned long long last_admitted = 0;
  };
  std::unordered_map<std::string, CallerState> callers_;
  unsigned long long admissions_ = 0;  // guarded by mutex_
  void Admit(const std::string& caller);  // lock held: a slot taken
  void Forget(const std::string& caller);  // lock held: drops the caller if it neither holds nor waits
};

}  // namespace grasp::server
