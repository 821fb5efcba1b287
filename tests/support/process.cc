#include "process.h"

#include <algorithm>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <thread>

namespace grasp::testing {
namespace {

// fork + exec with stdin/stdout/stderr redirected to files (empty path: /dev/null).
int Spawn(const std::vector<std::string>& argv, const std::string& in, const std::string& out,
          const std::string& err) {
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) {
    auto redirect = [](const std::string& path, int fd, int flags) {
      const int f = open(path.empty() ? "/dev/null" : path.c_str(), flags, 0644);
      if (f >= 0) dup2(f, fd);
    };
    redirect(in, 0, O_RDONLY);
    redirect(out, 1, O_WRONLY | O_CREAT | O_TRUNC);
    redirect(err, 2, O_WRONLY | O_CREAT | O_TRUNC);
    std::vector<char*> args;
    for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    execv(args[0], args.data());
    _exit(127);
  }
  return pid;
}

// Waits for pid up to `timeout`; returns its exit code (128+signal if killed), or -1.
int WaitFor(int pid, std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (true) {
    int status = 0;
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid) return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    if (std::chrono::steady_clock::now() >= end) return -1;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

}  // namespace

const std::string kPaperFile = std::string(GRASP_TEST_DATA_DIR) + "/paper_sphere.request.json";

::graspplan::v1::PlanGraspRequest PaperRequest() {
  ::graspplan::v1::PlanGraspRequest r;
  const auto status = google::protobuf::util::JsonStringToMessage(ReadFile(kPaperFile), &r);
  EXPECT_TRUE(status.ok()) << status.message();
  return r;
}

std::string ToJson(const google::protobuf::Message& m) {
  std::string out;
  (void)google::protobuf::util::MessageToJsonString(m, &out);
  return out;
}

GraspdProcess::GraspdProcess(const std::vector<std::string>& extra_args, bool metrics) : dir_(MakeTempDir()) {
  std::vector<std::string> argv = {GRASPD_PATH, "--port-file", dir_ + "/port"};
  if (std::find(extra_args.begin(), extra_args.end(), "--listen") == extra_args.end())
    argv.insert(argv.end(), {"--listen", "127.0.0.1:0"});
  if (metrics) argv.insert(argv.end(), {"--metrics-listen", "127.0.0.1:0", "--metrics-port-file", dir_ + "/metrics-port"});
  argv.insert(argv.end(), extra_args.begin(), extra_args.end());
  pid_ = Spawn(argv, "", "", dir_ + "/stderr");
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (std::chrono::steady_clock::now() < end) {
    const std::string port = ReadFileIfPresent(dir_ + "/port");
    if (!port.empty()) {
      port_ = std::stoi(port);
      // graspd writes the metrics port file before it serves.
      const std::string metrics_port = metrics ? ReadFile(dir_ + "/metrics-port") : std::string();
      metrics_port_ = metrics_port.empty() ? 0 : std::stoi(metrics_port);
      return;
    }
    exit_code_ = WaitFor(pid_, std::chrono::milliseconds(0));
    if (exit_code_ >= 0) {
      pid_ = -1;
      return;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

GraspdProcess::~GraspdProcess() {
  if (pid_ > 0) {
    kill(pid_, SIGKILL);
    WaitFor(pid_, std::chrono::seconds(10));
  }
  // In a sanitizer build a report from graspd fails the test that ran it, whenever it came.
  const std::string text = log();
  for (const char* report : {"ERROR: AddressSanitizer", "ERROR: LeakSanitizer", "WARNING: ThreadSanitizer",
                             "runtime error:"}) {
    if (text.find(report) != std::string::npos) ADD_FAILURE() << "graspd: " << report << "\n" << text;
  }
  std::error_code ec;
  std::filesystem::remove_all(dir_, ec);
}

bool GraspdProcess::Alive() {
  if (pid_ <= 0) return false;
  const int code = WaitFor(pid_, std::chrono::milliseconds(0));
  if (code >= 0) {
    exit_code_ = code;
    pid_ = -1;
    return false;
  }
  return true;
}

int GraspdProcess::Stop(int signal, std::chrono::milliseconds timeout) {
  if (pid_ <= 0) return exit_code_;
  kill(pid_, signal);
  exit_code_ = WaitFor(pid_, timeout);
  if (exit_code_ >= 0) pid_ = -1;
  return exit_code_;
}

int GraspdProcess::WaitForExit(std::chrono::milliseconds timeout) {
  if (pid_ <= 0) return exit_code_;
  exit_code_ = WaitFor(pid_, timeout);
  if (exit_code_ >= 0) pid_ = -1;
  return exit_code_;
}

std::string GraspdProcess::log() const { return ReadFileIfPresent(dir_ + "/stderr"); }

BackgroundCommand::BackgroundCommand(const std::vector<std::string>& argv) : dir_(MakeTempDir()) {
  pid_ = Spawn(argv, "", dir_ + "/out", dir_ + "/err");
}

BackgroundCommand::~BackgroundCommand() {
  if (pid_ > 0) {
    kill(pid_, SIGKILL);
    WaitFor(pid_, std::chrono::seconds(10));
  }
  std::error_code ec;
  std::filesystem::remove_all(dir_, ec);
}

void BackgroundCommand::Signal(int signal) {
  if (pid_ > 0) kill(pid_, signal);
}

CommandResult BackgroundCommand::Wait(std::chrono::milliseconds timeout) {
  if (pid_ > 0) {
    exit_code_ = WaitFor(pid_, timeout);
    if (exit_code_ >= 0) pid_ = -1;
  }
  CommandResult r;
  r.exit_code = exit_code_;
  r.out = ReadFileIfPresent(dir_ + "/out");
  r.err = ReadFileIfPresent(dir_ + "/err");
  return r;
}

ProcStatus ReadProcStatus(int pid) {
  ProcStatus s;
  if (pid <= 0) return s;
  std::istringstream lines(ReadFileIfPresent("/proc/" + std::to_string(pid) + "/status"));
  std::string line;
  while (std::getline(lines, line)) {
    auto value = [&](const char* key) { return std::strtol(line.c_str() + std::strlen(key), nullptr, 10); };
    if (line.rfind("VmRSS:", 0) == 0) s.rss_kb = value("VmRSS:");
    if (line.rfind("VmHWM:", 0) == 0) s.hwm_kb = value("VmHWM:");
    if (line.rfind("Threads:", 0) == 0) s.threads = static_cast<int>(value("Threads:"));
  }
  std::error_code ec;
  int fds = 0;
  for (std::filesystem::directory_iterator it("/proc/" + std::to_string(pid) + "/fd", ec), end; !ec && it != end;
       it.increment(ec))
    ++fds;
  if (!ec) s.fds = fds;
  return s;
}

CommandResult RunCommand(const std::vector<std::string>& argv, const std::string& input,
                         std::chrono::seconds timeout) {
  const std::string dir = MakeTempDir();
  WriteFile(dir + "/in", input);
  const int pid = Spawn(argv, dir + "/in", dir + "/out", dir + "/err");
  CommandResult r;
  r.exit_code = WaitFor(pid, timeout);
  if (r.exit_code < 0) {
    kill(pid, SIGKILL);
    WaitFor(pid, std::chrono::seconds(10));
  }
  r.out = ReadFileIfPresent(dir + "/out");
  r.err = ReadFileIfPresent(dir + "/err");
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
  return r;
}

::graspplan::v1::PlanGraspRequest InlineDclawRequest() {
  ::graspplan::v1::PlanGraspRequest request = PaperRequest();
  ::graspplan::v1::HandDescription* d = request.mutable_hand()->mutable_description();
  d->set_id("dclaw-inline");
  d->set_urdf(ReadFile(SharedPath("hands/dclaw_gripper/dclaw_gripper.urdf")));
  d->set_palm_link("base_link");
  d->add_fingers()->set_name("f1");
  d->mutable_fingers(0)->set_tip_link("link_f1_head");
  request.mutable_contacts()->DeleteSubrange(1, request.contacts_size() - 1);
  request.mutable_contacts(0)->set_finger("f1");
  return request;
}

std::string HttpGet(int port, const std::string& path, std::chrono::milliseconds timeout) {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return "";
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<std::uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string response;
  if (connect(fd, reinterpret_cast<const sockaddr*>(&address), sizeof address) == 0) {
    const std::string request = "GET " + path + " HTTP/1.0\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n";
    if (send(fd, request.data(), request.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(request.size())) {
      const auto end = std::chrono::steady_clock::now() + timeout;
      char buffer[65536];
      for (;;) {
        const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now());
        pollfd p{fd, POLLIN, 0};
        if (left.count() <= 0 || poll(&p, 1, static_cast<int>(left.count())) <= 0) break;
        const ssize_t n = recv(fd, buffer, sizeof buffer, 0);
        if (n <= 0) break;
        response.append(buffer, static_cast<size_t>(n));
      }
    }
  }
  close(fd);
  return response;
}

std::string ScrapeMetrics(int port) {
  const std::string response = HttpGet(port, "/metrics");
  const size_t body = response.find("\r\n\r\n");
  return body == std::string::npos ? "" : response.substr(body + 4);
}

double MetricValue(const std::string& exposition, const std::string& series) {
  std::istringstream lines(exposition);
  std::string line;
  while (std::getline(lines, line)) {
    if (line.size() > series.size() && line.compare(0, series.size(), series) == 0 && line[series.size()] == ' ')
      return std::strtod(line.c_str() + series.size() + 1, nullptr);
  }
  return std::nan("");
}

bool AwaitMetric(int port, const std::string& series, double value, std::chrono::milliseconds bound) {
  const auto end = std::chrono::steady_clock::now() + bound;
  while (MetricValue(ScrapeMetrics(port), series) != value) {
    if (std::chrono::steady_clock::now() > end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return true;
}

}  // namespace grasp::testing
