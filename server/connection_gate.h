#pragma once

// graspd's own TCP listener in front of gRPC, and a relay that watches HTTP/2 frames.
//
// gRPC 1.51 (Debian 12) has no bound on connections, and its listener closes for good on the first
// accept() that fails with EMFILE, so a client that opens connections until the process runs out of
// descriptors would take graspd off the network. It also applies SETTINGS_MAX_CONCURRENT_STREAMS
// only once the client has acknowledged it, and has no defence against "rapid reset" (HEADERS then
// RST_STREAM, thousands a second): a client that never acknowledges SETTINGS opens streams without
// bound, and either flood grows graspd by hundreds of MiB.
//
// So the gate accepts every TCP connection itself: at most `max_connections` at once, and at most
// `max_connections_per_peer` of them from one client host (an IPv4 address, or an IPv6 /64: one
// host is given a whole /64), so one client cannot take every connection from the others. One
// beyond either is closed at once: the client sees it reset and may retry elsewhere; running out of
// descriptors closes the connection that could not be taken, never the listener. Each connection is relayed
// to gRPC through a socket pair (gRPC's external-connection acceptor: TLS, HTTP/2 and everything
// after stay gRPC's). On plaintext connections the relay reads the 9-byte frame headers going both
// ways (never a payload): it counts the streams the client opened that gRPC has not ended, and the
// client's resets of such streams; a connection with more than `max_open_streams` such streams, or
// resetting faster than `resets_per_second` (after a burst of `reset_burst`), is closed. TLS
// connections are relayed without that check (the frames are encrypted); their bound is the
// connection cap and gRPC's own.

#include <grpcpp/server_builder.h>

#include <atomic>
#include <chrono>
#include <cstddef>
#include <functional>
#include <future>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

namespace grasp::server {

class ConnectionGate {
 public:
  struct Limits {
    std::size_t max_connections = 512;
    std::size_t max_connections_per_peer = 128;  // 0: no bound but max_connections
    bool inspect_frames = true;  // false for TLS
    std::size_t max_open_streams = 128;
    double reset_burst = 1000;
    double resets_per_second = 200;
  };
  /// Why the gate closed a connection.
  enum class Reason { kTooManyConnections, kTooManyFromPeer, kStreamFlood, kRapidReset };
  /// "too_many_connections", "too_many_from_peer", "stream_flood", "rapid_reset".
  [[nodiscard]] static const char* Name(Reason reason);
  /// Called from the gate's thread with the client's address ("ipv4:1.2.3.4:5678").
  using Closed = std::function<void(Reason reason, const std::string& peer)>;

  /// Binds `address` ("HOST:PORT", "[V6]:PORT"; port 0 picks one). Throws std::runtime_error
  /// when it cannot.
  ConnectionGate(const std::string& address, Limits limits, Closed closed = {});
  /// Stops relaying: every connection still open is closed.
  ~ConnectionGate();
  ConnectionGate(const ConnectionGate&) = delete;
  ConnectionGate& operator=(const ConnectionGate&) = delete;

  /// The port bound.
  [[nodiscard]] int port() const { return port_; }
  /// Starts accepting into `acceptor` (from ServerBuilder::experimental().AddExternalConnectionAcceptor).
  void Start(std::unique_ptr<grpc::experimental::ExternalConnectionAcceptor> acceptor);
  /// Closes the listener (new connections are refused from here); connections open stay relayed.
  void StopAccepting();

  /// The client's address for gRPC's name of a relayed connection (ServerContext::peer());
  /// any other name is returned as it is.
  static std::string ClientPeer(const std::string& grpc_peer);
  /// The client host whose connections max_connections_per_peer counts, for a gRPC peer name:
  /// "ipv4:10.0.0.7:4242" -> "10.0.0.7", "ipv6:[2001:db8:1:2:3::4]:99" -> "2001:db8:1:2::/64".
  /// Any other name is returned as it is.
  static std::string PeerHostOf(const std::string& peer);

  struct Relay;

 private:
  void Run();
  void Wake();
  void AcceptWaiting();
  void Accept(int fd, const std::string& peer, const std::string& host);
  // Each returns false when the relay was dropped.
  bool Pump(Relay& r, bool from_outer);  // reads one end
  bool Flush(Relay& r, bool to_inner);   // writes what waits for one end
  bool InnerClosed(Relay& r);            // gRPC closed its end
  void Scan(Relay& r, bool from_client, const char* bytes, std::size_t n);
  void Watch(Relay& r);                     // the events wanted, from what waits
  void Drop(Relay& r, std::optional<Reason> reason = std::nullopt);  // closes both ends
  void Sweep(std::chrono::steady_clock::time_point now);

  const Limits limits_;
  const Closed closed_;
  int listener_ = -1;
  int epoll_ = -1;
  int wake_[2] = {-1, -1};
  int spare_ = -1;  // a descriptor kept in reserve, given up to take (and close) a connection on EMFILE
  int port_ = 0;
  std::string nonce_;
  unsigned long long serial_ = 0;
  std::unique_ptr<grpc::experimental::ExternalConnectionAcceptor> acceptor_;
  std::thread thread_;
  std::atomic<bool> stopping_{false};
  std::atomic<bool> stop_accepting_{false};
  std::atomic<bool> running_{false};  // the gate's thread
  std::promise<void> listener_closed_;
  // The gate thread's only: the relays open, and those dropped while their events are handled.
  std::unordered_map<Relay*, std::unique_ptr<Relay>> relays_;
  std::unordered_map<std::string, std::size_t> per_host_;  // relays open by client host (no zeros)
  std::vector<std::unique_ptr<Relay>> dropped_;
};

}  // namespace grasp::server
