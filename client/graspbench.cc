// graspbench: a closed-loop load generator for graspd. N callers, each on its own channel, send
// the same PlanGraspRequest back to back for a fixed duration (and at most a bounded number of
// requests), then it prints requests/s, latency percentiles and error counts (text or JSON).

#include <google/protobuf/util/json_util.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "grasp_client.h"

namespace {

namespace v1 = ::graspplan::v1;
using Clock = std::chrono::steady_clock;

double Percentile(const std::vector<double>& sorted, double p) {
  if (sorted.empty()) return 0.0;
  const size_t i = std::min(sorted.size() - 1, static_cast<size_t>(p * static_cast<double>(sorted.size())));
  return sorted[i];
}

}  // namespace

int main(int argc, char** argv) {
  std::string server = "localhost:50051", request_file;
  int concurrency = 16;
  double duration_s = 10.0, timeout_s = 10.0;
  long long max_requests = 1000000;
  bool json = false;
  CLI::App app{"graspbench: closed-loop load on graspd's PlanGrasp (N callers, fixed duration)."};
  app.add_option("--server", server, "graspd address (any gRPC target)")->capture_default_str();
  app.add_option("--request", request_file, "a PlanGraspRequest in proto3 JSON")->required();
  app.add_option("--concurrency", concurrency, "callers, each with its own channel")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  app.add_option("--duration", duration_s, "seconds of load")
      ->check(CLI::Range(0.1, 3600.0))
      ->capture_default_str();
  app.add_option("--max-requests", max_requests, "stop after this many requests in all")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--timeout", timeout_s, "deadline of each call, seconds")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_flag("--json", json, "print the summary as one JSON object");
  CLI11_PARSE(app, argc, argv);

  std::ifstream in(request_file);
  if (!in) {
    std::cerr << "graspbench: cannot read " << request_file << "\n";
    return 2;
  }
  std::ostringstream text;
  text << in.rdbuf();
  v1::PlanGraspRequest request;
  if (!google::protobuf::util::JsonStringToMessage(text.str(), &request).ok()) {
    std::cerr << "graspbench: " << request_file << ": not a PlanGraspRequest in proto3 JSON\n";
    return 2;
  }

  std::atomic<long long> issued{0};
  std::mutex mutex;
  std::vector<double> latencies_ms;
  std::map<std::string, long long> errors;
  long long not_optimal = 0;
  const Clock::time_point start = Clock::now();
  const Clock::time_point end =
      start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(duration_s));
  std::vector<std::thread> callers;
  for (int c = 0; c < concurrency; ++c) {
    callers.emplace_back([&] {
      grasp::client::GraspClient client(server);
      grasp::client::CallOptions options;
      options.timeout = std::chrono::milliseconds(static_cast<long long>(timeout_s * 1000));
      std::vector<double> mine;
      std::map<std::string, long long> my_errors;
      long long my_not_optimal = 0;
      while (Clock::now() < end && issued.fetch_add(1) < max_requests) {
        v1::PlanGraspResponse response;
        const Clock::time_point t0 = Clock::now();
        const grpc::Status s = client.PlanGrasp(request, &response, options);
        const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        if (s.ok()) {
          mine.push_back(ms);
          my_not_optimal += response.status() != v1::PLAN_STATUS_OPTIMAL;
        } else {
          ++my_errors[grasp::client::StatusCodeName(s.error_code())];
        }
      }
      std::lock_guard<std::mutex> lock(mutex);
      latencies_ms.insert(latencies_ms.end(), mine.begin(), mine.end());
      for (const auto& [code, n] : my_errors) errors[code] += n;
      not_optimal += my_not_optimal;
    });
  }
  for (std::thread& t : callers) t.join();
  const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  std::sort(latencies_ms.begin(), latencies_ms.end());
  long long error_count = 0;
  for (const auto& [code, n] : errors) error_count += n;
  const double rps = static_cast<double>(latencies_ms.size()) / elapsed;
  if (json) {
    std::printf(
        "{\"concurrency\":%d,\"duration_s\":%.3f,\"ok\":%zu,\"not_optimal\":%lld,\"errors\":%lld,"
        "\"requests_per_s\":%.1f,\"p50_ms\":%.3f,\"p90_ms\":%.3f,\"p99_ms\":%.3f,\"max_ms\":%.3f,\"error_"
        "codes\":{",
        concurrency, elapsed, latencies_ms.size(), not_optimal, error_count, rps,
        Percentile(latencies_ms, 0.5), Percentile(latencies_ms, 0.9), Percentile(latencies_ms, 0.99),
        latencies_ms.empty() ? 0.0 : latencies_ms.back());
    bool first = true;
    for (const auto& [code, n] : errors) {
      std::printf("%s\"%s\":%lld", first ? "" : ",", code.c_str(), n);
      first = false;
    }
    std::printf("}}\n");
  } else {
    std::printf("concurrency %d, %.2f s: %zu ok (%lld not OPTIMAL), %lld errors\n", concurrency, elapsed,
                latencies_ms.size(), not_optimal, error_count);
    std::printf("requests/s %.1f\nlatency ms: p50 %.3f  p90 %.3f  p99 %.3f  max %.3f\n", rps,
                Percentile(latencies_ms, 0.5), Percentile(latencies_ms, 0.9), Percentile(latencies_ms, 0.99),
                latencies_ms.empty() ? 0.0 : latencies_ms.back());
    for (const auto& [code, n] : errors) std::printf("error %s: %lld\n", code.c_str(), n);
  }
  return error_count == 0 ? 0 : 3;
}
