#include "reflection.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/descriptor.pb.h>

#include <set>
#include <utility>

namespace grasp::server {
namespace {

namespace rv1 = ::grpc::reflection::v1alpha;
using google::protobuf::DescriptorPool;
using google::protobuf::FileDescriptor;

// `file` and every file it imports, transitively, each once, imports first.
void AddWithImports(const FileDescriptor* file, std::set<const FileDescriptor*>& seen,
                    rv1::FileDescriptorResponse* out) {
  if (!seen.insert(file).second) return;
  for (int i = 0; i < file->dependency_count(); ++i) AddWithImports(file->dependency(i), seen, out);
  google::protobuf::FileDescriptorProto proto;
  file->CopyTo(&proto);
  proto.SerializeToString(out->add_file_descriptor_proto());
}

void Error(rv1::ServerReflectionResponse* response, grpc::StatusCode code, const std::string& message) {
  response->mutable_error_response()->set_error_code(static_cast<int>(code));
  response->mutable_error_response()->set_error_message(message);
}

}  // namespace

ReflectionService::ReflectionService(std::vector<std::string> services) : services_(std::move(services)) {
  services_.push_back(rv1::ServerReflection::service_full_name());
}

void ReflectionService::Answer(const rv1::ServerReflectionRequest& request,
                               rv1::ServerReflectionResponse* response) const {
  response->set_valid_host(request.host());
  *response->mutable_original_request() = request;
  const DescriptorPool* pool = DescriptorPool::generated_pool();
  std::set<const FileDescriptor*> seen;
  switch (request.message_request_case()) {
    case rv1::ServerReflectionRequest::kListServices:
      for (const std::string& s : services_) response->mutable_list_services_response()->add_service()->set_name(s);
      return;
    case rv1::ServerReflectionRequest::kFileByFilename: {
      const FileDescriptor* file = pool->FindFileByName(request.file_by_filename());
      if (file == nullptr) return Error(response, grpc::StatusCode::NOT_FOUND, "file not found");
      AddWithImports(file, seen, response->mutable_file_descriptor_response());
      return;
    }
    case rv1::ServerReflectionRequest::kFileContainingSymbol: {
      const FileDescriptor* file = pool->FindFileContainingSymbol(request.file_containing_symbol());
      if (file == nullptr) return Error(response, grpc::StatusCode::NOT_FOUND, "symbol not found");
      AddWithImports(file, seen, response->mutable_file_descriptor_response());
      return;
    }
    case rv1::ServerReflectionRequest::kFileContainingExtension: {
      const rv1::ExtensionRequest& e = request.file_containing_extension();
      const google::protobuf::Descriptor* type = pool->FindMessageTypeByName(e.containing_type());
      const google::protobuf::FieldDescriptor* field =
          type == nullptr ? nullptr : pool->FindExtensionByNumber(type, e.extension_number());
      if (field == nullptr) return Error(response, grpc::StatusCode::NOT_FOUND, "extension not found");
      AddWithImports(field->file(), seen, response->mutable_file_descriptor_response());
      return;
    }
    case rv1::ServerReflectionRequest::kAllExtensionNumbersOfType: {
      const google::protobuf::Descriptor* type = pool->FindMessageTypeByName(request.all_extension_numbers_of_type());
      if (type == nullptr) return Error(response, grpc::StatusCode::NOT_FOUND, "type not found");
      rv1::ExtensionNumberResponse* out = response->mutable_all_extension_numbers_response();
      out->set_base_type_name(type->full_name());
      std::vector<const google::protobuf::FieldDescriptor*> extensions;
      pool->FindAllExtensions(type, &extensions);
      for (const google::protobuf::FieldDescriptor* f : extensions) out->add_extension_number(f->number());
      return;
    }
    case rv1::ServerReflectionRequest::MESSAGE_REQUEST_NOT_SET:
      break;
  }
  Error(response, grpc::StatusCode::INVALID_ARGUMENT, "no request");
}

grpc::Status ReflectionService::ServerReflectionInfo(
    grpc::ServerContext*, grpc::ServerReaderWriter<rv1::ServerReflectionResponse, rv1::ServerReflectionRequest>* stream) {
  struct Held {
    std::atomic<int>& open;
    ~Held() { open.fetch_sub(1); }
  } held{open_};
  if (open_.fetch_add(1) >= kMaxOpenStreams)
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        "server reflection: " + std::to_string(kMaxOpenStreams) + " streams open already");
  rv1::ServerReflectionRequest request;
  while (stream->Read(&request)) {
    rv1::ServerReflectionResponse response;
    Answer(request, &response);
    if (!stream->Write(response)) return grpc::Status(grpc::StatusCode::UNAVAILABLE, "the answer could not be written");
  }
  return grpc::Status::OK;
}

}  // namespace grasp::server
