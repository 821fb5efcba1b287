#pragma once

// Real processes for the integration tests: a graspd on a free loopback port, and one-shot
// commands (graspctl) with their output; the paper request the server tests share.

#include <google/protobuf/message.h>

#include <chrono>
#include <string>
#include <vector>

#include "graspplan/v1/grasp_planner.pb.h"
#include "test_util.h"

namespace grasp::testing {

/// A graspd child process listening on 127.0.0.1 with a port it picked itself (--listen
/// 127.0.0.1:0 --port-file); with `metrics`, its metrics endpoint too (--metrics-listen
/// 127.0.0.1:0 --metrics-port-file). The destructor kills it if it still runs.
class GraspdProcess {
 public:
  /// graspd --listen 127.0.0.1:0 (unless extra_args has its own --listen) --port-file ... extra_args.
  explicit GraspdProcess(const std::vector<std::string>& extra_args = {}, bool metrics = false);
  ~GraspdProcess();
  GraspdProcess(const GraspdProcess&) = delete;
  GraspdProcess& operator=(const GraspdProcess&) = delete;

  /// False if it exited before it served (see exit_code() and log()).
  [[nodiscard]] bool serving() const { return port_ > 0; }
  [[nodiscard]] int port() const { return port_; }
  /// The metrics endpoint's port (0 without `metrics`, or if graspd did not write it).
  [[nodiscard]] int metrics_port() const { return metrics_port_; }
  /// Its process id while it runs (-1 once it has exited).
  [[nodiscard]] int pid() const { return pid_; }
  [[nodiscard]] std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  [[nodiscard]] bool Alive();
  /// Sends `signal` and waits up to `timeout`; returns the exit code, or -1 if it did not exit.
  int Stop(int signal, std::chrono::milliseconds timeout);
  /// Waits up to `timeout` for it to exit (signalled by someone else); the exit code, or -1.
  int WaitForExit(std::chrono::milliseconds timeout);
  [[nodiscard]] int exit_code() const { return exit_code_; }
  /// Everything it wrote to stderr so far.
  [[nodiscard]] std::string log() const;

 private:
  std::string dir_;
  int pid_ = -1;
  int port_ = 0;
  int metrics_port_ = 0;
  int exit_code_ = -1;
};

struct CommandResult {
  int exit_code = -1;
  std::string out, err;
};

/// Runs argv[0] with arguments, optional standard input text; waits (bounded) for it to end.
CommandResult RunCommand(const std::vector<std::string>& argv, const std::string& input = "",
                         std::chrono::seconds timeout = std::chrono::seconds(120));

/// A command running in the background (stdin /dev/null, stdout and stderr kept); the destructor
/// kills it (SIGKILL) if it still runs.
class BackgroundCommand {
 public:
  explicit BackgroundCommand(const std::vector<std::string>& argv);
  ~BackgroundCommand();
  BackgroundCommand(const BackgroundCommand&) = delete;
  BackgroundCommand& operator=(const BackgroundCommand&) = delete;

  [[nodiscard]] int pid() const { return pid_; }
  /// Sends `signal` (if it still runs).
  void Signal(int signal);
  /// Waits up to `timeout` for it to end; exit_code -1 if it did not (it keeps running).
  CommandResult Wait(std::chrono::milliseconds timeout);

 private:
  std::string dir_;
  int pid_ = -1;
  int exit_code_ = -1;
};

/// What /proc/<pid>/status and /proc/<pid>/fd say of a running process (all -1 if unreadable).
struct ProcStatus {
  long rss_kb = -1;  ///< VmRSS
  long hwm_kb = -1;  ///< VmHWM (peak RSS)
  int threads = -1;  ///< Threads
  int fds = -1;      ///< open file descriptors (sockets included)
};
ProcStatus ReadProcStatus(int pid);

/// tests/data/paper_sphere.request.json, the paper's scenario, and that request parsed.
extern const std::string kPaperFile;
::graspplan::v1::PlanGraspRequest PaperRequest();
/// The paper request on the D'Claw (../shared/hands) sent inline, with one finger (its 3 joints)
/// and one contact; a URDF of several kilobytes.
::graspplan::v1::PlanGraspRequest InlineDclawRequest();
/// A message in proto3 JSON.
std::string ToJson(const google::protobuf::Message& m);

/// The whole HTTP/1.0 response (status line, headers, body) of GET `path` on 127.0.0.1:`port`;
/// empty if the connection failed.
std::string HttpGet(int port, const std::string& path,
                    std::chrono::milliseconds timeout = std::chrono::milliseconds(10000));
/// The body of GET /metrics on 127.0.0.1:`port` (graspd --metrics-listen); empty if none.
std::string ScrapeMetrics(int port);
/// The value of `series` (a metric name with its labels as exposed, e.g.
/// `graspd_rpcs_total{code="OK",method="PlanGrasp"}`) in a Prometheus text exposition; NaN if absent.
double MetricValue(const std::string& exposition, const std::string& series);
/// Polls graspd's /metrics on `port` (every 10 ms) until `series` has `value`; false if it has not
/// within `bound` (a bound only a hang reaches: callers scale it under a sanitizer).
bool AwaitMetric(int port, const std::string& series, double value, std::chrono::milliseconds bound);

}  // namespace grasp::testing
