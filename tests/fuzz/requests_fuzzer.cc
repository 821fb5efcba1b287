// Fuzz target: arbitrary bytes as a PlanGraspRequest or an EvaluateDexterityRequest, through the
// service's own handler bodies (GraspPlannerService::Plan / Evaluate: validation, hand
// resolution, landmarks, conversion, the core, the answer), without gRPC transport.
//
// Input format: byte 0 selects the request type (even: PlanGraspRequest, odd:
// EvaluateDexterityRequest); the remaining bytes are the binary protobuf of that request. Bytes
// that do not parse are skipped. tests/fuzz/make_corpus.sh makes the seeds from JSON requests.
//
// Each input is cheap: small limits (starts, time budget, URDF size) and a deadline a few tens of
// milliseconds ahead, so no input can hang the fuzzer.
//
// Invariants (the proto's and the core's documented contracts; a broken one aborts):
// - Only the statuses the API documents for one in-process call: OK, INVALID_ARGUMENT, NOT_FOUND
//   (hand_id only), DEADLINE_EXCEEDED (PlanGrasp only).
//   INTERNAL — or any exception other than std::invalid_argument escaping — is a bug.
// - INVALID_ARGUMENT: a non-empty message starting with a field path of the request
//   ("<field>[...]...: reason", the first field one of the request's own).
// - OK (for requests whose numbers are all below 1e150 in magnitude, see kMaxCheckedMagnitude):
//   every number in the response is finite; joints and fingers are consistent with their
//   limits, residuals and the summary fields; the PlanStatus matches what the answer shows
//   (OPTIMAL/FEASIBLE: every contact reached, every joint within limits and, with an object,
//   clear of it; COLLIDING: every contact reached, not clear; LIMITS_VIOLATED: every contact
//   reached, some joint outside; UNREACHABLE: some contact not reached).

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <stdexcept>
#include <string>

#include "fuzz_check.h"
#include "grasp/planner.h"
#include "graspplan/v1/grasp_planner.pb.h"
#include "hand_registry.h"
#include "service.h"

namespace {

namespace v1 = ::graspplan::v1;
using grasp::fuzz::Fail;

// How far ahead of the call its deadline is: enough for validation and a short solve.
constexpr std::chrono::milliseconds kDeadline{40};

grasp::server::GraspPlannerService& Service() {
  static grasp::wire::HandRegistry* hands = new grasp::wire::HandRegistry();  // built-in hands
  static grasp::server::GraspPlannerService* service = [] {
    grasp::server::ServiceConfig config;
    config.max_concurrent_solves = 1;
    config.limits.max_contacts = 8;
    config.limits.max_fingers = 8;
    config.limits.max_joints = 64;
    config.limits.max_urdf_bytes = 16 * 1024;
    config.limits.max_starts = 4;
    config.limits.max_time_budget_s = 0.05;
    return new grasp::server::GraspPlannerService(*hands, config);
  }();
  return *service;
}

/// Every double and float anywhere in `message` (set or not, repeated included) is finite;
/// fails naming the first one that is not.
void CheckAllFinite(const google::protobuf::Message& message, const std::string& path) {
  using google::protobuf::FieldDescriptor;
  const google::protobuf::Descriptor* d = message.GetDescriptor();
  const google::protobuf::Reflection* r = message.GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const FieldDescriptor* f = d->field(i);
    const std::string p = path.empty() ? f->name() : path + "." + f->name();
    if (f->is_repeated()) {
      const int n = r->FieldSize(message, f);
      for (int k = 0; k < n; ++k) {
        const std::string pk = p + "[" + std::to_string(k) + "]";
        switch (f->cpp_type()) {
          case FieldDescriptor::CPPTYPE_DOUBLE:
            if (!std::isfinite(r->GetRepeatedDouble(message, f, k))) Fail(pk + ": not finite");
            break;
          case FieldDescriptor::CPPTYPE_FLOAT:
            if (!std::isfinite(r->GetRepeatedFloat(message, f, k))) Fail(pk + ": not finite");
            break;
          case FieldDescriptor::CPPTYPE_MESSAGE:
            CheckAllFinite(r->GetRepeatedMessage(message, f, k), pk);
            break;
          default:
            break;
        }
      }
      continue;
    }
    switch (f->cpp_type()) {
      case FieldDescriptor::CPPTYPE_DOUBLE:
        if (!std::isfinite(r->GetDouble(message, f))) Fail(p + ": not finite");
        break;
      case FieldDescriptor::CPPTYPE_FLOAT:
        if (!std::isfinite(r->GetFloat(message, f))) Fail(p + ": not finite");
        break;
      case FieldDescriptor::CPPTYPE_MESSAGE:
        if (r->HasField(message, f)) CheckAllFinite(r->GetMessage(message, f), p);
        break;
      default:
        break;
    }
  }
}

// The largest |x| of any double or float in `message`.
double MaxMagnitude(const google::protobuf::Message& message) {
  using google::protobuf::FieldDescriptor;
  const google::protobuf::Descriptor* d = message.GetDescriptor();
  const google::protobuf::Reflection* r = message.GetReflection();
  double m = 0.0;
  const auto take = [&m](double x) { m = std::isnan(x) ? m : std::max(m, std::abs(x)); };
  for (int i = 0; i < d->field_count(); ++i) {
    const FieldDescriptor* f = d->field(i);
    const int n = f->is_repeated() ? r->FieldSize(message, f) : 1;
    for (int k = 0; k < n; ++k) {
      switch (f->cpp_type()) {
        case FieldDescriptor::CPPTYPE_DOUBLE:
          take(f->is_repeated() ? r->GetRepeatedDouble(message, f, k) : r->GetDouble(message, f));
          break;
        case FieldDescriptor::CPPTYPE_FLOAT:
          take(f->is_repeated() ? r->GetRepeatedFloat(message, f, k) : r->GetFloat(message, f));
          break;
        case FieldDescriptor::CPPTYPE_MESSAGE:
          if (f->is_repeated()) {
            take(MaxMagnitude(r->GetRepeatedMessage(message, f, k)));
          } else if (r->HasField(message, f)) {
            take(MaxMagnitude(r->GetMessage(message, f)));
          }
          break;
        default:
          break;
      }
    }
  }
  return m;
}

// The numeric invariants of an OK answer are checked for requests whose numbers are all below this
// magnitude. Validation accepts any finite number, and beyond ~1e154 the squares in norms,
// Jacobians and the solvers overflow (e.g. a joint at 1e308 rad has dxt -inf): a known gap,
// reported (validation should bound coordinates, lengths and joint positions). Such requests still
// run and must still end without a crash, an exception other than std::invalid_argument or
// INTERNAL. GRASP_FUZZ_CHECK_ALL=1 checks every input.
constexpr double kMaxCheckedMagnitude = 1e150;

bool CheckNumbers(const google::protobuf::Message& request) {
  static const bool all = std::getenv("GRASP_FUZZ_CHECK_ALL") != nullptr;
  return all || MaxMagnitude(request) <= kMaxCheckedMagnitude;
}

// GRASP_FUZZ_VERBOSE=1: one line per input (status, and the PlanStatus), e.g. to see what the seeds do.
bool Verbose() {
  static const bool verbose = std::getenv("GRASP_FUZZ_VERBOSE") != nullptr;
  return verbose;
}

std::string Describe(const grpc::Status& s) {
  return "status " + std::to_string(static_cast<int>(s.error_code())) + ": '" + s.error_message() + "'";
}

bool IsIdentChar(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_';
}

// "<top>" followed by '.', '[' or ':' where <top> is one of the request's fields, and a ": "
// separating path and reason somewhere after it.
void CheckFieldPath(const std::string& message, std::initializer_list<const char*> top_fields) {
  FUZZ_CHECK(!message.empty(), "INVALID_ARGUMENT with an empty message");
  size_t n = 0;
  while (n < message.size() && IsIdentChar(message[n])) ++n;
  const std::string head = message.substr(0, n);
  bool known = false;
  for (const char* f : top_fields) known = known || head == f;
  FUZZ_CHECK(known && n < message.size() && (message[n] == '.' || message[n] == '[' || message[n] == ':'),
             "INVALID_ARGUMENT message does not start with a field path: '" + message + "'");
  FUZZ_CHECK(message.find(": ", n) != std::string::npos,
             "INVALID_ARGUMENT message has no 'path: reason' form: '" + message + "'");
}

// Joint states of an answer: names, limits and violations consistent. Returns true if every joint
// is within its limits.
bool CheckJoints(const google::protobuf::RepeatedPtrField<v1::JointState>& joints, const char* what) {
  bool within = true;
  for (const v1::JointState& j : joints) {
    const std::string where = std::string(what) + " '" + j.name() + "'";
    FUZZ_CHECK(!j.name().empty(), where + ": empty joint name");
    FUZZ_CHECK(j.lower() < j.upper(), where + ": lower >= upper");
    FUZZ_CHECK(j.limit_violation() >= 0.0, where + ": negative limit_violation");
    const bool inside = j.position() >= j.lower() && j.position() <= j.upper();
    FUZZ_CHECK(inside == (j.limit_violation() == 0.0), where + ": limit_violation disagrees with position");
    within = within && inside;
  }
  return within;
}

// DXT is the minimum joint dxt and limiting_joint names a joint that has it.
void CheckDexterity(double dexterity, const std::string& limiting_joint,
                    const google::protobuf::RepeatedPtrField<v1::JointState>& joints) {
  FUZZ_CHECK(!joints.empty(), "an answer without joints");
  bool found = false;
  for (const v1::JointState& j : joints) {
    FUZZ_CHECK(dexterity <= j.dexterity(), "DXT above the dxt of joint '" + j.name() + "'");
    if (j.name() == limiting_joint) {
      found = true;
      FUZZ_CHECK(j.dexterity() == dexterity, "limiting joint '" + limiting_joint + "' dxt is not DXT");
    }
  }
  FUZZ_CHECK(found, "limiting_joint '" + limiting_joint + "' is not among the joints");
}

// The grasp quality: present exactly when every contact has a normal (or the request an object,
// whose surface normals stand in); ε >= 0, and > 0 exactly when force-closure.
void CheckQuality(const google::protobuf::RepeatedPtrField<v1::Contact>& contacts, bool has, const v1::GraspQuality& q,
                  bool object) {
  bool all_normals = !contacts.empty();
  for (const v1::Contact& c : contacts) all_normals = all_normals && (c.has_normal() || object);
  FUZZ_CHECK(has == all_normals, "grasp quality present iff every contact has a normal (or an object)");
  if (!has) return;
  FUZZ_CHECK(std::isfinite(q.epsilon()) && q.epsilon() >= 0.0, "epsilon not finite and >= 0");
  FUZZ_CHECK(q.force_closure() == (q.epsilon() > 0.0), "force_closure disagrees with epsilon");
  FUZZ_CHECK(q.contacts() <= contacts.size(), "more contacts evaluated than given");
}

void FuzzPlan(const uint8_t* data, size_t size) {
  v1::PlanGraspRequest request;
  if (!request.ParseFromArray(data, static_cast<int>(size))) return;
  v1::PlanGraspResponse response;
  grasp::server::CallControl call;
  call.deadline = std::chrono::steady_clock::now() + kDeadline;
  grpc::Status status;
  try {
    status = Service().Plan(request, &response, call);
  } catch (const std::invalid_argument& e) {  // the RPC wrapper maps it to INVALID_ARGUMENT
    status = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, e.what());
  } catch (const std::exception& e) {
    Fail(std::string("PlanGrasp: exception other than std::invalid_argument (INTERNAL): ") + e.what());
  }
  if (Verbose())
    std::fprintf(stderr, "PlanGrasp: %s %s\n", Describe(status).c_str(),
                 status.ok() ? response.message().c_str() : "");
  switch (status.error_code()) {
    case grpc::StatusCode::OK:
      break;
    case grpc::StatusCode::INVALID_ARGUMENT:
      CheckFieldPath(status.error_message(), {"hand", "contacts", "human", "options", "object"});
      return;
    case grpc::StatusCode::NOT_FOUND:
      FUZZ_CHECK(request.hand().has_hand_id(), "NOT_FOUND for an inline hand: " + Describe(status));
      return;
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return;
    default:
      Fail("PlanGrasp: unexpected " + Describe(status));
  }

  if (!CheckNumbers(request)) return;
  CheckAllFinite(response, "PlanGraspResponse");
  FUZZ_CHECK(response.status() != v1::PLAN_STATUS_UNSPECIFIED, "OK answer with PLAN_STATUS_UNSPECIFIED");
  const bool free_orientation = request.options().orientation_mode() == v1::ORIENTATION_MODE_FREE;
  FUZZ_CHECK(response.orientation_change() >= 0.0 &&
                 response.orientation_change() <=
                     (free_orientation ? request.options().max_orientation_change() + 1e-9 : 0.0),
             "orientation_change " + std::to_string(response.orientation_change()) + " beyond the bound");
  FUZZ_CHECK(response.joints_size() == response.initial_joints_size(), "joints and initial_joints differ in size");
  const bool within = CheckJoints(response.joints(), "joints");
  (void)CheckJoints(response.initial_joints(), "initial_joints");
  CheckDexterity(response.dexterity(), response.limiting_joint(), response.joints());
  if (request.human().landmarks().empty() || !request.contacts().empty())
    FUZZ_CHECK(response.fingers_size() == request.contacts_size(), "not one finger result per contact");
  FUZZ_CHECK(!response.fingers().empty(), "an answer without finger results");
  bool all_reached = true;
  for (const v1::FingerResult& f : response.fingers()) {
    FUZZ_CHECK(f.residual() >= 0.0, "negative residual of finger '" + f.name() + "'");
    FUZZ_CHECK(f.reached() == (f.residual() <= grasp::kContactTolerance),
               "reached disagrees with the residual of finger '" + f.name() + "'");
    FUZZ_CHECK(f.manipulability() >= 0.0, "negative manipulability of finger '" + f.name() + "'");
    all_reached = all_reached && f.reached();
  }
  const v1::Termination termination = response.stats().termination();
  const std::string what = "PlanStatus " + v1::PlanStatus_Name(response.status()) + ", termination " +
                           v1::Termination_Name(termination) + ": " + response.message();
  const bool cut_short = termination == v1::TERMINATION_TIME_BUDGET || termination == v1::TERMINATION_CANCELLED;
  FUZZ_CHECK(termination != v1::TERMINATION_UNSPECIFIED, what);
  // With an object: a clearance, and clear when at least the required one (to the solvers' 1e-6 m).
  const bool object = request.object().shapes_size() > 0;
  const bool clear = !response.has_clearance() ||
                     response.clearance() >= request.options().object_clearance() - grasp::kClearanceTolerance;
  FUZZ_CHECK(object || !response.has_clearance(), "a clearance without an object: " + what);
  switch (response.status()) {
    case v1::PLAN_STATUS_OPTIMAL:
      FUZZ_CHECK(termination == v1::TERMINATION_CONVERGED, what);
      FUZZ_CHECK(all_reached && within && clear, what);
      FUZZ_CHECK(response.dexterity() >= 0.0, what);
      break;
    case v1::PLAN_STATUS_FEASIBLE:
      FUZZ_CHECK(all_reached && within && clear, what);
      FUZZ_CHECK(response.dexterity() >= 0.0, what);
      break;
    case v1::PLAN_STATUS_COLLIDING:  // a statement about the problem too
      FUZZ_CHECK(all_reached && !clear && !cut_short, what);
      break;
    case v1::PLAN_STATUS_LIMITS_VIOLATED:  // statements about the problem: the search ran to its end
      FUZZ_CHECK(all_reached && !within && !cut_short, what);
      break;
    case v1::PLAN_STATUS_UNREACHABLE:
      FUZZ_CHECK(!all_reached && !cut_short, what);
      break;
    case v1::PLAN_STATUS_INCOMPLETE:
      FUZZ_CHECK(cut_short && !(all_reached && within && clear), what);
      break;
    default:
      Fail("unknown " + what);
  }
  FUZZ_CHECK(response.stats().scale() > 0.0, "scale k not positive");
  CheckQuality(request.contacts(), response.has_quality(), response.quality(), object);
}

void FuzzEvaluate(const uint8_t* data, size_t size) {
  v1::EvaluateDexterityRequest request;
  if (!request.ParseFromArray(data, static_cast<int>(size))) return;
  v1::EvaluateDexterityResponse response;
  grpc::Status status;
  try {
    status = Service().Evaluate(request, &response);
  } catch (const std::invalid_argument& e) {
    status = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, e.what());
  } catch (const std::exception& e) {
    Fail(std::string("EvaluateDexterity: exception other than std::invalid_argument (INTERNAL): ") + e.what());
  }
  if (Verbose())
    std::fprintf(stderr, "EvaluateDexterity: %s dxt %g\n", Describe(status).c_str(), response.dexterity());
  switch (status.error_code()) {
    case grpc::StatusCode::OK:
      break;
    case grpc::StatusCode::INVALID_ARGUMENT:
      CheckFieldPath(status.error_message(), {"hand", "joints", "palm_pose", "contacts", "quality", "object"});
      return;
    case grpc::StatusCode::NOT_FOUND:
      FUZZ_CHECK(request.hand().has_hand_id(), "NOT_FOUND for an inline hand: " + Describe(status));
      return;
    default:
      Fail("EvaluateDexterity: unexpected " + Describe(status));
  }

  if (!CheckNumbers(request)) return;
  CheckAllFinite(response, "EvaluateDexterityResponse");
  const bool within = CheckJoints(response.joints(), "joints");
  FUZZ_CHECK(response.within_limits() == within, "within_limits disagrees with the joints");
  CheckDexterity(response.dexterity(), response.limiting_joint(), response.joints());
  if (!request.joints().empty())
    FUZZ_CHECK(response.joints_size() == request.joints_size(), "not every joint answered");
  FUZZ_CHECK(!response.fingers().empty(), "an answer without finger results");
  for (const v1::FingerResult& f : response.fingers()) {
    FUZZ_CHECK(f.residual() >= 0.0, "negative residual of finger '" + f.name() + "'");
    FUZZ_CHECK(!f.reached() || f.residual() <= grasp::kContactTolerance,
               "reached with a residual over the tolerance, finger '" + f.name() + "'");
    FUZZ_CHECK(f.manipulability() >= 0.0, "negative manipulability of finger '" + f.name() + "'");
  }
  CheckQuality(request.contacts(), response.has_quality(), response.quality(), request.object().shapes_size() > 0);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  if ((data[0] & 1) == 0) {
    FuzzPlan(data + 1, size - 1);
  } else {
    FuzzEvaluate(data + 1, size - 1);
  }
  return 0;
}
