#pragma once

// The canonical names of gRPC status codes ("INVALID_ARGUMENT"), for the client's messages and the
// server's metric labels alike.

#include <grpcpp/support/status.h>

namespace grasp {

/// The canonical name of a status code; "UNKNOWN" for a value outside the 17 codes.
[[nodiscard]] const char* StatusCodeName(grpc::StatusCode code);

}  // namespace grasp
