#pragma once

// The exit codes of graspd, graspctl and graspbench: one table for the three (server/README.md and
// client/README.md show it; tests/server/server_test.cc checks every row).

#include <grpcpp/support/status.h>

namespace grasp::exit_code {

/// Success: graspd drained and stopped; graspctl's call answered as asked (plan OPTIMAL, health
/// SERVING, every stream frame OPTIMAL); graspbench's calls all OK.
inline constexpr int kOk = 0;
/// graspd cannot serve: a hands directory, the metrics endpoint or the listening port failed.
inline constexpr int kCannotServe = 1;
/// Usage: a bad command line (an unknown flag, a value out of range), or an input or configuration
/// file that cannot be read or parsed (graspd's TLS files and tokens, graspctl's request).
inline constexpr int kUsage = 2;
/// The server answered with an error: the call's status (INVALID_ARGUMENT, NOT_FOUND,
/// UNAUTHENTICATED, RESOURCE_EXHAUSTED, ...), or a stream frame answered with one; graspbench: any
/// call not OK.
inline constexpr int kRpcError = 3;
/// Answered without an error, but not as asked: a plan (or a stream frame) whose status is not
/// PLAN_STATUS_OPTIMAL (the answer is printed), health NOT_SERVING.
inline constexpr int kNotOptimal = 4;
/// No answer: the server could not be reached or did not answer before the deadline (UNAVAILABLE,
/// DEADLINE_EXCEEDED); a script may retry.
inline constexpr int kNoAnswer = 5;

/// kNoAnswer for UNAVAILABLE and DEADLINE_EXCEEDED, kRpcError for any other failure, kOk for OK.
[[nodiscard]] inline int ForStatus(grpc::StatusCode code) {
  if (code == grpc::StatusCode::OK) return kOk;
  if (code == grpc::StatusCode::UNAVAILABLE || code == grpc::StatusCode::DEADLINE_EXCEEDED) return kNoAnswer;
  return kRpcError;
}

}  // namespace grasp::exit_code
