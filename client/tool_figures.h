#pragma once

// The figures graspctl and graspbench print (their summaries, graspplan.tools.v1): one rounding and
// one percentile, so that the two tools' p50, p90 and p99 mean the same.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

namespace grasp::tools {

/// To three decimals (µs of a latency in ms, ms of a duration in s): what the figures resolve.
inline double Round(double v) { return std::round(v * 1e3) / 1e3; }

/// The percentile p (0 to 1) of `sorted` (ascending): the value with ⌊p·n⌋ of the n values
/// before it (the largest for p = 1); 0 when empty.
inline double Percentile(const std::vector<double>& sorted, double p) {
  if (sorted.empty()) return 0.0;
  const size_t i = std::min(sorted.size() - 1, static_cast<size_t>(p * static_cast<double>(sorted.size())));
  return sorted[i];
}

}  // namespace grasp::tools
