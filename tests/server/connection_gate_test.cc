// The connection gate in front of a real gRPC server on loopback: calls pass through its relay,
// the server still sees the client's own address, and --max-connections holds.

#include "connection_gate.h"

#include <arpa/inet.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

#include "grpc/health/v1/health.grpc.pb.h"

namespace grasp::testing {
namespace {

using server::ConnectionGate;

// Records the client address of every call, as graspd's log names it.
class PeerRecorder final : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  grpc::experimental::Interceptor* CreateServerInterceptor(grpc::experimental::ServerRpcInfo* info) override {
    return new Recorder(info, this);
  }
  std::vector<std::string> peers() {
    const std::lock_guard<std::mutex> lock(mutex_);
    return peers_;
  }

 private:
  class Recorder final : public grpc::experimental::Interceptor {
   public:
    Recorder(grpc::experimental::ServerRpcInfo* info, PeerRecorder* owner) : info_(info), owner_(owner) {}
    void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
      if (methods->QueryInterceptionHookPoint(
              grpc::experimental::InterceptionHookPoints::POST_RECV_INITIAL_METADATA)) {
        const std::lock_guard<std::mutex> lock(owner_->mutex_);
        owner_->peers_.push_back(ConnectionGate::ClientPeer(info_->server_context()->peer()));
      }
      methods->Proceed();
    }

   private:
    grpc::experimental::ServerRpcInfo* info_;
    PeerRecorder* owner_;
  };
  std::mutex mutex_;
  std::vector<std::string> peers_;
};

// A health service that answers SERVING (the call the tests make through the gate).
class Serving final : public grpc::health::v1::Health::Service {
  grpc::Status Check(grpc::ServerContext*, const grpc::health::v1::HealthCheckRequest*,
                     grpc::health::v1::HealthCheckResponse* response) override {
    response->set_status(grpc::health::v1::HealthCheckResponse::SERVING);
    return grpc::Status::OK;
  }
};

ConnectionGate::Limits LimitsOf(std::size_t max_connections) {
  ConnectionGate::Limits limits;
  limits.max_connections = max_connections;
  return limits;
}

struct GatedServer {
  explicit GatedServer(const std::string& listen, std::size_t max_connections = 512)
      : GatedServer(listen, LimitsOf(max_connections)) {}
  GatedServer(const std::string& listen, const ConnectionGate::Limits& limits) {
    gate = std::make_unique<ConnectionGate>(listen, limits, [this](ConnectionGate::Reason reason, const std::string&) {
      const std::lock_guard<std::mutex> lock(mutex);
      closed.emplace_back(ConnectionGate::Name(reason));
    });
    grpc::ServerBuilder builder;
    builder.RegisterService(&serving);
    auto acceptor = builder.experimental().AddExternalConnectionAcceptor(
        grpc::ServerBuilder::experimental_type::ExternalConnectionType::FROM_FD,
        grpc::InsecureServerCredentials());
    auto factory = std::make_unique<PeerRecorder>();
    recorder = factory.get();
    std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> interceptors;
    interceptors.push_back(std::move(factory));
    builder.experimental().SetInterceptorCreators(std::move(interceptors));
    server = builder.BuildAndStart();
    if (server == nullptr) throw std::runtime_error("the gRPC server did not start");
    gate->Start(std::move(acceptor));
  }
  ~GatedServer() {
    server->Shutdown();
    gate.reset();
  }
  [[nodiscard]] std::vector<std::string> Closed() {
    const std::lock_guard<std::mutex> lock(mutex);
    return closed;
  }

  Serving serving;
  std::unique_ptr<ConnectionGate> gate;
  std::unique_ptr<grpc::Server> server;
  PeerRecorder* recorder = nullptr;
  std::mutex mutex;
  std::vector<std::string> closed;
};

grpc::Status Check(const std::string& target) {
  auto channel = grpc::CreateChannel(target, grpc::InsecureChannelCredentials());
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  grpc::health::v1::HealthCheckRequest request;
  grpc::health::v1::HealthCheckResponse response;
  return stub->Check(&context, request, &response);
}

TEST(ConnectionGate, CallsPassAndTheServerSeesTheClientsAddress) {
  GatedServer s("127.0.0.1:0");
  const grpc::Status status = Check("127.0.0.1:" + std::to_string(s.gate->port()));
  ASSERT_TRUE(status.ok()) << status.error_message();
  const std::vector<std::string> peers = s.recorder->peers();
  ASSERT_EQ(peers.size(), 1u);
  EXPECT_EQ(peers[0].rfind("ipv4:127.0.0.1:", 0), 0u) << peers[0];
  EXPECT_NE(peers[0], "ipv4:127.0.0.1:" + std::to_string(s.gate->port())) << "the server's own address";
}

TEST(ConnectionGate, AnIpv6ClientIsNamedAsGrpcNamesIt) {
  std::unique_ptr<GatedServer> s;
  try {
    s = std::make_unique<GatedServer>("[::1]:0");
  } catch (const std::exception& e) {
    GTEST_SKIP() << "no IPv6 loopback here: " << e.what();
  }
  const grpc::Status status = Check("[::1]:" + std::to_string(s->gate->port()));
  ASSERT_TRUE(status.ok()) << status.error_message();
  const std::vector<std::string> peers = s->recorder->peers();
  ASSERT_EQ(peers.size(), 1u);
  EXPECT_EQ(peers[0].rfind("ipv6:[::1]:", 0), 0u) << peers[0];
}

TEST(ConnectionGate, OtherPeerNamesAreLeftAsTheyAre) {
  EXPECT_EQ(ConnectionGate::ClientPeer("ipv4:10.0.0.7:4242"), "ipv4:10.0.0.7:4242");
  EXPECT_EQ(ConnectionGate::ClientPeer("unix:/run/graspd.sock"), "unix:/run/graspd.sock");
  EXPECT_EQ(ConnectionGate::ClientPeer(""), "");
}

TEST(ConnectionGate, APeersHostIsItsAddressOrItsIpv6Slash64) {
  EXPECT_EQ(ConnectionGate::PeerHostOf("ipv4:10.0.0.5:41234"), "10.0.0.5");
  EXPECT_EQ(ConnectionGate::PeerHostOf("ipv4:10.0.0.5"), "10.0.0.5");
  EXPECT_EQ(ConnectionGate::PeerHostOf("ipv6:[2001:db8:1:2:3:4:5:6]:50051"), "2001:db8:1:2::/64");
  EXPECT_EQ(ConnectionGate::PeerHostOf("ipv6:[2001:db8:1:2::99]:7"), "2001:db8:1:2::/64");
  EXPECT_EQ(ConnectionGate::PeerHostOf("ipv6:[::1]:5"), "::/64");
  EXPECT_NE(ConnectionGate::PeerHostOf("ipv6:[2001:db8:1:3::1]:7"), ConnectionGate::PeerHostOf("ipv6:[2001:db8:1:2::1]:7"));
  EXPECT_EQ(ConnectionGate::PeerHostOf("ipv6:[not an address]:7"), "ipv6:[not an address]:7");
  EXPECT_EQ(ConnectionGate::PeerHostOf("unix:/run/graspd.sock"), "unix:/run/graspd.sock");
}

TEST(ConnectionGate, AConnectionOverTheLimitIsClosedAndTheOthersServed) {
  GatedServer s("127.0.0.1:0", 2);
  const int port = s.gate->port();
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<uint16_t>(port));
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::vector<int> held;
  for (int i = 0; i < 3; ++i) {
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    ASSERT_GE(fd, 0);
    ASSERT_EQ(connect(fd, reinterpret_cast<sockaddr*>(&to), sizeof to), 0);
    held.push_back(fd);
  }
  // The third is closed by the gate: it reads end of file (or a reset) within the bound.
  pollfd p{held[2], POLLIN, 0};
  ASSERT_EQ(poll(&p, 1, 30000), 1);
  char byte = 0;
  EXPECT_LE(recv(held[2], &byte, 1, 0), 0);
  EXPECT_EQ(s.Closed(), std::vector<std::string>{"too_many_connections"});
  close(held[2]);
  close(held[1]);
  // One slot is free again once the gate has seen that close: a call gets through (retried while
  // the gate may not have seen it yet).
  grpc::Status status;
  for (int attempt = 0; attempt < 50; ++attempt) {
    status = Check("127.0.0.1:" + std::to_string(port));
    if (status.ok()) break;
  }
  EXPECT_TRUE(status.ok()) << status.error_message();
  close(held[0]);
}

// A TCP connection to 127.0.0.1:port from the loopback address `from` (127.0.0.0/8 is all
// loopback on Linux: each address is another client host to the gate), which sends the HTTP/2
// preface and an empty SETTINGS frame. -1 when it cannot connect.
int ConnectFrom(const char* from, int port) {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  sockaddr_in source{};
  source.sin_family = AF_INET;
  inet_pton(AF_INET, from, &source.sin_addr);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<uint16_t>(port));
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  static const char kHello[] = "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n\0\0\0\x04\0\0\0\0\0";
  if (bind(fd, reinterpret_cast<sockaddr*>(&source), sizeof source) != 0 ||
      connect(fd, reinterpret_cast<sockaddr*>(&to), sizeof to) != 0 ||
      send(fd, kHello, sizeof kHello - 1, MSG_NOSIGNAL) != static_cast<ssize_t>(sizeof kHello - 1)) {
    close(fd);
    return -1;
  }
  return fd;
}

// Whether the server behind the gate answered the connection (gRPC's SETTINGS arrive) rather than
// the gate closing it (end of file or a reset), within a generous bound.
bool Served(int fd) {
  pollfd p{fd, POLLIN, 0};
  if (poll(&p, 1, 30000) != 1) return false;
  char bytes[64];
  return recv(fd, bytes, sizeof bytes, 0) > 0;
}

TEST(ConnectionGate, OneHostHoldsAtMostItsShareOfTheConnections) {
  ConnectionGate::Limits limits = LimitsOf(512);
  limits.max_connections_per_peer = 2;
  GatedServer s("127.0.0.1:0", limits);
  const int port = s.gate->port();
  const int a = ConnectFrom("127.0.0.2", port), b = ConnectFrom("127.0.0.2", port);
  ASSERT_GE(a, 0);
  ASSERT_GE(b, 0);
  EXPECT_TRUE(Served(a));
  EXPECT_TRUE(Served(b));
  const int c = ConnectFrom("127.0.0.2", port);  // a third from that host: closed at once
  ASSERT_GE(c, 0);
  EXPECT_FALSE(Served(c));
  EXPECT_EQ(s.Closed(), std::vector<std::string>{"too_many_from_peer"});
  close(c);
  // Another host is served beside them, and so is a call (from 127.0.0.1).
  const int d = ConnectFrom("127.0.0.3", port);
  ASSERT_GE(d, 0);
  EXPECT_TRUE(Served(d));
  const grpc::Status status = Check("127.0.0.1:" + std::to_string(port));
  EXPECT_TRUE(status.ok()) << status.error_message();
  // Once one of the host's two closes, the host has a connection again (tried again while the
  // gate may not have seen the close yet: each refusal is one more too_many_from_peer).
  close(a);
  bool served = false;
  for (int attempt = 0; attempt < 50 && !served; ++attempt) {
    const int e = ConnectFrom("127.0.0.2", port);
    ASSERT_GE(e, 0);
    served = Served(e);
    close(e);
  }
  EXPECT_TRUE(served);
  for (const std::string& reason : s.Closed()) EXPECT_EQ(reason, "too_many_from_peer");
  close(b);
  close(d);
}

TEST(ConnectionGate, ZeroConnectionsPerPeerMeansOnlyTheOverallBound) {
  ConnectionGate::Limits limits = LimitsOf(512);
  limits.max_connections_per_peer = 0;
  GatedServer s("127.0.0.1:0", limits);
  std::vector<int> held;
  for (int i = 0; i < 200; ++i) {
    held.push_back(ConnectFrom("127.0.0.2", s.gate->port()));
    ASSERT_GE(held.back(), 0);
  }
  for (int fd : held) EXPECT_TRUE(Served(fd));
  EXPECT_TRUE(s.Closed().empty());
  for (int fd : held) close(fd);
}

}  // namespace
}  // namespace grasp::testing
