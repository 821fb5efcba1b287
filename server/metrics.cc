#include "metrics.h"

#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <google/protobuf/stubs/common.h>
#include <grpcpp/grpcpp.h>
#include <prometheus/collectable.h>
#include <prometheus/metric_family.h>
#include <prometheus/registry.h>
#include <sys/resource.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <vector>

#include "status_code_name.h"

namespace grasp::server {
namespace {

// Latency buckets, seconds: 100 us to 30 s, about three to a decade (plans take 0.3-5 ms on the
// built-in hand; a budget may allow seconds).
prometheus::Histogram::BucketBoundaries LatencyBuckets() {
  return {0.0001, 0.0002, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05,
          0.1,    0.2,    0.5,    1.0,   2.0,   5.0,   10.0,  30.0};
}

const char* RejectionName(Metrics::Rejection r) {
  switch (r) {
    case Metrics::Rejection::kSaturated: return "saturated";
    case Metrics::Rejection::kQueueTimeout: return "queue_timeout";
    case Metrics::Rejection::kTooManyStreams: return "too_many_streams";
    case Metrics::Rejection::kDraining: return "draining";
    case Metrics::Rejection::kUnauthenticated: return "unauthenticated";
    case Metrics::Rejection::kTooManyConnections: return "too_many_connections";
    case Metrics::Rejection::kTooManyFromPeer: return "too_many_from_peer";
    case Metrics::Rejection::kStreamFlood: return "stream_flood";
    case Metrics::Rejection::kRapidReset: return "rapid_reset";
  }
  return "other";
}

const char* FrameOutcomeName(Metrics::FrameOutcome o) {
  switch (o) {
    case Metrics::FrameOutcome::kPlanned: return "planned";
    case Metrics::FrameOutcome::kError: return "error";
    case Metrics::FrameOutcome::kSkipped: return "skipped";
  }
  return "other";
}

// The process series of Prometheus' client libraries, from /proc/self at each scrape. A value
// that cannot be read is left out (the family stays, empty), never made up.
class ProcessCollector : public prometheus::Collectable {
 public:
  std::vector<prometheus::MetricFamily> Collect() const override {
    std::vector<prometheus::MetricFamily> out;
    const auto add = [&](const char* name, const char* help, prometheus::MetricType type, std::optional<double> v) {
      prometheus::MetricFamily f;
      f.name = name;
      f.help = help;
      f.type = type;
      if (v) {
        prometheus::ClientMetric m;
        (type == prometheus::MetricType::Counter ? m.counter.value : m.gauge.value) = *v;
        f.metric.push_back(m);
      }
      out.push_back(std::move(f));
    };
    const Stat stat = ReadStat();
    const double tick = static_cast<double>(sysconf(_SC_CLK_TCK));
    const double page = static_cast<double>(sysconf(_SC_PAGESIZE));
    add("process_cpu_seconds_total", "Total user and system CPU time spent in seconds",
        prometheus::MetricType::Counter,
        stat.valid ? std::optional<double>((stat.utime + stat.stime) / tick) : std::nullopt);
    add("process_resident_memory_bytes", "Resident memory size in bytes", prometheus::MetricType::Gauge,
        stat.valid ? std::optional<double>(stat.rss_pages * page) : std::nullopt);
    add("process_virtual_memory_bytes", "Virtual memory size in bytes", prometheus::MetricType::Gauge,
        stat.valid ? std::optional<double>(stat.vsize) : std::nullopt);
    add("process_open_fds", "Number of open file descriptors", prometheus::MetricType::Gauge, OpenFds());
    rlimit limit{};
    add("process_max_fds", "Maximum number of open file descriptors (the soft limit)",
        prometheus::MetricType::Gauge,
        getrlimit(RLIMIT_NOFILE, &limit) == 0 && limit.rlim_cur != RLIM_INFINITY
            ? std::optional<double>(static_cast<double>(limit.rlim_cur))
            : std::nullopt);
    const std::optional<double> boot = BootTime();
    add("process_start_time_seconds", "Start time of the process since unix epoch in seconds",
        prometheus::MetricType::Gauge,
        stat.valid && boot ? std::optional<double>(*boot + stat.starttime / tick) : std::nullopt);
    return out;
  }

 private:
  struct Stat {
    bool valid = false;
    double utime = 0, stime = 0, starttime = 0, vsize = 0, rss_pages = 0;
  };

  // proc(5): after "pid (comm) " — comm may hold spaces and parentheses, so from the last ')' —
  // field 3 is the state; utime 14, stime 15, starttime 22, vsize 23, rss 24.
  static Stat ReadStat() {
    Stat s;
    std::ifstream in("/proc/self/stat");
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const size_t close = text.rfind(')');
    if (close == std::string::npos) return s;
    std::istringstream fields(text.substr(close + 1));
    std::vector<std::string> f;
    for (std::string v; fields >> v;) f.push_back(v);
    // f[0] is field 3, so field n is f[n − 3].
    if (f.size() < 22) return s;
    try {
      s.utime = std::stod(f[11]);
      s.stime = std::stod(f[12]);
      s.starttime = std::stod(f[19]);
      s.vsize = std::stod(f[20]);
      s.rss_pages = std::stod(f[21]);
      s.valid = true;
    } catch (const std::exception&) {
      s.valid = false;
    }
    return s;
  }

  static std::optional<double> OpenFds() {
    std::error_code ec;
    double n = 0;
    for (std::filesystem::directory_iterator it("/proc/self/fd", ec), end; !ec && it != end; it.increment(ec)) ++n;
    if (ec) return std::nullopt;
    return n - 1;  // the iterator's own descriptor
  }

  static std::optional<double> BootTime() {
    std::ifstream in("/proc/stat");
    for (std::string line; std::getline(in, line);) {
      if (line.rfind("btime ", 0) == 0) {
        try {
          return std::stod(line.substr(6));
        } catch (const std::exception&) {
          return std::nullopt;
        }
      }
    }
    return std::nullopt;
  }
};

std::string CompilerName() {
#if defined(__clang__)
  return "clang " __clang_version__;
#elif defined(__GNUC__)
  return "gcc " __VERSION__;
#else
  return "unknown";
#endif
}

}  // namespace

Metrics::Metrics(int solve_slots)
    : registry_(std::make_shared<prometheus::Registry>()),
      process_(std::make_shared<ProcessCollector>()),
      rpcs_(prometheus::BuildCounter()
                .Name("graspd_rpcs_total")
                .Help("RPCs answered, by method and gRPC status code")
                .Register(*registry_)),
      rpc_seconds_(prometheus::BuildHistogram()
                       .Name("graspd_rpc_duration_seconds")
                       .Help("Time from a call's arrival in its handler to its answer, by method")
                       .Register(*registry_)),
      rejected_(prometheus::BuildCounter()
                    .Name("graspd_rejected_requests_total")
                    .Help("Calls refused before any work: saturated (every solve slot busy and "
                          "--max-queued calls waiting), queue_timeout (no slot within --max-queue-wait), "
                          "too_many_streams (--max-streams), draining, unauthenticated; and connections closed by "
                          "graspd: too_many_connections (--max-connections), too_many_from_peer "
                          "(--max-connections-per-peer), stream_flood (more open streams than "
                          "4 x --max-streams-per-connection), rapid_reset (client stream resets too fast)")
                    .Register(*registry_)),
      solve_seconds_(prometheus::BuildHistogram()
                         .Name("graspd_solve_duration_seconds")
                         .Help("Time in the planner per solve, by hand (\"inline\": a hand sent in the "
                               "request) and solver")
                         .Register(*registry_)),
      queue_seconds_(prometheus::BuildHistogram()
                         .Name("graspd_queue_wait_seconds")
                         .Help("Time a call admitted to a solve slot waited for it in the queue")
                         .Register(*registry_)
                         .Add({}, LatencyBuckets())),
      plans_(prometheus::BuildCounter()
                 .Name("graspd_plans_total")
                 .Help("Plans answered, by hand and plan status")
                 .Register(*registry_)),
      frames_(prometheus::BuildCounter()
                  .Name("graspd_stream_frames_total")
                  .Help("StreamPlanGrasp frames: planned (answered with a plan), error (answered with "
                        "an error), skipped (replaced by a newer frame before being planned)")
                  .Register(*registry_)),
      inline_hands_(prometheus::BuildCounter()
                        .Name("graspd_inline_hands_total")
                        .Help("Hands sent in requests (hand.description), by outcome: cached (found parsed "
                              "among the last --inline-hand-cache), parsed, refused (the description)")
                        .Register(*registry_)),
      solves_in_flight_(prometheus::BuildGauge()
                            .Name("graspd_solves_in_flight")
                            .Help("Solves in progress")
                            .Register(*registry_)
                            .Add({})),
      streams_open_(prometheus::BuildGauge()
                        .Name("graspd_streams_open")
                        .Help("StreamPlanGrasp calls open")
                        .Register(*registry_)
                        .Add({})),
      solves_queued_(prometheus::BuildGauge()
                         .Name("graspd_solves_queued")
                         .Help("Calls waiting for a solve slot (at most --max-queued)")
                         .Register(*registry_)
                         .Add({})) {
  prometheus::BuildGauge()
      .Name("graspd_build_info")
      .Help("1, labelled with what this graspd is: its version, build type, compiler and the gRPC and "
            "protobuf it was built with")
      .Register(*registry_)
      .Add({{"version", GRASPPLAN_VERSION},
            {"build_type", GRASPPLAN_BUILD_TYPE},
            {"compiler", CompilerName()},
            {"grpc", grpc::Version()},
            {"protobuf", google::protobuf::internal::VersionString(GOOGLE_PROTOBUF_VERSION)}})
      .Set(1);
  prometheus::BuildGauge()
      .Name("graspd_solve_slots")
      .Help("Solves allowed at once (--max-concurrent-solves)")
      .Register(*registry_)
      .Add({})
      .Set(solve_slots);
  // The refusal reasons and frame outcomes exist from the start (at 0), so rates need no absent
  // series.
  for (Rejection r : {Rejection::kSaturated, Rejection::kQueueTimeout, Rejection::kTooManyStreams, Rejection::kDraining,
                      Rejection::kUnauthenticated, Rejection::kTooManyConnections, Rejection::kTooManyFromPeer,
                      Rejection::kStreamFlood, Rejection::kRapidReset})
    rejected_.Add({{"reason", RejectionName(r)}});
  for (FrameOutcome o : {FrameOutcome::kPlanned, FrameOutcome::kError, FrameOutcome::kSkipped})
    frames_.Add({{"outcome", FrameOutcomeName(o)}});
  for (const char* o : {"cached", "parsed", "refused"}) inline_hands_.Add({{"outcome", o}});
}

Metrics::~Metrics() = default;

template <typename T, typename... Args>
T& Metrics::Get(prometheus::Family<T>& family, const std::string& key,
                const std::map<std::string, std::string>& labels, Args&&... args) {
  const std::string cache_key = family.GetName() + '\0' + key;
  const std::lock_guard<std::mutex> lock(mutex_);
  auto it = cache_.find(cache_key);
  if (it == cache_.end())
    it = cache_.emplace(cache_key, &family.Add(labels, std::forward<Args>(args)...)).first;
  return *static_cast<T*>(it->second);
}

void Metrics::Rpc(const std::string& method, grpc::StatusCode code, double seconds) {
  const std::string code_name = StatusCodeName(code);
  Get(rpcs_, method + '\0' + code_name, {{"method", method}, {"code", code_name}}).Increment();
  Get(rpc_seconds_, method, {{"method", method}}, LatencyBuckets()).Observe(seconds);
}

void Metrics::Rejected(Rejection reason) {
  const char* name = RejectionName(reason);
  Get(rejected_, name, {{"reason", name}}).Increment();
}

void Metrics::Solve(const std::string& hand, const std::string& solver, double seconds) {
  Get(solve_seconds_, hand + '\0' + solver, {{"hand", hand}, {"solver", solver}}, LatencyBuckets())
      .Observe(seconds);
}

void Metrics::Queued(double seconds) { queue_seconds_.Observe(seconds); }

void Metrics::Waiting(int calls) { solves_queued_.Set(calls); }

void Metrics::Plan(const std::string& hand, const std::string& status) {
  Get(plans_, hand + '\0' + status, {{"hand", hand}, {"status", status}}).Increment();
}

void Metrics::Frames(FrameOutcome outcome, double count) {
  const char* name = FrameOutcomeName(outcome);
  Get(frames_, name, {{"outcome", name}}).Increment(count);
}

void Metrics::InlineHand(const char* outcome) { Get(inline_hands_, outcome, {{"outcome", outcome}}).Increment(); }

Metrics::InFlight::InFlight(prometheus::Gauge& gauge) : gauge_(gauge) { gauge_.Increment(); }
Metrics::InFlight::~InFlight() { gauge_.Decrement(); }

}  // namespace grasp::server
