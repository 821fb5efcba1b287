#include "grasp/evaluate.h"

#include "check.h"
#include "grasp/kinematics.h"
#include "grasp/validate.h"

namespace grasp {

GraspEvaluation EvaluateGrasp(const HandModel& model, const GraspToEvaluate& grasp) {
  if (grasp.object) ValidateObject(*grasp.object);
  const int num_fingers = static_cast<int>(model.fingers().size());
  GraspEvaluation out;
  // Per finger: the index of its contact, or -1.
  std::vector<int> contact_of_finger(num_fingers, -1);
  std::vector<double> residual;
  const Eigen::Isometry3d X_WL = grasp.X_WL.value_or(Eigen::Isometry3d::Identity());
  if (!grasp.X_WL) {
    out.theta = grasp.theta;
  } else {
    for (int i = 0; i < static_cast<int>(grasp.contacts.size()); ++i) {
      const int f = grasp.contacts[i].finger;
      GRASP_CHECK_ARG(f >= 0 && f < num_fingers, "evaluate: contact " << i << " names finger " << f
                                                                      << " of a hand with " << num_fingers);
      GRASP_CHECK_ARG(contact_of_finger[f] < 0, "evaluate: finger " << f << " has two contacts");
      contact_of_finger[f] = i;
    }
    const IkResult ik = SolveFingerIk(model, X_WL, grasp.contacts, IkSeed(model, grasp.contacts));
    residual = ik.residual;
    out.theta = model.JointPositions(ik.q);
  }

  out.report = EvaluateDexterity(model, out.theta);
  for (int f = 0; f < num_fingers; ++f) {
    FingerOutcome& finger = out.fingers.emplace_back();
    finger.name = model.fingers()[f].name;
    const Eigen::Vector3d p_LT = FingertipPosition(model, f, out.theta);
    finger.p_WT = grasp.X_WL ? Eigen::Vector3d(X_WL * p_LT) : p_LT;
    if (contact_of_finger[f] >= 0) {
      finger.residual = residual[contact_of_finger[f]];
      finger.reached = finger.residual <= kContactTolerance;
    }
  }
  if (grasp.object) {
    std::vector<bool> contacting(num_fingers, false);
    for (int f = 0; f < num_fingers; ++f) contacting[f] = contact_of_finger[f] >= 0;
    out.clearances = FingerClearances(model, X_WL, out.theta, *grasp.object, contacting);
    for (int f = 0; f < num_fingers; ++f) out.fingers[f].clearance = out.clearances[f].clearance;
  }
  return out;
}

}  // namespace grasp
