#pragma once

// Finger inverse kinematics at a given palm pose: every listed finger to its contact point.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
#include <vector>

#include "grasp/hand_model.h"

namespace grasp {

/// A contact point for one finger, in world.
struct FingerTarget {
  int finger = -1;       ///< index into HandModel::fingers()
  Eigen::Vector3d p_WC;  ///< contact position in world (m)
};

struct IkOptions {
  int max_iterations = 200;  ///< per phase
  double tolerance = 1e-10;  ///< fingertip distance (m) that counts as reached
  /// false: the projected phase only (an answer within the limits, or none reached).
  bool unbounded_phase = true;
};

struct IkResult {
  Eigen::VectorXd q;                  ///< hand variables (size num_variables)
  std::vector<double> residual;       ///< per target: |p_WT − p_WC| (m)
  std::vector<Eigen::Vector3d> p_WT;  ///< per target: fingertip position reached, in world
  bool reached = false;               ///< every residual ≤ tolerance
  bool within_limits = false;         ///< every joint within its limits
};

/// Where the IK of the targeted fingers begins: their variables at the hand's rest posture
/// (HandModel::RestVariables), every other variable at mid-range, where a finger without a contact
/// is most dexterous.
[[nodiscard]] Eigen::VectorXd IkSeed(const HandModel& model, const std::vector<FingerTarget>& targets);

/// Solves for the variables of the targeted fingers with the palm link at X_WL, starting from
/// q_seed (size num_variables); other variables keep their seed value. First within the joint
/// limits (projected Levenberg–Marquardt); if some contact cannot be reached that way, again
/// without limits, so that a reachable contact is reported as reached (outside limits) and an
/// unreachable one with the residual distance of the closest fingertip point found.
/// Deterministic. Throws std::invalid_argument for a bad finger index or seed size.
[[nodiscard]] IkResult SolveFingerIk(const HandModel& model, const Eigen::Isometry3d& X_WL,
                                     const std::vector<FingerTarget>& targets, const Eigen::VectorXd& q_seed,
                                     const IkOptions& options = {});

/// SolveFingerIk for one set of targets solved again and again (a planner's starts, other palm
/// poses and seeds): the targets' grouping, the bounds and every buffer are made once. The same
/// answers as SolveFingerIk; one object per thread. Throws std::invalid_argument for a bad finger
/// index (constructor) or seed (Solve).
class FingerIkSolver {
 public:
  FingerIkSolver(const HandModel& model, const std::vector<FingerTarget>& targets);
  ~FingerIkSolver();
  FingerIkSolver(const FingerIkSolver&) = delete;
  FingerIkSolver& operator=(const FingerIkSolver&) = delete;

  [[nodiscard]] IkResult Solve(const Eigen::Isometry3d& X_WL, const Eigen::VectorXd& q_seed,
                               const IkOptions& options = {});

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace grasp
