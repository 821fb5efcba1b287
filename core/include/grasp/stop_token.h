#pragma once

// Cooperative stop for long-running solves: the caller owns a StopToken, keeps it alive for the
// call, and may call RequestStop() from any thread; the solver polls it every iteration.

#include <atomic>

namespace grasp {

class StopToken {
 public:
  void RequestStop() { stop_.store(true, std::memory_order_relaxed); }
  [[nodiscard]] bool StopRequested() const { return stop_.load(std::memory_order_relaxed); }

 private:
  std::atomic<bool> stop_{false};
};

}  // namespace grasp
