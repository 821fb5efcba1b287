#pragma once

// Whether this test binary (and with it graspd, built alike) carries a sanitizer (GRASP_SANITIZE).
// Solves then run many times slower: tests scale their amount of work and their time budgets to
// it, never what they check.

namespace grasp::testing {

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define GRASP_TESTS_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define GRASP_TESTS_SANITIZED 1
#endif
#endif

#ifdef GRASP_TESTS_SANITIZED
inline constexpr bool kSanitized = true;
#else
inline constexpr bool kSanitized = false;
#endif

/// How many times slower than a Release build to expect (budgets are multiplied by it).
inline constexpr int kSlowdown = kSanitized ? 10 : 1;

}  // namespace grasp::testing
