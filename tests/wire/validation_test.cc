// The wire's side of validation: a core FieldError reaches the client as INVALID_ARGUMENT with its
// field path, and a rule of the plan (not of the proto) passes the wire to be refused by the core.

#include "validation.h"

#include <gtest/gtest.h>

#include "conversions.h"
#include "grasp/builtin_hands.h"
#include "grasp/validate.h"

namespace grasp::wire {
namespace {

TEST(ToStatus, IsInvalidArgumentStartingWithTheFieldPath) {
  const grpc::Status s = ToStatus(FieldError("contacts[0].position.x", "not finite"));
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(s.error_message(), "contacts[0].position.x: not finite");
}

TEST(ToStatus, CarriesTheCoreRefusalOfAConvertedRequest) {
  const HandModelPtr bh3 = MakeBh3Hand();
  v1::PlanGraspRequest r;
  r.mutable_hand()->set_hand_id("bh3");
  const char* fingers[] = {"thumb", "index", "middle"};
  for (int i = 0; i < 3; ++i) {
    v1::Contact* c = r.add_contacts();
    c->set_finger(fingers[i]);
    *c->mutable_position() = ToProto(Eigen::Vector3d(0.05 * i, 0.02, 0.1));
  }
  r.mutable_options()->set_max_grasps(33);  // the core's rule: the wire lets it through
  ASSERT_TRUE(ValidatePlanRequest(r, RequestLimits{}).ok());
  grpc::Status s;  // OK if the core accepts it
  try {
    ValidateRequest(*bh3, FromProto(r, *bh3));
  } catch (const FieldError& e) {
    s = ToStatus(e);
  }
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(s.error_message(), "options.max_grasps: expected 1 to 32 (unset: 1), got 33");
}

}  // namespace
}  // namespace grasp::wire
