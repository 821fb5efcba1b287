#pragma once

// The least of a convex function along a segment (private to the core): the shared search of
// object.cc's segment distances and body_distance.cc's.

namespace grasp {

/// Bisections of a segment's closest approach: 2^-64, below double precision.
inline constexpr int kSegmentBisections = 64;

/// The parameter s ∈ [0, 1] that minimises a convex function f along a segment, from its slope
/// f'(s) (nondecreasing): bisection on the slope's sign finds the minimiser to the last bits of s (a
/// search on the values alone would stop at √ε, where the values near the minimum no longer differ,
/// and the gradient there would be noisy at that level).
template <class Slope>
double SegmentMinimiser(const Slope& slope) {
  if (slope(0.0) >= 0.0) return 0.0;
  if (slope(1.0) <= 0.0) return 1.0;
  double lo = 0.0, hi = 1.0;
  for (int i = 0; i < kSegmentBisections && hi - lo > 0.0; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (mid <= lo || mid >= hi) break;
    (slope(mid) < 0.0 ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace grasp
