#pragma once

// One log line per RPC, as text (key=value) or JSON, through spdlog's default logger.

#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

namespace grasp::server {

enum class LogFormat { kText, kJson };

/// Installs the process logger: stderr, the given level ("trace" ... "off") and format.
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
