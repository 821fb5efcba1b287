#pragma once

// graspd's server reflection (grpc.reflection.v1alpha.ServerReflection), on gRPC's callback API:
// an open reflection stream holds no thread of the server's pool (gRPC's own implementation is a
// synchronous service, whose every open stream held one of --max-threads, so one client opening a
// few hundred could leave no thread for PlanGrasp), and at most kMaxOpenStreams are open at once
// (the others are refused RESOURCE_EXHAUSTED at once). Descriptors come from the generated pool:
// the files of the services served and everything they import.

#include <atomic>
#include <string>
#include <vector>

#include "grpc/reflection/v1alpha/reflection.grpc.pb.h"

namespace grasp::server {

class ReflectionService final : public ::grpc::reflection::v1alpha::ServerReflection::CallbackService {
 public:
  static constexpr int kMaxOpenStreams = 16;
  /// `services`: the full names ListServices answers (this service's own is added).
  explicit ReflectionService(std::vector<std::string> services);

  // The synchronous overload, never called (gRPC's generated base keeps it).
  using ::grpc::reflection::v1alpha::ServerReflection::WithCallbackMethod_ServerReflectionInfo<
      ::grpc::reflection::v1alpha::ServerReflection::Service>::ServerReflectionInfo;

  ::grpc::ServerBidiReactor<::grpc::reflection::v1alpha::ServerReflectionRequest,
                            ::grpc::reflection::v1alpha::ServerReflectionResponse>*
  ServerReflectionInfo(::grpc::CallbackServerContext* context) override;

  /// Streams open now (for tests).
  [[nodiscard]] int open_streams() const { return open_.load(); }

  /// The answer to one request (no I/O): what each stream writes for what it reads.
  void Answer(const ::grpc::reflection::v1alpha::ServerReflectionRequest& request,
              ::grpc::reflection::v1alpha::ServerReflectionResponse* response) const;

 private:
  class Stream;
  std::vector<std::string> services_;
  std::atomic<int> open_{0};
};

}  // namespace grasp::server
