#include "connection_gate.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/epoll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <unordered_set>

namespace grasp::server {
namespace {

constexpr char kRelayName[] = "graspd-relay/";      // + NONCE/SERIAL/PEER: the name of a relayed connection
constexpr std::size_t kPrefaceBytes = 24;           // "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"
constexpr std::size_t kBufferBytes = 16 * 1024;     // read at a time, each way
constexpr std::size_t kMaxLingerBytes = 4 << 20;    // kept of what gRPC sent before it closed
constexpr auto kLinger = std::chrono::seconds(10);  // for the client to take it
constexpr unsigned kData = 0x0, kHeaders = 0x1, kRstStream = 0x3;  // HTTP/2 frame types
constexpr unsigned kEndStream = 0x1;

// "HOST:PORT" or "[V6]:PORT"; an empty host or "*" is every address.
void SplitAddress(const std::string& address, std::string* host, std::string* port) {
  if (!address.empty() && address.front() == '[') {
    const size_t close = address.find(']');
    if (close == std::string::npos || close + 1 >= address.size() || address[close + 1] != ':')
      throw std::runtime_error("--listen " + address + ": expected [IPV6]:PORT");
    *host = address.substr(1, close - 1);
    *port = address.substr(close + 2);
    return;
  }
  const size_t colon = address.rfind(':');
  if (colon == std::string::npos) throw std::runtime_error("--listen " + address + ": expected HOST:PORT");
  *host = address.substr(0, colon);
  *port = address.substr(colon + 1);
  if (*host == "*") host->clear();
}

std::string PeerName(const sockaddr_storage& address) {
  char text[INET6_ADDRSTRLEN] = "";
  if (address.ss_family == AF_INET) {
    const auto& a = reinterpret_cast<const sockaddr_in&>(address);
    inet_ntop(AF_INET, &a.sin_addr, text, sizeof text);
    return std::string("ipv4:") + text + ":" + std::to_string(ntohs(a.sin_port));
  }
  if (address.ss_family == AF_INET6) {
    const auto& a = reinterpret_cast<const sockaddr_in6&>(address);
    if (IN6_IS_ADDR_V4MAPPED(&a.sin6_addr)) {  // an IPv4 client of a dual-stack listener
      inet_ntop(AF_INET, &a.sin6_addr.s6_addr[12], text, sizeof text);
      return std::string("ipv4:") + text + ":" + std::to_string(ntohs(a.sin6_port));
    }
    inet_ntop(AF_INET6, &a.sin6_addr, text, sizeof text);
    return std::string("ipv6:[") + text + "]:" + std::to_string(ntohs(a.sin6_port));
  }
  return "unknown";
}

}  // namespace

ConnectionGate::ConnectionGate(const std::string& address, Limits limits, Closed closed)
    : limits_(limits), closed_(std::move(closed)) {
  std::string host, port;
  SplitAddress(address, &host, &port);
  // Every address ("", "*", "0.0.0.0", "::") as gRPC does it: IPv6 with IPv4 mapped where the
  // host has IPv6, else IPv4.
  const bool any = host.empty() || host == "0.0.0.0" || host == "::";
  std::string why = "no address";
  const auto try_bind = [&](int family) {
    addrinfo hints{};
    hints.ai_family = family;
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
    addrinfo* found = nullptr;
    const int rc = getaddrinfo(any ? nullptr : host.c_str(), port.c_str(), &hints, &found);
    if (rc != 0) {
      why = gai_strerror(rc);
      return;
    }
    for (addrinfo* a = found; a != nullptr && listener_ < 0; a = a->ai_next) {
      const int fd = socket(a->ai_family, a->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC, a->ai_protocol);
      if (fd < 0) {
        why = std::strerror(errno);
        continue;
      }
      const int one = 1, zero = 0;
      setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
      if (a->ai_family == AF_INET6 && any) setsockopt(fd, IPPROTO_IPV6, IPV6_V6ONLY, &zero, sizeof zero);
      if (bind(fd, a->ai_addr, a->ai_addrlen) == 0 && listen(fd, 1024) == 0) {
        listener_ = fd;
      } else {
        why = std::strerror(errno);
        close(fd);
      }
    }
    freeaddrinfo(found);
  };
  if (any) {
    try_bind(AF_INET6);
    if (listener_ < 0) try_bind(AF_INET);
  } else {
    try_bind(AF_UNSPEC);
  }
  if (listener_ < 0) throw std::runtime_error("cannot listen on " + address + ": " + why);
  sockaddr_storage bound{};
  socklen_t length = sizeof bound;
  getsockname(listener_, reinterpret_cast<sockaddr*>(&bound), &length);
  port_ = ntohs(bound.ss_family == AF_INET6 ? reinterpret_cast<sockaddr_in6*>(&bound)->sin6_port
                                            : reinterpret_cast<sockaddr_in*>(&bound)->sin_port);
  epoll_ = epoll_create1(EPOLL_CLOEXEC);
  if (epoll_ < 0 || pipe2(wake_, O_CLOEXEC | O_NONBLOCK) != 0) {
    const std::string error = std::strerror(errno);
    close(listener_);
    if (epoll_ >= 0) close(epoll_);
    throw std::runtime_error("connection gate: " + error);
  }
  spare_ = open("/dev/null", O_RDONLY | O_CLOEXEC);
  // Names of relayed connections (see Accept) are unique among the graspd processes that share a
  // network namespace (the containers of a pod all have pid 1).
  nonce_ = std::to_string(getpid()) + "." +
           std::to_string(std::chrono::steady_clock::now().time_since_epoch().count() & 0xffffffffffULL);
}

struct ConnectionGate::Relay {
  struct Side {
    Relay* relay;
    bool outer;
  };
  // Bytes read from one end and not yet written to the other.
  struct Pipe {
    std::string bytes;
    std::size_t begin = 0;
    [[nodiscard]] bool empty() const { return begin == bytes.size(); }
  };
  // Finds the 9-byte frame headers in a byte stream, a payload never being read.
  struct Scanner {
    std::size_t skip;  // bytes to pass before the next header: the client's preface, then each payload
    unsigned char header[9] = {};
    std::size_t have = 0;
    template <class OnFrame>
    void Feed(const char* p, std::size_t n, OnFrame&& on_frame) {
      while (n > 0) {
        if (skip > 0) {
          const std::size_t k = std::min(skip, n);
          skip -= k, p += k, n -= k;
          continue;
        }
        const std::size_t k = std::min(sizeof header - have, n);
        std::memcpy(header + have, p, k);
        have += k, p += k, n -= k;
        if (have < sizeof header) break;
        have = 0;
        skip = std::size_t{header[0]} << 16 | std::size_t{header[1]} << 8 | header[2];
        const std::uint32_t stream = std::uint32_t{header[5] & 0x7fu} << 24 | std::uint32_t{header[6]} << 16 |
                                     std::uint32_t{header[7]} << 8 | header[8];
        on_frame(header[3], header[4], stream);
      }
    }
  };

  int outer = -1;  // the client's TCP connection
  int inner = -1;  // the gate's end of the socket pair whose other end is gRPC's
  Side outer_side{this, true}, inner_side{this, false};
  std::uint32_t outer_events = 0, inner_events = 0;
  std::string peer;
  std::string host;  // the key of ConnectionGate::per_host_
  Pipe up, down;  // up: client to gRPC
  Scanner up_scan{kPrefaceBytes}, down_scan{0};
  std::unordered_set<std::uint32_t> open_streams;  // opened by the client, not yet ended by gRPC
  std::uint32_t highest_stream = 0;
  double reset_tokens = 0;
  std::chrono::steady_clock::time_point refilled;
  std::optional<ConnectionGate::Reason> offence;
  bool inner_closed = false;  // gRPC closed its end: what it sent goes to the client, then the relay ends
  std::chrono::steady_clock::time_point linger_until;
  bool dropped = false;
};

namespace {

std::uint32_t EventsOf(const ConnectionGate::Relay::Pipe& read_into,
                       const ConnectionGate::Relay::Pipe& write_from, bool read) {
  return (read && read_into.empty() ? std::uint32_t{EPOLLIN} : 0u) |
         (write_from.empty() ? 0u : std::uint32_t{EPOLLOUT});
}

}  // namespace

ConnectionGate::~ConnectionGate() {
  stopping_.store(true);
  Wake();
  if (thread_.joinable()) thread_.join();
  for (auto& [raw, relay] : relays_) {
    for (int fd : {relay->outer, relay->inner}) {
      if (fd >= 0) close(fd);
    }
  }
  for (int fd : {listener_, epoll_, wake_[0], wake_[1], spare_}) {
    if (fd >= 0) close(fd);
  }
}

void ConnectionGate::Wake() {
  const char byte = 0;
  (void)!write(wake_[1], &byte, 1);
}

void ConnectionGate::Start(std::unique_ptr<grpc::experimental::ExternalConnectionAcceptor> acceptor) {
  acceptor_ = std::move(acceptor);
  epoll_event e{};
  e.events = EPOLLIN;
  e.data.ptr = &listener_;
  epoll_ctl(epoll_, EPOLL_CTL_ADD, listener_, &e);
  e.data.ptr = &wake_;
  epoll_ctl(epoll_, EPOLL_CTL_ADD, wake_[0], &e);
  running_.store(true);
  thread_ = std::thread([this] { Run(); });
}

void ConnectionGate::StopAccepting() {
  if (stop_accepting_.exchange(true)) return;
  if (!thread_.joinable()) {
    close(listener_);
    listener_ = -1;
    return;
  }
  Wake();
  std::future<void> closed = listener_closed_.get_future();
  while (closed.wait_for(std::chrono::milliseconds(10)) != std::future_status::ready && running_.load()) {
  }
  if (!running_.load() && listener_ >= 0) {  // the gate's thread had stopped (epoll failed): close it here
    thread_.join();
    close(listener_);
    listener_ = -1;
  }
}

const char* ConnectionGate::Name(Reason reason) {
  switch (reason) {
    case Reason::kTooManyConnections:
      return "too_many_connections";
    case Reason::kTooManyFromPeer:
      return "too_many_from_peer";
    case Reason::kStreamFlood:
      return "stream_flood";
    case Reason::kRapidReset:
      return "rapid_reset";
  }
  return "other";
}

std::string ConnectionGate::PeerHostOf(const std::string& peer) {
  if (peer.rfind("ipv4:", 0) == 0) {
    const std::size_t port = peer.rfind(':');
    return port > 4 ? peer.substr(5, port - 5) : peer.substr(5);
  }
  if (peer.rfind("ipv6:[", 0) != 0) return peer;
  const std::size_t close = peer.find(']');
  if (close == std::string::npos) return peer;
  const std::string text = peer.substr(6, close - 6);
  in6_addr address{};
  if (inet_pton(AF_INET6, text.c_str(), &address) != 1) return peer;
  // One host is given a /64 (RFC 4291's interface identifier: the rest is the host's to choose).
  std::memset(&address.s6_addr[8], 0, 8);
  char prefix[INET6_ADDRSTRLEN] = "";
  inet_ntop(AF_INET6, &address, prefix, sizeof prefix);
  return std::string(prefix) + "/64";
}

std::string ConnectionGate::ClientPeer(const std::string& grpc_peer) {
  // gRPC names the socket pair's end "unix-abstract:" + the name bound in Accept, percent-encoding
  // what a URI path may not hold.
  const std::size_t at = grpc_peer.find(kRelayName);
  if (at == std::string::npos) return grpc_peer;
  std::string name;
  for (std::size_t i = at; i < grpc_peer.size(); ++i) {
    if (grpc_peer[i] == '%' && i + 2 < grpc_peer.size() &&
        std::isxdigit(static_cast<unsigned char>(grpc_peer[i + 1])) &&
        std::isxdigit(static_cast<unsigned char>(grpc_peer[i + 2]))) {
      name += static_cast<char>(std::stoi(grpc_peer.substr(i + 1, 2), nullptr, 16));
      i += 2;
    } else {
      name += grpc_peer[i];
    }
  }
  // kRelayName + NONCE/SERIAL/PEER
  const std::size_t first = name.find('/', sizeof kRelayName - 1);
  const std::size_t second = first == std::string::npos ? first : name.find('/', first + 1);
  return second == std::string::npos ? grpc_peer : name.substr(second + 1);
}

void ConnectionGate::Run() {
  std::array<epoll_event, 64> events{};
  auto next_sweep = std::chrono::steady_clock::now() + std::chrono::seconds(1);
  while (!stopping_.load()) {
    const int n = epoll_wait(epoll_, events.data(), static_cast<int>(events.size()), 1000);
    if (n < 0 && errno != EINTR) break;
    for (int i = 0; i < n; ++i) {
      const epoll_event& e = events[i];
      if (e.data.ptr == &wake_) {
        char drain[64];
        while (read(wake_[0], drain, sizeof drain) > 0) {
        }
        if (stop_accepting_.load() && listener_ >= 0) {
          close(listener_);  // leaves the epoll set with it
          listener_ = -1;
          listener_closed_.set_value();
        }
        continue;
      }
      if (e.data.ptr == &listener_) {
        if (listener_ >= 0) AcceptWaiting();
        continue;
      }
      const auto* side = static_cast<const Relay::Side*>(e.data.ptr);
      Relay& r = *side->relay;
      if (r.dropped) continue;
      if (side->outer) {
        if ((e.events & (EPOLLERR | EPOLLHUP)) != 0) {  // the client is gone: nothing left to give it
          Drop(r);
          continue;
        }
        if ((e.events & EPOLLOUT) != 0 && !Flush(r, false)) continue;
        if ((e.events & EPOLLIN) != 0 && !Pump(r, true)) continue;
      } else if ((e.events & (EPOLLERR | EPOLLHUP)) != 0) {
        if (!InnerClosed(r)) continue;
      } else {
        if ((e.events & EPOLLOUT) != 0 && !Flush(r, true)) continue;
        if ((e.events & EPOLLIN) != 0 && !Pump(r, false)) continue;
      }
      Watch(r);
    }
    dropped_.clear();
    const auto now = std::chrono::steady_clock::now();
    if (now >= next_sweep) {
      Sweep(now);
      dropped_.clear();
      next_sweep = now + std::chrono::seconds(1);
    }
  }
  running_.store(false);
}

void ConnectionGate::AcceptWaiting() {
  for (int n = 0; n < 64; ++n) {  // a burst, then the relays' turn
    sockaddr_storage address{};
    socklen_t length = sizeof address;
    const int fd =
        accept4(listener_, reinterpret_cast<sockaddr*>(&address), &length, SOCK_CLOEXEC | SOCK_NONBLOCK);
    if (fd >= 0) {
      const std::string peer = PeerName(address);
      Accept(fd, peer, PeerHostOf(peer));
      continue;
    }
    if (errno == EINTR || errno == ECONNABORTED) continue;
    if (errno == EMFILE || errno == ENFILE) {
      // Out of descriptors: take the waiting connection with the spare one and close it, so that
      // it does not sit in the backlog (nor wake this loop forever); the listener stays.
      if (spare_ >= 0) {
        close(spare_);
        const int taken = accept4(listener_, reinterpret_cast<sockaddr*>(&address), &length, SOCK_CLOEXEC);
        if (taken >= 0) close(taken);
        spare_ = open("/dev/null", O_RDONLY | O_CLOEXEC);
      }
      if (closed_) closed_(Reason::kTooManyConnections, "unknown");
      return;  // descriptors free as connections close; the next wake-up tries again
    }
    return;  // EAGAIN (nothing more waiting), or an error on this connection only
  }
}

void ConnectionGate::Accept(int fd, const std::string& peer, const std::string& host) {
  int pair[2] = {-1, -1};
  std::optional<Reason> refused;
  if (relays_.size() >= limits_.max_connections) {
    refused = Reason::kTooManyConnections;
  } else if (limits_.max_connections_per_peer > 0) {
    const auto held = per_host_.find(host);
    if (held != per_host_.end() && held->second >= limits_.max_connections_per_peer)
      refused = Reason::kTooManyFromPeer;
  }
  if (!refused && socketpair(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0, pair) != 0)
    refused = Reason::kTooManyConnections;
  if (refused) {
    if (closed_) closed_(*refused, peer);  // before the client can see the close
    close(fd);
    return;
  }
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  // gRPC names a connection by its peer's address: the gate's end gets an abstract name that
  // carries the client's (ClientPeer reads it back).
  sockaddr_un name{};
  name.sun_family = AF_UNIX;
  const std::string text = std::string(kRelayName) + nonce_ + "/" + std::to_string(++serial_) + "/" + peer;
  const std::size_t used = std::min(text.size(), sizeof name.sun_path - 1);
  std::memcpy(name.sun_path + 1, text.data(), used);
  bind(pair[0], reinterpret_cast<sockaddr*>(&name),
       static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + 1 + used));

  auto relay = std::make_unique<Relay>();
  Relay& r = *relay;
  r.outer = fd;
  r.inner = pair[0];
  r.peer = peer;
  r.host = host;
  r.reset_tokens = limits_.reset_burst;
  r.refilled = std::chrono::steady_clock::now();
  epoll_event e{};
  e.events = r.outer_events = EPOLLIN;
  e.data.ptr = &r.outer_side;
  const bool watched = epoll_ctl(epoll_, EPOLL_CTL_ADD, r.outer, &e) == 0;
  e.events = r.inner_events = EPOLLIN;
  e.data.ptr = &r.inner_side;
  if (!watched || epoll_ctl(epoll_, EPOLL_CTL_ADD, r.inner, &e) != 0) {
    if (closed_) closed_(Reason::kTooManyConnections, peer);
    for (int x : {fd, pair[0], pair[1]}) close(x);
    return;
  }
  relays_.emplace(&r, std::move(relay));
  ++per_host_[host];
  grpc::experimental::ExternalConnectionAcceptor::NewConnectionParameters p;
  p.listener_fd = listener_;
  p.fd = pair[1];
  acceptor_->HandleNewConnection(&p);  // gRPC owns pair[1] from here (and closes it on failure)
}

bool ConnectionGate::Pump(Relay& r, bool from_outer) {
  Relay::Pipe& pipe = from_outer ? r.up : r.down;
  if (!pipe.empty() || (from_outer && r.inner_closed)) return true;
  pipe.bytes.resize(kBufferBytes);
  pipe.begin = 0;
  const ssize_t n = recv(from_outer ? r.outer : r.inner, pipe.bytes.data(), pipe.bytes.size(), 0);
  pipe.bytes.resize(n > 0 ? static_cast<std::size_t>(n) : 0);
  if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) return true;
  if (n <= 0) {
    if (!from_outer) return InnerClosed(r);
    Drop(r);  // the client closed: gRPC sees its end close too
    return false;
  }
  Scan(r, from_outer, pipe.bytes.data(), pipe.bytes.size());
  if (r.offence) {
    Drop(r, r.offence);
    return false;
  }
  return Flush(r, from_outer);
}

void ConnectionGate::Scan(Relay& r, bool from_client, const char* bytes, std::size_t n) {
  if (!limits_.inspect_frames) return;
  if (from_client) {
    r.up_scan.Feed(bytes, n, [&](unsigned type, unsigned, std::uint32_t stream) {
      if (type == kHeaders && stream % 2 == 1 && stream > r.highest_stream) {  // a new stream
        r.highest_stream = stream;
        r.open_streams.insert(stream);
        if (r.open_streams.size() > limits_.max_open_streams) r.offence = Reason::kStreamFlood;
      } else if (type == kRstStream &&
                 r.open_streams.erase(stream) > 0) {  // the client ends one gRPC has not
        const auto now = std::chrono::steady_clock::now();
        r.reset_tokens = std::min(limits_.reset_burst,
                                  r.reset_tokens + std::chrono::duration<double>(now - r.refilled).count() *
                                                       limits_.resets_per_second);
        r.refilled = now;
        r.reset_tokens -= 1.0;
        if (r.reset_tokens < 0.0) r.offence = Reason::kRapidReset;
      }
    });
  } else {
    r.down_scan.Feed(bytes, n, [&](unsigned type, unsigned flags, std::uint32_t stream) {
      if (type == kRstStream || ((type == kHeaders || type == kData) && (flags & kEndStream) != 0))
        r.open_streams.erase(stream);
    });
  }
}

bool ConnectionGate::Flush(Relay& r, bool to_inner) {
  Relay::Pipe& pipe = to_inner ? r.up : r.down;
  const int fd = to_inner ? r.inner : r.outer;
  while (!pipe.empty()) {
    const ssize_t n = send(fd, pipe.bytes.data() + pipe.begin, pipe.bytes.size() - pipe.begin, MSG_NOSIGNAL);
    if (n > 0) {
      pipe.begin += static_cast<std::size_t>(n);
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return true;
    if (to_inner) return InnerClosed(r);
    Drop(r);
    return false;
  }
  if (!to_inner && r.inner_closed) {  // the last of what gRPC sent has gone
    Drop(r);
    return false;
  }
  return true;
}

bool ConnectionGate::InnerClosed(Relay& r) {
  if (r.inner_closed) return true;
  // Whatever gRPC wrote before closing (a GOAWAY, the last answers) still goes to the client: read
  // it all now (at most its socket buffer), then close this end.
  for (;;) {
    char chunk[kBufferBytes];
    const ssize_t n = recv(r.inner, chunk, sizeof chunk, 0);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0 || r.down.bytes.size() - r.down.begin > kMaxLingerBytes) break;
    Scan(r, false, chunk, static_cast<std::size_t>(n));
    r.down.bytes.append(chunk, static_cast<std::size_t>(n));
  }
  close(r.inner);
  r.inner = -1;
  r.inner_closed = true;
  r.linger_until = std::chrono::steady_clock::now() + kLinger;
  return Flush(r, false);
}

void ConnectionGate::Watch(Relay& r) {
  const std::uint32_t outer = EventsOf(r.up, r.down, !r.inner_closed);
  if (outer != r.outer_events) {
    epoll_event e{};
    e.events = r.outer_events = outer;
    e.data.ptr = &r.outer_side;
    epoll_ctl(epoll_, EPOLL_CTL_MOD, r.outer, &e);
  }
  if (r.inner < 0) return;
  const std::uint32_t inner = EventsOf(r.down, r.up, true);
  if (inner != r.inner_events) {
    epoll_event e{};
    e.events = r.inner_events = inner;
    e.data.ptr = &r.inner_side;
    epoll_ctl(epoll_, EPOLL_CTL_MOD, r.inner, &e);
  }
}

void ConnectionGate::Drop(Relay& r, std::optional<Reason> reason) {
  if (reason && closed_) closed_(*reason, r.peer);
  for (int* fd : {&r.outer, &r.inner}) {
    if (*fd >= 0) close(*fd);
    *fd = -1;
  }
  r.dropped = true;
  const auto held = per_host_.find(r.host);
  if (held != per_host_.end() && --held->second == 0) per_host_.erase(held);
  const auto found = relays_.find(&r);
  dropped_.push_back(std::move(found->second));  // freed once this batch of events is handled
  relays_.erase(found);
}

void ConnectionGate::Sweep(std::chrono::steady_clock::time_point now) {
  std::vector<Relay*> expired;
  for (const auto& [raw, relay] : relays_) {
    if (relay->inner_closed && now >= relay->linger_until)
      expired.push_back(raw);  // a client that stopped reading
  }
  for (Relay* r : expired) Drop(*r);
}

}  // namespace grasp::server
