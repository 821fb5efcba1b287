#include "service.h"

#include <google/protobuf/util/time_util.h>

#include <grpc/support/time.h>
#include <grpcpp/server_context.h>
#include <grpcpp/support/server_interceptor.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <mutex>
#include <optional>
#include <random>
#include <stdexcept>
#include <string_view>
#include <thread>

#include "connection_gate.h"
#include "conversions.h"
#include "grasp/evaluate.h"
#include "landmark_inputs.h"
#include "request_log.h"
#include "security.h"

namespace grasp::server {

// The contract's conversions and checks (proto/), used throughout the handlers.
using namespace ::grasp::wire;  // NOLINT(google-build-using-namespace)
namespace {

using Clock = std::chrono::steady_clock;

// The longest status message graspd sends (of the text it would have sent; SafeText cuts it).
constexpr size_t kMaxMessageBytes = 1024;

// How long a stream that ends with an error waits for its reader to see the client's next frame.
constexpr std::chrono::milliseconds kReaderWait{250};

const std::string kInlineHandLabel = "inline";

// The client's x-request-id when graspd keeps it (ValidRequestId); `sent` tells whether there was one.
std::optional<std::string> KeptRequestId(const grpc::ServerContextBase& context, bool* sent) {
  const auto& md = context.client_metadata();
  const auto it = md.find("x-request-id");
  *sent = it != md.end();
  if (!*sent) return std::nullopt;
  const std::string_view id(it->second.data(), it->second.size());
  if (!ValidRequestId(id)) return std::nullopt;
  return std::string(id);
}

// The client's x-request-id, or a fresh one; echoed in the response's initial metadata.
// `replaced` tells whether the client sent one that was not kept.
std::string RequestId(grpc::ServerContext* context, bool* replaced) {
  bool sent = false;
  std::optional<std::string> id = KeptRequestId(*context, &sent);
  *replaced = sent && !id;
  if (!id) {
    thread_local std::mt19937_64 rng(std::random_device{}());
    char buf[17];
    std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(rng()));
    id = buf;
  }
  context->AddInitialMetadata("x-request-id", *id);
  return *id;
}

// The end of a call's log line and its metrics: its code, error and time; INTERNAL logged as an error.
void FinishCall(LogLine& line, const std::string& method, const grpc::Status& status, double seconds,
                Metrics& metrics) {
  line.Add("code", static_cast<int>(status.error_code()));
  if (!status.ok()) line.Add("error", status.error_message());
  metrics.Rpc(method, status.error_code(), seconds);
  line.Add("ms", 1e3 * seconds);
  if (status.error_code() == grpc::StatusCode::INTERNAL) {
    line.Error();
  } else {
    line.Info();
  }
}

// Polled by the solver (every iteration, from the one thread that solves the call): set by the
// core's own flag or by the client cancelling the RPC. ServerContext::IsCancelled takes locks
// inside gRPC that concurrent calls contend for (it cost 3x the throughput when asked every
// iteration), so it is asked at most once per kCancelPollInterval.
class CallStopToken final : public StopToken {
 public:
  static constexpr std::chrono::microseconds kCancelPollInterval{500};

  explicit CallStopToken(grpc::ServerContext* context) : context_(context) {}
  [[nodiscard]] bool StopRequested() const override {
    if (StopToken::StopRequested() || cancelled_) return true;
    const Clock::time_point now = Clock::now();
    if (now < next_poll_) return false;
    next_poll_ = now + kCancelPollInterval;
    cancelled_ = context_->IsCancelled();
    return cancelled_;
  }

 private:
  grpc::ServerContext* context_;
  mutable Clock::time_point next_poll_{};
  mutable bool cancelled_ = false;
};

// One of a bounded number (open streams), released on scope exit.
class CountedSlot {
 public:
  CountedSlot(std::atomic<int>& counter, int limit) : counter_(counter) {
    acquired_ = counter_.fetch_add(1) < limit;
    if (!acquired_) counter_.fetch_sub(1);
  }
  ~CountedSlot() {
    if (acquired_) counter_.fetch_sub(1);
  }
  CountedSlot(const CountedSlot&) = delete;
  CountedSlot& operator=(const CountedSlot&) = delete;
  [[nodiscard]] bool acquired() const { return acquired_; }

 private:
  std::atomic<int>& counter_;
  bool acquired_ = false;
};

// Runs `body`, turning what it throws into its status: a malformed request (any
// std::invalid_argument, the core's FieldError among them) is INVALID_ARGUMENT with its message,
// as ToStatus makes it; anything else is a bug, whose status `internal(e)` makes (and logs). The
// one place exceptions become statuses.
template <typename Body, typename Internal>
grpc::Status Guarded(Body&& body, Internal&& internal) {
  try {
    return body();
  } catch (const std::invalid_argument& e) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, e.what());
  } catch (const std::exception& e) {
    return internal(e);
  }
}

// Runs a handler body with the shared wrapper: request id, draining check, exceptions → status
// (Guarded), one log line.
template <typename Body>
grpc::Status Handle(const char* method, grpc::ServerContext* context, const std::atomic<bool>& draining,
                    CallActivity& activity, const std::vector<std::string>& tokens, Metrics& metrics, Body&& body) {
  const Clock::time_point start = Clock::now();
  activity.last_start_ns.store(std::chrono::duration_cast<std::chrono::nanoseconds>(start.time_since_epoch()).count());
  activity.in_progress.fetch_add(1);
  struct Done {
    CallActivity& activity;
    ~Done() { activity.in_progress.fetch_sub(1); }
  } done{activity};
  bool id_replaced = false;
  const std::string request_id = RequestId(context, &id_replaced);
  LogLine line("rpc");
  line.Add("method", method)
      .Add("request_id", request_id)
      .Add("peer", ConnectionGate::ClientPeer(context->peer()))
      .Add("caller", CallerOf(*context, tokens));
  if (id_replaced) line.Add("client_request_id", "replaced (not 1-128 bytes of [A-Za-z0-9-_.:/+=@])");
  grpc::Status status;
  if (!Authorized(*context, tokens)) {
    metrics.Rejected(Metrics::Rejection::kUnauthenticated);
    status = grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                          "missing or unknown bearer token (authorization: Bearer <token>)");
  } else if (draining.load()) {
    metrics.Rejected(Metrics::Rejection::kDraining);
    activity.HoldRefusal(*context);
    status = grpc::Status(grpc::StatusCode::UNAVAILABLE, "server draining");
  } else {
    status = Guarded([&] { return body(line); },
                     [&](const std::exception& e) {
                       line.Add("internal_error", e.what());
                       return grpc::Status(grpc::StatusCode::INTERNAL, "internal error (request id " + request_id + ")");
                     });
  }
  // A message quotes client text (names, URDF errors): cut and escaped before it is sent or logged.
  if (!status.ok()) status = grpc::Status(status.error_code(), SafeText(status.error_message(), kMaxMessageBytes));
  FinishCall(line, method, status, std::chrono::duration<double>(Clock::now() - start).count(), metrics);
  return status;
}

// The RPC's deadline on the steady clock, if it has a practical one. Worked out on gRPC's own
// timespec: a grpc-timeout such as 2562047H is near the largest number of nanoseconds an int64
// holds, and ServerContext::deadline()'s conversion to a system_clock time point overflows into the
// past. A deadline further away than kNoPracticalDeadlineSeconds is none.
constexpr std::int64_t kNoPracticalDeadlineSeconds = 10LL * 365 * 24 * 3600;

std::optional<Clock::time_point> SteadyDeadline(const grpc::ServerContext& context) {
  const gpr_timespec raw = context.raw_deadline();
  if (gpr_time_cmp(raw, gpr_inf_future(raw.clock_type)) == 0) return std::nullopt;
  const gpr_timespec remaining =
      gpr_time_sub(gpr_convert_clock_type(raw, GPR_CLOCK_MONOTONIC), gpr_now(GPR_CLOCK_MONOTONIC));
  if (remaining.tv_sec >= kNoPracticalDeadlineSeconds) return std::nullopt;
  const auto left = std::chrono::seconds(remaining.tv_sec) + std::chrono::nanoseconds(remaining.tv_nsec);
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(left);
}

CallControl ControlOf(grpc::ServerContext* context, const StopToken& stop, const std::vector<std::string>& tokens) {
  return {SteadyDeadline(*context), &stop, [context] { return context->IsCancelled(); }, CallerOf(*context, tokens)};
}

// DEADLINE_EXCEEDED or CANCELLED when the call's deadline has passed or its caller has gone.
grpc::Status CallEnded(const CallControl& call) {
  if (call.deadline && *call.deadline <= Clock::now())
    return grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, "deadline exceeded during the evaluation");
  if (call.cancelled && call.cancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "client cancelled");
  return grpc::Status::OK;
}

std::string FormatSeconds(std::chrono::duration<double> d) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g s", d.count());
  return buf;
}

bool AllFinite(const PlanResult& r) {
  return r.X_WL.matrix().allFinite() && r.theta.allFinite() && std::isfinite(r.dexterity);
}

// The grasp quality of the contacts whose `reached` entry is true into the answer, when every
// contact has a normal (QualityToProto).
template <typename Response>
void SetQuality(const google::protobuf::RepeatedPtrField<v1::Contact>& contacts,
                const std::vector<bool>& reached, const v1::QualityOptions& options,
                const v1::GraspObject& object, Response* response) {
  v1::GraspQuality quality;
  const GraspObject grasped = FromProto(object);
  if (QualityToProto(contacts, reached, options, &quality, &grasped))
    *response->mutable_quality() = std::move(quality);
}

// Answers a request body that does not parse INVALID_ARGUMENT with a message and a log line. gRPC
// parses the body before the handler runs and answers a failure INTERNAL with an empty message (the
// proto3 parser's InitializationErrorString); none of graspd's own INTERNAL answers is empty.
class BodyParseInterceptor final : public grpc::experimental::Interceptor {
 public:
  BodyParseInterceptor(grpc::experimental::ServerRpcInfo* info, Metrics& metrics)
      : info_(info), metrics_(metrics), start_(Clock::now()) {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(grpc::experimental::InterceptionHookPoints::PRE_SEND_STATUS)) {
      const grpc::Status status = methods->GetSendStatus();
      if (status.error_code() == grpc::StatusCode::INTERNAL && status.error_message().empty()) {
        const std::string method = info_->method() != nullptr ? info_->method() : "";
        const grpc::Status invalid(grpc::StatusCode::INVALID_ARGUMENT,
                                   "request body: not readable as the request message of " + method +
                                       " (malformed protobuf, or a grpc-encoding other than identity)");
        methods->ModifySendStatus(invalid);
        bool sent = false;
        const std::optional<std::string> id = KeptRequestId(*info_->server_context(), &sent);
        const std::string short_name = method.substr(method.rfind('/') + 1);
        LogLine line("rpc");
        line.Add("method", short_name).Add("request_id", id.value_or("-")).Add("peer", ConnectionGate::ClientPeer(info_->server_context()->peer()));
        FinishCall(line, short_name, invalid, std::chrono::duration<double>(Clock::now() - start_).count(), metrics_);
      }
    }
    methods->Proceed();
  }

 private:
  grpc::experimental::ServerRpcInfo* info_;
  Metrics& metrics_;
  Clock::time_point start_;
};

class BodyParseInterceptorFactory final : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit BodyParseInterceptorFactory(std::shared_ptr<Metrics> metrics) : metrics_(std::move(metrics)) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(grpc::experimental::ServerRpcInfo* info) override {
    return new BodyParseInterceptor(info, *metrics_);
  }

 private:
  std::shared_ptr<Metrics> metrics_;
};

}  // namespace

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> GraspPlannerService::BodyParseGuard() const {
  return std::make_unique<BodyParseInterceptorFactory>(metrics_);
}

GraspPlannerService::GraspPlannerService(HandRegistry& hands, ServiceConfig config)
    : hands_(hands),
      config_(std::move(config)),
      metrics_(config_.metrics ? config_.metrics : std::make_shared<Metrics>(config_.max_concurrent_solves)),
      solves_(SolveQueue::Config{config_.max_concurrent_solves, config_.max_queued,
                                 std::chrono::duration_cast<SolveQueue::Clock::duration>(config_.max_queue_wait),
                                 [metrics = metrics_](int waiting) { metrics->Waiting(waiting); }}) {}

grpc::Status GraspPlannerService::PlanGrasp(grpc::ServerContext* context, const v1::PlanGraspRequest* request,
                                            v1::PlanGraspResponse* response) {
  return Handle("PlanGrasp", context, draining_, activity_, config_.auth_tokens, *metrics_, [&](LogLine& line) {
    // Every slot busy and the queue full: refused before validation and the hand, so that under
    // overload a refusal costs next to nothing (Plan queues for the slot itself; this early look
    // may let a few more reach the queue, which then refuses them).
    const CallStopToken stop(context);
    const CallControl control = ControlOf(context, stop, config_.auth_tokens);
    if (solves_.Full(control.caller)) return Refused(SolveQueue::Outcome::kQueueFull, {});
    const grpc::Status status = Plan(*request, response, control);
    if (status.ok()) {
      line.Add("hand", request->hand().has_description() ? request->hand().description().id()
                                                         : request->hand().hand_id())
          .Add("status", v1::PlanStatus_Name(response->status()))
          .Add("dxt", response->dexterity())
          .Add("solver", response->stats().solver())
          .Add("solve_ms",
               1e-6 * static_cast<double>(response->stats().solve_time().seconds() * 1000000000LL +
                                          response->stats().solve_time().nanos()));
    }
    return status;
  });
}

grpc::Status GraspPlannerService::Refused(SolveQueue::Outcome outcome, SolveQueue::Clock::duration waited) const {
  const std::string busy = std::to_string(config_.max_concurrent_solves) + " solves in progress (--max-concurrent-solves)";
  const std::string after = FormatSeconds(std::chrono::duration<double>(waited));
  switch (outcome) {
    case SolveQueue::Outcome::kDeadline:
      return grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED,
                          "deadline passed while queued for a solve slot (after " + after + ")");
    case SolveQueue::Outcome::kCancelled:
      return grpc::Status(grpc::StatusCode::CANCELLED, "client cancelled while queued for a solve slot");
    case SolveQueue::Outcome::kWaitedTooLong:
      metrics_->Rejected(Metrics::Rejection::kQueueTimeout);
      return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                          "server saturated: " + busy + ", no slot freed within " + after + " in the queue (--max-queue-wait)");
    case SolveQueue::Outcome::kQueueFull:
    case SolveQueue::Outcome::kAdmitted:
      break;
  }
  metrics_->Rejected(Metrics::Rejection::kSaturated);
  return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                      "server saturated: " + busy + " and " + std::to_string(config_.max_queued) +
                          " calls queued (--max-queued)");
}

SolveQueue::Ticket GraspPlannerService::AcquireSlot(const CallControl& call) {
  SolveQueue::Ticket ticket = solves_.Acquire(call.deadline, call.cancelled, call.caller);
  if (ticket.admitted()) metrics_->Queued(std::chrono::duration<double>(ticket.waited()).count());
  return ticket;
}

grpc::Status GraspPlannerService::ResolveHand(const v1::HandSource& source, HandModelPtr* model) {
  bool cached = false;
  grpc::Status status;
  try {
    status = hands_.Resolve(source, model, &cached);
  } catch (const FieldError&) {  // counted, then Handle's to answer
    metrics_->InlineHand("refused");
    throw;
  }
  if (source.has_description()) metrics_->InlineHand(status.ok() ? (cached ? "cached" : "parsed") : "refused");
  if (!status.ok() || !source.has_description()) return status;
  // An inline hand is the client's: the joint limit applies to it (never to the server's own hands).
  const int joints = (*model)->num_joints();
  if (joints > config_.limits.max_joints) {
    model->reset();
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "hand.description.urdf: " + std::to_string(joints) + " joints, over the limit of " +
                            std::to_string(config_.limits.max_joints) + " (graspd --max-joints)");
  }
  return grpc::Status::OK;
}

grpc::Status GraspPlannerService::Admit(const grpc::Status& validated, const v1::HandSource& hand,
                                        const CallControl& call, std::optional<SolveQueue::Ticket>* slot,
                                        HandModelPtr* model) {
  if (!validated.ok()) return validated;
  // Admission before the hand: an inline URDF is parsed only for a call that will be solved. An
  // evaluation holds a slot like a solve: its IK and grasp-quality hull are work too.
  slot->emplace(AcquireSlot(call));
  if (!(*slot)->admitted()) return Refused((*slot)->outcome(), (*slot)->waited());
  return ResolveHand(hand, model);
}

grpc::Status GraspPlannerService::Plan(const v1::PlanGraspRequest& request, v1::PlanGraspResponse* response,
                                       const CallControl& call) {
  std::optional<SolveQueue::Ticket> slot;
  HandModelPtr model;
  grpc::Status status =
      Admit(ValidatePlanRequest(request, config_.limits), request.hand(), call, &slot, &model);
  if (!status.ok()) return status;
  if (!request.human().landmarks().empty()) {  // derive what the request leaves to the landmarks
    v1::PlanGraspRequest derived = request;
    ApplyLandmarks(*model, derived);
    status = Solve(derived, *model, response, call);
  } else {
    status = Solve(request, *model, response, call);
  }
  if (status.ok()) *response->mutable_stats()->mutable_queue_time() = google::protobuf::util::TimeUtil::NanosecondsToDuration(
        std::chrono::duration_cast<std::chrono::nanoseconds>(slot->waited()).count());
  return status;
}

grpc::Status GraspPlannerService::Solve(const v1::PlanGraspRequest& request, const HandModel& hand,
                                        v1::PlanGraspResponse* response, const CallControl& call) {
  // The warm start's joint names are the wire's to map onto the hand; every other rule of the plan
  // is PlanGrasp's (grasp/validate.h).
  grpc::Status status;
  if (request.options().has_warm_start()) {
    status = ValidateJointStates(request.options().warm_start().joints(), hand, "options.warm_start.joints");
    if (!status.ok()) return status;
  }

  // The RPC deadline becomes the solver's (steady clock); a call already late is not solved.
  PlanRequest plan = FromProto(request, hand);
  const std::optional<Clock::time_point>& deadline = call.deadline;
  if (deadline) {
    if (*deadline <= Clock::now())
      return grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, "deadline passed before the solve started");
    plan.options.deadline = deadline;
  }
  plan.options.stop = call.stop;
  // graspd's cap on a solve whose caller set no time budget (a deadline further away than the cap
  // does not lift it): every solve ends.
  bool capped = false;
  if (!plan.options.time_budget) {
    const auto cap = std::chrono::duration_cast<std::chrono::nanoseconds>(config_.max_solve_time);
    if (!deadline || Clock::now() + cap < *deadline) {
      plan.options.time_budget = cap;
      capped = true;
    }
  }

  const Clock::time_point solve_start = Clock::now();
  const PlanResult result = [&] {
    const Metrics::InFlight in_flight = metrics_->SolveInProgress();
    return grasp::PlanGrasp(hand, plan);
  }();
  const double solve_seconds = std::chrono::duration<double>(Clock::now() - solve_start).count();
  // gRPC also marks a call cancelled when its deadline passes, and its timer may fire a moment
  // before our clock reads the deadline: a stop that near the deadline is the deadline's.
  const bool late = deadline && Clock::now() + std::chrono::milliseconds(20) >= *deadline;
  const bool stopped =
      result.termination == Termination::kTimeBudget || result.termination == Termination::kCancelled;
  if (stopped && late)
    return grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, "deadline exceeded during the solve");
  if (result.termination == Termination::kCancelled && call.cancelled && call.cancelled())
    return grpc::Status(grpc::StatusCode::CANCELLED, "client cancelled");
  if (!AllFinite(result)) throw std::logic_error("solver returned a non-finite answer: " + result.message);
  ToProto(hand, result, response);
  if (request.options().max_grasps() > 1 && result.status == PlanStatus::kOptimal)
    response->mutable_stats()->set_alternatives_termination(ToProto(result.stats.alternatives_stopped));
  if (capped && (result.termination == Termination::kTimeBudget ||
                 result.stats.alternatives_stopped == Termination::kTimeBudget)) {
    response->set_message(response->message() + " (graspd --max-solve-time " +
                          FormatSeconds(config_.max_solve_time) +
                          ": the cap on a solve without options.time_budget)");
  }
  std::vector<bool> reached;
  for (const v1::FingerResult& f : response->fingers()) reached.push_back(f.reached());
  SetQuality(request.contacts(), reached, request.options().quality(), request.object(), response);
  // Hands sent in requests share one label: clients cannot grow the label set.
  const std::string& hand_label = request.hand().has_description() ? kInlineHandLabel : request.hand().hand_id();
  metrics_->Solve(hand_label, response->stats().solver(), solve_seconds);
  metrics_->Plan(hand_label, v1::PlanStatus_Name(response->status()));
  return grpc::Status::OK;
}

grpc::Status GraspPlannerService::EvaluateDexterity(grpc::ServerContext* context,
                                                    const v1::EvaluateDexterityRequest* request,
                                                    v1::EvaluateDexterityResponse* response) {
  return Handle("EvaluateDexterity", context, draining_, activity_, config_.auth_tokens, *metrics_, [&](LogLine& line) {
    const CallStopToken stop(context);
    const grpc::Status status = Evaluate(*request, response, ControlOf(context, stop, config_.auth_tokens));
    if (status.ok()) line.Add("dxt", response->dexterity());
    return status;
  });
}

grpc::Status GraspPlannerService::Evaluate(const v1::EvaluateDexterityRequest& request,
                                           v1::EvaluateDexterityResponse* response, const CallControl& call) {
  std::optional<SolveQueue::Ticket> slot;
  HandModelPtr model;
  grpc::Status status =
      Admit(ValidateEvaluateRequest(request, config_.limits), request.hand(), call, &slot, &model);
  if (status.ok())
    status = request.has_palm_pose() ? ValidateContactFingers(request.contacts(), *model)
                                     : ValidateJointStates(request.joints(), *model);
  if (!status.ok()) return status;
  const GraspEvaluation evaluation = EvaluateGrasp(*model, FromProto(request, *model));
  ToProto(*model, evaluation, response);
  if (!request.has_palm_pose()) return grpc::Status::OK;
  // The hull cannot be interrupted (its size is bounded: kMaxPrimitiveWrenches); it is not
  // started for a caller who has gone or whose deadline has passed.
  if (const grpc::Status gone = CallEnded(call); !gone.ok()) return gone;
  std::vector<bool> reached;
  for (const v1::Contact& c : request.contacts())
    reached.push_back(evaluation.fingers[model->FindFinger(c.finger())].reached);
  SetQuality(request.contacts(), reached, request.quality(), request.object(), response);
  return grpc::Status::OK;
}

void CallActivity::HoldRefusals() {
  const std::lock_guard<std::mutex> lock(mutex_);
  if (refusals_ == Refusals::kAnswered) refusals_ = Refusals::kHeld;
}

void CallActivity::ReleaseRefusals() {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    refusals_ = Refusals::kReleased;
  }
  released_.notify_all();
}

void CallActivity::HoldRefusal(grpc::ServerContext& context) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (refusals_ != Refusals::kHeld) return;
  held.fetch_add(1);
  auto until = Clock::now() + kMaxHold;
  if (const auto deadline = SteadyDeadline(context)) until = std::min(until, *deadline);
  // The caller's departure is polled: gRPC tells of it only by IsCancelled (or a notification
  // registered before the call starts, which the synchronous API does not offer).
  while (refusals_ == Refusals::kHeld && Clock::now() < until && !context.IsCancelled())
    released_.wait_until(lock, std::min(until, Clock::now() + std::chrono::milliseconds(10)));
  held.fetch_sub(1);
}

bool GraspPlannerService::Idle(std::chrono::steady_clock::duration quiet) const {
  if (activity_.in_progress.load() > activity_.held.load()) return false;
  const Clock::time_point last(std::chrono::nanoseconds(activity_.last_start_ns.load()));
  return Clock::now() - last >= quiet;
}

grpc::Status GraspPlannerService::ListHands(grpc::ServerContext* context, const v1::ListHandsRequest*,
                                            v1::ListHandsResponse* response) {
  return Handle("ListHands", context, draining_, activity_, config_.auth_tokens, *metrics_, [&](LogLine& line) {
    for (const HandRegistry::Entry& e : hands_.List())
      HandInfoToProto(*e.model, e.source, response->add_hands());
    line.Add("hands", response->hands_size());
    return grpc::Status::OK;
  });
}

// StreamPlanGrasp: a reader thread offers the client's frames to the stream's FrameMailbox (newest
// wins, and the pacing: frame_mailbox.h); this thread plans frames one at a time, each warm-started
// from the previous answer for the same hand, and writes one answer per planned frame, in order. A
// frame that fails gets its error in the answer and the stream goes on.
grpc::Status GraspPlannerService::StreamPlanGrasp(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<v1::PlanGraspResponse, v1::PlanGraspRequest>* stream) {
  return Handle("StreamPlanGrasp", context, draining_, activity_, config_.auth_tokens, *metrics_, [&](LogLine& line) {
    // Each open stream holds a server thread: bounded.
    const CountedSlot open(streams_, config_.max_streams);
    if (!open.acquired()) {
      metrics_->Rejected(Metrics::Rejection::kTooManyStreams);
      return grpc::Status(
          grpc::StatusCode::RESOURCE_EXHAUSTED,
          "too many streams: " + std::to_string(config_.max_streams) + " open (--max-streams)");
    }
    const Metrics::InFlight open_stream = metrics_->StreamOpen();
    const CallStopToken call_stop(context);
    FrameStopToken frame_stop(call_stop);
    FrameMailbox mailbox(frame_stop);
    std::thread reader([&] {
      v1::PlanGraspRequest frame;
      while (stream->Read(&frame) && mailbox.Offer(std::move(frame))) {
      }
      mailbox.Close();
    });

    const CallControl call = ControlOf(context, frame_stop, config_.auth_tokens);
    StreamState state;
    grpc::Status status = grpc::Status::OK;
    for (;;) {
      FrameMailbox::Taken next =
          mailbox.Take([&] { return draining_.load(); }, [&] { return context->IsCancelled(); });
      if (next.outcome == FrameMailbox::Outcome::kClosed) break;
      status = StreamEnded(next.outcome);
      if (!status.ok()) break;
      const v1::PlanGraspResponse answer = AnswerFrame(next, call, mailbox, &state);
      if (!stream->Write(answer)) {
        status = grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
        break;
      }
      ++state.answered;
    }
    if (!status.ok()) {
      // The handler may not return while the reader is in Read. A client that goes on sending
      // (a live stream does) lets the reader return within a frame, and the stream ends with
      // `status`; a silent one is cancelled after kReaderWait (its client sees CANCELLED).
      mailbox.StopReading();
      if (!mailbox.WaitClosed(kReaderWait)) context->TryCancel();
    }
    reader.join();
    line.Add("frames", static_cast<long long>(mailbox.received()))
        .Add("answered", static_cast<long long>(state.answered))
        .Add("planned", static_cast<long long>(state.planned_ok))
        .Add("skipped", static_cast<long long>(state.skipped));
    return status;
  });
}

grpc::Status GraspPlannerService::StreamEnded(FrameMailbox::Outcome outcome) {
  switch (outcome) {
    case FrameMailbox::Outcome::kDraining:
      // Draining ends the stream between frames, whether or not more are waiting: UNAVAILABLE,
      // which the client retries on another replica.
      return grpc::Status(grpc::StatusCode::UNAVAILABLE, "server draining");
    case FrameMailbox::Outcome::kCancelled:
      return grpc::Status(grpc::StatusCode::CANCELLED, "client cancelled");
    case FrameMailbox::Outcome::kFrame:
    case FrameMailbox::Outcome::kClosed:
      break;
  }
  return grpc::Status::OK;
}

v1::PlanGraspResponse GraspPlannerService::AnswerFrame(FrameMailbox::Taken& next, const CallControl& call,
                                                       FrameMailbox& mailbox, StreamState* stream) {
  v1::PlanGraspRequest& frame = next.frame;
  const std::uint64_t index = next.index;
  stream->skipped += next.skipped;
  if (next.skipped > 0) metrics_->Frames(Metrics::FrameOutcome::kSkipped, next.skipped);
  if (next.budget) {
    *frame.mutable_options()->mutable_time_budget() = google::protobuf::util::TimeUtil::NanosecondsToDuration(
        std::chrono::duration_cast<std::chrono::nanoseconds>(*next.budget).count());
  }
  // A stream follows a hand: no pre-grasp unless the frame asks for one.
  if (!frame.options().has_pre_grasp_distance()) frame.mutable_options()->set_pre_grasp_distance(0.0);
  const std::string hand_key = frame.hand().SerializeAsString();
  if (stream->previous && hand_key == stream->previous_hand && !frame.options().has_warm_start()) {
    v1::WarmStart* warm = frame.mutable_options()->mutable_warm_start();
    *warm->mutable_palm_pose() = stream->previous->palm_pose();
    *warm->mutable_joints() = stream->previous->joints();
  }
  v1::PlanGraspResponse answer;
  // A bug is this frame's, not the stream's (nor the reader's).
  const grpc::Status frame_status = Guarded([&] { return Plan(frame, &answer, call); }, [&](const std::exception& e) {
    LogLine bug("stream_frame");
    bug.Add("frame", static_cast<long long>(index)).Add("internal_error", e.what()).Error();
    return grpc::Status(grpc::StatusCode::INTERNAL, "internal error (frame " + std::to_string(index) + ")");
  });
  if (mailbox.Finished() && frame_status.ok() && answer.stats().termination() == v1::TERMINATION_CANCELLED)
    answer.set_message(answer.message() + " (stopped for the newer frames: graspd's frame budget)");
  if (frame_status.ok()) {
    ++stream->planned_ok;
    // Every answer carries a posture (the reachable contacts' when some are not): the one the
    // robot is sent to, so the next frame starts, and is step-bounded, from it.
    stream->previous = answer;
    stream->previous_hand = hand_key;
  } else {
    answer.Clear();
    answer.mutable_error()->set_code(static_cast<int>(frame_status.error_code()));
    answer.mutable_error()->set_message(SafeText(frame_status.error_message(), kMaxMessageBytes));
  }
  metrics_->Frames(frame_status.ok() ? Metrics::FrameOutcome::kPlanned : Metrics::FrameOutcome::kError);
  answer.set_frame(static_cast<std::uint32_t>(index));  // modulo 2^32 (the proto says so)
  answer.set_skipped_frames(next.skipped);
  return answer;
}

}  // namespace grasp::server
