#pragma once

// graspd's server reflection (grpc.reflection.v1alpha.ServerReflection): at most kMaxOpenStreams
// streams open at once, the next refused RESOURCE_EXHAUSTED at once. Each open stream holds a thread
// of the server's pool (a synchronous service), so graspd's start-up counts them against
// --max-threads; gRPC's own reflection library, also synchronous, bounded nothing, and one client
// holding a few hundred streams left no thread for PlanGrasp. Descriptors come from the generated
// pool: the files of the services served and everything they import.

#include <atomic>
#include <string>
#include <vector>

#include "grpc/reflection/v1alpha/reflection.grpc.pb.h"

namespace grasp::server {

class ReflectionService final : public ::grpc::reflection::v1alpha::ServerReflection::Service {
 public:
  static constexpr int kMaxOpenStreams = 16;
  /// `services`: the full names ListServices answers (this service's own is added).
  explicit ReflectionService(std::vector<std::string> services);

  ::grpc::Status ServerReflectionInfo(
      ::grpc::ServerContext* context,
      ::grpc::ServerReaderWriter<::grpc::reflection::v1alpha::ServerReflectionResponse,
                                 ::grpc::reflection::v1alpha::ServerReflectionRequest>* stream) override;

  /// The answer to one request (no I/O): what each stream writes for what it reads.
  void Answer(const ::grpc::reflection::v1alpha::ServerReflectionRequest& request,
              ::grpc::reflection::v1alpha::ServerReflectionResponse* response) const;

 private:
  std::vector<std::string> services_;
  std::atomic<int> open_{0};
};

}  // namespace grasp::server
