#pragma once

// The figures graspctl and graspbench print (their summaries, graspplan.tools.v1): one rounding,
// and the two tools' percentiles. The tools pick a sample's percentile by different rules (kept so
// their figures stay what they were); both rules are here, side by side.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

namespace grasp::tools {

/// To three decimals (µs of a latency in ms, ms of a duration in s): what the figures resolve.
inline double Round(double v) { return std::round(v * 1e3) / 1e3; }

/// graspbench's percentile p (0 to 1) of `sorted` (ascending): the value with ⌊p·n⌋ of the n values
/// before it (the largest for p = 1); 0 when empty.
inline double Percentile(const std::vector<double>& sorted, double p) {
  if (sorted.empty()) return 0.0;
  const size_t i = std::min(sorted.size() - 1, static_cast<size_t>(p * static_cast<double>(sorted.size())));
  return sorted[i];
}

/// graspctl's percentile q (0 to 1) of `values` (any order): the value nearest the position
/// q·(n − 1) of the sorted values (the largest for q = 1); 0 when empty.
inline double NearestPercentile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const size_t i =
      std::min(values.size() - 1, static_cast<size_t>(q * static_cast<double>(values.size() - 1) + 0.5));
  return values[i];
}

}  // namespace grasp::tools
