#pragma once

// A typed C++ client for graspplan.v1 with a deadline on every call.

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>

#include "graspplan/v1/grasp_planner.grpc.pb.h"
#include "status_code_name.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace grasp::client {

namespace v1 = ::graspplan::v1;

struct CallOptions {
  std::chrono::milliseconds timeout{10000};    ///< the call's deadline, from now
  std::string request_id;                      ///< sent as x-request-id when not empty
  std::string token;                           ///< sent as "authorization: Bearer <token>" when not empty
  std::string* response_request_id = nullptr;  ///< receives the x-request-id the server echoed
};

/// How to reach a TLS graspd: tls on, the CA that signed its certificate (PEM; empty = the
/// system's roots), and for mutual TLS this client's certificate and key (PEM).
struct ChannelSecurity {
  bool tls = false;
  std::string ca_pem, cert_pem, key_pem;
  std::string server_name;  ///< overrides the name checked against the certificate (empty = the target's)
};

/// How a channel spreads and retries its calls (the channel's default service config).
struct ChannelPolicy {
  /// "round_robin": every address the target names or resolves to ("ipv4:10.0.0.1:50051,10.0.0.2:50051",
  /// "dns:///graspd-headless:50051" over a Kubernetes headless Service) gets a connection and calls go
  /// to each in turn; "pick_first": one connection, to the first address that answers.
  std::string load_balancing = "round_robin";
  /// Attempts per call (1 to 5) while it fails UNAVAILABLE before any answer reached the client
  /// (a replica that died or is draining): the retry goes to the next address. 1 = no retries.
  int max_attempts = 4;
};

/// The service config JSON of `policy` (throws std::invalid_argument for an unknown policy or
/// attempts outside 1..5).
[[nodiscard]] std::string ServiceConfigJson(const ChannelPolicy& policy);

/// A target that names several addresses itself ("ipv4:A,B,C", "ipv6:..."), rotated to start at
/// the address `start` picks (start modulo their number); any other target unchanged. round_robin
/// begins at the first address it is given, so one-shot clients (a graspctl per plan) that all
/// name the same list would otherwise all send their one call to its first address.
[[nodiscard]] std::string RotateAddresses(const std::string& target, std::uint64_t start);

/// A channel to `target` (any gRPC target), plaintext or TLS, balanced and retried by `policy`.
/// With round_robin, a multi-address target starts at a random one of its addresses
/// (RotateAddresses), so that separate clients spread their first calls.
[[nodiscard]] std::shared_ptr<grpc::Channel> MakeChannel(const std::string& target,
                                                         const ChannelSecurity& security = {},
                                                         const ChannelPolicy& policy = {});

/// The canonical name of a status code ("INVALID_ARGUMENT").
using ::grasp::StatusCodeName;

class GraspClient {
 public:
  /// A plaintext channel to `target` (any gRPC target: "host:port", "ipv4:...", "dns:///..."),
  /// with the default ChannelPolicy.
  explicit GraspClient(const std::string& target);
  explicit GraspClient(std::shared_ptr<grpc::Channel> channel);

  grpc::Status PlanGrasp(const v1::PlanGraspRequest& request, v1::PlanGraspResponse* response,
                         const CallOptions& options = {});
  grpc::Status EvaluateDexterity(const v1::EvaluateDexterityRequest& request,
                                 v1::EvaluateDexterityResponse* response, const CallOptions& options = {});
  grpc::Status ListHands(v1::ListHandsResponse* response, const CallOptions& options = {});
  /// StreamPlanGrasp on `context` (its deadline and metadata are the caller's to set).
  std::unique_ptr<grpc::ClientReaderWriter<v1::PlanGraspRequest, v1::PlanGraspResponse>> StreamPlanGrasp(
      grpc::ClientContext* context);
  /// grpc.health.v1 Check of `service` ("" = the whole server).
  grpc::Status Health(::grpc::health::v1::HealthCheckResponse::ServingStatus* status,
                      const std::string& service = "", const CallOptions& options = {});

 private:
  template <typename Call>
  grpc::Status Invoke(const CallOptions& options, Call&& call);

  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::GraspPlannerService::Stub> stub_;
  std::unique_ptr<::grpc::health::v1::Health::Stub> health_;
};

}  // namespace grasp::client
