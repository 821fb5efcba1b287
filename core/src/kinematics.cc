#include "grasp/kinematics.h"

namespace grasp {

FingerKinematics::FingerKinematics(const HandModel& model) : FingerKinematics(model.max_chain_length()) {}

FingerKinematics::FingerKinematics(int max_chain_length)
    : p_LT(Eigen::Vector3d::Zero()),
      J_LT(3, max_chain_length),
      p_LO(3, max_chain_length),
      w_L(3, max_chain_length) {}

void ComputeFingerKinematics(const HandModel& model, int finger, const Eigen::VectorXd& theta,
                             FingerKinematics& out) {
  const Finger& f = model.fingers()[finger];
  const auto& joints = model.joints();
  const int n = static_cast<int>(f.chain.size());
  out.size = n;
  Eigen::Isometry3d X_LE = Eigen::Isometry3d::Identity();
  for (int c = 0; c < n; ++c) {
    const Joint& j = joints[f.chain[c]];
    X_LE = X_LE * j.X_AJ;  // joint frame at zero motion
    out.p_LO.col(c) = X_LE.translation();
    out.w_L.col(c) = X_LE.linear() * j.axis_J;
    const double q = theta[f.chain[c]];
    if (j.type == JointType::kRevolute) {
      X_LE.linear() = X_LE.linear() * Eigen::AngleAxisd(q, j.axis_J).toRotationMatrix();
    } else {
      X_LE.translation() += out.w_L.col(c) * q;
    }
  }
  out.p_LT = X_LE * f.p_ET;
  for (int c = 0; c < n; ++c) {
    if (joints[f.chain[c]].type == JointType::kRevolute) {
      out.J_LT.col(c) = out.w_L.col(c).cross(out.p_LT - out.p_LO.col(c));
    } else {
      out.J_LT.col(c) = out.w_L.col(c);
    }
  }
}

void JointFrames(const HandModel& model, const Eigen::VectorXd& theta, std::vector<Eigen::Isometry3d>& X_LJ) {
  const auto& joints = model.joints();
  X_LJ.resize(joints.size());
  for (size_t i = 0; i < joints.size(); ++i) {  // parents first (HandModelSpec)
    const Joint& j = joints[i];
    Eigen::Isometry3d X = j.parent < 0 ? j.X_AJ : X_LJ[j.parent] * j.X_AJ;
    if (j.type == JointType::kRevolute)
      X.linear() = X.linear() * Eigen::AngleAxisd(theta[i], j.axis_J).toRotationMatrix();
    else
      X.translation() += X.linear() * j.axis_J * theta[i];
    X_LJ[i] = X;
  }
}

Eigen::Isometry3d BodyPose(const Eigen::Isometry3d& X_WL, const std::vector<Eigen::Isometry3d>& X_LJ,
                           const CollisionBody& body) {
  return body.joint < 0 ? X_WL * body.X_JB : X_WL * X_LJ[body.joint] * body.X_JB;
}

Eigen::Vector3d FingertipPosition(const HandModel& model, int finger, const Eigen::VectorXd& theta) {
  FingerKinematics fk(model);
  ComputeFingerKinematics(model, finger, theta, fk);
  return fk.p_LT;
}

// For c ≤ d (c nearer the palm): a revolute joint c turns everything after it, so
//   revolute d:  ∂/∂θ_c [w_d × (p − o_d)] = w_c × (w_d × (p − o_d))   (Jacobi identity)
//   prismatic d: ∂/∂θ_c [w_d] = w_c × w_d
// A prismatic joint c translates p and o_d alike and turns nothing, so its row is zero.
Eigen::Vector3d FingertipSecondDerivative(const FingerKinematics& fk, const HandModel& model, int finger,
                                          int c, int d) {
  if (c > d) std::swap(c, d);
  const auto& chain = model.fingers()[finger].chain;
  const auto& joints = model.joints();
  if (joints[chain[c]].type == JointType::kPrismatic) return Eigen::Vector3d::Zero();
  return fk.w_L.col(c).cross(fk.J_LT.col(d));
}

void ContractedFingertipHessian(const FingerKinematics& fk, const HandModel& model, int finger,
                                const Eigen::Vector3d& lambda_L, Eigen::Ref<Eigen::MatrixXd> H) {
  const auto& chain = model.fingers()[finger].chain;
  const auto& joints = model.joints();
  for (int c = 0; c < fk.size; ++c) {
    const bool revolute = joints[chain[c]].type == JointType::kRevolute;
    // λ · (w_c × J_d) = J_d · (λ × w_c)
    const Eigen::Vector3d lw = lambda_L.cross(fk.w_L.col(c));
    for (int d = c; d < fk.size; ++d) {
      const double h = revolute ? fk.J_LT.col(d).dot(lw) : 0.0;
      H(c, d) = h;
      H(d, c) = h;
    }
  }
}

void AddVariableJacobian(const HandModel& model, int finger, const FingerKinematics& fk,
                         Eigen::Ref<Eigen::Matrix3Xd> J) {
  const auto& chain = model.fingers()[finger].chain;
  for (int c = 0; c < fk.size; ++c) {
    const Joint& j = model.joints()[chain[c]];
    J.col(j.variable) += j.multiplier * fk.J_LT.col(c);
  }
}

Eigen::Matrix3Xd VariableJacobian(const HandModel& model, int finger, const FingerKinematics& fk) {
  Eigen::Matrix3Xd J = Eigen::Matrix3Xd::Zero(3, model.num_variables());
  AddVariableJacobian(model, finger, fk, J);
  return J;
}

}  // namespace grasp
