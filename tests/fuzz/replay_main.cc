// A stand-in for libFuzzer's main in ordinary (non-Clang, non-fuzzing) builds: runs the target's
// LLVMFuzzerTestOneInput once on every file given, or on every regular file of every directory
// given (sorted, not recursive). A crash or broken invariant aborts, so the test fails; an empty
// run (no file found) fails too, so a missing corpus is noticed.
//
// Usage: <target>_replay <file-or-dir>...

#include <sys/resource.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

#if defined(__SANITIZE_ADDRESS__)
#define GRASP_REPLAY_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define GRASP_REPLAY_SANITIZED 1
#endif
#endif

int main(int argc, char** argv) {
  namespace fs = std::filesystem;
#ifndef GRASP_REPLAY_SANITIZED
  // libFuzzer stops an input at -rss_limit_mb; here an address-space limit does it: an input that
  // would eat the machine's memory gets std::bad_alloc (an abort, so a failed test) instead.
  // (Not under ASan, whose shadow memory needs far more address space.)
  const rlim_t limit = rlim_t{4} << 30;
  const rlimit rl{limit, limit};
  (void)setrlimit(RLIMIT_AS, &rl);
#endif
  std::vector<fs::path> files;
  for (int i = 1; i < argc; ++i) {
    const fs::path p(argv[i]);
    if (fs::is_directory(p)) {
      for (const fs::directory_entry& e : fs::directory_iterator(p))
        if (e.is_regular_file()) files.push_back(e.path());
    } else if (fs::is_regular_file(p)) {
      files.push_back(p);
    } else {
      std::fprintf(stderr, "replay: no such file or directory: %s\n", argv[i]);
      return 2;
    }
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) {
    std::fprintf(stderr, "replay: no input files\n");
    return 2;
  }
  for (const fs::path& f : files) {
    std::ifstream in(f, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (!in.good() && !in.eof()) {
      std::fprintf(stderr, "replay: cannot read %s\n", f.c_str());
      return 2;
    }
    std::printf("replay: %s (%zu bytes)\n", f.c_str(), bytes.size());
    std::fflush(stdout);
    (void)LLVMFuzzerTestOneInput(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
  }
  std::printf("replay: %zu inputs, no crash\n", files.size());
  return 0;
}
