#pragma once

// Dexterity as Li, Zhang and Guo (2003) define it, and the classical per-finger measures.
//
// Def. 1: θ_m = (θ_max + θ_min)/2, Δθ_max = (θ_max − θ_min)/2, dxt = 1 − |θ − θ_m| / Δθ_max:
// 1 at mid-range, 0 at a limit, negative outside (the formula is applied as written).
// Def. 2: DXT = min over every joint of the hand (coupled joints included) of dxt.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "grasp/hand_model.h"

namespace grasp {

/// dxt of one joint value against its limits (Def. 1). Precondition: lower < upper.
[[nodiscard]] double JointDexterity(double theta, double lower, double upper);

/// Classical measures of one finger's position Jacobian with respect to the variables that move
/// it (J = ∂p_LT/∂q_f, 3 × n_f).
struct FingerMeasures {
  /// Yoshikawa: the product of J's min(3, n_f) singular values, i.e. sqrt(det(J Jᵀ)) for n_f ≥ 3
  /// and sqrt(det(Jᵀ J)) for n_f < 3.
  double manipulability = 0.0;
  /// σ_min / σ_max over those singular values (0 at a singularity, 1 isotropic).
  double inverse_condition_number = 0.0;
};

struct DexterityReport {
  Eigen::VectorXd joint_dexterity;      ///< dxt per joint (size num_joints)
  double dexterity = 0.0;               ///< DXT = min of joint_dexterity
  int limiting_joint = -1;              ///< lowest-index joint whose dxt equals DXT
  bool within_limits = false;           ///< every joint in [lower, upper]
  std::vector<FingerMeasures> fingers;  ///< per finger, in model order
};

/// Evaluates every joint and finger at joint angles θ (size num_joints).
/// Throws std::invalid_argument if θ has the wrong size or a non-finite entry.
[[nodiscard]] DexterityReport EvaluateDexterity(const HandModel& model, const Eigen::VectorXd& theta);

/// dxt of every joint at θ (size num_joints).
[[nodiscard]] Eigen::VectorXd JointDexterities(const HandModel& model, const Eigen::VectorXd& theta);

/// Every joint within [lower, upper] at θ.
[[nodiscard]] bool WithinLimits(const HandModel& model, const Eigen::VectorXd& theta);

/// DXT and its limiting joint only (no allocation): returns DXT, writes the joint index.
[[nodiscard]] double HandDexterity(const HandModel& model, const Eigen::VectorXd& theta,
                                   int* limiting_joint = nullptr);

}  // namespace grasp
