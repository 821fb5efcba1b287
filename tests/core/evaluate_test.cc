// EvaluateGrasp (grasp/evaluate.h): a posture given by its joints, or reached for by the fingers at
// a palm pose, evaluated — its DXT, fingertips, residuals and clearances — checked against the
// kinematics and dexterity functions it is built from, on random postures of bh3 and a generated
// hand with couplings.

#include <gtest/gtest.h>

#include <random>
#include <stdexcept>

#include "grasp/builtin_hands.h"
#include "grasp/evaluate.h"
#include "grasp/kinematics.h"
#include "grasp/validate.h"
#include "test_util.h"

namespace grasp {
namespace {

std::vector<HandModelPtr> Hands() {
  return {MakeBh3Hand(), LoadHand(testing::GeneratedHand({905, 4, 4, true}))};
}

TEST(EvaluateGrasp, JointsGivenAreEvaluatedAsTheyAre) {
  std::mt19937_64 rng(71);
  for (const HandModelPtr& model : Hands()) {
    for (int i = 0; i < 20; ++i) {
      const Eigen::VectorXd theta = model->JointPositions(testing::RandomVariables(*model, rng));
      GraspToEvaluate grasp;
      grasp.theta = theta;
      const GraspEvaluation e = EvaluateGrasp(*model, grasp);
      EXPECT_EQ(e.theta, theta);
      EXPECT_EQ(e.report.dexterity, HandDexterity(*model, theta));
      EXPECT_TRUE(e.report.within_limits);
      ASSERT_EQ(e.fingers.size(), model->fingers().size());
      for (int f = 0; f < static_cast<int>(e.fingers.size()); ++f) {
        EXPECT_EQ(e.fingers[f].name, model->fingers()[f].name);
        EXPECT_LT((e.fingers[f].p_WT - FingertipPosition(*model, f, theta)).norm(), 1e-12);  // palm frame
        EXPECT_FALSE(e.fingers[f].reached);
      }
      EXPECT_TRUE(e.clearances.empty());
    }
  }
}

TEST(EvaluateGrasp, ContactsAtAPalmPoseAreReachedByTheFingers) {
  std::mt19937_64 rng(72);
  for (const HandModelPtr& model : Hands()) {
    for (int i = 0; i < 20; ++i) {
      const testing::RandomCase c = testing::MakeRandomCase(*model, rng);
      GraspToEvaluate grasp;
      grasp.X_WL = c.X_WL;
      // Every finger but the last in contact, at the random posture's fingertips.
      for (int f = 0; f + 1 < static_cast<int>(model->fingers().size()); ++f)
        grasp.contacts.push_back({f, c.request.contacts[f].p_WC});
      const GraspEvaluation e = EvaluateGrasp(*model, grasp);
      EXPECT_EQ(e.report.dexterity, HandDexterity(*model, e.theta));
      for (size_t k = 0; k < grasp.contacts.size(); ++k) {
        const FingerOutcome& f = e.fingers[grasp.contacts[k].finger];
        EXPECT_TRUE(f.reached) << model->id() << " case " << i << " finger " << f.name << " residual " << f.residual;
        EXPECT_LE(f.residual, 1e-6);
        // The tip in world, where the posture's own forward kinematics puts it.
        const Eigen::Vector3d tip = c.X_WL * FingertipPosition(*model, grasp.contacts[k].finger, e.theta);
        EXPECT_LT((f.p_WT - tip).norm(), 1e-12);
        EXPECT_NEAR((tip - grasp.contacts[k].p_WC).norm(), f.residual, 1e-12);
      }
      EXPECT_FALSE(e.fingers.back().reached);  // no contact
    }
  }
}

TEST(EvaluateGrasp, AnObjectGivesEveryFingersClearance) {
  const HandModelPtr model = MakeBh3Hand();
  std::mt19937_64 rng(73);
  const testing::RandomCase c = testing::MakeRandomCase(*model, rng);
  GraspToEvaluate grasp;
  grasp.X_WL = c.X_WL;
  grasp.contacts.push_back({0, c.request.contacts[0].p_WC});
  GraspObject far;
  far.shapes.push_back(ObjectShape::Sphere(c.X_WL.translation() + Eigen::Vector3d(5, 0, 0), 0.1));
  grasp.object = far;
  const GraspEvaluation e = EvaluateGrasp(*model, grasp);
  ASSERT_EQ(e.clearances.size(), model->fingers().size());
  std::vector<bool> contacting(model->fingers().size(), false);
  contacting[0] = true;
  const std::vector<FingerClearance> reference = FingerClearances(*model, c.X_WL, e.theta, far, contacting);
  for (size_t f = 0; f < e.clearances.size(); ++f) {
    EXPECT_GT(e.clearances[f].clearance, 4.0);
    EXPECT_EQ(e.clearances[f].clearance, reference[f].clearance);
    EXPECT_EQ(e.fingers[f].clearance, reference[f].clearance);
  }
  // A small sphere at the contact: the contacting finger's tip end is exempt, the others' are not.
  GraspObject at_contact;
  at_contact.shapes.push_back(ObjectShape::Sphere(c.request.contacts[0].p_WC, 0.005));
  grasp.object = at_contact;
  const std::vector<FingerClearance> near = EvaluateGrasp(*model, grasp).clearances;
  const std::vector<FingerClearance> near_reference = FingerClearances(*model, c.X_WL, e.theta, at_contact, contacting);
  for (size_t f = 0; f < near.size(); ++f) EXPECT_EQ(near[f].clearance, near_reference[f].clearance) << f;
  // A sphere about the palm origin: every finger's links through it.
  GraspObject through;
  through.shapes.push_back(ObjectShape::Sphere(c.X_WL.translation(), 0.3));
  grasp.object = through;
  for (const FingerClearance& f : EvaluateGrasp(*model, grasp).clearances) EXPECT_LT(f.clearance, 0.0);
}

TEST(EvaluateGrasp, MalformedGraspsAreRefused) {
  const HandModelPtr model = MakeBh3Hand();
  GraspToEvaluate wrong_size;
  wrong_size.theta = Eigen::VectorXd::Zero(model->num_joints() + 1);
  EXPECT_THROW((void)EvaluateGrasp(*model, wrong_size), std::invalid_argument);
  GraspToEvaluate not_finite;
  not_finite.theta = Eigen::VectorXd::Zero(model->num_joints());
  not_finite.theta[0] = std::nan("");
  EXPECT_THROW((void)EvaluateGrasp(*model, not_finite), std::invalid_argument);
  GraspToEvaluate no_finger;
  no_finger.X_WL = Eigen::Isometry3d::Identity();
  no_finger.contacts.push_back({static_cast<int>(model->fingers().size()), Eigen::Vector3d::Zero()});
  EXPECT_THROW((void)EvaluateGrasp(*model, no_finger), std::invalid_argument);
  GraspToEvaluate twice;
  twice.X_WL = Eigen::Isometry3d::Identity();
  twice.contacts = {{0, Eigen::Vector3d::Zero()}, {0, Eigen::Vector3d::Zero()}};
  EXPECT_THROW((void)EvaluateGrasp(*model, twice), std::invalid_argument);
  // The object's rule is the plan's (grasp/validate.h), with the wire's field path.
  GraspToEvaluate bad_object;
  bad_object.theta = Eigen::VectorXd::Zero(model->num_joints());
  bad_object.object = GraspObject{};
  bad_object.object->shapes.push_back(ObjectShape::Sphere(Eigen::Vector3d::Zero(), 0.0));
  try {
    (void)EvaluateGrasp(*model, bad_object);
    ADD_FAILURE() << "a sphere of radius 0 accepted";
  } catch (const FieldError& e) {
    EXPECT_EQ(e.field(), "object.shapes[0].sphere.radius") << e.what();
  }
}

}  // namespace
}  // namespace grasp
