#pragma once

// graspd's Prometheus metrics: what the service counts and times, in a registry that graspd's
// --metrics-listen endpoint serves (prometheus-cpp; the text exposition format at /metrics).
//
//   graspd_rpcs_total{method,code}                   RPCs answered, by method and status code
//   graspd_rpc_duration_seconds{method}              their latency (histogram)
//   graspd_rejected_requests_total{reason}           calls refused before any work: saturated,
//                                                    queue_timeout, too_many_streams, draining,
//                                                    unauthenticated;
//                                                    connections closed by the gate:
//                                                    too_many_connections, too_many_from_peer,
//                                                    stream_flood, rapid_reset
//   graspd_solves_in_flight                          solves in progress now
//   graspd_solve_slots                               --max-concurrent-solves
//   graspd_queue_wait_seconds                        time admitted calls waited for a slot (histogram)
//   graspd_solves_queued                             calls waiting for a slot now
//   graspd_solve_duration_seconds{hand,solver}       time in the planner per solve (histogram)
//   graspd_plans_total{hand,status}                  plans answered, by hand and PlanStatus
//   graspd_streams_open                              StreamPlanGrasp calls open now
//   graspd_stream_frames_total{outcome}              stream frames: planned, error, skipped
//   graspd_build_info{version,build_type,compiler,grpc,protobuf}  1: what this graspd is
//
// and, read from /proc/self at each scrape (process()), the series every Prometheus client exposes
// for its process (the names of Prometheus' own client libraries):
//
//   process_cpu_seconds_total                        user + system CPU time
//   process_resident_memory_bytes, process_virtual_memory_bytes
//   process_open_fds, process_max_fds                descriptors open, and the soft limit
//   process_start_time_seconds                       since the Unix epoch
//
// `hand` is a server hand's id, or "inline" for every hand sent in a request (so that clients
// cannot grow the label set). Every method is safe to call from any thread.

#include <grpcpp/support/status.h>

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>

namespace prometheus {
class Collectable;
class Counter;
class Gauge;
class Histogram;
class Registry;
template <typename T>
class Family;
}  // namespace prometheus

namespace grasp::server {

class Metrics {
 public:
  enum class Rejection {
    kSaturated,
    kQueueTimeout,
    kTooManyStreams,
    kDraining,
    kUnauthenticated,
    kTooManyConnections,
    kTooManyFromPeer,
    kStreamFlood,
    kRapidReset
  };
  enum class FrameOutcome { kPlanned, kError, kSkipped };

  explicit Metrics(int solve_slots = 0);
  ~Metrics();
  Metrics(const Metrics&) = delete;
  Metrics& operator=(const Metrics&) = delete;

  /// The registry to expose (prometheus::Exposer::RegisterCollectable).
  [[nodiscard]] std::shared_ptr<prometheus::Registry> registry() const { return registry_; }
  /// The process series, collected at each scrape: to expose beside registry().
  [[nodiscard]] std::shared_ptr<prometheus::Collectable> process() const { return process_; }

  void Rpc(const std::string& method, grpc::StatusCode code, double seconds);
  void Rejected(Rejection reason);
  void Solve(const std::string& hand, const std::string& solver, double seconds);
  void Plan(const std::string& hand, const std::string& status);
  void Queued(double seconds);
  void Waiting(int calls);
  void Frames(FrameOutcome outcome, double count = 1);
  /// An inline hand resolved: "cached" (found parsed), "parsed" or "refused" (its description).
  void InlineHand(const char* outcome);

  /// One more in a gauge for as long as it lives.
  class InFlight {
   public:
    explicit InFlight(prometheus::Gauge& gauge);
    ~InFlight();
    InFlight(const InFlight&) = delete;
    InFlight& operator=(const InFlight&) = delete;

   private:
    prometheus::Gauge& gauge_;
  };
  /// graspd_solves_in_flight while the result lives.
  [[nodiscard]] InFlight SolveInProgress() { return InFlight(solves_in_flight_); }
  /// graspd_streams_open while the result lives.
  [[nodiscard]] InFlight StreamOpen() { return InFlight(streams_open_); }

 private:
  // Family::Add looks the label set up under the family's lock each time; the metrics of a label
  // set are looked up once and kept here (a family's metrics live as long as the registry).
  template <typename T, typename... Args>
  T& Get(prometheus::Family<T>& family, const std::string& key, const std::map<std::string, std::string>& labels,
         Args&&... args);

  std::shared_ptr<prometheus::Registry> registry_;
  std::shared_ptr<prometheus::Collectable> process_;
  prometheus::Family<prometheus::Counter>& rpcs_;
  prometheus::Family<prometheus::Histogram>& rpc_seconds_;
  prometheus::Family<prometheus::Counter>& rejected_;
  prometheus::Family<prometheus::Histogram>& solve_seconds_;
  prometheus::Histogram& queue_seconds_;
  prometheus::Family<prometheus::Counter>& plans_;
  prometheus::Family<prometheus::Counter>& frames_;
  prometheus::Family<prometheus::Counter>& inline_hands_;
  prometheus::Gauge& solves_in_flight_;
  prometheus::Gauge& streams_open_;
  prometheus::Gauge& solves_queued_;
  std::mutex mutex_;
  std::unordered_map<std::string, void*> cache_;
};

}  // namespace grasp::server
