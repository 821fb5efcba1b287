#pragma once

// The hand's collision geometry: every finger link as a capsule around its centre line, the
// segment between consecutive joint origins of the finger's chain and, for the last link, from the
// last joint origin to the fingertip point, with the finger's link_radius (hand_model.h).
// Consecutive joint origins that coincide (a two-axis knuckle) make no capsule.
//
// A contacting finger's fingertip touches the object at its contact, so the tip end of its distal
// capsule is exempt: the part of the centre line within kTipExemptRadii · link_radius of the
// fingertip. (Exempting only one radius would admit a distal link only exactly along the surface
// normal: the centre-line point one radius from the contact would have to be one radius from a
// surface the contact lies on. Two radii admit a distal link up to about 60° from the normal on a
// flat surface.)
//
// Clearance of a capsule to the object: the signed distance of its centre line to the object
// minus its radius (negative: the capsule penetrates by that much).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <limits>
#include <vector>

#include "grasp/hand_model.h"
#include "grasp/kinematics.h"
#include "grasp/object.h"

namespace grasp {

inline constexpr double kTipExemptRadii = 2.0;

/// One link capsule: the centre line from chain position `from` to `to` of `finger` (a chain
/// position k < chain size is joint chain[k]'s origin; the chain size is the fingertip).
struct LinkCapsule {
  int finger = 0;
  int from = 0;
  int to = 0;
  double radius = 0.0;
  double length = 0.0;  ///< of the centre line (rigid: it does not depend on the posture)
  [[nodiscard]] bool distal(const HandModel& model) const;
};

/// Every link capsule of the hand, finger by finger, palm to tip.
[[nodiscard]] std::vector<LinkCapsule> LinkCapsules(const HandModel& model);

/// Chain point k of a finger from its kinematics: joint origin k, or the fingertip for k = size.
[[nodiscard]] inline Eigen::Vector3d ChainPoint(const FingerKinematics& fk, int k) {
  return k < fk.size ? Eigen::Vector3d(fk.p_LO.col(k)) : fk.p_LT;
}

/// The fraction of the capsule's centre line, at its `to` end, that is exempt: a contacting
/// finger's distal capsule loses kTipExemptRadii · radius (all of it when shorter), others none.
/// The checked centre line is from a to a + (1 − fraction)·(b − a).
[[nodiscard]] double ExemptFraction(const HandModel& model, const LinkCapsule& capsule, bool contacting);

/// A capsule's centre line in world at one posture: from a to b, checked from a to checked_b
/// (b when nothing is exempt).
struct CentreLine {
  Eigen::Vector3d a, b, checked_b;
};

/// The centre line from a to b (world) with the tip-end fraction `exempt` (ExemptFraction) left out.
[[nodiscard]] CentreLine CheckedCentreLine(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double exempt);

/// One capsule against every shape of the object at one posture.
struct CapsuleApproach {
  CentreLine line;
  double exempt = 0.0;
  int shape = -1;  ///< the first shape of least clearance, -1 when none is checked
  double clearance = std::numeric_limits<double>::infinity();  ///< to it: distance − radius (m)
  /// The checked centre-line point nearest that shape (line.a when none is checked).
  Eigen::Vector3d nearest = Eigen::Vector3d::Zero();
};

/// The capsule–shape pass: every capsule of `capsules` (LinkCapsules order) at palm pose X_WL and
/// joints theta (size num_joints); `contacting` (size num_fingers) says whose tip end is exempt.
[[nodiscard]] std::vector<CapsuleApproach> CapsuleApproaches(const HandModel& model,
                                                             const std::vector<LinkCapsule>& capsules,
                                                             const Eigen::Isometry3d& X_WL,
                                                             const Eigen::VectorXd& theta, const GraspObject& object,
                                                             const std::vector<bool>& contacting);

/// The least clearance of one finger's capsules to the object, where it is and to which shape.
struct FingerClearance {
  double clearance = std::numeric_limits<double>::infinity();  ///< m; +∞ without an object
  int capsule = -1;                                             ///< index into LinkCapsules
  int body = -1;  ///< index into HandModel::bodies() when a collision body has it (capsule −1)
  int shape = -1;
  /// The centre-line point nearest the object (a body's: the body's point nearest it).
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();
};

/// Per joint of the model: whether it carries a contacting finger's distal link (the last joint of
/// its chain), whose capsule stands in for its collision bodies when the bodies are checked
/// (FingerClearances with bodies; grasp_problem.h: ObjectConstraint::bodies).
[[nodiscard]] std::vector<bool> TouchingDistalJoints(const HandModel& model,
                                                     const std::vector<bool>& contacting);

/// Per finger of the model (model order), at palm pose X_WL and joints theta (size num_joints);
/// `contacting` (size num_fingers) says whose tip end is exempt.
///
/// With `bodies` and a hand that has collision bodies, the hand's bodies instead (body_distance.h),
/// as the planning problem's rows have them (grasp_problem.h: ObjectConstraint::bodies): a finger's
/// entry is the least over the bodies of the joints of its chain, but a contacting finger's distal
/// link, whose capsule (its tip end exempt) stands in for its bodies; and there is one entry more,
/// after the fingers': the palm's, the bodies no finger's chain moves (+∞ when there are none).
[[nodiscard]] std::vector<FingerClearance> FingerClearances(
    const HandModel& model, const Eigen::Isometry3d& X_WL, const Eigen::VectorXd& theta,
    const GraspObject& object, const std::vector<bool>& contacting, bool bodies = false);

/// The checked centre line of every capsule in world (a, b after the exemption), for pictures.
struct WorldCapsule {
  int finger = 0;
  Eigen::Vector3d a, b;             ///< the whole centre line
  Eigen::Vector3d checked_b;        ///< where the checked part ends (b when nothing is exempt)
  double radius = 0.0;
  double clearance = std::numeric_limits<double>::infinity();
  /// The checked centre-line point nearest the object (a when nothing is checked).
  Eigen::Vector3d nearest = Eigen::Vector3d::Zero();
};
[[nodiscard]] std::vector<WorldCapsule> WorldCapsules(const HandModel& model, const Eigen::Isometry3d& X_WL,
                                                      const Eigen::VectorXd& theta, const GraspObject& object,
                                                      const std::vector<bool>& contacting);

}  // namespace grasp
