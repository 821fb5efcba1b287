#include "grasp_client.h"

namespace grasp::client {

const char* StatusCodeName(grpc::StatusCode code) {
  static const char* const kNames[] = {
      "OK",        "CANCELLED",      "UNKNOWN",           "INVALID_ARGUMENT",   "DEADLINE_EXCEEDED",
      "NOT_FOUND", "ALREADY_EXISTS", "PERMISSION_DENIED", "RESOURCE_EXHAUSTED", "FAILED_PRECONDITION",
      "ABORTED",   "OUT_OF_RANGE",   "UNIMPLEMENTED",     "INTERNAL",           "UNAVAILABLE",
      "DATA_LOSS", "UNAUTHENTICATED"};
  const int c = static_cast<int>(code);
  return c >= 0 && c <= 16 ? kNames[c] : "UNKNOWN";
}

std::shared_ptr<grpc::Channel> MakeChannel(const std::string& target, const ChannelSecurity& security) {
  if (!security.tls) return grpc::CreateChannel(target, grpc::InsecureChannelCredentials());
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = security.ca_pem;
  ssl.pem_private_key = security.key_pem;
  ssl.pem_cert_chain = security.cert_pem;
  grpc::ChannelArguments args;
  if (!security.server_name.empty()) args.SetSslTargetNameOverride(security.server_name);
  return grpc::CreateCustomChannel(target, grpc::SslCredentials(ssl), args);
}

GraspClient::GraspClient(const std::string& target)
    : GraspClient(grpc::CreateChannel(target, grpc::InsecureChannelCredentials())) {}

GraspClient::GraspClient(std::shared_ptr<grpc::Channel> channel)
    : channel_(std::move(channel)),
      stub_(v1::GraspPlanner::NewStub(channel_)),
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
