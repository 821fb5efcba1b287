#include "request_log.h"

#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>
#include <grpc/support/log.h>

#include <cstdio>
#include <stdexcept>
#include <vector>

namespace grasp::server {
namespace {

LogFormat g_format = LogFormat::kText;

// Written by hand, not by a JSON library, on purpose: every key and value is SafeText already
// (printable ASCII 0x20-0x7e, cut at kMaxLogValueBytes), so of RFC 8259's escapes only '"' and
// '\' can occur; the line's keys keep their order (time, level, event, then the fields as added),
// which protobuf's JSON mapping of a Struct does not (it prints a map), and numbers are printed
// as they are logged. A JSON writer would be a dependency for these two escapes; the metadata
// fuzzer checks that no value ends its string early, and the JSON-format test reads the lines back.
std::string JsonEscape(const std::string& s) {
  std::string out;
  for (const char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out;
}

std::string TextValue(const std::string& v) {
  const bool plain = !v.empty() && v.find_first_of(" \"=\\") == std::string::npos;
  return plain ? v : "\"" + JsonEscape(v) + "\"";
}

// gRPC's own log lines (what GRPC_VERBOSITY lets through: errors by default), as graspd's events.
void LogFromGrpc(gpr_log_func_args* args) {
  LogLine line("grpc");
  line.Add("message", args->message != nullptr ? args->message : "");
  if (args->file != nullptr) line.Add("source", std::string(args->file) + ":" + std::to_string(args->line));
  switch (args->severity) {
    case GPR_LOG_SEVERITY_ERROR:
      line.Error();
      break;
    case GPR_LOG_SEVERITY_INFO:
      line.Info();
      break;
    default:  // debug
      spdlog::debug("{}", line.Render(g_format));
  }
}

}  // namespace

bool ValidRequestId(std::string_view id) {
  if (id.empty() || id.size() > kMaxRequestIdBytes) return false;
  for (const char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    std::string_view("-_.:/+=@").find(c) != std::string_view::npos;
    if (!ok) return false;
  }
  return true;
}

void ConfigureLogging(const std::string& level, LogFormat format) {
  const spdlog::level::level_enum l = spdlog::level::from_str(level);
  if (l == spdlog::level::off && level != "off")
    throw std::invalid_argument(
        "--log-level: expected trace, debug, info, warn, error, critical or off, got '" + level + "'");
  auto logger = spdlog::stderr_logger_mt("graspd");
  logger->set_level(l);
  logger->flush_on(spdlog::level::trace);
  if (format == LogFormat::kJson) {
    logger->set_pattern(R"({"time":"%Y-%m-%dT%H:%M:%S.%fZ","level":"%l",%v})",
                        spdlog::pattern_time_type::utc);
  } else {
    logger->set_pattern("%Y-%m-%dT%H:%M:%S.%fZ %l %v", spdlog::pattern_time_type::utc);
  }
  spdlog::set_default_logger(logger);
  g_format = format;
  gpr_set_log_function(LogFromGrpc);
}

LogLine::LogLine(std::string event) : event_(std::move(event)) {}

LogLine& LogLine::Add(const std::string& key, const std::string& value) {
  fields_.push_back({key, SafeText(value, kMaxLogValueBytes), true});
  return *this;
}

LogLine& LogLine::Add(const std::string& key, double value) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", value);
  fields_.push_back({key, buf, false});
  return *this;
}

LogLine& LogLine::Add(const std::string& key, long long value) {
  fields_.push_back({key, std::to_string(value), false});
  return *this;
}

std::string LogLine::Render(LogFormat format) const {
  std::string out;
  if (format == LogFormat::kJson) {
    out = "\"event\":\"" + JsonEscape(event_) + "\"";
    for (const Field& f : fields_)
      out += ",\"" + JsonEscape(f.key) + "\":" + (f.quoted ? "\"" + JsonEscape(f.value) + "\"" : f.value);
  } else {
    out = event_;
    for (const Field& f : fields_) out += " " + f.key + "=" + (f.quoted ? TextValue(f.value) : f.value);
  }
  return out;
}

void LogLine::Info() const { spdlog::info("{}", Render(g_format)); }
void LogLine::Warn() const { spdlog::warn("{}", Render(g_format)); }
void LogLine::Error() const { spdlog::error("{}", Render(g_format)); }

}  // namespace grasp::server
