#pragma once

// graspd's own TCP listener in front of gRPC. gRPC 1.51 (Debian 12) has no bound on connections,
// and its listener closes for good on the first accept() that fails with EMFILE, so a client that
// opens connections until the process runs out of descriptors would take graspd off the network.
// The gate accepts instead: at most `max_connections` connections are handed to gRPC (through its
// external-connection acceptor, so TLS, HTTP/2 and everything after the accept stay gRPC's); a
// connection beyond that is closed at once (the client sees it reset and may retry elsewhere), and
// running out of descriptors closes the connection that could not be taken, never the listener.

#include <grpcpp/server_builder.h>

#include <atomic>
#include <cstddef>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

namespace grasp::server {

class ConnectionGate {
 public:
  /// Binds `address` ("HOST:PORT", "[V6]:PORT"; port 0 picks one). Throws std::runtime_error
  /// when it cannot. `refused` is called (from the gate's thread) for each connection closed at once.
  ConnectionGate(const std::string& address, std::size_t max_connections, std::function<void()> refused = {});
  ~ConnectionGate();
  ConnectionGate(const ConnectionGate&) = delete;
  ConnectionGate& operator=(const ConnectionGate&) = delete;

  /// The port bound.
  [[nodiscard]] int port() const { return port_; }
  /// Starts accepting into `acceptor` (from ServerBuilder::experimental().AddExternalConnectionAcceptor).
  void Start(std::unique_ptr<grpc::experimental::ExternalConnectionAcceptor> acceptor);
  /// Stops accepting and closes the listener (connections already handed over stay gRPC's).
  void Stop();

 private:
  void Run();
  void Accept(int fd);
  void Refuse();        // counts a connection closed at once
  std::size_t Prune();  // forgets connections gRPC has closed; returns how many are open

  const std::size_t max_connections_;
  const std::function<void()> refused_cb_;
  int listener_ = -1;
  int wake_[2] = {-1, -1};
  int spare_ = -1;  // a descriptor kept in reserve, given up to take (and close) a connection on EMFILE
  int port_ = 0;
  std::unique_ptr<grpc::experimental::ExternalConnectionAcceptor> acceptor_;
  std::thread thread_;
  std::atomic<bool> stopping_{false};

  struct Handed {
    int fd;
    unsigned long long device, inode;  // of the socket, to tell a reused descriptor number from it
  };
  std::vector<Handed> handed_;  // the gate thread's only
};

}  // namespace grasp::server
