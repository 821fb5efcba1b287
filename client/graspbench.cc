// graspbench: a load generator for graspd's PlanGrasp, sending the same PlanGraspRequest for a fixed
// duration (and at most a bounded number of requests), then printing requests/s, latency
// percentiles and counts per status code (text or JSON).
//  - closed loop (default): N callers, each on its own channel, call back to back;
//  - open loop (--rate R): R requests/s issued on schedule whatever the answers (asynchronous calls
//    over N channels, at most --max-in-flight unanswered; a scheduled request finding that many is
//    not sent and counted as shed), latency measured from the scheduled send time.

#include <google/protobuf/util/json_util.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <thread>

#include "exit_codes.h"
#include "grasp_client.h"
#include "graspplan/tools/v1/tool_output.pb.h"
#include "tool_figures.h"

namespace {

namespace v1 = ::graspplan::v1;
using Clock = std::chrono::steady_clock;

using grasp::tools::Percentile;
using grasp::tools::Round;

double MillisecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

graspplan::tools::v1::LatencyPercentiles Percentiles(const std::vector<double>& sorted_ms) {
  graspplan::tools::v1::LatencyPercentiles p;
  p.set_p50(Round(Percentile(sorted_ms, 0.5)));
  p.set_p90(Round(Percentile(sorted_ms, 0.9)));
  p.set_p99(Round(Percentile(sorted_ms, 0.99)));
  p.set_max(Round(sorted_ms.empty() ? 0.0 : sorted_ms.back()));
  return p;
}

// One line of proto3 JSON, zeros included.
void PrintJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.always_print_primitive_fields = true;
  options.preserve_proto_field_names = true;
  std::string out;
  (void)google::protobuf::util::MessageToJsonString(message, &out, options);
  std::printf("%s\n", out.c_str());
}

// What the calls got: latencies by status code name ("OK", "RESOURCE_EXHAUSTED", ...).
struct Tally {
  std::map<std::string, std::vector<double>> latencies_ms;
  long long not_optimal = 0;

  void Add(const grpc::Status& s, const v1::PlanGraspResponse& response, double ms) {
    latencies_ms[grasp::client::StatusCodeName(s.error_code())].push_back(ms);
    not_optimal += s.ok() && response.status() != v1::PLAN_STATUS_OPTIMAL;
  }
  void Merge(Tally&& other) {
    for (auto& [code, ms] : other.latencies_ms) {
      std::vector<double>& mine = latencies_ms[code];
      mine.insert(mine.end(), ms.begin(), ms.end());
    }
    not_optimal += other.not_optimal;
  }
  void Sort() {
    for (auto& [code, ms] : latencies_ms) std::sort(ms.begin(), ms.end());
  }
  [[nodiscard]] const std::vector<double>& Ok() const {
    static const std::vector<double> kNone;
    const auto it = latencies_ms.find("OK");
    return it == latencies_ms.end() ? kNone : it->second;
  }
  [[nodiscard]] long long Errors() const {
    long long n = 0;
    for (const auto& [code, ms] : latencies_ms) n += code == "OK" ? 0 : static_cast<long long>(ms.size());
    return n;
  }
  // status_codes and latency_ms (every code, OK included), error_codes (the others).
  void FillByCode(graspplan::tools::v1::BenchSummary* summary) const {
    for (const auto& [code, ms] : latencies_ms) {
      const auto n = static_cast<uint32_t>(ms.size());
      (*summary->mutable_status_codes())[code] = n;
      if (code != "OK") (*summary->mutable_error_codes())[code] = n;
      (*summary->mutable_latency_ms())[code] = Percentiles(ms);
    }
  }
  void PrintByCode() const {
    for (const auto& [code, ms] : latencies_ms)
      std::printf("%s: %zu, latency ms p50 %.3f  p90 %.3f  p99 %.3f  max %.3f\n", code.c_str(), ms.size(),
                  Percentile(ms, 0.5), Percentile(ms, 0.9), Percentile(ms, 0.99), ms.empty() ? 0.0 : ms.back());
  }
};

// The fields both loops fill alike: OK answers, their rate and latency, errors, per code.
void FillCommon(const Tally& tally, double rps, graspplan::tools::v1::BenchSummary* summary) {
  const std::vector<double>& ok = tally.Ok();
  summary->set_ok(static_cast<uint32_t>(ok.size()));
  summary->set_not_optimal(static_cast<uint32_t>(tally.not_optimal));
  summary->set_errors(static_cast<uint32_t>(tally.Errors()));
  summary->set_requests_per_s(Round(rps));
  const graspplan::tools::v1::LatencyPercentiles p = Percentiles(ok);
  summary->set_p50_ms(p.p50());
  summary->set_p90_ms(p.p90());
  summary->set_p99_ms(p.p99());
  summary->set_max_ms(p.max());
  tally.FillByCode(summary);
}

struct Settings {
  std::string server;
  int concurrency = 16;
  double duration_s = 10.0, timeout_s = 10.0, rate = 0.0;
  long long max_requests = 1000000;
  int max_in_flight = 2000;
  bool json = false;
};

Clock::duration Seconds(double s) {
  return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
}

int RunClosedLoop(const Settings& o, const v1::PlanGraspRequest& request) {
  std::atomic<long long> issued{0};
  std::mutex mutex;
  Tally tally;
  const Clock::time_point start = Clock::now();
  const Clock::time_point end = start + Seconds(o.duration_s);
  std::vector<std::thread> callers;
  for (int c = 0; c < o.concurrency; ++c) {
    callers.emplace_back([&] {
      grasp::client::GraspClient client(o.server);
      grasp::client::CallOptions options;
      options.timeout = std::chrono::milliseconds(static_cast<long long>(o.timeout_s * 1000));
      Tally mine;
      while (Clock::now() < end && issued.fetch_add(1) < o.max_requests) {
        v1::PlanGraspResponse response;
        const Clock::time_point t0 = Clock::now();
        const grpc::Status s = client.PlanGrasp(request, &response, options);
        mine.Add(s, response, MillisecondsSince(t0));
      }
      std::lock_guard<std::mutex> lock(mutex);
      tally.Merge(std::move(mine));
    });
  }
  for (std::thread& t : callers) t.join();
  const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  tally.Sort();
  const std::vector<double>& ok = tally.Ok();
  const long long error_count = tally.Errors();
  const double rps = static_cast<double>(ok.size()) / elapsed;
  if (o.json) {
    graspplan::tools::v1::BenchSummary summary;
    summary.set_mode("closed");
    summary.set_concurrency(static_cast<uint32_t>(o.concurrency));
    summary.set_duration_s(Round(elapsed));
    FillCommon(tally, rps, &summary);
    PrintJson(summary);
  } else {
    std::printf("concurrency %d, %.2f s: %zu ok (%lld not OPTIMAL), %lld errors\n", o.concurrency, elapsed,
                ok.size(), tally.not_optimal, error_count);
    std::printf("requests/s %.1f\nlatency ms: p50 %.3f  p90 %.3f  p99 %.3f  max %.3f\n", rps, Percentile(ok, 0.5),
                Percentile(ok, 0.9), Percentile(ok, 0.99), ok.empty() ? 0.0 : ok.back());
    for (const auto& [code, ms] : tally.latencies_ms)
      if (code != "OK") std::printf("error %s: %zu\n", code.c_str(), ms.size());
  }
  return error_count == 0 ? grasp::exit_code::kOk : grasp::exit_code::kRpcError;
}

// One asynchronous call in flight; deleted by its completion callback.
struct OpenCall {
  grpc::ClientContext context;
  v1::PlanGraspResponse response;
  Clock::time_point scheduled;
};

// Each channel its own connection (gRPC otherwise shares one between channels to one target).
std::vector<std::unique_ptr<v1::GraspPlannerService::Stub>> OpenLoopStubs(const Settings& o) {
  std::vector<std::unique_ptr<v1::GraspPlannerService::Stub>> stubs;
  for (int c = 0; c < o.concurrency; ++c) {
    grpc::ChannelArguments args;
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
    args.SetServiceConfigJSON(grasp::client::ServiceConfigJson({}));  // round_robin over every address
    stubs.push_back(
        v1::GraspPlannerService::NewStub(grpc::CreateCustomChannel(grasp::client::RotateAddresses(o.server, c),
                                                            grpc::InsecureChannelCredentials(), args)));
  }
  return stubs;
}

// What an open-loop run saw: the answers, the schedule kept and shed.
struct OpenLoopRun {
  Tally tally;
  int peak_in_flight = 0;
  long long issued = 0, shed = 0;
  std::vector<double> lag_ms;  // how late each call was sent after its scheduled time
  double elapsed = 0.0;        // s
};

void PrintOpenLoop(const Settings& o, OpenLoopRun& run) {
  run.tally.Sort();
  std::sort(run.lag_ms.begin(), run.lag_ms.end());
  const std::vector<double>& ok = run.tally.Ok();
  const std::vector<double>& lag_ms = run.lag_ms;
  const long long error_count = run.tally.Errors();
  const double offered = static_cast<double>(run.issued) / run.elapsed,
               rps = static_cast<double>(ok.size()) / run.elapsed;
  if (o.json) {
    graspplan::tools::v1::BenchSummary summary;
    summary.set_mode("open");
    summary.set_rate(o.rate);
    summary.set_concurrency(static_cast<uint32_t>(o.concurrency));
    summary.set_duration_s(Round(run.elapsed));
    summary.set_issued(static_cast<uint32_t>(run.issued));
    summary.set_shed(static_cast<uint32_t>(run.shed));
    summary.set_peak_in_flight(static_cast<uint32_t>(run.peak_in_flight));
    summary.set_offered_per_s(Round(offered));
    FillCommon(run.tally, rps, &summary);
    summary.set_send_lag_p99_ms(Round(Percentile(lag_ms, 0.99)));
    summary.set_send_lag_max_ms(Round(lag_ms.empty() ? 0.0 : lag_ms.back()));
    PrintJson(summary);
  } else {
    std::printf("open loop at %.1f/s over %d channels, %.2f s: %lld issued (%.1f/s), %lld shed, peak %d in flight\n",
                o.rate, o.concurrency, run.elapsed, run.issued, offered, run.shed, run.peak_in_flight);
    std::printf("%zu ok (%lld not OPTIMAL, %.1f/s), %lld errors; sent late by p99 %.3f ms, max %.3f ms\n", ok.size(),
                run.tally.not_optimal, rps, error_count, Percentile(lag_ms, 0.99), lag_ms.empty() ? 0.0 : lag_ms.back());
    run.tally.PrintByCode();
  }
}

int RunOpenLoop(const Settings& o, const v1::PlanGraspRequest& request) {
  const std::vector<std::unique_ptr<v1::GraspPlannerService::Stub>> stubs = OpenLoopStubs(o);
  std::mutex mutex;
  std::condition_variable done;
  OpenLoopRun run;
  int in_flight = 0;
  const auto timeout = std::chrono::milliseconds(static_cast<long long>(o.timeout_s * 1000));
  const double period_s = 1.0 / o.rate;
  const Clock::time_point start = Clock::now();
  const Clock::time_point end = start + Seconds(o.duration_s);
  Clock::time_point last = start;
  for (long long n = 0; n < o.max_requests; ++n) {
    const Clock::time_point at = start + Seconds(period_s * static_cast<double>(n));
    if (at >= end) break;
    std::this_thread::sleep_until(at);
    last = at;
    {
      std::lock_guard<std::mutex> lock(mutex);
      if (in_flight >= o.max_in_flight) {
        ++run.shed;
        continue;
      }
      run.peak_in_flight = std::max(run.peak_in_flight, ++in_flight);
    }
    auto* call = new OpenCall;
    call->scheduled = at;
    call->context.set_deadline(std::chrono::system_clock::now() + timeout);
    run.lag_ms.push_back(MillisecondsSince(at));
    ++run.issued;
    stubs[static_cast<size_t>(n) % stubs.size()]->async()->PlanGrasp(
        &call->context, &request, &call->response, [&, call](grpc::Status s) {
          const double ms = MillisecondsSince(call->scheduled);
          std::lock_guard<std::mutex> lock(mutex);
          run.tally.Add(s, call->response, ms);
          delete call;
          if (--in_flight == 0) done.notify_all();
        });
  }
  run.elapsed = std::max(1e-9, std::chrono::duration<double>(last - start).count() + period_s);
  {
    // Every call has a deadline: the last answer is due within the timeout (plus a margin).
    std::unique_lock<std::mutex> lock(mutex);
    if (!done.wait_for(lock, timeout + std::chrono::seconds(5), [&] { return in_flight == 0; })) {
      std::cerr << "graspbench: " << in_flight << " calls still unanswered past their deadline\n";
      std::fflush(nullptr);
      std::_Exit(3);
    }
  }
  PrintOpenLoop(o, run);
  return run.tally.Errors() == 0 ? grasp::exit_code::kOk : grasp::exit_code::kRpcError;
}

}  // namespace

int main(int argc, char** argv) {
  Settings o;
  o.server = "localhost:50051";
  std::string request_file;
  CLI::App app{
      "graspbench: load on graspd's PlanGrasp for a fixed duration: closed loop (N callers back to back) or, "
      "with --rate, open loop (requests issued on schedule whatever the answers).\n"
      "Exit code 0 if every call answered OK, 3 if any did not (counts per status code are printed)."};
  app.add_option("--server", o.server,
                 "graspd address: any gRPC target; calls go round_robin over every address it names or resolves to")
      ->capture_default_str();
  app.add_option("--request", request_file, "a PlanGraspRequest in proto3 JSON")->required();
  app.add_option("--concurrency", o.concurrency,
                 "callers, each with its own channel (open loop: channels, each its own connection, "
                 "the calls spread over them in turn)")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  app.add_option("--duration", o.duration_s, "seconds of load")
      ->check(CLI::Range(0.1, 3600.0))
      ->capture_default_str();
  app.add_option("--max-requests", o.max_requests, "stop after this many requests in all")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--timeout", o.timeout_s, "deadline of each call, seconds")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--rate", o.rate,
                 "open loop: requests per second, issued on schedule whatever the answers (0 = closed loop); "
                 "latencies count from the scheduled send time")
      ->check(CLI::Range(0.0, 1e6))
      ->capture_default_str();
  app.add_option("--max-in-flight", o.max_in_flight,
                 "open loop: unanswered calls at most; a scheduled request finding that many is shed (not sent)")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  app.add_flag("--json", o.json, "print the summary as one JSON object");
  app.set_version_flag("--version", "graspbench " GRASPPLAN_VERSION);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? grasp::exit_code::kOk : grasp::exit_code::kUsage;
  }

  std::ifstream in(request_file);
  if (!in) {
    std::cerr << "graspbench: cannot read " << request_file << "\n";
    return grasp::exit_code::kUsage;
  }
  std::ostringstream text;
  text << in.rdbuf();
  v1::PlanGraspRequest request;
  if (!google::protobuf::util::JsonStringToMessage(text.str(), &request).ok()) {
    std::cerr << "graspbench: " << request_file << ": not a PlanGraspRequest in proto3 JSON\n";
    return grasp::exit_code::kUsage;
  }
  return o.rate > 0 ? RunOpenLoop(o, request) : RunClosedLoop(o, request);
}
