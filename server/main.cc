// graspd: the grasp-planning gRPC server.

#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/impl/server_builder_option.h>
#include <grpcpp/impl/server_builder_plugin.h>
#include <malloc.h>
#include <netdb.h>
#include <sys/socket.h>
#include <unistd.h>
#include <sys/resource.h>
#include <signal.h>

#include <prometheus/exposer.h>
#include <prometheus/registry.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <climits>
#include <condition_variable>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <optional>
#include <thread>

#include "connection_gate.h"
#include "exit_codes.h"
#include "grasp/planner.h"
#include "grasp/urdf_loader.h"
#include "hand_registry.h"
#include "metrics.h"
#include "reflection.h"
#include "request_log.h"
#include "security.h"
#include "service.h"

namespace {

struct Options {
  std::string listen = "0.0.0.0:50051";
  std::string hands_dir;
  // One solve per core: more at once only make each slower (and under overload every call waits).
  int max_concurrent_solves = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  // Calls that find every slot busy wait, behind at most this many, for at most max_queue_wait_s:
  // a burst of a few dozen callers (h2load's 32 in flight, say) is served, not refused.
  int max_queued = 64;
  double max_queue_wait_s = 1.0;
  int max_streams = 16;
  std::string log_level = "info";
  std::string log_format = "text";
  double shutdown_grace_s = 10.0;
  std::string port_file;
  std::string metrics_listen;  // empty: no metrics endpoint
  std::string metrics_port_file;
  int max_message_bytes = 4 << 20;
  int max_threads = 256;
  double max_solve_time_s = 5.0;
  // Memory (README.md, "Reliability"): gRPC's buffers are held to a quota, each
  // connection to a number of concurrent streams.
  int max_memory_mib = 128;
  int max_streams_per_connection = 32;
  int max_connections = 512;
  int max_connections_per_peer = 128;
  std::size_t inline_hand_cache = grasp::wire::HandRegistry::kDefaultInlineCacheSize;
  grasp::wire::RequestLimits limits;
  // Connection management (seconds; 0 turns a timer off).
  double keepalive_time_s = 60.0;
  double keepalive_timeout_s = 20.0;
  double min_ping_interval_s = 10.0;
  int max_ping_strikes = 2;
  double max_connection_idle_s = 300.0;
  double max_connection_age_s = 0.0;
  grasp::server::SecurityOptions security;
};

int Milliseconds(double seconds) { return static_cast<int>(seconds * 1000.0 + 0.5); }

constexpr auto kTrimPeriod = std::chrono::seconds(5);
constexpr const char* kMetricsRequestTimeoutMs = "500";

// Logs the connections the gate closed: the first of each reason at once, then at most one line a
// second with how many were closed since (a flood must not flood the log too). Called from the
// gate's thread only.
class GateLog {
 public:
  void operator()(const std::string& reason, const std::string& peer) {
    const auto now = std::chrono::steady_clock::now();
    Entry& e = entries_[reason];
    ++e.unlogged;
    if (e.logged && now - e.last < std::chrono::seconds(1)) return;
    grasp::server::LogLine("connection_closed").Add("reason", reason).Add("peer", peer).Add("closed", e.unlogged).Warn();
    e.logged = true;
    e.last = now;
    e.unlogged = 0;
  }

 private:
  struct Entry {
    bool logged = false;
    std::chrono::steady_clock::time_point last;
    long long unlogged = 0;
  };
  std::map<std::string, Entry> entries_;
};

// Returns the heap's free memory to the system every kTrimPeriod until stopped.
class HeapTrimmer {
 public:
  HeapTrimmer()
      : thread_([this] {
          std::unique_lock<std::mutex> lock(mutex_);
          while (!stop_) {
            if (!wake_.wait_for(lock, kTrimPeriod, [this] { return stop_; })) malloc_trim(0);
          }
        }) {}
  ~HeapTrimmer() {
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    thread_.join();
  }
  HeapTrimmer(const HeapTrimmer&) = delete;
  HeapTrimmer& operator=(const HeapTrimmer&) = delete;

 private:
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stop_ = false;
  std::thread thread_;
};

// Written whole, then renamed: a reader never sees half a number.
void WritePortFile(const std::string& path, int port) {
  std::ofstream(path + ".tmp") << port << "\n";
  std::rename((path + ".tmp").c_str(), path.c_str());
}

// The flags of serving and its bounds on calls, memory and threads.
void AddServingFlags(CLI::App& app, Options& o) {
  app.add_option("--listen", o.listen, "address to listen on, HOST:PORT (port 0 picks a free one)")
      ->capture_default_str();
  app.add_option(
      "--hands-dir", o.hands_dir,
      "load every *.hand.json manifest in this directory (a HandDescription in proto3 JSON, urdf_file "
      "relative to it); any broken manifest stops start-up");
  app.add_option("--max-concurrent-solves", o.max_concurrent_solves,
                 "solves in progress at once; a call that finds them all busy waits in the queue")
      ->check(CLI::Range(1, 4096))
      ->capture_default_str();
  app.add_option("--max-queued", o.max_queued,
                 "calls waiting for a solve slot at most (first come, first served; each holds a thread); "
                 "one more is answered RESOURCE_EXHAUSTED at once. 0: no queue")
      ->check(CLI::Range(0, 4096))
      ->capture_default_str();
  app.add_option("--max-queue-wait", o.max_queue_wait_s,
                 "the longest a call waits for a solve slot (seconds; its deadline may end the wait "
                 "sooner); then RESOURCE_EXHAUSTED")
      ->check(CLI::Range(0.0, 60.0))
      ->capture_default_str();
  app.add_option("--max-streams", o.max_streams,
                 "StreamPlanGrasp calls open at once (each holds a thread); more get RESOURCE_EXHAUSTED")
      ->check(CLI::Range(1, 4096))
      ->capture_default_str();
  app.add_option("--log-level", o.log_level, "trace, debug, info, warn, error, critical or off")
      ->capture_default_str();
  app.add_option("--log-format", o.log_format, "text or json")
      ->check(CLI::IsMember({"text", "json"}))
      ->capture_default_str();
  app.add_option("--shutdown-grace", o.shutdown_grace_s,
                 "on SIGTERM/SIGINT: seconds in-flight RPCs get to finish before they are cancelled")
      ->check(CLI::Range(0.0, 3600.0))
      ->capture_default_str();
  app.add_option("--max-message-bytes", o.max_message_bytes,
                 "largest request accepted (bytes); larger ones get RESOURCE_EXHAUSTED")
      ->check(CLI::Range(1024, 1 << 30))
      ->capture_default_str();
  app.add_option("--max-solve-time", o.max_solve_time_s,
                 "longest a solve runs when its request sets no options.time_budget (seconds; also with "
                 "a deadline further away): every solve ends")
      ->check(CLI::Range(0.001, 3600.0))
      ->capture_default_str();
  app.add_option("--max-memory", o.max_memory_mib,
                 "gRPC's memory quota (MiB): request buffers of every connection together; beyond it "
                 "windows shrink, idle connections close and the largest calls are cancelled")
      ->check(CLI::Range(16, 65536))
      ->capture_default_str();
  app.add_option("--max-streams-per-connection", o.max_streams_per_connection,
                 "HTTP/2 SETTINGS_MAX_CONCURRENT_STREAMS: calls in progress on one connection (a TCP "
                 "client with more than 4 x this many streams open, not having taken the setting, is "
                 "closed)")
      ->check(CLI::Range(1, 4096))
      ->capture_default_str();
  app.add_option("--max-connections", o.max_connections,
                 "client connections open at once; one more is closed as soon as it is accepted")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  app.add_option("--max-connections-per-peer", o.max_connections_per_peer,
                 "client connections open at once from one host (an IPv4 address, an IPv6 /64); one "
                 "more is closed as soon as it is accepted; 0 = no bound but --max-connections")
      ->check(CLI::Range(0, 1000000))
      ->capture_default_str();
  app.add_option("--max-threads", o.max_threads,
                 "server threads at most (one per call in progress); calls beyond get RESOURCE_EXHAUSTED")
      ->check(CLI::Range(8, 65536))
      ->capture_default_str();
}

// The bounds on one request (the "Request limits" group of --help).
void AddRequestLimitFlags(CLI::App& app, Options& o) {
  auto* limits = app.add_option_group("Request limits", "larger requests get INVALID_ARGUMENT naming the flag");
  limits->add_option("--max-contacts", o.limits.max_contacts, "contacts in one request")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  limits->add_option("--max-fingers", o.limits.max_fingers, "fingers of an inline hand (and finger_map entries)")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  limits->add_option("--max-joints", o.limits.max_joints,
                     "joints of an inline hand (and its couplings, joint limits; joint lists)")
      ->check(CLI::Range(1, 4096))
      ->capture_default_str();
  limits->add_option("--max-urdf-bytes", o.limits.max_urdf_bytes,
                     "URDF text of an inline hand or of a hands-directory manifest (bytes; the "
                     "loader's own cap is the maximum)")
      ->check(CLI::Range(std::size_t{1024}, grasp::kMaxUrdfBytes))
      ->capture_default_str();
  limits->add_option("--max-starts", o.limits.max_starts, "options.num_starts (at most the planner's own limit)")
      ->check(CLI::Range(1, grasp::kMaxStarts))
      ->capture_default_str();
  limits->add_option("--max-time-budget", o.limits.max_time_budget_s, "options.time_budget (seconds)")
      ->check(CLI::Range(0.001, 3600.0))
      ->capture_default_str();
  limits->add_option("--inline-hand-cache", o.inline_hand_cache,
                     "inline hands kept parsed (by SHA-256 of the description; least recently used out)")
      ->check(CLI::Range(std::size_t{0}, std::size_t{4096}))
      ->capture_default_str();
}

// Keepalive and the connections' lifetimes (the "Connections" group).
void AddConnectionFlags(CLI::App& app, Options& o) {
  auto* conn = app.add_option_group("Connections", "HTTP/2 keepalive and connection lifetime (seconds; 0 = off)");
  conn->add_option("--keepalive-time", o.keepalive_time_s,
                   "ping a connection after this long without traffic, to find dead peers")
      ->check(CLI::Range(0.0, 86400.0))
      ->capture_default_str();
  conn->add_option("--keepalive-timeout", o.keepalive_timeout_s,
                   "close a connection whose ping is not answered within this")
      ->check(CLI::Range(0.1, 3600.0))
      ->capture_default_str();
  conn->add_option("--min-ping-interval", o.min_ping_interval_s,
                   "clients may ping at most this often; each earlier ping is a strike")
      ->check(CLI::Range(0.0, 86400.0))
      ->capture_default_str();
  conn->add_option("--max-ping-strikes", o.max_ping_strikes,
                   "strikes after which a connection is closed (GOAWAY too_many_pings); 0 = never")
      ->check(CLI::Range(0, 1000))
      ->capture_default_str();
  conn->add_option("--max-connection-idle", o.max_connection_idle_s,
                   "close connections without calls for this long (clients reconnect when they need to)")
      ->check(CLI::Range(0.0, 86400.0 * 30))
      ->capture_default_str();
  conn->add_option("--max-connection-age", o.max_connection_age_s,
                   "close every connection after this long, letting its calls finish within --shutdown-grace "
                   "(spreads clients over new replicas)")
      ->check(CLI::Range(0.0, 86400.0 * 30))
      ->capture_default_str();
}

// The files graspd writes and reads, the metrics endpoint, TLS and bearer tokens.
void AddEndpointFlags(CLI::App& app, Options& o) {
  app.add_option("--port-file", o.port_file, "write the port actually bound to this file once serving");
  app.add_option("--metrics-listen", o.metrics_listen,
                 "serve Prometheus metrics at http://HOST:PORT/metrics (plaintext HTTP, no authentication: "
                 "bind it where only the scraper reaches; port 0 picks a free one); default off");
  app.add_option("--metrics-port-file", o.metrics_port_file,
                 "write the metrics port actually bound to this file (before --port-file)");
  app.add_option("--tls-cert", o.security.tls_cert_file, "serve TLS with this PEM certificate (chain)");
  app.add_option("--tls-key", o.security.tls_key_file, "the PEM private key of --tls-cert");
  app.add_option("--tls-client-ca", o.security.tls_client_ca_file,
                 "mutual TLS: require client certificates signed by this PEM CA");
  app.add_option("--auth-tokens", o.security.auth_tokens_file,
                 "require 'authorization: Bearer <token>' with a token from this file (one per line); "
                 "health checks need none");
}

// The flags, into `o`, in the order --help lists them.
void AddFlags(CLI::App& app, Options& o) {
  AddServingFlags(app, o);
  AddRequestLimitFlags(app, o);
  AddConnectionFlags(app, o);
  AddEndpointFlags(app, o);
}

// The process before any thread starts: logging, the heap, the descriptor limit, and SIGTERM and
// SIGINT blocked everywhere (one thread takes them with sigwait, DrainOnSignal). Returns those
// signals; throws std::invalid_argument for a bad log level.
sigset_t SetUpProcess(const Options& o) {
  grasp::server::ConfigureLogging(o.log_level, o.log_format == "json" ? grasp::server::LogFormat::kJson
                                                                      : grasp::server::LogFormat::kText);
  // Memory freed after a burst goes back to the system: few malloc arenas (graspd's threads are
  // mostly idle), and a trim every kTrimPeriod (HeapTrimmer).
  mallopt(M_ARENA_MAX, 2);
  // Each TCP connection takes three descriptors (the client's socket and the two ends of its relay
  // to gRPC): the soft limit on descriptors goes up to the hard one (often 1024 and far more).
  rlimit files{};
  if (getrlimit(RLIMIT_NOFILE, &files) == 0 && files.rlim_cur < files.rlim_max) {
    files.rlim_cur = files.rlim_max;
    setrlimit(RLIMIT_NOFILE, &files);
  }
  if (getrlimit(RLIMIT_NOFILE, &files) == 0 && files.rlim_cur < 3 * static_cast<rlim_t>(o.max_connections) + 64)
    grasp::server::LogLine("descriptor_limit")
        .Add("limit", static_cast<long long>(files.rlim_cur))
        .Add("needed", 3LL * o.max_connections + 64)
        .Add("effect", "connections beyond the limit are closed as they arrive")
        .Warn();
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  return signals;
}

grasp::server::ServiceConfig MakeServiceConfig(const Options& o) {
  grasp::server::ServiceConfig config;
  config.max_concurrent_solves = o.max_concurrent_solves;
  config.max_queued = o.max_queued;
  config.max_queue_wait = std::chrono::duration<double>(o.max_queue_wait_s);
  config.metrics = std::make_shared<grasp::server::Metrics>(o.max_concurrent_solves);
  config.max_streams = o.max_streams;
  config.limits = o.limits;
  config.max_solve_time = std::chrono::duration<double>(o.max_solve_time_s);
  return config;
}

// The metrics endpoint (none without --metrics-listen); its port into --metrics-port-file.
// Throws std::runtime_error when it cannot listen.
std::unique_ptr<prometheus::Exposer> StartMetrics(const Options& o, const grasp::server::Metrics& metrics) {
  if (o.metrics_listen.empty()) return nullptr;
  std::unique_ptr<prometheus::Exposer> exposer;
  try {
    // civetweb's options: two workers, and a connection gets kMetricsRequestTimeoutMs to send its
    // request (civetweb's default, 30 s, let an idle connection hold a worker, and graspd's exit,
    // that long; a scraper sends its request as it connects).
    exposer = std::make_unique<prometheus::Exposer>(std::vector<std::string>{
        "listening_ports", o.metrics_listen, "num_threads", "2", "request_timeout_ms", kMetricsRequestTimeoutMs});
  } catch (const std::exception& e) {
    throw std::runtime_error("cannot serve metrics on " + o.metrics_listen + ": " + e.what());
  }
  exposer->RegisterCollectable(metrics.registry());
  exposer->RegisterCollectable(metrics.process());
  const std::vector<int> ports = exposer->GetListeningPorts();
  if (!o.metrics_port_file.empty() && !ports.empty()) WritePortFile(o.metrics_port_file, ports.front());
  grasp::server::LogLine("metrics").Add("listen", o.metrics_listen).Add("port", ports.empty() ? 0 : ports.front()).Info();
  return exposer;
}

// Stops the metrics endpoint. Its HTTP server (civetweb) notices a stop only when its listener's
// poll returns, which without a connection takes its 2 s quantum: so while the exposer is being
// destroyed, a connection to its port every 20 ms wakes it (a wildcard address is reached on
// loopback).
void StopMetrics(std::unique_ptr<prometheus::Exposer> exposer, const std::string& listen) {
  if (!exposer) return;
  const std::vector<int> ports = exposer->GetListeningPorts();
  const size_t colon = listen.rfind(':');
  std::string host = colon == std::string::npos ? "" : listen.substr(0, colon);
  if (host.size() >= 2 && host.front() == '[') host = host.substr(1, host.size() - 2);
  if (host.empty() || host == "0.0.0.0") host = "127.0.0.1";
  if (host == "::") host = "::1";
  std::atomic<bool> stopped{false};
  std::thread waker([&] {
    addrinfo hints{};
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = AI_NUMERICSERV;
    while (!stopped.load()) {
      for (const int port : ports) {
        addrinfo* found = nullptr;
        if (getaddrinfo(host.c_str(), std::to_string(port).c_str(), &hints, &found) != 0) continue;
        const int fd = socket(found->ai_family, found->ai_socktype | SOCK_CLOEXEC, found->ai_protocol);
        if (fd >= 0) {
          (void)connect(fd, found->ai_addr, found->ai_addrlen);
          close(fd);
        }
        freeaddrinfo(found);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
  exposer.reset();
  stopped = true;
  waker.join();
}

// Where graspd listens: TCP addresses through graspd's connection gate (a bound on connections,
// and a listener that survives running out of descriptors); unix: and other gRPC URIs are gRPC's
// own (the port then comes from BuildAndStart). Throws std::runtime_error when the gate cannot
// listen.
struct Listener {
  std::unique_ptr<grasp::server::ConnectionGate> gate;
  std::unique_ptr<grpc::experimental::ExternalConnectionAcceptor> acceptor;
  int port = 0;
};

void AddListener(grpc::ServerBuilder& builder, const Options& o,
                 const std::shared_ptr<grpc::ServerCredentials>& credentials,
                 const std::shared_ptr<grasp::server::Metrics>& metrics, Listener& listener) {
  if (o.listen.find("://") != std::string::npos || o.listen.rfind("unix:", 0) == 0) {
    builder.AddListeningPort(o.listen, credentials, &listener.port);
    return;
  }
  grasp::server::ConnectionGate::Limits gate_limits;
  gate_limits.max_connections = static_cast<std::size_t>(o.max_connections);
  gate_limits.max_connections_per_peer = static_cast<std::size_t>(o.max_connections_per_peer);
  gate_limits.inspect_frames = o.security.tls_cert_file.empty();
  gate_limits.max_open_streams = 4 * static_cast<std::size_t>(o.max_streams_per_connection);
  listener.gate = std::make_unique<grasp::server::ConnectionGate>(
      o.listen, gate_limits, [metrics, log = GateLog()](grasp::server::ConnectionGate::Reason reason,
                                                        const std::string& peer) mutable {
        using Gate = grasp::server::ConnectionGate;
        using R = grasp::server::Metrics::Rejection;
        metrics->Rejected(reason == Gate::Reason::kStreamFlood       ? R::kStreamFlood
                          : reason == Gate::Reason::kRapidReset      ? R::kRapidReset
                          : reason == Gate::Reason::kTooManyFromPeer ? R::kTooManyFromPeer
                                                                     : R::kTooManyConnections);
        log(Gate::Name(reason), peer);
      });
  listener.acceptor = builder.experimental().AddExternalConnectionAcceptor(
      grpc::ServerBuilder::experimental_type::ExternalConnectionType::FROM_FD, credentials);
  listener.port = listener.gate->port();
}

// Message size, threads and memory, streams per connection, compression, metadata, keepalive and
// connection lifetimes.
void ConfigureTransport(grpc::ServerBuilder& builder, const Options& o, grpc::ResourceQuota& quota) {
  builder.SetMaxReceiveMessageSize(o.max_message_bytes);
  quota.SetMaxThreads(o.max_threads);
  quota.Resize(static_cast<size_t>(o.max_memory_mib) << 20);
  builder.SetResourceQuota(quota);
  builder.AddChannelArgument(GRPC_ARG_MAX_CONCURRENT_STREAMS, o.max_streams_per_connection);
  // Compressed requests are refused (UNIMPLEMENTED): gRPC inflates a message whole before any
  // size check, so a 200 KiB gzip body could take 200 MiB. Requests are small; answers go
  // uncompressed too.
  builder.SetCompressionAlgorithmSupportStatus(GRPC_COMPRESS_DEFLATE, false);
  builder.SetCompressionAlgorithmSupportStatus(GRPC_COMPRESS_GZIP, false);
  // Small metadata only (HTTP/2 header lists; gRPC's default is 8 KiB too, said here on purpose).
  builder.AddChannelArgument(GRPC_ARG_MAX_METADATA_SIZE, 8 * 1024);
  if (o.keepalive_time_s > 0.0) {
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, Milliseconds(o.keepalive_time_s));
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, Milliseconds(o.keepalive_timeout_s));
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  } else {
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, INT_MAX);
  }
  // Pings from clients: the interval applies with or without calls in progress (teleoperation
  // clients keep their connection warm between streams).
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS,
                             Milliseconds(o.min_ping_interval_s));
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PING_STRIKES, o.max_ping_strikes);
  if (o.max_connection_idle_s > 0.0)
    builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_IDLE_MS, Milliseconds(o.max_connection_idle_s));
  if (o.max_connection_age_s > 0.0) {
    builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_AGE_MS, Milliseconds(o.max_connection_age_s));
    builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_AGE_GRACE_MS, Milliseconds(o.shutdown_grace_s));
  }
}

// Waits for SIGTERM or SIGINT, then drains: see the comment inside.
void DrainOnSignal(const sigset_t& signals, const Options& o, grasp::server::GraspPlannerService& service,
                   grpc::HealthCheckServiceInterface* health, grasp::server::ConnectionGate* gate,
                   grpc::Server& server) {
  using grasp::server::LogLine;
  int sig = 0;
  sigwait(&signals, &sig);
  LogLine("draining")
      .Add("signal", sig == SIGTERM ? "SIGTERM" : "SIGINT")
      .Add("grace_s", o.shutdown_grace_s)
      .Info();
  service.StartDraining();
  health->SetServingStatus(false);
  // The calls in progress finish and those already on their way are answered UNAVAILABLE (which
  // clients retry elsewhere) before the server stops dispatching: its Shutdown resets the
  // streams of calls not yet dispatched, which clients see as CANCELLED. So: wait, within the
  // grace, for no call in progress and none started for kQuiet. Callers that send again at once
  // when refused never leave such a quiet: kHoldAfter after the calls in progress first all
  // ended, refusals are held (each caller then has one call dispatched and waiting, and sends no
  // other), and at most kMaxQuietWait after it the server stops dispatching regardless. The held
  // refusals are answered kGoawayLead after Shutdown began, so that its GOAWAY reaches their
  // clients first and their next calls go to a closed port (UNAVAILABLE) instead of into the
  // shutdown.
  constexpr auto kQuiet = std::chrono::milliseconds(50);
  constexpr auto kHoldAfter = std::chrono::milliseconds(200);
  constexpr auto kMaxQuietWait = std::chrono::seconds(1);
  constexpr auto kGoawayLead = std::chrono::milliseconds(100);
  const auto grace = std::chrono::milliseconds(static_cast<long long>(o.shutdown_grace_s * 1000));
  const auto steady_end = std::chrono::steady_clock::now() + grace;
  const auto system_end = std::chrono::system_clock::now() + grace;
  std::optional<std::chrono::steady_clock::time_point> idle_since;
  bool holding = false;
  for (auto now = std::chrono::steady_clock::now(); now < steady_end && !service.Idle(kQuiet);
       now = std::chrono::steady_clock::now()) {
    if (!idle_since && service.Idle(std::chrono::steady_clock::duration::zero())) idle_since = now;
    if (idle_since && !holding && now - *idle_since >= kHoldAfter) {
      service.HoldRefusals();
      holding = true;
    }
    if (idle_since && now - *idle_since >= kMaxQuietWait) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  LogLine("stopping").Add("held_refusals", holding ? "yes" : "no").Info();
  std::thread release([&] {
    std::this_thread::sleep_for(kGoawayLead);
    service.ReleaseRefusals();
  });
  if (gate) gate->StopAccepting();  // new connections are refused from here (clients retry elsewhere)
  // Once no call was in progress, only refusals can be (draining answers every new call
  // UNAVAILABLE at once), so the server needs no more than kAfterIdle to stop: gRPC's graceful
  // GOAWAY waits for each open connection's client (an idle C++ or Python channel held its
  // shutdown 5 s), and the deadline ends that wait.
  constexpr auto kAfterIdle = std::chrono::milliseconds(500);
  const bool was_idle = idle_since || service.Idle(std::chrono::steady_clock::duration::zero());
  server.Shutdown(was_idle ? std::min(system_end, std::chrono::system_clock::now() + kAfterIdle) : system_end);
  release.join();
}

int Fail(int code, const std::string& reason, const std::string& shown) {
  grasp::server::LogLine("startup_failed").Add("reason", reason).Error();
  std::cerr << "graspd: " << shown << "\n";
  return code;
}

// The command line into `o`: an exit code when graspd must not go on (--help, --version, a usage
// error), none to serve.
std::optional<int> ParseCommandLine(int argc, char** argv, Options& o) {
  CLI::App app{
      "graspd: plans fingertip grasps for multi-fingered robot hands (graspplan.v1 over gRPC).\n"
      "Serves graspplan.v1.GraspPlannerService, grpc.health.v1.Health and server reflection."};
  AddFlags(app, o);
  app.set_version_flag("--version", "graspd " GRASPPLAN_VERSION);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version exit 0; every other parse error is a usage error (CLI11's own codes, 105
    // to 109, are not graspd's).
    return app.exit(e) == 0 ? grasp::exit_code::kOk : grasp::exit_code::kUsage;
  }
  // Every call that holds a thread is bounded by a limit: solves, queued calls, streams and
  // reflection streams; 8 more for the rest (ListHands, refusals on their way out).
  const int needed_threads = o.max_concurrent_solves + o.max_queued + o.max_streams +
                             grasp::server::ReflectionService::kMaxOpenStreams + 8;
  if (o.max_threads < needed_threads) {
    std::cerr << "graspd: --max-threads " << o.max_threads << " is too few for --max-concurrent-solves "
              << o.max_concurrent_solves << ", --max-queued " << o.max_queued << ", --max-streams "
              << o.max_streams << " and " << grasp::server::ReflectionService::kMaxOpenStreams
              << " reflection streams (need at least " << needed_threads << ")\n";
    return grasp::exit_code::kUsage;
  }
  return std::nullopt;
}

// What graspd serves with, read before it listens: the credentials and tokens, the hands and the
// metrics endpoint.
struct Resources {
  std::shared_ptr<grpc::ServerCredentials> credentials;
  std::unique_ptr<prometheus::Exposer> exposer;
};

// Loads them; an exit code (2 for a bad configuration, 1 for hands or metrics that cannot be
// served) when one fails.
std::optional<int> LoadResources(const Options& o, grasp::wire::HandRegistry& hands,
                                 grasp::server::ServiceConfig& config, Resources& r) {
  try {
    r.credentials = grasp::server::MakeServerCredentials(o.security);
    if (!o.security.auth_tokens_file.empty())
      config.auth_tokens = grasp::server::LoadTokens(o.security.auth_tokens_file);
  } catch (const std::exception& e) {
    return Fail(grasp::exit_code::kUsage, e.what(), e.what());
  }
  if (!o.hands_dir.empty()) {
    try {
      hands.LoadDirectory(o.hands_dir, o.limits.max_urdf_bytes);
    } catch (const std::exception& e) {
      return Fail(grasp::exit_code::kCannotServe, e.what(), std::string("hands directory rejected: ") + e.what());
    }
  }
  try {
    r.exposer = StartMetrics(o, *config.metrics);
  } catch (const std::exception& e) {
    return Fail(grasp::exit_code::kCannotServe, "cannot serve metrics on " + o.metrics_listen, e.what());
  }
  return std::nullopt;
}

// The one "serving" line: where graspd listens, its hands and its security.
void LogServing(const Options& o, const Listener& listener, const grasp::wire::HandRegistry& hands,
                const grasp::server::ServiceConfig& config) {
  std::string ids;
  for (const auto& e : hands.List()) {
    ids += (ids.empty() ? "" : ",") + e.model->id();
    for (const std::string& w : e.model->warnings())
      grasp::server::LogLine("hand_warning")
          .Add("hand", e.model->id())
          .Add("source", e.source)
          .Add("warning", w)
          .Warn();
  }
  grasp::server::LogLine("serving")
      .Add("listen", o.listen)
      .Add("port", listener.port)
      .Add("hands", ids)
      .Add("tls", o.security.tls_cert_file.empty() ? "off" : o.security.tls_client_ca_file.empty() ? "on" : "mutual")
      .Add("auth", config.auth_tokens.empty() ? "off" : "bearer")
      .Info();
}

// Builds the server, serves until a signal's drain has ended it, and stops the metrics endpoint.
int Serve(const Options& o, const sigset_t& signals, grasp::wire::HandRegistry& hands,
          const grasp::server::ServiceConfig& config, Resources r) {
  grasp::server::GraspPlannerService service(hands, config);
  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  // Server reflection asks for no bearer token: with --auth-tokens it is not served
  // (UNIMPLEMENTED; the proto ships with graspplan, so an authenticated client builds its stubs
  // from it).
  grasp::server::ReflectionService reflection(
      {graspplan::v1::GraspPlannerService::service_full_name(), "grpc.health.v1.Health"});
  if (config.auth_tokens.empty()) builder.RegisterService(&reflection);
  Listener listener;
  try {
    AddListener(builder, o, r.credentials, config.metrics, listener);
  } catch (const std::exception& e) {
    return Fail(grasp::exit_code::kCannotServe, e.what(), e.what());
  }
  grpc::ResourceQuota quota("graspd");
  ConfigureTransport(builder, o, quota);
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(service.BodyParseGuard());
  builder.experimental().SetInterceptorCreators(std::move(interceptors));
  builder.RegisterService(&service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server != nullptr && listener.gate) listener.gate->Start(std::move(listener.acceptor));
  if (server == nullptr || listener.port == 0)
    return Fail(grasp::exit_code::kCannotServe, "cannot listen on " + o.listen, "cannot listen on " + o.listen);
  const HeapTrimmer trimmer;
  grpc::HealthCheckServiceInterface* health = server->GetHealthCheckService();
  health->SetServingStatus(true);
  health->SetServingStatus("graspplan.v1.GraspPlannerService", true);
  if (!o.port_file.empty()) WritePortFile(o.port_file, listener.port);
  LogServing(o, listener, hands, config);

  std::thread signal_thread([&] { DrainOnSignal(signals, o, service, health, listener.gate.get(), *server); });
  server->Wait();
  signal_thread.join();
  server.reset();
  StopMetrics(std::move(r.exposer), o.metrics_listen);
  grasp::server::LogLine("stopped").Info();
  return grasp::exit_code::kOk;
}

}  // namespace

// Start-up in named steps; exit 2 for a bad command line or configuration, 1 when graspd cannot
// serve (hands, metrics or listening port), 0 after a drain (exit_codes.h).
int main(int argc, char** argv) {
  Options o;
  if (const std::optional<int> code = ParseCommandLine(argc, argv, o)) return *code;
  sigset_t signals;
  try {
    signals = SetUpProcess(o);
  } catch (const std::exception& e) {
    std::cerr << "graspd: " << e.what() << "\n";
    return grasp::exit_code::kUsage;
  }
  grasp::wire::HandRegistry hands(o.inline_hand_cache);
  grasp::server::ServiceConfig config = MakeServiceConfig(o);
  Resources resources;
  if (const std::optional<int> code = LoadResources(o, hands, config, resources)) return *code;
  return Serve(o, signals, hands, config, std::move(resources));
}
