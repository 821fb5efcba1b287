// graspctl: command-line client of graspd. Reads requests and prints responses in proto3 JSON.

#include <google/protobuf/util/json_util.h>

#include <CLI/CLI.hpp>
#include <fstream>
#include <iostream>
#include <sstream>

#include "grasp_client.h"

namespace {

namespace v1 = ::graspplan::v1;

// Exit codes.
constexpr int kOk = 0;
constexpr int kUsage = 2;       // bad command line or unreadable / malformed input file
constexpr int kRpcError = 3;    // the RPC failed (status code and message on stderr)
constexpr int kNotOptimal = 4;  // plan: the response is printed, but its status is not OPTIMAL;
                                // health: the server is not SERVING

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
  return kRpcError;
}

}  // namespace

int main(int argc, char** argv) {
  std::string server = "localhost:50051";
  double timeout_s = 10.0;
  std::string request_id;
  CLI::App app{
      "graspctl: client of the graspd grasp-planning service (graspplan.v1).\n"
      "Requests and responses are proto3 JSON; FILE may be - for standard input."};
  app.footer(
      "Exit codes: 0 success; 2 usage or input error; 3 RPC error (code and message on stderr);\n"
      "4 plan answered but not PLAN_STATUS_OPTIMAL, or health not SERVING.");
  app.add_option("--server", server, "graspd address (any gRPC target)")->capture_default_str();
  app.add_option("--timeout", timeout_s, "deadline of the call, seconds")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--request-id", request_id, "x-request-id to send (the server echoes it in its log)");
  app.require_subcommand(1);
  std::string plan_file, evaluate_file;
  CLI::App* plan = app.add_subcommand("plan", "PlanGrasp: plan the request in FILE");
  plan->add_option("FILE", plan_file, "a PlanGraspRequest in proto3 JSON, or -")->required();
  CLI::App* evaluate = app.add_subcommand("evaluate", "EvaluateDexterity: evaluate the request in FILE");
  evaluate->add_option("FILE", evaluate_file, "an EvaluateDexterityRequest in proto3 JSON, or -")->required();
  CLI::App* hands = app.add_subcommand("hands", "ListHands: the hands the server knows");
  CLI::App* health = app.add_subcommand("health", "grpc.health.v1 Check of the server");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? kOk : kUsage;
  }

  grasp::client::GraspClient client(server);
  grasp::client::CallOptions options;
  options.timeout = std::chrono::milliseconds(static_cast<long long>(timeout_s * 1000));
  options.request_id = request_id;
  if (*plan) {
    v1::PlanGraspRequest request;
    if (!ParseInput(plan_file, &request)) return kUsage;
    v1::PlanGraspResponse response;
    const grpc::Status status = client.PlanGrasp(request, &response, options);
    if (!status.ok()) return RpcError(status);
    Print(response);
    return response.status() == v1::PLAN_STATUS_OPTIMAL ? kOk : kNotOptimal;
  }
  if (*evaluate) {
    v1::EvaluateDexterityRequest request;
    if (!ParseInput(evaluate_file, &request)) return kUsage;
    v1::EvaluateDexterityResponse response;
    const grpc::Status status = client.EvaluateDexterity(request, &response, options);
    if (!status.ok()) return RpcError(status);
    Print(response);
    return kOk;
  }
  if (*hands) {
    v1::ListHandsResponse response;
    const grpc::Status status = client.ListHands(&response, options);
    if (!status.ok()) return RpcError(status);
    Print(response);
    return kOk;
  }
  (void)health;
  ::grpc::health::v1::HealthCheckResponse::ServingStatus serving{};
  const grpc::Status status = client.Health(&serving, "", options);
  if (!status.ok()) return RpcError(status);
  std::cout << "{\n \"status\": \"" << ::grpc::health::v1::HealthCheckResponse::ServingStatus_Name(serving)
            << "\"\n}\n";
  return serving == ::grpc::health::v1::HealthCheckResponse::SERVING ? kOk : kNotOptimal;
}
