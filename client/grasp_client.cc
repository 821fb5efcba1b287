#include "grasp_client.h"

#include <algorithm>
#include <random>
#include <stdexcept>
#include <vector>

namespace grasp::client {

std::string ServiceConfigJson(const ChannelPolicy& policy) {
  if (policy.load_balancing != "round_robin" && policy.load_balancing != "pick_first")
    throw std::invalid_argument("load balancing policy '" + policy.load_balancing +
                                "': expected round_robin or pick_first");
  if (policy.max_attempts < 1 || policy.max_attempts > 5)
    throw std::invalid_argument("max attempts " + std::to_string(policy.max_attempts) + ": expected 1 to 5");
  std::string json = R"({"loadBalancingConfig": [{")" + policy.load_balancing + R"(": {}}])";
  if (policy.max_attempts > 1) {
    // UNAVAILABLE only: the call did not run (connection refused or lost, replica draining).
    // Other codes are answers. Throttling stops retries while most calls fail (every replica
    // down), so that retries cannot multiply an outage's load.
    json += R"(, "methodConfig": [{"name": [{"service": "graspplan.v1.GraspPlannerService"}],)"
            R"( "retryPolicy": {"maxAttempts": )" +
            std::to_string(policy.max_attempts) +
            R"(, "initialBackoff": "0.02s", "maxBackoff": "0.5s", "backoffMultiplier": 2,)"
            R"( "retryableStatusCodes": ["UNAVAILABLE"]}}],)"
            R"( "retryThrottling": {"maxTokens": 100, "tokenRatio": 0.1})";
  }
  return json + "}";
}

std::string RotateAddresses(const std::string& target, std::uint64_t start) {
  const size_t colon = target.find(':');
  if (colon == std::string::npos) return target;
  const std::string scheme = target.substr(0, colon);
  if (scheme != "ipv4" && scheme != "ipv6") return target;
  std::vector<std::string> addresses;
  for (size_t from = colon + 1;;) {
    const size_t comma = target.find(',', from);
    addresses.push_back(target.substr(from, comma == std::string::npos ? std::string::npos : comma - from));
    if (comma == std::string::npos) break;
    from = comma + 1;
  }
  if (addresses.size() < 2) return target;
  std::rotate(addresses.begin(), addresses.begin() + static_cast<std::ptrdiff_t>(start % addresses.size()),
              addresses.end());
  std::string out = scheme + ":";
  for (size_t i = 0; i < addresses.size(); ++i) out += (i ? "," : "") + addresses[i];
  return out;
}

std::shared_ptr<grpc::Channel> MakeChannel(const std::string& given_target, const ChannelSecurity& security,
                                           const ChannelPolicy& policy) {
  const std::string target =
      policy.load_balancing == "round_robin" ? RotateAddresses(given_target, std::random_device{}()) : given_target;
  grpc::ChannelArguments args;
  args.SetServiceConfigJSON(ServiceConfigJson(policy));
  if (!security.tls) return grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args);
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = security.ca_pem;
  ssl.pem_private_key = security.key_pem;
  ssl.pem_cert_chain = security.cert_pem;
  if (!security.server_name.empty()) args.SetSslTargetNameOverride(security.server_name);
  return grpc::CreateCustomChannel(target, grpc::SslCredentials(ssl), args);
}

GraspClient::GraspClient(const std::string& target) : GraspClient(MakeChannel(target)) {}

GraspClient::GraspClient(std::shared_ptr<grpc::Channel> channel)
    : channel_(std::move(channel)),
      stub_(v1::GraspPlannerService::NewStub(channel_)),
      health_(::grpc::health::v1::Health::NewStub(channel_)) {}

template <typename Call>
grpc::Status GraspClient::Invoke(const CallOptions& options, Call&& call) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + options.timeout);
  if (!options.request_id.empty()) context.AddMetadata("x-request-id", options.request_id);
  if (!options.token.empty()) context.AddMetadata("authorization", "Bearer " + options.token);
  const grpc::Status status = call(&context);
  if (options.response_request_id != nullptr) {
    const auto& md = context.GetServerInitialMetadata();
    const auto it = md.find("x-request-id");
    options.response_request_id->assign(it == md.end() ? ""
                                                       : std::string(it->second.data(), it->second.size()));
  }
  return status;
}

grpc::Status GraspClient::PlanGrasp(const v1::PlanGraspRequest& request, v1::PlanGraspResponse* response,
                                    const CallOptions& options) {
  return Invoke(options, [&](grpc::ClientContext* c) { return stub_->PlanGrasp(c, request, response); });
}

grpc::Status GraspClient::EvaluateDexterity(const v1::EvaluateDexterityRequest& request,
                                            v1::EvaluateDexterityResponse* response,
                                            const CallOptions& options) {
  return Invoke(options,
                [&](grpc::ClientContext* c) { return stub_->EvaluateDexterity(c, request, response); });
}

grpc::Status GraspClient::ListHands(v1::ListHandsResponse* response, const CallOptions& options) {
  return Invoke(
      options, [&](grpc::ClientContext* c) { return stub_->ListHands(c, v1::ListHandsRequest(), response); });
}

grpc::Status GraspClient::Health(::grpc::health::v1::HealthCheckResponse::ServingStatus* status,
                                 const std::string& service, const CallOptions& options) {
  ::grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  ::grpc::health::v1::HealthCheckResponse response;
  const grpc::Status s =
      Invoke(options, [&](grpc::ClientContext* c) { return health_->Check(c, request, &response); });
  *status = response.status();
  return s;
}

std::unique_ptr<grpc::ClientReaderWriter<v1::PlanGraspRequest, v1::PlanGraspResponse>>
GraspClient::StreamPlanGrasp(grpc::ClientContext* context) {
  return stub_->StreamPlanGrasp(context);
}

}  // namespace grasp::client
