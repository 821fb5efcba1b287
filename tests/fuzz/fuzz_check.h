#pragma once

// Invariant checks for the fuzz targets: a broken invariant prints what broke and aborts, which
// libFuzzer (and the replay driver) reports as a crash with the input that caused it.

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace grasp::fuzz {

[[noreturn]] inline void Fail(const std::string& what) {
  std::fprintf(stderr, "FUZZ INVARIANT BROKEN: %s\n", what.c_str());
  std::fflush(stderr);
  std::abort();
}

#define FUZZ_CHECK(cond, what)                                                  \
  do {                                                                          \
    if (!(cond)) ::grasp::fuzz::Fail(std::string(#cond) + " -- " + (what));     \
  } while (false)

}  // namespace grasp::fuzz
