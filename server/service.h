#pragma once

// graspplan.v1.GraspPlannerService: thin handlers. Each one validates (INVALID_ARGUMENT naming the field
// path), resolves the hand, converts, calls the core, converts back, maps the outcome to a gRPC
// status, and writes one log line with method, request id, outcome and solve time.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <grpcpp/support/server_interceptor.h>

#include "grasp/stop_token.h"

#include "frame_mailbox.h"
#include "graspplan/v1/grasp_planner.grpc.pb.h"
#include "hand_registry.h"
#include "metrics.h"
#include "solve_queue.h"
#include "validation.h"

namespace grasp::server {

namespace v1 = ::graspplan::v1;

struct ServiceConfig {
  int max_concurrent_solves = 4;  ///< solves in progress at once (graspd: one per core)
  /// A call that finds every slot busy waits for one (first come, first served) behind at most
  /// max_queued others and for at most max_queue_wait; beyond either → RESOURCE_EXHAUSTED.
  int max_queued = 64;
  std::chrono::duration<double> max_queue_wait{1.0};
  wire::RequestLimits limits;
  int max_streams = 16;  ///< StreamPlanGrasp calls open at once; more → RESOURCE_EXHAUSTED
  /// The longest a solve runs when its request sets no options.time_budget (graspd --max-solve-time):
  /// a call without limits, or with a deadline further away, cannot hold a solve slot for longer.
  std::chrono::duration<double> max_solve_time{5.0};
  /// Bearer tokens (--auth-tokens); empty = no authentication. Health checks need none.
  std::vector<std::string> auth_tokens;
  /// Where the service counts and times its calls (graspd exposes it with --metrics-listen);
  /// null: the service keeps its own, unexposed.
  std::shared_ptr<Metrics> metrics;
};

/// What a call brings besides its request: when it must be answered and how to tell its caller left.
struct CallControl {
  std::optional<std::chrono::steady_clock::time_point> deadline;
  const StopToken* stop = nullptr;  ///< polled by the solver; may be null
  std::function<bool()> cancelled;  ///< true once the caller has gone; may be empty
  std::string caller;               ///< who the call is for the solve queue's fairness (CallerOf)
};

/// The service's calls in progress and when the last one started (steady clock), for draining;
/// and, in draining's last step, the refused calls held until the server has stopped dispatching.
struct CallActivity {
  std::atomic<int> in_progress{0};  ///< calls being served, held refusals included
  std::atomic<int> held{0};         ///< refusals waiting in HoldRefusal
  std::atomic<std::int64_t> last_start_ns{0};

  /// From now on (unless released already) HoldRefusal waits for ReleaseRefusals.
  void HoldRefusals();
  /// Lets the held refusals be answered; none is held from now on.
  void ReleaseRefusals();
  /// While holding: waits until released, for at most kMaxHold, and never past the call's deadline
  /// or once its caller has gone. Returns at once otherwise.
  void HoldRefusal(grpc::ServerContext& context);
  static constexpr std::chrono::milliseconds kMaxHold{1000};

 private:
  enum class Refusals { kAnswered, kHeld, kReleased };
  std::mutex mutex_;
  std::condition_variable released_;
  Refusals refusals_ = Refusals::kAnswered;  ///< guarded by mutex_
};

class GraspPlannerService final : public v1::GraspPlannerService::Service {
 public:
  GraspPlannerService(wire::HandRegistry& hands, ServiceConfig config);

  grpc::Status PlanGrasp(grpc::ServerContext* context, const v1::PlanGraspRequest* request,
                         v1::PlanGraspResponse* response) override;
  grpc::Status EvaluateDexterity(grpc::ServerContext* context, const v1::EvaluateDexterityRequest* request,
                                 v1::EvaluateDexterityResponse* response) override;
  grpc::Status ListHands(grpc::ServerContext* context, const v1::ListHandsRequest* request,
                         v1::ListHandsResponse* response) override;
  grpc::Status StreamPlanGrasp(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::PlanGraspResponse, v1::PlanGraspRequest>* stream) override;

  /// From now on every new call gets UNAVAILABLE; calls in progress finish.
  void StartDraining() { draining_.store(true); }
  /// No call in progress (but held refusals) and none started for `quiet`. After StartDraining:
  /// the calls that were on their way have been answered (UNAVAILABLE, which clients retry
  /// elsewhere), so the server can stop dispatching — gRPC's Shutdown resets the streams of calls
  /// it has not dispatched yet, which their clients see as CANCELLED.
  [[nodiscard]] bool Idle(std::chrono::steady_clock::duration quiet) const;
  /// Draining's last step, for callers that send again at once when refused (so no quiet comes):
  /// from now on a refusal waits (up to CallActivity::kMaxHold) for ReleaseRefusals before it is
  /// answered, so such a caller has its call held, dispatched, and sends no other; the server can
  /// then stop dispatching with no call of theirs undispatched.
  void HoldRefusals() { activity_.HoldRefusals(); }
  /// Answers the held refusals (UNAVAILABLE) and holds none from now on.
  void ReleaseRefusals() { activity_.ReleaseRefusals(); }

  /// For the server builder: answers request bodies that do not parse INVALID_ARGUMENT (gRPC's own
  /// answer is INTERNAL with no message) and logs them like any call.
  [[nodiscard]] std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> BodyParseGuard() const;

  /// The bodies of PlanGrasp and EvaluateDexterity without the transport (no authentication, no
  /// log line): validation, the hand, the solve, the answer. The RPC handlers call these; so do
  /// in-process callers such as the fuzz targets.
  grpc::Status Plan(const v1::PlanGraspRequest& request, v1::PlanGraspResponse* response,
                    const CallControl& call);
  grpc::Status Evaluate(const v1::EvaluateDexterityRequest& request, v1::EvaluateDexterityResponse* response,
                        const CallControl& call = {});

 private:
  // RESOURCE_EXHAUSTED naming the bound that refused the call (queue full, or waited too long);
  // DEADLINE_EXCEEDED or CANCELLED for a call that left the queue so.
  grpc::Status Refused(SolveQueue::Outcome outcome, SolveQueue::Clock::duration waited) const;
  // A slot, waited for in the queue as the call's deadline and departure allow.
  SolveQueue::Ticket AcquireSlot(const CallControl& call);
  // The start of Plan and Evaluate: the request's validation (`validated`), then a slot (*slot),
  // then the hand (*model). Not OK: the call's answer.
  grpc::Status Admit(const grpc::Status& validated, const v1::HandSource& hand, const CallControl& call,
                     std::optional<SolveQueue::Ticket>* slot, HandModelPtr* model);
  // The registry's answer, plus the request limits that apply to an inline hand.
  grpc::Status ResolveHand(const v1::HandSource& source, HandModelPtr* model);
  // After validation, the hand resolved and landmarks applied.
  grpc::Status Solve(const v1::PlanGraspRequest& request, const HandModel& hand, v1::PlanGraspResponse* response,
                     const CallControl& call);

  // What a stream's frames share: the last answer and its hand (for warm starts), and the counts
  // of its log line.
  struct StreamState {
    std::optional<v1::PlanGraspResponse> previous;
    std::string previous_hand;
    std::uint64_t answered = 0, planned_ok = 0, skipped = 0;
  };
  // OK for a frame, or the reader's end; the status that ends the stream otherwise.
  static grpc::Status StreamEnded(FrameMailbox::Outcome outcome);
  // The answer to a stream's frame (warm-started from the stream's last answer), its error if it failed.
  v1::PlanGraspResponse AnswerFrame(FrameMailbox::Taken& next, const CallControl& call, FrameMailbox& mailbox,
                                    StreamState* stream);

  wire::HandRegistry& hands_;
  const ServiceConfig config_;
  const std::shared_ptr<Metrics> metrics_;
  SolveQueue solves_;
  std::atomic<int> streams_{0};
  std::atomic<bool> draining_{false};
  CallActivity activity_;
};

}  // namespace grasp::server
