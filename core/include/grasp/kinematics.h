#pragma once

// Fingertip forward kinematics, Jacobians and second derivatives, analytic and allocation-free
// once the FingerKinematics buffers are sized (FingerKinematics(model) sizes them for any finger).
//
// Everything is in the palm link frame L: p_LT is the fingertip T of a finger in L, J_LT its
// Jacobian with respect to the finger's joint angles in chain order (column c ↔ joint chain[c]).
// World quantities follow from a palm pose X_WL: p_WT = X_WL · p_LT, J_WT = R_WL · J_LT.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

#include "grasp/hand_model.h"

namespace grasp {

/// Kinematic quantities of one finger at one configuration, all in L.
struct FingerKinematics {
  /// Buffers for any finger of `model` (sized to its longest chain).
  explicit FingerKinematics(const HandModel& model);
  explicit FingerKinematics(int max_chain_length);

  int size = 0;           ///< number of joints in the chain computed last
  Eigen::Vector3d p_LT;   ///< fingertip position in L (m)
  Eigen::Matrix3Xd J_LT;  ///< 3 × size: ∂p_LT/∂θ_chain[c] (m/rad or m/m)
  Eigen::Matrix3Xd p_LO;  ///< 3 × size: joint origins in L at this configuration (m)
  Eigen::Matrix3Xd w_L;   ///< 3 × size: unit joint axes in L at this configuration
};

/// Computes p_LT, J_LT, joint origins and axes of `finger` at joint angles `theta`
/// (size model.num_joints(); only the finger's own entries are read). No allocation.
void ComputeFingerKinematics(const HandModel& model, int finger, const Eigen::VectorXd& theta,
                             FingerKinematics& out);

/// The child frame of every joint in L at joint angles `theta` (size num_joints): J_i moved by θ_i,
/// the frame that carries joint i's collision bodies (hand_model.h). X_LJ is resized.
void JointFrames(const HandModel& model, const Eigen::VectorXd& theta, std::vector<Eigen::Isometry3d>& X_LJ);
/// A collision body's frame in world at palm pose X_WL, from JointFrames' X_LJ.
[[nodiscard]] Eigen::Isometry3d BodyPose(const Eigen::Isometry3d& X_WL,
                                         const std::vector<Eigen::Isometry3d>& X_LJ,
                                         const CollisionBody& body);

/// Fingertip position only, p_LT (m).
[[nodiscard]] Eigen::Vector3d FingertipPosition(const HandModel& model, int finger,
                                                const Eigen::VectorXd& theta);

/// ∂²p_LT/∂θ_c∂θ_d for chain positions c, d, from kinematics computed at the same configuration.
[[nodiscard]] Eigen::Vector3d FingertipSecondDerivative(const FingerKinematics& fk, const HandModel& model,
                                                        int finger, int c, int d);

/// H(c, d) = λ_L · ∂²p_LT/∂θ_c∂θ_d: the fingertip Hessian contracted with a multiplier λ_L (in L),
/// which is what a Lagrangian needs. H must be at least size × size; only the top-left
/// size × size block is written. No allocation.
void ContractedFingertipHessian(const FingerKinematics& fk, const HandModel& model, int finger,
                                const Eigen::Vector3d& lambda_L, Eigen::Ref<Eigen::MatrixXd> H);

/// The chain rule from joints to hand variables (hand_model.h: θ_i = multiplier_i · q[variable_i]
/// + offset_i): adds ∂p_LT/∂q to J (3 × num_variables, column v for variable v), that is
/// multiplier · J_LT.col(c) to the column of the variable driving chain joint c, in chain order.
/// `fk` computed for `finger`. No allocation.
void AddVariableJacobian(const HandModel& model, int finger, const FingerKinematics& fk,
                         Eigen::Ref<Eigen::Matrix3Xd> J);

/// ∂p_LT/∂q (3 × num_variables; zero in the columns of variables that do not move the finger).
[[nodiscard]] Eigen::Matrix3Xd VariableJacobian(const HandModel& model, int finger, const FingerKinematics& fk);

}  // namespace grasp
