// Fuzz target: arbitrary bytes as the client text graspd logs or echoes (an x-request-id, a hand
// id, a finger name, an error message quoting them).
//
// Contract under test (server/request_log.h):
// - an id ValidRequestId keeps is a legal gRPC metadata value by gRPC's own check
//   (grpc_header_nonbin_value_is_legal): echoing it cannot trip gRPC's assertion, which aborted
//   graspd on an x-request-id holding a control character; and it is 1 to kMaxRequestIdBytes bytes;
// - SafeText's output is printable ASCII only, bounded by its cut, and the same as its input when the
//   input is printable ASCII within the cut;
// - a log line carrying the bytes, in text and in JSON, is one line of printable ASCII, bounded,
//   and in JSON a value never ends its string early (every '"' it holds is escaped).

#include <grpc/grpc.h>
#include <grpc/slice.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "fuzz_check.h"
#include "request_log.h"

namespace {

bool PrintableAscii(std::string_view s) {
  for (const char c : s) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u >= 0x7f) return false;
  }
  return true;
}

// The JSON line's quotes that are not escaped: its own structure only.
size_t BareQuotes(std::string_view json) {
  size_t quotes = 0;
  for (size_t i = 0; i < json.size(); ++i) {
    if (json[i] == '\\') {
      ++i;
    } else if (json[i] == '"') {
      ++quotes;
    }
  }
  return quotes;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace grasp::server;
  const std::string text(reinterpret_cast<const char*>(data), size);

  if (ValidRequestId(text)) {
    FUZZ_CHECK(!text.empty() && text.size() <= kMaxRequestIdBytes, "a kept id outside 1 to 128 bytes");
    const grpc_slice slice = grpc_slice_from_copied_buffer(text.data(), text.size());
    const bool legal = grpc_header_nonbin_value_is_legal(slice) != 0;
    grpc_slice_unref(slice);
    FUZZ_CHECK(legal, "a kept id that gRPC would refuse in metadata");
  }

  for (const size_t cut : {size_t{0}, size_t{64}, kMaxLogValueBytes}) {
    const std::string safe = SafeText(text, cut);
    FUZZ_CHECK(PrintableAscii(safe), "SafeText let a non-printable byte through");
    FUZZ_CHECK(safe.size() <= 4 * cut + 40, "SafeText output not bounded by its cut");
    if (text.size() <= cut && PrintableAscii(text)) FUZZ_CHECK(safe == text, "SafeText changed printable text");
  }

  LogLine line("rpc");
  line.Add("request_id", text).Add("hand", text).Add("code", 3);
  const std::string plain = line.Render(LogFormat::kText);
  const std::string json = line.Render(LogFormat::kJson);
  for (const std::string* rendered : {&plain, &json}) {
    FUZZ_CHECK(PrintableAscii(*rendered), "a log line with a byte that is not printable ASCII");
    // Each value: SafeText's at most 4 bytes per input byte (+ the cut's note), then its
    // backslashes escaped once more for the line: at most 5 per input byte.
    FUZZ_CHECK(rendered->size() <= 2 * (5 * kMaxLogValueBytes + 64) + 64, "a log line not bounded");
  }
  // The structure's own quotes: "event":"rpc", two quoted fields (key and value) and the key "code".
  FUZZ_CHECK(BareQuotes(json) == 14, "a JSON log value that ends its string early");
  return 0;
}
