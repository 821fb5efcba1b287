#include "connection_gate.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>


namespace grasp::server {
namespace {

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

bool Identify(int fd, unsigned long long* device, unsigned long long* inode) {
  struct stat st {};
  if (fstat(fd, &st) != 0 || !S_ISSOCK(st.st_mode)) return false;
  *device = st.st_dev;
  *inode = st.st_ino;
  return true;
}

}  // namespace

ConnectionGate::ConnectionGate(const std::string& address, std::size_t max_connections, std::function<void()> refused)
    : max_connections_(max_connections), refused_cb_(std::move(refused)) {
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
  if (pipe2(wake_, O_CLOEXEC | O_NONBLOCK) != 0) {
    close(listener_);
    throw std::runtime_error("connection gate: pipe: " + std::string(std::strerror(errno)));
  }
  spare_ = open("/dev/null", O_RDONLY | O_CLOEXEC);
}

ConnectionGate::~ConnectionGate() {
  Stop();
  for (int fd : {wake_[0], wake_[1], spare_}) {
    if (fd >= 0) close(fd);
  }
}

void ConnectionGate::Start(std::unique_ptr<grpc::experimental::ExternalConnectionAcceptor> acceptor) {
  acceptor_ = std::move(acceptor);
  thread_ = std::thread([this] { Run(); });
}

void ConnectionGate::Stop() {
  if (stopping_.exchange(true)) return;
  if (wake_[1] >= 0) {
    const char byte = 0;
    (void)!write(wake_[1], &byte, 1);
  }
  if (thread_.joinable()) thread_.join();
  if (listener_ >= 0) {
    close(listener_);
    listener_ = -1;
  }
}

void ConnectionGate::Refuse() {
  if (refused_cb_) refused_cb_();
}

std::size_t ConnectionGate::Prune() {
  std::vector<Handed> still;
  still.reserve(handed_.size());
  for (const Handed& h : handed_) {
    unsigned long long device = 0, inode = 0;
    if (Identify(h.fd, &device, &inode) && device == h.device && inode == h.inode) still.push_back(h);
  }
  handed_.swap(still);
  return handed_.size();
}

void ConnectionGate::Run() {
  pollfd fds[2] = {{listener_, POLLIN, 0}, {wake_[0], POLLIN, 0}};
  while (!stopping_.load()) {
    if (poll(fds, 2, -1) < 0) {
      if (errno == EINTR) continue;
      break;
    }
    if (fds[1].revents != 0) break;
    if ((fds[0].revents & POLLIN) == 0) continue;
    for (int n = 0; n < 64 && !stopping_.load(); ++n) {  // a burst, then look at the wake pipe again
      // Non-blocking, as gRPC's own listener makes them: its endpoint reads until EAGAIN.
      const int fd = accept4(listener_, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
      if (fd >= 0) {
        Accept(fd);
        continue;
      }
      if (errno == EINTR || errno == ECONNABORTED) continue;
      if (errno == EMFILE || errno == ENFILE) {
        // Out of descriptors: take the waiting connection with the spare one and close it, so that
        // it does not sit in the backlog (nor wake this loop forever); the listener stays.
        if (spare_ >= 0) {
          close(spare_);
          const int taken = accept4(listener_, nullptr, nullptr, SOCK_CLOEXEC);
          if (taken >= 0) close(taken);
          spare_ = open("/dev/null", O_RDONLY | O_CLOEXEC);
        }
        Refuse();
        poll(nullptr, 0, 10);  // descriptors free as connections close: do not spin
      }
      break;  // EAGAIN (nothing more waiting), or an error on this connection only
    }
  }
}

void ConnectionGate::Accept(int fd) {
  if (Prune() >= max_connections_) {
    close(fd);
    Refuse();
    return;
  }
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  Handed h{fd, 0, 0};
  if (!Identify(fd, &h.device, &h.inode)) {
    close(fd);
    return;
  }
  handed_.push_back(h);
  grpc::experimental::ExternalConnectionAcceptor::NewConnectionParameters p;
  p.listener_fd = listener_;
  p.fd = fd;
  acceptor_->HandleNewConnection(&p);  // gRPC owns fd from here (and closes it on failure)
}

}  // namespace grasp::server
