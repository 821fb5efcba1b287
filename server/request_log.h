#pragma once

// One log line per RPC, as text (key=value) or JSON, through spdlog's default logger.

#include <cstddef>
#include <initializer_list>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "grasp/safe_text.h"

namespace grasp::server {

enum class LogFormat { kText, kJson };

using ::grasp::SafeText;

/// A client's x-request-id is kept (logged, and echoed in the response's metadata) when it is 1 to
/// kMaxRequestIdBytes bytes of letters, digits and "-_.:/+=@" (what tracing systems and UUIDs use);
/// graspd replaces any other value by a fresh id. gRPC accepts only printable ASCII in metadata it
/// sends (and aborts otherwise), so a client's raw value is never echoed.
inline constexpr std::size_t kMaxRequestIdBytes = 128;
[[nodiscard]] bool ValidRequestId(std::string_view id);

/// The longest value a log field shows (of its input bytes); longer ones are cut by SafeText.
inline constexpr std::size_t kMaxLogValueBytes = 1024;

/// Installs the process logger: stderr, the given level ("trace" ... "off") and format; gRPC's own
/// log lines go through it too (event "grpc", its message and source), in the same format.
/// Throws std::invalid_argument for an unknown level.
void ConfigureLogging(const std::string& level, LogFormat format);

/// A log event: ordered fields, rendered as `event k=v ...` or as one JSON object.
class LogLine {
 public:
  explicit LogLine(std::string event);
  LogLine& Add(const std::string& key, const std::string& value);
  LogLine& Add(const std::string& key, const char* value) { return Add(key, std::string(value)); }
  LogLine& Add(const std::string& key, double value);
  LogLine& Add(const std::string& key, long long value);
  LogLine& Add(const std::string& key, int value) { return Add(key, static_cast<long long>(value)); }
  void Info() const;
  void Warn() const;
  void Error() const;
  [[nodiscard]] std::string Render(LogFormat format) const;

 private:
  struct Field {
    std::string key, value;
    bool quoted;
  };
  std::string event_;
  std::vector<Field> fields_;
};

}  // namespace grasp::server
