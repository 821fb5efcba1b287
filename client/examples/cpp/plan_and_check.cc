// Plans the paper's experiment on graspd's built-in hand (graspplan::client), then checks the
// answer with the core library in this process (graspplan::core): the same hand built here, its
// fingertips by forward kinematics at the answer's palm pose and joints, against the contacts.
//
// usage: plan_and_check [HOST:PORT]   (default localhost:50051); exit 0 when OPTIMAL and checked.

#include <grasp/builtin_hands.h>
#include <grasp/dexterity.h>
#include <grasp/kinematics.h>

#include <cstdio>

#include "grasp_client.h"

namespace v1 = ::graspplan::v1;

int main(int argc, char** argv) {
  const std::string target = argc > 1 ? argv[1] : "localhost:50051";
  v1::PlanGraspRequest request;
  request.mutable_hand()->set_hand_id("bh3");
  const struct {
    const char* finger;
    double x, y, z;
  } contacts[] = {{"thumb", 0.0, -0.04, 0.04}, {"middle", 0.034641016151378, 0.02, 0.04},
                  {"index", -0.034641016151378, 0.02, 0.04}};
  for (const auto& c : contacts) {
    v1::Contact* contact = request.add_contacts();
    contact->set_finger(c.finger);
    contact->mutable_position()->set_x(c.x);
    contact->mutable_position()->set_y(c.y);
    contact->mutable_position()->set_z(c.z);
  }
  v1::Pose* palm = request.mutable_human()->mutable_palm_pose();
  palm->mutable_position()->set_x(0.03958333333333334);
  palm->mutable_position()->set_y(-0.023333333333333334);
  palm->mutable_position()->set_z(-0.0067);
  palm->mutable_orientation()->set_x(0.7071067811865476);
  palm->mutable_orientation()->set_w(0.7071067811865476);
  request.mutable_options()->set_scale(1.2);

  grasp::client::GraspClient client(target);
  grasp::client::CallOptions options;
  options.timeout = std::chrono::seconds(30);
  v1::PlanGraspResponse response;
  const grpc::Status status = client.PlanGrasp(request, &response, options);
  if (!status.ok()) {
    std::fprintf(stderr, "PlanGrasp failed: %s: %s\n", grasp::client::StatusCodeName(status.error_code()),
                 status.error_message().c_str());
    return 2;
  }
  std::printf("plan: %s, DXT %.6f, %d starts, solver %s\n", v1::PlanStatus_Name(response.status()).c_str(),
              response.dexterity(), response.stats().starts(), response.stats().solver().c_str());

  // The check, in this process: the built-in hand, its joints from the answer by name.
  const grasp::HandModelPtr hand = grasp::MakeBh3Hand();
  Eigen::VectorXd theta = Eigen::VectorXd::Zero(hand->num_joints());
  for (const v1::JointState& j : response.joints()) theta[hand->FindJoint(j.name())] = j.position();
  const auto& p = response.palm_pose().position();
  const auto& q = response.palm_pose().orientation();
  Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();
  X_WL.linear() = Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z()).normalized().toRotationMatrix();
  X_WL.translation() = Eigen::Vector3d(p.x(), p.y(), p.z());
  double worst = 0.0;
  for (const auto& c : contacts) {
    const Eigen::Vector3d tip = X_WL * grasp::FingertipPosition(*hand, hand->FindFinger(c.finger), theta);
    worst = std::max(worst, (tip - Eigen::Vector3d(c.x, c.y, c.z)).norm());
  }
  const double dexterity = grasp::HandDexterity(*hand, theta);
  std::printf("check: fingertips within %.2e m of their contacts, DXT %.6f here\n", worst, dexterity);
  const bool ok = response.status() == v1::PLAN_STATUS_OPTIMAL && worst <= 1e-6 &&
                  std::abs(dexterity - response.dexterity()) <= 1e-9;
  return ok ? 0 : 1;
}
