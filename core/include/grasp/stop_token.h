#pragma once

// Cooperative stop for long-running solves: the caller owns a StopToken, keeps it alive for the
// call, and may call RequestStop() from any thread; the solver polls it every iteration.

#include <atomic>

namespace grasp {

class StopToken {
 public:
  StopToken() = default;
  StopToken(const StopToken&) = delete;
  StopToken& operator=(const StopToken&) = delete;
  virtual ~StopToken() = default;

  void RequestStop() { stop_.store(true, std::memory_order_relaxed); }
  /// Polled once per solver iteration, from the solving thread. A subclass may add its own
  /// condition (an RPC's cancellation, say); it must be cheap and thread-safe.
  [[nodiscard]] virtual bool StopRequested() const { return stop_.load(std::memory_order_relaxed); }

 private:
  std::atomic<bool> stop_{false};
};

}  // namespace grasp
