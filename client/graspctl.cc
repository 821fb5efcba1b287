// graspctl: command-line client of graspd. Reads requests and prints responses in proto3 JSON.

#include <google/protobuf/util/json_util.h>

#include <google/protobuf/struct.pb.h>

#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cerrno>
#include <functional>
#include <limits>
#include <cctype>
#include <cmath>
#include <condition_variable>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <mutex>
#include <sstream>
#include <thread>
#include <vector>

#include "conversions.h"
#include "exit_codes.h"
#include "grasp_client.h"
#include "graspplan/tools/v1/tool_output.pb.h"
#include "moveit.h"
#include "render.h"
#include "tool_figures.h"

namespace {

namespace v1 = ::graspplan::v1;

// Exit codes: exit_codes.h, shared with graspd and graspbench.
using grasp::exit_code::kNotOptimal;
using grasp::exit_code::kOk;
using grasp::exit_code::kRpcError;
using grasp::exit_code::kUsage;
// The summaries' figures: tool_figures.h, shared with graspbench.
using grasp::tools::Percentile;
using grasp::tools::Round;

bool ReadInput(const std::string& file, std::string* text) {
  std::ostringstream s;
  if (file == "-") {
    s << std::cin.rdbuf();
  } else {
    std::ifstream in(file);
    if (!in) {
      std::cerr << "graspctl: cannot read " << file << "\n";
      return false;
    }
    s << in.rdbuf();
  }
  *text = s.str();
  return true;
}

template <typename Message>
bool ParseInput(const std::string& file, Message* message) {
  std::string text;
  if (!ReadInput(file, &text)) return false;
  const auto status = google::protobuf::util::JsonStringToMessage(text, message);
  if (!status.ok()) {
    std::cerr << "graspctl: " << file << ": not a " << message->GetTypeName()
              << " in proto3 JSON: " << status.message() << "\n";
    return false;
  }
  return true;
}

void Print(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.always_print_primitive_fields = true;
  options.preserve_proto_field_names = true;
  std::string out;
  (void)google::protobuf::util::MessageToJsonString(message, &out, options);
  std::cout << out;
}

int RpcError(const grpc::Status& status) {
  std::cerr << "graspctl: RPC failed: " << status.error_code() << " ("
            << grasp::client::StatusCodeName(status.error_code()) << "): " << status.error_message() << "\n";
  return grasp::exit_code::ForStatus(status.error_code());
}

// One line of proto3 JSON; with `zeros`, fields at their zero value too.
std::string OneLine(const google::protobuf::Message& message, bool zeros = false) {
  google::protobuf::util::JsonPrintOptions options;
  options.always_print_primitive_fields = zeros;
  options.preserve_proto_field_names = true;
  std::string out;
  (void)google::protobuf::util::MessageToJsonString(message, &out, options);
  return out;
}

// Landmark frames for a stream: a recording (a JSON array [frame][21][x, y, z], MediaPipe world
// landmarks in metres, read whole) or a live source (JSON lines, one frame [21][x, y, z] per line,
// each sent as it arrives: a tracker piping into `graspctl stream -`). Read from a descriptor with
// poll, so that a stream that has ended stops waiting for input that may never come.
class FrameSource {
 public:
  ~FrameSource() {
    if (fd_ > 0) close(fd_);
  }

  /// Opens `file` ("-": standard input) and tells the two forms apart by the first frame's
  /// nesting; false (with a message on stderr) when it cannot.
  bool Open(const std::string& file, const std::function<bool()>& stop) {
    file_ = file;
    stop_ = stop;
    fd_ = file == "-" ? 0 : open(file.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd_ < 0) {
      std::cerr << "graspctl: cannot read " << file << "\n";
      return false;
    }
    // The depth of '[' before the first value: 3 for a recording, 2 for a line of one frame.
    int depth = 0;
    for (size_t i = 0;;) {
      if (i == buffer_.size()) {
        if (!Fill()) break;
        continue;
      }
      const char c = buffer_[i++];
      if (c == '[') {
        ++depth;
      } else if (!std::isspace(static_cast<unsigned char>(c))) {
        break;
      }
    }
    live_ = depth == 2;
    if (live_) return true;
    while (Fill()) {
    }
    google::protobuf::Value root;
    const auto status = google::protobuf::util::JsonStringToMessage(buffer_, &root);
    if (!status.ok() || !root.has_list_value()) {
      std::cerr << "graspctl: " << file << ": neither a JSON array of frames [frame][21][x, y, z] nor JSON lines "
                << "of frames [21][x, y, z]: " << status.message() << "\n";
      return false;
    }
    for (int f = 0; f < root.list_value().values_size(); ++f) {
      std::vector<v1::Vector3> points;
      if (!ToFrame(root.list_value().values(f), "frame " + std::to_string(f), &points)) return false;
      recording_.push_back(std::move(points));
    }
    return true;
  }

  [[nodiscard]] bool live() const { return live_; }
  [[nodiscard]] size_t recorded() const { return recording_.size(); }

  /// Frame i: of the recording (i modulo its length), or the next line of a live source (blank
  /// lines skipped). False at the end, when stopped, or for a malformed line (message on stderr,
  /// malformed() true).
  bool Next(size_t i, std::vector<v1::Vector3>* frame) {
    if (!live_) {
      if (recording_.empty()) return false;
      *frame = recording_[i % recording_.size()];
      return true;
    }
    for (;;) {
      const size_t end = buffer_.find('\n');
      if (end == std::string::npos && !eof_) {
        if (!Fill() && !eof_) return false;  // stopped
        continue;
      }
      const std::string line = buffer_.substr(0, end);
      buffer_.erase(0, end == std::string::npos ? buffer_.size() : end + 1);
      ++line_;
      if (line.find_first_not_of(" \t\r") == std::string::npos) {
        if (end == std::string::npos) return false;  // the end
        continue;
      }
      google::protobuf::Value value;
      const auto parsed = google::protobuf::util::JsonStringToMessage(line, &value);
      if (!parsed.ok()) std::cerr << "graspctl: " << file_ << ": line " << line_ << ": not JSON: " << parsed.message() << "\n";
      if (!parsed.ok() || !ToFrame(value, "line " + std::to_string(line_), frame)) {
        malformed_ = true;
        return false;
      }
      return true;
    }
  }

  [[nodiscard]] bool malformed() const { return malformed_; }

 private:
  // Reads what is there into the buffer, waiting in slices of 50 ms while stop_ says go on; false
  // at the end of the input or when stopped.
  bool Fill() {
    if (eof_) return false;
    for (;;) {
      if (stop_ && stop_()) return false;
      pollfd p{fd_, POLLIN, 0};
      const int ready = poll(&p, 1, 50);
      if (ready < 0 && errno != EINTR) {
        eof_ = true;
        return false;
      }
      if (ready <= 0) continue;
      char chunk[65536];
      const ssize_t n = read(fd_, chunk, sizeof chunk);
      if (n < 0 && (errno == EINTR || errno == EAGAIN)) continue;
      if (n <= 0) {
        eof_ = true;
        return false;
      }
      buffer_.append(chunk, static_cast<size_t>(n));
      return true;
    }
  }

  // One frame: a list of [x, y, z].
  bool ToFrame(const google::protobuf::Value& value, const std::string& where, std::vector<v1::Vector3>* points) {
    points->clear();
    if (!value.has_list_value()) {
      std::cerr << "graspctl: " << file_ << ": " << where << " is not an array of landmarks\n";
      return false;
    }
    for (const auto& p : value.list_value().values()) {
      if (!p.has_list_value() || p.list_value().values_size() != 3) {
        std::cerr << "graspctl: " << file_ << ": " << where << ": a landmark is not [x, y, z]\n";
        return false;
      }
      v1::Vector3 v;
      v.set_x(p.list_value().values(0).number_value());
      v.set_y(p.list_value().values(1).number_value());
      v.set_z(p.list_value().values(2).number_value());
      points->push_back(v);
    }
    return true;
  }

  std::string file_;
  std::function<bool()> stop_;
  int fd_ = -1;
  std::string buffer_;
  bool eof_ = false, live_ = false, malformed_ = false;
  size_t line_ = 0;
  std::vector<std::vector<v1::Vector3>> recording_;
};

struct StreamArgs {
  std::string file, template_file, hand = "bh3", handedness;
  double rate = 100.0, max_joint_step = 0.0, frame_budget_s = 0.0;
  int repeat = 1, first = 0;  // first: only the first N frames (0 = all)
  std::vector<std::string> finger_map;
};

// --finger-map's ROBOT=HUMAN pairs into the request's human finger map; false (with a message) for
// a pair that is not one.
bool AddFingerMap(const std::vector<std::string>& pairs, v1::PlanGraspRequest* base) {
  for (const std::string& pair : pairs) {
    const size_t eq = pair.find('=');
    if (eq == std::string::npos) {
      std::cerr << "graspctl: --finger-map expects ROBOT=HUMAN, got " << pair << "\n";
      return false;
    }
    std::string human = pair.substr(eq + 1);
    std::transform(human.begin(), human.end(), human.begin(), [](unsigned char c) { return std::toupper(c); });
    if (human.rfind("HUMAN_FINGER_", 0) != 0) human = "HUMAN_FINGER_" + human;
    v1::HumanFinger finger = v1::HUMAN_FINGER_UNSPECIFIED;
    if (!v1::HumanFinger_Parse(human, &finger) || finger == v1::HUMAN_FINGER_UNSPECIFIED) {
      std::cerr << "graspctl: --finger-map: unknown human finger in " << pair
                << " (expected thumb, index, middle, ring or pinky)\n";
      return false;
    }
    (*base->mutable_human()->mutable_finger_map())[pair.substr(0, eq)] = finger;
  }
  return true;
}

// The request every frame is sent in (its landmarks added per frame): --template or --hand, with
// the stream's options; false (with a message) for bad input.
bool StreamTemplate(const StreamArgs& a, v1::PlanGraspRequest* base) {
  if (!a.template_file.empty()) {
    if (!ParseInput(a.template_file, base)) return false;
  } else {
    base->mutable_hand()->set_hand_id(a.hand);
  }
  if (a.handedness == "right") base->mutable_human()->set_handedness(v1::HANDEDNESS_RIGHT);
  if (a.handedness == "left") base->mutable_human()->set_handedness(v1::HANDEDNESS_LEFT);
  if (!AddFingerMap(a.finger_map, base)) return false;
  if (a.max_joint_step > 0.0) base->mutable_options()->set_max_joint_step(a.max_joint_step);
  if (a.frame_budget_s > 0.0) {
    const auto ns = static_cast<long long>(a.frame_budget_s * 1e9);
    base->mutable_options()->mutable_time_budget()->set_seconds(ns / 1000000000LL);
    base->mutable_options()->mutable_time_budget()->set_nanos(static_cast<int>(ns % 1000000000LL));
  }
  return true;
}

using StreamClock = std::chrono::steady_clock;
using AnswerStream = grpc::ClientReaderWriterInterface<v1::PlanGraspRequest, v1::PlanGraspResponse>;

// What the stream's three threads (the writer, the watchdog and the reader, which is the caller's)
// share, under `mutex`; `progressed` is notified whenever any of it changes.
struct StreamProgress {
  std::mutex mutex;
  std::condition_variable progressed;
  bool ended = false;                   // the stream has ended (its last answer read, or an error): send no more
  std::vector<StreamClock::time_point> sent;  // per frame sent
  size_t settled = 0;                   // frames answered or counted as skipped
  bool opened = false;                  // the call has started (the server's connection is up)
  StreamClock::time_point start = StreamClock::now();
  StreamClock::time_point last_answer = start;
  bool timed_out = false;
};

// The watchdog: cancels the call when its start, or an answer owed, is later than `timeout`.
void Watchdog(StreamProgress& p, grpc::ClientContext& context, StreamClock::duration timeout) {
  std::unique_lock<std::mutex> lock(p.mutex);
  while (!p.ended) {
    const bool owed = !p.opened || p.settled < p.sent.size();
    if (owed && StreamClock::now() - (!p.opened ? p.start : std::max(p.last_answer, p.sent[p.settled])) > timeout) {
      p.timed_out = true;
      context.TryCancel();
      return;
    }
    p.progressed.wait_for(lock, std::min<StreamClock::duration>(timeout / 4, std::chrono::milliseconds(50)));
  }
}

// The writer: up to `limit` frames, each on its schedule (--rate) or once the one before is
// answered (lock step), until the stream ends or the source does; then the half-close.
void WriteFrames(StreamProgress& p, FrameSource& source, const v1::PlanGraspRequest& base, size_t limit,
                 double rate, AnswerStream& stream) {
  std::vector<v1::Vector3> frame;
  for (size_t i = 0; i < limit; ++i) {
    {
      std::unique_lock<std::mutex> lock(p.mutex);
      if (rate > 0.0) {
        p.progressed.wait_until(lock, p.start + std::chrono::nanoseconds(static_cast<long long>(1e9 * i / rate)),
                                [&] { return p.ended; });
      } else {  // lock step: the next frame once the previous one is answered
        p.progressed.wait(lock, [&] { return p.settled >= i || p.ended; });
      }
      if (p.ended) break;
    }
    if (!source.Next(i, &frame)) break;
    v1::PlanGraspRequest request = base;
    for (const v1::Vector3& point : frame) *request.mutable_human()->add_landmarks() = point;
    {
      const std::lock_guard<std::mutex> lock(p.mutex);
      p.sent.push_back(StreamClock::now());
    }
    p.progressed.notify_all();
    if (!stream.Write(request)) break;
  }
  stream.WritesDone();
}

// The answers read: one JSON line each on stdout, counted for the summary.
struct StreamTally {
  std::vector<double> latency_ms;
  std::map<std::string, int> outcomes;
  long long skipped = 0;
  size_t answered = 0, frame_errors = 0;
};

void ReadAnswers(StreamProgress& p, AnswerStream& stream, StreamTally& t) {
  v1::PlanGraspResponse answer;
  while (stream.Read(&answer)) {
    const StreamClock::time_point now = StreamClock::now();
    double ms = 0.0;
    {
      const std::lock_guard<std::mutex> lock(p.mutex);
      if (answer.frame() < p.sent.size())
        ms = std::chrono::duration<double, std::milli>(now - p.sent[answer.frame()]).count();
      p.settled = std::max<size_t>(p.settled, answer.frame() + 1);
      p.last_answer = now;
    }
    p.progressed.notify_all();
    t.latency_ms.push_back(ms);
    ++t.answered;
    t.skipped += answer.skipped_frames();
    if (answer.has_error()) ++t.frame_errors;
    if (answer.has_error())
      ++t.outcomes[std::string("error ") + grasp::client::StatusCodeName(static_cast<grpc::StatusCode>(answer.error().code()))];
    else
      ++t.outcomes[v1::PlanStatus_Name(answer.status())];
    graspplan::tools::v1::StreamAnswerLine line;
    line.set_latency_ms(Round(ms));
    *line.mutable_answer() = answer;
    std::cout << OneLine(line) << std::endl;  // flushed: a consumer reads each answer as it comes
  }
}

// The summary line (stderr, last) and the exit code: as a plan would exit for each frame — no
// answer in time, then the call's error, then an error answered, then any answer not OPTIMAL;
// skipped frames (newer ones superseded them) count for neither. The messages first, the summary last.
int FinishStream(StreamTally& t, size_t frames_sent, double elapsed, bool timed_out, double timeout_s,
                  const grpc::Status& status, bool malformed) {
  const int optimal = t.outcomes.count("PLAN_STATUS_OPTIMAL") ? t.outcomes["PLAN_STATUS_OPTIMAL"] : 0;
  graspplan::tools::v1::StreamSummary summary;
  summary.set_frames(static_cast<uint32_t>(frames_sent));
  summary.set_answered(static_cast<uint32_t>(t.answered));
  summary.set_skipped(static_cast<uint32_t>(t.skipped));
  summary.set_optimal_percent(Round(t.answered > 0 ? 100.0 * optimal / static_cast<double>(t.answered) : 0.0));
  graspplan::tools::v1::LatencyPercentiles& latency = *summary.mutable_latency_ms();
  std::sort(t.latency_ms.begin(), t.latency_ms.end());
  latency.set_p50(Round(Percentile(t.latency_ms, 0.5)));
  latency.set_p90(Round(Percentile(t.latency_ms, 0.9)));
  latency.set_p99(Round(Percentile(t.latency_ms, 0.99)));
  latency.set_max(Round(Percentile(t.latency_ms, 1.0)));
  summary.set_answers_per_s(Round(elapsed > 0.0 ? static_cast<double>(t.answered) / elapsed : 0.0));
  for (const auto& [name, count] : t.outcomes) (*summary.mutable_outcomes())[name] = static_cast<uint32_t>(count);
  int code = kOk;
  if (timed_out) {
    std::cerr << "graspctl: RPC failed: 4 (DEADLINE_EXCEEDED): stream: no answer within --timeout " << timeout_s
              << " s of a frame sent\n";
    code = grasp::exit_code::kNoAnswer;
  } else if (!status.ok()) {
    code = RpcError(status);
  } else if (malformed) {
    code = kUsage;
  } else if (t.frame_errors > 0) {
    std::cerr << "graspctl: stream: " << t.frame_errors << " of " << t.answered << " answers are errors\n";
    code = kRpcError;
  } else if (t.answered == 0 || optimal != static_cast<int>(t.answered)) {
    code = kNotOptimal;
  }
  std::cerr << OneLine(summary, /*zeros=*/true) << "\n";
  return code;
}

// Streams landmark frames through StreamPlanGrasp: a recording at --rate (0 = lock step), or a live
// source's JSON lines as they come (FrameSource). One JSON line per answer on stdout
// ({"latency_ms": ..., "answer": PlanGraspResponse}); on stderr any error, then the summary as the
// last line, one JSON object. --timeout is the longest wait for an answer owed (a frame sent and
// neither answered nor skipped); beyond it the stream is cancelled (exit 5).
int Stream(grasp::client::GraspClient& client, const StreamArgs& a, double timeout_s,
           const std::string& request_id, const std::string& token) {
  StreamProgress p;
  FrameSource source;
  if (!source.Open(a.file, [&] {
        const std::lock_guard<std::mutex> lock(p.mutex);
        return p.ended;
      }))
    return kUsage;
  if (source.live() && a.repeat > 1) {
    std::cerr << "graspctl: --repeat replays a recording (a JSON array of frames), not JSON lines\n";
    return kUsage;
  }
  v1::PlanGraspRequest base;
  if (!StreamTemplate(a, &base)) return kUsage;
  // Frames to send at most: the recording (times --repeat), or a live source's lines; --first caps both.
  size_t limit = source.live() ? std::numeric_limits<size_t>::max()
                               : source.recorded() * static_cast<size_t>(std::max(1, a.repeat));
  if (a.first > 0) limit = std::min(limit, static_cast<size_t>(a.first));

  grpc::ClientContext context;
  if (!request_id.empty()) context.AddMetadata("x-request-id", request_id);
  if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
  p.start = p.last_answer = StreamClock::now();
  const auto timeout =
      std::chrono::duration_cast<StreamClock::duration>(std::chrono::duration<double>(timeout_s));
  std::thread watchdog([&] { Watchdog(p, context, timeout); });
  auto stream = client.StreamPlanGrasp(&context);  // blocks until the connection is up (or fails)
  {
    const std::lock_guard<std::mutex> lock(p.mutex);
    p.opened = true;
  }
  std::thread writer([&] { WriteFrames(p, source, base, limit, a.rate, *stream); });
  StreamTally tally;
  ReadAnswers(p, *stream, tally);
  size_t frames_sent = 0;
  {
    const std::lock_guard<std::mutex> lock(p.mutex);
    p.ended = true;  // the writer (waiting for an answer, its schedule or input) and the watchdog stop
    frames_sent = p.sent.size();
  }
  p.progressed.notify_all();
  writer.join();
  watchdog.join();
  const grpc::Status status = stream->Finish();
  const double elapsed = std::chrono::duration<double>(StreamClock::now() - p.start).count();
  std::cout.flush();
  return FinishStream(tally, frames_sent, elapsed, p.timed_out, timeout_s, status, source.malformed());
}

struct RenderArgs {
  std::string response_file, request_file, out, hands_dir, png;
};

// Draws a PlanGraspResponse (local: no RPC): the SVG to --out (- for standard output), the PNG to
// --png when a converter is found.
int Render(const RenderArgs& a) {
  if (a.response_file == "-" && a.request_file == "-") {
    std::cerr << "graspctl: render: the response and the request cannot both be standard input\n";
    return kUsage;
  }
  v1::PlanGraspResponse response;
  v1::PlanGraspRequest request;
  if (!ParseInput(a.response_file, &response)) return kUsage;
  std::string error;
  grasp::HandModelPtr model;
  if (a.request_file.empty()) {  // the hand from the response's joints; no contacts, no object
    if (!grasp::client::FindHandOfResponse(response, a.hands_dir, &model, &error)) {
      std::cerr << "graspctl: render: " << a.response_file << ": " << error << "\n";
      return kUsage;
    }
    std::cerr << "graspctl: render: hand '" << model->id()
              << "' (by the response's hand_id and joints); without --request the contacts and the object are not drawn\n";
  } else if (!ParseInput(a.request_file, &request)) {
    return kUsage;
  } else if (!grasp::client::ResolveHand(request, a.hands_dir, &model, &error)) {
    // A broken hands directory is no fault of the request.
    const bool directory = error.rfind("--hands-dir", 0) == 0;
    std::cerr << "graspctl: render: " << (directory ? "" : a.request_file + ": ") << error << "\n";
    return kUsage;
  }
  grasp::client::RenderScene scene;
  if (!grasp::client::BuildScene(request, response, *model, &scene, &error)) {
    std::cerr << "graspctl: render: " << a.response_file << ": " << error << "\n";
    return kUsage;
  }
  const std::string svg = grasp::client::RenderSvg(scene);
  if (a.out == "-") {
    std::cout << svg;
  } else {
    std::ofstream out(a.out, std::ios::binary);
    if (!(out << svg) || !out.flush()) {
      std::cerr << "graspctl: render: cannot write " << a.out << "\n";
      return kUsage;
    }
  }
  if (!a.png.empty()) {
    if (a.out == "-") {
      std::cerr << "graspctl: render: --png needs --out to name a file\n";
      return kUsage;
    }
    if (!grasp::client::ConvertSvgToPng(a.out, a.png, grasp::client::PictureSize(), &error)) {
      std::cerr << "graspctl: render: " << error << "\n";
      return kUsage;
    }
  }
  return kOk;
}

// The options every command shares: where graspd is and how to reach it.
struct ConnectionArgs {
  std::string server = "localhost:50051";
  double timeout_s = 10.0;
  std::string request_id;
  grasp::client::ChannelPolicy policy;
  grasp::client::ChannelSecurity security;
  std::string tls_ca, tls_cert, tls_key, token_file;
};

void AddConnectionFlags(CLI::App& app, ConnectionArgs& c) {
  app.add_option("--server", c.server,
                 "graspd address: any gRPC target (HOST:PORT, ipv4:ADDR:PORT,ADDR:PORT,..., dns:///NAME:PORT)")
      ->capture_default_str();
  app.add_option("--lb-policy", c.policy.load_balancing,
                 "round_robin (calls spread over every address of --server) or pick_first (one)")
      ->check(CLI::IsMember({"round_robin", "pick_first"}))
      ->capture_default_str();
  app.add_option("--max-attempts", c.policy.max_attempts,
                 "attempts per call while it fails UNAVAILABLE (the next address each time); 1 = no retries")
      ->check(CLI::Range(1, 5))
      ->capture_default_str();
  app.add_option("--timeout", c.timeout_s,
                 "deadline of the call, seconds (stream: the longest wait for an answer owed, from the frame's "
                 "sending or the answer before, whichever is later)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--request-id", c.request_id, "x-request-id to send (the server echoes it in its log)");
  app.add_flag("--tls", c.security.tls, "connect with TLS (implied by the --tls-* options)");
  app.add_option("--tls-ca", c.tls_ca, "PEM CA that signed the server's certificate (default: system roots)");
  app.add_option("--tls-cert", c.tls_cert, "mutual TLS: this client's PEM certificate");
  app.add_option("--tls-key", c.tls_key, "mutual TLS: the PEM key of --tls-cert");
  app.add_option("--tls-server-name", c.security.server_name, "name to check the server's certificate against");
  app.add_option("--token-file", c.token_file, "send 'authorization: Bearer <first line of FILE>'");
}

struct PlanArgs {
  std::string file, format = "json";
  grasp::client::MoveItOptions moveit;
};

CLI::App* AddPlanCommand(CLI::App& app, PlanArgs& a) {
  CLI::App* plan = app.add_subcommand("plan", "PlanGrasp: plan the request in FILE");
  plan->add_option("FILE", a.file, "a PlanGraspRequest in proto3 JSON, or -")->required();
  plan->add_option("--format", a.format,
                   "json: the PlanGraspResponse in proto3 JSON; moveit: its grasps (the answer when OPTIMAL or "
                   "FEASIBLE, then its alternatives) as a ROS 2 YAML list of moveit_msgs/msg/Grasp")
      ->check(CLI::IsMember({"json", "moveit"}))
      ->capture_default_str();
  plan->add_option("--frame-id", a.moveit.frame_id,
                   "moveit: header.frame_id of grasp_pose, the postures and the approach and retreat (the frame "
                   "the request's coordinates are in)")
      ->capture_default_str();
  plan->add_option("--posture-time", a.moveit.posture_time, "moveit: time_from_start of each posture's point, seconds")
      ->check(CLI::Range(0.0, 3600.0))
      ->capture_default_str();
  plan->add_option("--touch-object", a.moveit.allowed_touch_objects,
                   "moveit: a collision object the hand may touch (allowed_touch_objects; repeatable)");
  return plan;
}

CLI::App* AddStreamCommand(CLI::App& app, StreamArgs& a) {
  CLI::App* stream = app.add_subcommand(
      "stream", "StreamPlanGrasp: replay landmark frames (a JSON array [frame][21][x,y,z]) at a rate");
  stream->add_option("FILE", a.file,
                     "the frames, or - (standard input): a JSON array [frame][21][x,y,z] (a recording, sent at "
                     "--rate), or JSON lines of one frame [21][x,y,z] each (a live source, each sent as it is read)")
      ->required();
  stream->add_option("--rate", a.rate, "frames per second at most (a live source: as they come, no faster); 0 = lock step (each frame once the previous is answered)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  stream->add_option("--hand", a.hand, "hand_id (without --template)")->capture_default_str();
  stream->add_option("--template", a.template_file,
                     "a PlanGraspRequest in proto3 JSON for every frame (its landmarks are replaced)");
  stream->add_option("--handedness", a.handedness, "right or left (default: the landmarks')")
      ->check(CLI::IsMember({"right", "left"}));
  stream->add_option("--finger-map", a.finger_map, "ROBOT=HUMAN, HUMAN one of thumb, index, middle, ring, pinky (repeatable; default: by name)");
  stream->add_option("--max-joint-step", a.max_joint_step,
                     "bound on any hand variable's motion per frame (rad or m; 0 = none)")
      ->check(CLI::NonNegativeNumber);
  stream->add_option("--frame-budget", a.frame_budget_s, "time budget per frame, seconds")
      ->check(CLI::NonNegativeNumber);
  stream->add_option("--repeat", a.repeat, "replay a recording this many times")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  stream->add_option("--first", a.first, "only the first N frames (0 = all)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  return stream;
}

CLI::App* AddRenderCommand(CLI::App& app, RenderArgs& a) {
  CLI::App* render = app.add_subcommand(
      "render", "draw a PlanGraspResponse as an SVG picture: three orthographic views and an oblique one "
                "(local: no RPC)");
  render->add_option("RESPONSE", a.response_file, "a PlanGraspResponse in proto3 JSON, or -")->required();
  render->add_option("--request", a.request_file,
                     "the PlanGraspRequest it answers (hand, contacts, object), or -; without it the "
                     "hand is the one whose joints the response has, and no contacts or object are drawn");
  render->add_option("--out", a.out, "the SVG file to write, or - for standard output")->required();
  render->add_option("--hands-dir", a.hands_dir,
                     "a directory of *.hand.json manifests (as graspd --hands-dir) for the request's hand_id");
  render->add_option("--png", a.png,
                     "also write a PNG (needs rsvg-convert or chromium on PATH; exit code 2 without)");
  return render;
}

// The hand as ListHands describes it (which joints are coupled): graspd's own for a hand_id,
// resolved here as graspd does for an inline description. An exit code when it cannot be had.
std::optional<int> HandOfRequest(grasp::client::GraspClient& client, const v1::PlanGraspRequest& request,
                                 const grasp::client::CallOptions& options, v1::HandInfo* hand) {
  if (request.hand().has_description()) {
    grasp::HandModelPtr model;
    std::string error;
    if (!grasp::client::ResolveHand(request, "", &model, &error)) {
      std::cerr << "graspctl: plan: " << error << "\n";
      return kUsage;
    }
    grasp::wire::HandInfoToProto(*model, "inline", hand);
    return std::nullopt;
  }
  v1::ListHandsResponse listed_hands;
  const grpc::Status listed = client.ListHands(&listed_hands, options);
  if (!listed.ok()) return RpcError(listed);
  const auto& known = listed_hands.hands();
  const auto found = std::find_if(known.begin(), known.end(),
                                  [&](const v1::HandInfo& h) { return h.id() == request.hand().hand_id(); });
  if (found == known.end()) {
    std::cerr << "graspctl: plan: ListHands has no hand '" << request.hand().hand_id() << "'\n";
    return kRpcError;
  }
  *hand = *found;
  return std::nullopt;
}

// PlanGrasp: the response as JSON, or its grasps as MoveIt YAML.
int Plan(grasp::client::GraspClient& client, const PlanArgs& a, const grasp::client::CallOptions& options) {
  v1::PlanGraspRequest request;
  if (!ParseInput(a.file, &request)) return kUsage;
  v1::PlanGraspResponse response;
  const grpc::Status status = client.PlanGrasp(request, &response, options);
  if (!status.ok()) return RpcError(status);
  const int code = response.status() == v1::PLAN_STATUS_OPTIMAL ? kOk : kNotOptimal;
  if (a.format == "json") {
    Print(response);
    return code;
  }
  v1::HandInfo hand;
  if (const std::optional<int> failed = HandOfRequest(client, request, options, &hand)) return *failed;
  std::string yaml, error;
  if (!grasp::client::MoveItGraspsYaml(request, response, hand, a.moveit, &yaml, &error)) {
    std::cerr << "graspctl: plan: the response does not fit hand '" << hand.id() << "': " << error << "\n";
    return kRpcError;
  }
  std::cout << "# moveit_msgs/msg/Grasp[] from graspd: hand '" << hand.id() << "', "
            << v1::PlanStatus_Name(response.status()) << ", " << response.alternatives_size()
            << " alternative(s)\n"
            << yaml;
  return code;
}

int Evaluate(grasp::client::GraspClient& client, const std::string& file, const grasp::client::CallOptions& options) {
  v1::EvaluateDexterityRequest request;
  if (!ParseInput(file, &request)) return kUsage;
  v1::EvaluateDexterityResponse response;
  const grpc::Status status = client.EvaluateDexterity(request, &response, options);
  if (!status.ok()) return RpcError(status);
  Print(response);
  return kOk;
}

int Hands(grasp::client::GraspClient& client, const grasp::client::CallOptions& options) {
  v1::ListHandsResponse response;
  const grpc::Status status = client.ListHands(&response, options);
  if (!status.ok()) return RpcError(status);
  Print(response);
  return kOk;
}

int Health(grasp::client::GraspClient& client, const grasp::client::CallOptions& options) {
  ::grpc::health::v1::HealthCheckResponse::ServingStatus serving{};
  const grpc::Status status = client.Health(&serving, "", options);
  if (!status.ok()) return RpcError(status);
  std::cout << "{\n \"status\": \"" << ::grpc::health::v1::HealthCheckResponse::ServingStatus_Name(serving)
            << "\"\n}\n";
  return serving == ::grpc::health::v1::HealthCheckResponse::SERVING ? kOk : kNotOptimal;
}

// The TLS files and the token read: false (with a message) when one cannot be.
bool ReadCredentials(ConnectionArgs& c, std::string* token) {
  if ((!c.tls_ca.empty() && !ReadInput(c.tls_ca, &c.security.ca_pem)) ||
      (!c.tls_cert.empty() && !ReadInput(c.tls_cert, &c.security.cert_pem)) ||
      (!c.tls_key.empty() && !ReadInput(c.tls_key, &c.security.key_pem)) ||
      (!c.token_file.empty() && !ReadInput(c.token_file, token)))
    return false;
  c.security.tls = c.security.tls || !c.tls_ca.empty() || !c.tls_cert.empty() || !c.tls_key.empty();
  *token = token->substr(0, token->find_first_of("\r\n"));
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "graspctl: client of the graspd grasp-planning service (graspplan.v1).\n"
      "Requests and responses are proto3 JSON; FILE may be - for standard input."};
  app.set_version_flag("--version", "graspctl " GRASPPLAN_VERSION);
  app.footer(
      "Exit codes: 0 success; 2 usage or input error; 3 the server answered an error (code and message on\n"
      "stderr; a stream: any frame answered with an error); 4 answered, but a plan (or a stream frame) not\n"
      "PLAN_STATUS_OPTIMAL, or health not SERVING; 5 no answer (UNAVAILABLE or DEADLINE_EXCEEDED).\n"
      "render reads files only (no server) and exits 0 or 2.\n"
      "stream prints one JSON line per answer on stdout and, as its last line on stderr, a summary (one JSON object).");
  ConnectionArgs connection;
  AddConnectionFlags(app, connection);
  app.require_subcommand(1);
  PlanArgs plan_args;
  CLI::App* plan = AddPlanCommand(app, plan_args);
  std::string evaluate_file;
  CLI::App* evaluate = app.add_subcommand("evaluate", "EvaluateDexterity: evaluate the request in FILE");
  evaluate->add_option("FILE", evaluate_file, "an EvaluateDexterityRequest in proto3 JSON, or -")->required();
  CLI::App* hands = app.add_subcommand("hands", "ListHands: the hands the server knows");
  app.add_subcommand("health", "grpc.health.v1 Check of the server");
  StreamArgs stream_args;
  CLI::App* stream = AddStreamCommand(app, stream_args);
  RenderArgs render_args;
  CLI::App* render = AddRenderCommand(app, render_args);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? kOk : kUsage;
  }

  if (*render) return Render(render_args);
  std::string token;
  if (!ReadCredentials(connection, &token)) return kUsage;
  grasp::client::GraspClient client(grasp::client::MakeChannel(connection.server, connection.security, connection.policy));
  grasp::client::CallOptions options;
  options.timeout = std::chrono::milliseconds(static_cast<long long>(connection.timeout_s * 1000));
  options.request_id = connection.request_id;
  options.token = token;
  if (*plan) return Plan(client, plan_args, options);
  if (*evaluate) return Evaluate(client, evaluate_file, options);
  if (*hands) return Hands(client, options);
  if (*stream) return Stream(client, stream_args, connection.timeout_s, connection.request_id, token);
  return Health(client, options);
}

