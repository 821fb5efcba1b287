// Scale-out on loopback: graspd replicas behind one client channel (round_robin and the retry
// policy of grasp::client::MakeChannel) and the Prometheus endpoint that counts what each replica
// did. Which replica answered a call is the client's own record (ClientContext::peer); the
// replicas' metrics must agree with it.

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <iostream>
#include <sstream>
#include <map>
#include <memory>
#include <mutex>
#include <thread>

#include "grasp_client.h"
#include "process.h"
#include "sanitized.h"

namespace grasp::testing {
namespace {

namespace v1 = ::graspplan::v1;
using Clock = std::chrono::steady_clock;
using grpc::StatusCode;

// 3,000 calls; a fifth of them under a sanitizer (each call is ~10x slower there, and
// what a sanitizer looks for needs no more).
constexpr int kCalls = kSanitized ? 600 : 3000;
constexpr int kCallers = 4;

// A graspd on a free loopback port with its metrics endpoint on another. As many solve slots as
// there are callers: round_robin may send every caller's call to one replica at once, and a
// saturated replica's RESOURCE_EXHAUSTED is an answer (not retried), which is not what these
// tests are about.
class Replica {
 public:
  explicit Replica(std::vector<std::string> extra = {}, int solve_slots = kCallers) {
    std::vector<std::string> args = {"--max-concurrent-solves", std::to_string(solve_slots)};
    args.insert(args.end(), extra.begin(), extra.end());
    process_ = std::make_unique<GraspdProcess>(args, /*metrics=*/true);
  }
  GraspdProcess& process() { return *process_; }
  [[nodiscard]] bool serving() const { return process_->serving() && metrics_port() > 0; }
  [[nodiscard]] std::string peer() const { return "ipv4:" + process_->address(); }
  [[nodiscard]] int metrics_port() const { return process_->metrics_port(); }
  // The body of a scrape of /metrics.
  [[nodiscard]] std::string Scrape() const { return ScrapeMetrics(metrics_port()); }
  [[nodiscard]] double Metric(const std::string& series) const { return MetricValue(Scrape(), series); }

 private:
  std::unique_ptr<GraspdProcess> process_;
};

std::string Target(const std::vector<Replica*>& replicas) {
  std::string target = "ipv4:";
  for (size_t i = 0; i < replicas.size(); ++i)
    target += (i ? "," : "") + replicas[i]->process().address();
  return target;
}

constexpr char kPlanOk[] = R"(graspd_rpcs_total{code="OK",method="PlanGrasp"})";

// `total` PlanGrasp calls of the paper request from `callers` threads over one channel; `at(n)` is
// called by the thread that completed the n-th call (1-based) before it starts another.
struct CallTally {
  std::map<std::string, int> ok_by_peer;
  std::map<StatusCode, int> failures;
  int ok = 0;
  int in_flight_at_kill = -1;
};

class Caller {
 public:
  Caller(std::shared_ptr<grpc::Channel> channel, int total, int callers)
      : stub_(v1::GraspPlannerService::NewStub(std::move(channel))), total_(total), callers_(callers) {}

  // Runs every call; `event` runs once, in its own thread, when `trigger_after` calls have completed.
  CallTally Go(int trigger_after, const std::function<void(Caller&)>& event) {
    std::vector<std::thread> threads;
    for (int t = 0; t < callers_; ++t) threads.emplace_back([this] { Loop(); });
    std::thread side;
    if (event) {
      side = std::thread([&] {
        while (completed_.load() < trigger_after && completed_.load() + failed_.load() < total_)
          std::this_thread::sleep_for(std::chrono::milliseconds(1));
        event(*this);
      });
    }
    for (std::thread& t : threads) t.join();
    if (side.joinable()) side.join();
    return run_;
  }
  // Calls started and not yet answered.
  [[nodiscard]] int InFlight() const { return started_.load() - completed_.load() - failed_.load(); }
  [[nodiscard]] int Answered() const { return completed_.load() + failed_.load(); }
  void RecordInFlightAtKill(int n) {
    const std::lock_guard<std::mutex> lock(mutex_);
    run_.in_flight_at_kill = n;
  }

 private:
  void Loop() {
    const v1::PlanGraspRequest request = PaperRequest();
    while (next_.fetch_add(1) < total_) {
      grpc::ClientContext context;
      context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
      v1::PlanGraspResponse response;
      ++started_;
      const grpc::Status status = stub_->PlanGrasp(&context, request, &response);
      {
        const std::lock_guard<std::mutex> lock(mutex_);
        if (status.ok()) {
          ++run_.ok_by_peer[context.peer()];
          ++run_.ok;
        } else {
          ++run_.failures[status.error_code()];
        }
      }
      (status.ok() ? completed_ : failed_)++;
    }
  }

  std::unique_ptr<v1::GraspPlannerService::Stub> stub_;
  const int total_, callers_;
  std::atomic<int> next_{0}, started_{0}, completed_{0}, failed_{0};
  std::mutex mutex_;
  CallTally run_;
};

void Report(const char* what, const CallTally& run) {
  std::cout << "[ info     ] " << what << ": " << run.ok << " OK";
  for (const auto& [peer, n] : run.ok_by_peer) std::cout << ", " << peer << " " << n;
  for (const auto& [code, n] : run.failures) std::cout << ", " << StatusCodeName(code) << " " << n;
  if (run.in_flight_at_kill >= 0) std::cout << "; " << run.in_flight_at_kill << " in flight at the kill";
  std::cout << "\n";
}

// Stops a replica (SIGSTOP) so that the calls it is sent hang, waits until no call has been
// answered for a while (every caller is then waiting on it), then kills it (SIGKILL) with those
// calls in flight: the way a machine or a pod dies under load, made repeatable.
void FreezeThenKill(Caller& caller, Replica& replica) {
  kill(replica.process().pid(), SIGSTOP);
  const auto quiet = std::chrono::milliseconds(300 * kSlowdown);
  const auto end = Clock::now() + std::chrono::seconds(30);
  int answered = caller.Answered();
  auto since = Clock::now();
  while (Clock::now() < end && Clock::now() - since < quiet) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (caller.Answered() != answered) {
      answered = caller.Answered();
      since = Clock::now();
    }
  }
  caller.RecordInFlightAtKill(caller.InFlight());
  kill(replica.process().pid(), SIGKILL);
  replica.process().WaitForExit(std::chrono::seconds(10));
}

// 3,000 calls over three replicas: each answers at least a fifth, and each replica's own count of
// the calls it answered equals the client's.
TEST(LoadBalancing, RoundRobinSpreadsCallsOverThreeReplicas) {
  Replica a, b, c;
  ASSERT_TRUE(a.serving() && b.serving() && c.serving());
  Caller caller(client::MakeChannel(Target({&a, &b, &c})), kCalls, kCallers);
  const CallTally run = caller.Go(0, nullptr);
  Report("three replicas", run);
  EXPECT_EQ(run.ok, kCalls);
  EXPECT_TRUE(run.failures.empty());
  ASSERT_EQ(run.ok_by_peer.size(), 3u);
  for (Replica* r : {&a, &b, &c}) {
    const int answered = run.ok_by_peer.count(r->peer()) ? run.ok_by_peer.at(r->peer()) : 0;
    EXPECT_GE(answered, kCalls / 5) << r->peer();
    EXPECT_EQ(r->Metric(kPlanOk), answered) << r->peer();
  }
}

// A multi-address target starts at an address the caller picks: every rotation keeps the addresses,
// and others than the first come first.
TEST(LoadBalancing, AMultiAddressTargetIsRotated) {
  const std::string target = "ipv4:127.0.0.1:1,127.0.0.1:2,127.0.0.1:3";
  EXPECT_EQ(client::RotateAddresses(target, 0), target);
  EXPECT_EQ(client::RotateAddresses(target, 1), "ipv4:127.0.0.1:2,127.0.0.1:3,127.0.0.1:1");
  EXPECT_EQ(client::RotateAddresses(target, 5), "ipv4:127.0.0.1:3,127.0.0.1:1,127.0.0.1:2");
  EXPECT_EQ(client::RotateAddresses("ipv6:[::1]:1,[::1]:2", 1), "ipv6:[::1]:2,[::1]:1");
  for (const char* unchanged : {"127.0.0.1:1", "ipv4:127.0.0.1:1", "dns:///graspd:50051", "localhost:5"})
    EXPECT_EQ(client::RotateAddresses(unchanged, 1), unchanged);
}

// One-shot clients (a graspctl process per plan, as scripts run it) naming three replicas spread
// their calls: with each channel starting at a random address, 24 processes all landing on one
// replica has probability 3 · 3^-24 ≈ 1e-11.
TEST(LoadBalancing, OneShotClientsSpreadOverTheReplicas) {
  Replica a, b, c;
  ASSERT_TRUE(a.serving() && b.serving() && c.serving());
  const std::string request = std::string(GRASP_TEST_DATA_DIR) + "/paper_sphere.request.json";
  constexpr int kProcesses = 24;
  for (int i = 0; i < kProcesses; ++i) {
    const CommandResult r = RunCommand({GRASPCTL_PATH, "--server", Target({&a, &b, &c}), "plan", request});
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  double total = 0;
  int used = 0;
  for (Replica* r : {&a, &b, &c}) {
    const double n = r->Metric(kPlanOk);
    total += n;
    used += n > 0;
  }
  EXPECT_EQ(total, kProcesses);
  EXPECT_GE(used, 2);
}

// The same with one replica dying mid-run with calls in flight: the retry policy sends those calls
// to the others and every call succeeds; the dead replica answers nothing after its death.
TEST(LoadBalancing, AReplicaKilledMidRunLosesNoCall) {
  Replica a, b, c;
  ASSERT_TRUE(a.serving() && b.serving() && c.serving());
  Caller caller(client::MakeChannel(Target({&a, &b, &c})), kCalls, kCallers);
  const CallTally run = caller.Go(kCalls / 3, [&](Caller& k) { FreezeThenKill(k, c); });
  Report("one killed, with retries", run);
  EXPECT_EQ(run.ok, kCalls);
  EXPECT_TRUE(run.failures.empty()) << run.failures.size() << " codes failed, e.g. "
                                    << (run.failures.empty() ? "" : StatusCodeName(run.failures.begin()->first));
  EXPECT_GE(run.in_flight_at_kill, 1) << "the kill found no call in flight: the test proved nothing";
  EXPECT_FALSE(c.process().Alive());
  // The survivors counted what the client says they answered; the dead one answered the rest.
  int survivors = 0;
  for (Replica* r : {&a, &b}) {
    const int answered = run.ok_by_peer.count(r->peer()) ? run.ok_by_peer.at(r->peer()) : 0;
    EXPECT_EQ(r->Metric(kPlanOk), answered) << r->peer();
    survivors += answered;
  }
  const int by_dead = run.ok_by_peer.count(c.peer()) ? run.ok_by_peer.at(c.peer()) : 0;
  EXPECT_EQ(survivors + by_dead, kCalls);
  EXPECT_GT(by_dead, 0);
  EXPECT_LE(by_dead, kCalls / 3 + kCallers);  // nothing after the freeze at a third of the run
}

// The control: without retries the calls in flight on the killed replica fail UNAVAILABLE, so it
// is the retry policy that saves them above.
TEST(LoadBalancing, WithoutRetriesTheCallsInFlightOnAKilledReplicaFail) {
  Replica a, b, c;
  ASSERT_TRUE(a.serving() && b.serving() && c.serving());
  client::ChannelPolicy no_retries;
  no_retries.max_attempts = 1;
  Caller caller(client::MakeChannel(Target({&a, &b, &c}), {}, no_retries), kCalls / 3, kCallers);
  const CallTally run = caller.Go(kCalls / 9, [&](Caller& k) { FreezeThenKill(k, c); });
  Report("one killed, no retries", run);
  ASSERT_GE(run.in_flight_at_kill, 1);
  int failed = 0;
  for (const auto& [code, n] : run.failures) {
    EXPECT_EQ(code, StatusCode::UNAVAILABLE) << StatusCodeName(code);
    failed += n;
  }
  EXPECT_GE(failed, 1);
  // Those in flight, and at most one more per caller sent in the moment before the channel saw
  // the connection gone.
  EXPECT_LE(failed, run.in_flight_at_kill + kCallers);
  EXPECT_EQ(run.ok + failed, kCalls / 3);
}

TEST(LoadBalancing, PolicyIsChecked) {
  client::ChannelPolicy bad;
  bad.load_balancing = "least_request";
  EXPECT_THROW((void)client::ServiceConfigJson(bad), std::invalid_argument);
  bad = {};
  bad.max_attempts = 6;  // gRPC caps attempts at 5
  EXPECT_THROW((void)client::ServiceConfigJson(bad), std::invalid_argument);
  // graspctl refuses the same, exit 2.
  const CommandResult r = RunCommand({GRASPCTL_PATH, "--lb-policy", "least_request", "hands"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  // And balances over any target list: three replicas, three ListHands via round_robin.
  Replica a, b, c;
  ASSERT_TRUE(a.serving() && b.serving() && c.serving());
  for (int i = 0; i < 3; ++i) {
    const CommandResult h = RunCommand({GRASPCTL_PATH, "--server", Target({&a, &b, &c}), "hands"});
    EXPECT_EQ(h.exit_code, 0) << h.err;
  }
}

// What the metrics endpoint counts, call by call, against what the calls were answered.
TEST(Metrics, EndpointCountsCallsSolvesRejectionsAndFrames) {
  const std::string dir = MakeTempDir();
  WriteFile(dir + "/tokens", "metrics-test-token\n");
  Replica r({"--auth-tokens", dir + "/tokens", "--max-queued", "0"}, 1);  // refused at once
  ASSERT_TRUE(r.serving()) << r.process().log();
  client::GraspClient c(r.process().address());
  client::CallOptions with_token;
  with_token.token = "metrics-test-token";

  // Before any call: the fixed series exist at zero, the slot gauge is the flag.
  const std::string empty = r.Scrape();
  EXPECT_EQ(MetricValue(empty, "graspd_solve_slots"), 1);
  EXPECT_EQ(MetricValue(empty, "graspd_solves_in_flight"), 0);
  EXPECT_EQ(MetricValue(empty, R"(graspd_rejected_requests_total{reason="saturated"})"), 0);
  EXPECT_TRUE(std::isnan(MetricValue(empty, kPlanOk)));
  const std::string http = HttpGet(r.metrics_port(), "/metrics");
  EXPECT_EQ(http.rfind("HTTP/1.1 200", 0), 0u) << http.substr(0, 80);
  EXPECT_NE(http.find("text/plain"), std::string::npos);

  // Five plans on the built-in hand, one inline hand, one unknown hand, one invalid request.
  constexpr int kPlans = 5;
  for (int i = 0; i < kPlans; ++i) {
    v1::PlanGraspResponse response;
    ASSERT_TRUE(c.PlanGrasp(PaperRequest(), &response, with_token).ok());
    ASSERT_EQ(response.status(), v1::PLAN_STATUS_OPTIMAL);
  }
  const v1::PlanGraspRequest inline_hand = InlineDclawRequest();
  v1::PlanGraspResponse inline_response;
  ASSERT_TRUE(c.PlanGrasp(inline_hand, &inline_response, with_token).ok());
  v1::PlanGraspRequest unknown = PaperRequest();
  unknown.mutable_hand()->set_hand_id("no-such-hand");
  v1::PlanGraspResponse ignored;
  EXPECT_EQ(c.PlanGrasp(unknown, &ignored, with_token).error_code(), StatusCode::NOT_FOUND);
  v1::PlanGraspRequest invalid = PaperRequest();
  invalid.mutable_options()->set_num_starts(-1);
  EXPECT_EQ(c.PlanGrasp(invalid, &ignored, with_token).error_code(), StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(c.PlanGrasp(PaperRequest(), &ignored).error_code(), StatusCode::UNAUTHENTICATED);

  // Saturation: slow IPOPT plans from six callers at once on one slot and no queue; some are refused.
  std::atomic<int> exhausted{0};
  std::atomic<int> ok{0}, ok_optimal{0};
  {
    std::vector<std::thread> threads;
    for (int i = 0; i < 6; ++i) {
      threads.emplace_back([&] {
        client::GraspClient own(r.process().address());
        v1::PlanGraspRequest slow = PaperRequest();
        slow.mutable_options()->set_solver(v1::SOLVER_IPOPT);
        v1::PlanGraspResponse response;
        const grpc::Status s = own.PlanGrasp(slow, &response, with_token);
        if (s.error_code() == StatusCode::RESOURCE_EXHAUSTED) ++exhausted;
        if (s.ok()) ++ok;
        if (s.ok() && response.status() == v1::PLAN_STATUS_OPTIMAL) ++ok_optimal;
      });
    }
    for (std::thread& t : threads) t.join();
  }
  ASSERT_GE(exhausted.load(), 1);

  // A stream of four frames, all planned.
  {
    grpc::ClientContext context;
    context.AddMetadata("authorization", "Bearer metrics-test-token");
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60 * kSlowdown));
    auto stream = c.StreamPlanGrasp(&context);
    v1::PlanGraspResponse answer;
    for (int i = 0; i < 4; ++i) {
      ASSERT_TRUE(stream->Write(PaperRequest()));
      ASSERT_TRUE(stream->Read(&answer));  // lock step: none skipped
      EXPECT_FALSE(answer.has_error());
    }
    stream->WritesDone();
    EXPECT_FALSE(stream->Read(&answer));
    ASSERT_TRUE(stream->Finish().ok());
  }

  const std::string m = r.Scrape();
  const double builtin_plans = kPlans + ok.load() + 4;  // every answered plan of the built-in hand
  EXPECT_EQ(MetricValue(m, kPlanOk), kPlans + 1 + ok.load());
  EXPECT_EQ(MetricValue(m, R"(graspd_rpcs_total{code="NOT_FOUND",method="PlanGrasp"})"), 1);
  EXPECT_EQ(MetricValue(m, R"(graspd_rpcs_total{code="INVALID_ARGUMENT",method="PlanGrasp"})"), 1);
  EXPECT_EQ(MetricValue(m, R"(graspd_rpcs_total{code="UNAUTHENTICATED",method="PlanGrasp"})"), 1);
  EXPECT_EQ(MetricValue(m, R"(graspd_rpcs_total{code="RESOURCE_EXHAUSTED",method="PlanGrasp"})"),
            exhausted.load());
  EXPECT_EQ(MetricValue(m, R"(graspd_rpcs_total{code="OK",method="StreamPlanGrasp"})"), 1);
  EXPECT_EQ(MetricValue(m, R"(graspd_rejected_requests_total{reason="saturated"})"), exhausted.load());
  EXPECT_EQ(MetricValue(m, R"(graspd_rejected_requests_total{reason="unauthenticated"})"), 1);
  EXPECT_EQ(MetricValue(m, R"(graspd_rejected_requests_total{reason="too_many_streams"})"), 0);
  EXPECT_EQ(MetricValue(m, R"(graspd_plans_total{hand="bh3",status="PLAN_STATUS_OPTIMAL"})"),
            kPlans + ok_optimal.load() + 4);
  EXPECT_EQ(MetricValue(m, std::string(R"(graspd_plans_total{hand="inline",status=")") +
                               v1::PlanStatus_Name(inline_response.status()) + "\"}"),
            1);
  EXPECT_TRUE(std::isnan(MetricValue(m, R"(graspd_plans_total{hand="no-such-hand",status="PLAN_STATUS_OPTIMAL"})")));
  EXPECT_TRUE(std::isnan(MetricValue(m, R"(graspd_plans_total{hand="dclaw-inline",status="PLAN_STATUS_OPTIMAL"})")));
  EXPECT_EQ(MetricValue(m, R"(graspd_stream_frames_total{outcome="planned"})"), 4);
  EXPECT_EQ(MetricValue(m, R"(graspd_stream_frames_total{outcome="skipped"})"), 0);
  EXPECT_EQ(MetricValue(m, "graspd_solves_in_flight"), 0);
  EXPECT_EQ(MetricValue(m, "graspd_streams_open"), 0);
  // The solve histogram: every solve of the built-in hand by either solver, buckets cumulative.
  double solves = 0;
  for (const char* solver : {"interior-point", "ipopt"}) {
    const std::string labels = std::string(R"(hand="bh3",solver=")") + solver + "\"";
    const double count = MetricValue(m, "graspd_solve_duration_seconds_count{" + labels + "}");
    if (std::isnan(count)) continue;
    solves += count;
    EXPECT_GT(MetricValue(m, "graspd_solve_duration_seconds_sum{" + labels + "}"), 0);
    EXPECT_EQ(MetricValue(m, "graspd_solve_duration_seconds_bucket{" + labels + R"(,le="+Inf"})"), count);
    double previous = 0;
    for (const char* le : {"0.0001", "0.001", "0.01", "0.1", "1", "10"}) {
      const double in_bucket =
          MetricValue(m, "graspd_solve_duration_seconds_bucket{" + labels + ",le=\"" + le + "\"}");
      EXPECT_GE(in_bucket, previous) << solver << " le=" << le;
      previous = in_bucket;
    }
  }
  EXPECT_EQ(solves, builtin_plans);
  EXPECT_EQ(r.process().Stop(SIGTERM, std::chrono::seconds(30)), 0);
}

// The process's own figures by this test's reading of /proc/<pid>: the user + system CPU ticks
// (stat fields 14 and 15), the descriptors open.
double CpuSecondsOf(int pid) {
  const std::string stat = ReadFileIfPresent("/proc/" + std::to_string(pid) + "/stat");
  std::istringstream fields(stat.substr(stat.rfind(')') + 2));
  std::vector<std::string> f;
  for (std::string v; fields >> v;) f.push_back(v);
  return (std::stod(f.at(11)) + std::stod(f.at(12))) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

int OpenFdsOf(int pid) {
  int n = 0;
  for ([[maybe_unused]] const auto& entry : std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/fd")) ++n;
  return n;
}

// The process series and graspd_build_info: each present once, and each process figure between
// this test's own readings of /proc/<pid> taken just before and just after the scrape (CPU time
// only grows; the descriptors differ by the scrape's own connection and gRPC's few).
TEST(Metrics, ProcessSeriesAndBuildInfo) {
  const double started = static_cast<double>(std::time(nullptr));
  Replica r;
  ASSERT_TRUE(r.serving()) << r.process().log();
  client::GraspClient c(r.process().address());
  v1::PlanGraspResponse response;
  ASSERT_TRUE(c.PlanGrasp(PaperRequest(), &response).ok());
  const int pid = r.process().pid();
  // /proc counts CPU time in clock ticks (10 ms): plan until graspd has used at least one, so that
  // the exported figure has something to be checked against (a bounded count of plans, ~1 ms each).
  double cpu_before = CpuSecondsOf(pid);
  for (int i = 0; i < 1000 && cpu_before == 0.0; ++i) {
    ASSERT_TRUE(c.PlanGrasp(PaperRequest(), &response).ok());
    cpu_before = CpuSecondsOf(pid);
  }
  ASSERT_GT(cpu_before, 0.0) << "1,000 plans within one clock tick of CPU time";
  const int fds_before = OpenFdsOf(pid);
  const std::string scrape = r.Scrape();
  const double cpu_after = CpuSecondsOf(pid);
  const int fds_after = OpenFdsOf(pid);

  const double cpu = MetricValue(scrape, "process_cpu_seconds_total");
  EXPECT_GE(cpu, cpu_before - 1e-9);
  EXPECT_LE(cpu, cpu_after + 1e-9);
  EXPECT_GT(cpu, 0.0);
  const double fds = MetricValue(scrape, "process_open_fds");
  EXPECT_GE(fds, std::min(fds_before, fds_after) - 4) << scrape;
  EXPECT_LE(fds, std::max(fds_before, fds_after) + 4) << scrape;
  rlimit limit{};
  ASSERT_EQ(prlimit(pid, RLIMIT_NOFILE, nullptr, &limit), 0);
  EXPECT_EQ(MetricValue(scrape, "process_max_fds"), static_cast<double>(limit.rlim_cur));
  // Resident memory: VmRSS of /proc/<pid>/status (kB) read after the scrape, within a factor of 2
  // (the allocator may give pages back between the two readings) and above 1 MiB.
  const std::string status = ReadFileIfPresent("/proc/" + std::to_string(pid) + "/status");
  const double rss_kb = std::stod(status.substr(status.find("VmRSS:") + 6));
  const double rss = MetricValue(scrape, "process_resident_memory_bytes");
  EXPECT_GT(rss, 1 << 20);
  EXPECT_GT(rss, 0.5 * rss_kb * 1024) << rss_kb;
  EXPECT_LT(rss, 2.0 * rss_kb * 1024) << rss_kb;
  EXPECT_GE(MetricValue(scrape, "process_virtual_memory_bytes"), rss);
  const double start = MetricValue(scrape, "process_start_time_seconds");
  EXPECT_GE(start, started - 2.0);
  EXPECT_LE(start, static_cast<double>(std::time(nullptr)) + 2.0);
  for (const char* family : {"process_cpu_seconds_total", "process_resident_memory_bytes", "process_open_fds"})
    EXPECT_NE(scrape.find(std::string("# TYPE ") + family), std::string::npos) << family;

  // graspd_build_info: one series, value 1, with its labels.
  const size_t at = scrape.find("\ngraspd_build_info{");
  ASSERT_NE(at, std::string::npos) << scrape;
  const std::string line = scrape.substr(at + 1, scrape.find('\n', at + 1) - at - 1);
  EXPECT_EQ(scrape.find("\ngraspd_build_info{", at + 1), std::string::npos) << "one series";
  EXPECT_EQ(line.substr(line.rfind(' ') + 1), "1") << line;
  for (const char* label : {"version=\"", "build_type=\"", "compiler=\"", "grpc=\"", "protobuf=\""})
    EXPECT_NE(line.find(label), std::string::npos) << label << " in " << line;
  EXPECT_NE(line.find("grpc=\"" + std::string(grpc::Version()) + "\""), std::string::npos) << line;
}

TEST(Metrics, EndpointThatCannotListenStopsStartUp) {
  Replica first;
  ASSERT_TRUE(first.serving());
  // The same metrics port again: taken.
  const CommandResult r = RunCommand(
      {GRASPD_PATH, "--listen", "127.0.0.1:0", "--metrics-listen", "127.0.0.1:" + std::to_string(first.metrics_port())},
      "", std::chrono::seconds(30));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("cannot serve metrics on 127.0.0.1:"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace grasp::testing
