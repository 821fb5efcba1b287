// The plan rules' FieldError: the field path as the wire contract names it (what a graspd client
// reads), the message without it, and what() the two joined, as every std::invalid_argument before.

#include "grasp/validate.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "grasp/builtin_hands.h"
#include "test_util.h"

namespace grasp {
namespace {

struct Case {
  std::string name;
  std::function<void(PlanRequest&)> spoil;
  std::string field;
};

TEST(Validate, AFieldErrorNamesTheFieldAsTheWireDoes) {
  const HandModelPtr bh3 = MakeBh3Hand();
  const std::vector<Case> cases = {
      {"unknown finger", [](PlanRequest& r) { r.contacts[1].finger = "ring"; }, "contacts[1].finger"},
      {"non-finite contact", [](PlanRequest& r) { r.contacts[0].p_WC.y() = NAN; }, "contacts[0].position.y"},
      {"zero normal", [](PlanRequest& r) { r.contacts[2].n_W = Eigen::Vector3d::Zero(); }, "contacts[2].normal"},
      {"far palm", [](PlanRequest& r) { r.human->X_WH.translation().z() = 1e7; }, "human.palm_pose.position.z"},
      {"scale without a human hand",
       [](PlanRequest& r) {
         r.human.reset();
         r.options.scale = 1.2;
       },
       "options.scale"},
      {"separation", [](PlanRequest& r) { r.options.min_grasp_separation_position = -1; },
       "options.min_grasp_separation.position"},
      {"region", [](PlanRequest& r) { r.options.palm_region = PalmRegion{Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 0, 1)}; },
       "options.palm_region.upper.y"},
      {"cone axis", [](PlanRequest& r) { r.options.approach = ApproachCone{Eigen::Vector3d::UnitZ(), 0.5, {NAN, 0, 1}}; },
       "options.approach.palm_axis.x"},
  };
  for (const Case& c : cases) {
    PlanRequest r = testing::PaperScenario();
    ASSERT_NO_THROW(ValidateRequest(*bh3, r));
    c.spoil(r);
    try {
      ValidateRequest(*bh3, r);
      ADD_FAILURE() << c.name << ": accepted";
    } catch (const FieldError& e) {
      EXPECT_EQ(e.field(), c.field) << c.name << ": " << e.what();
      EXPECT_EQ(std::string(e.what()), e.field() + ": " + e.message()) << c.name;
    }
    // PlanGrasp refuses it the same way, as the std::invalid_argument it has always thrown.
    EXPECT_EQ(testing::PlanError(*bh3, r).rfind(c.field + ": ", 0), 0u) << c.name;
  }
}

// A client's finger name is quoted cut and escaped (SafeText): a 100 kB name, or one with control
// bytes, stays out of the message; the hand's own names are listed.
TEST(Validate, ContactFingerNamesAreQuotedCutAndEscaped) {
  const HandModelPtr bh3 = MakeBh3Hand();
  PlanRequest r = testing::PaperScenario();
  r.contacts[0].finger = std::string(100000, 'f');
  try {
    ValidateRequest(*bh3, r);
    ADD_FAILURE() << "accepted";
  } catch (const FieldError& e) {
    EXPECT_EQ(e.field(), "contacts[0].finger");
    EXPECT_LT(e.message().size(), 300u) << e.message().substr(0, 300);
    EXPECT_NE(e.message().find("...(100000 bytes)"), std::string::npos) << e.message().substr(0, 300);
    for (const Finger& f : bh3->fingers()) EXPECT_NE(e.message().find(f.name), std::string::npos) << f.name;
  }
  r = testing::PaperScenario();
  r.contacts[1].finger = r.contacts[0].finger;
  const std::optional<FieldError> twice =
      ContactFingersError(*bh3, {r.contacts[0].finger, r.contacts[1].finger, r.contacts[2].finger});
  ASSERT_TRUE(twice.has_value());
  EXPECT_EQ(twice->field(), "contacts[1].finger");
  EXPECT_NE(twice->message().find("has two contacts"), std::string::npos) << twice->what();
  const std::optional<FieldError> escaped = ContactFingersError(*bh3, {std::string("a\nb\x01", 4)});
  ASSERT_TRUE(escaped.has_value());
  EXPECT_NE(escaped->message().find("'a\\x0ab\\x01'"), std::string::npos) << escaped->what();
}

}  // namespace
}  // namespace grasp
