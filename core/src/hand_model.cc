#include "grasp/hand_model.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <unordered_map>

#include "check.h"

namespace grasp {
namespace {

bool AllFinite(const Eigen::Isometry3d& X) { return X.matrix().allFinite(); }

// The largest distance (m) a joint origin, a fingertip offset, a prismatic limit or the palm frame
// may have: any real hand is far smaller, and finite but huge numbers (1e308) overflow the lengths,
// kinematics and dexterity computed from them.
constexpr double kMaxLength = 1e3;
// The largest |limit| of any joint (rad or m), so that mid-range, half range and coupled joint
// positions stay far from overflow.
constexpr double kMaxJointValue = 1e6;

bool Bounded(const Eigen::Vector3d& v) { return v.cwiseAbs().maxCoeff() <= kMaxLength; }

void ValidateJoint(const Joint& j, int index, int num_joints) {
  const std::string where = "joint '" + j.name + "'";
  GRASP_CHECK_ARG(!j.name.empty(), "joint " << index << ": expected a name, got an empty one");
  GRASP_CHECK_ARG(j.parent >= -1 && j.parent < index, where << ": expected a parent index in [-1, "
                                                            << index - 1 << "] (parents first), got "
                                                            << j.parent << " of " << num_joints);
  GRASP_CHECK_ARG(AllFinite(j.X_AJ), where << ": origin has a non-finite number");
  GRASP_CHECK_ARG(IsRotation(j.X_AJ.linear()), where << ": origin rotation is not a rotation matrix");
  GRASP_CHECK_ARG(j.axis_J.allFinite() && j.axis_J.norm() > 1e-9,
                  where << ": expected a finite non-zero axis, got (" << j.axis_J.transpose() << ")");
  GRASP_CHECK_ARG(std::isfinite(j.lower) && std::isfinite(j.upper),
                  where << ": expected finite limits, got [" << j.lower << ", " << j.upper << "]");
  GRASP_CHECK_ARG(j.lower < j.upper,
                  where << ": expected lower < upper, got [" << j.lower << ", " << j.upper << "]");
  GRASP_CHECK_ARG(!j.rest || (*j.rest >= j.lower && *j.rest <= j.upper),
                  where << ": expected a rest position within the limits, got " << j.rest.value_or(0.0));
  GRASP_CHECK_ARG(std::abs(j.lower) <= kMaxJointValue && std::abs(j.upper) <= kMaxJointValue,
                  where << ": limits beyond " << kMaxJointValue << ", got [" << j.lower << ", " << j.upper << "]");
  GRASP_CHECK_ARG(Bounded(j.X_AJ.translation()),
                  where << ": origin more than " << kMaxLength << " m away, got ("
                        << j.X_AJ.translation().transpose() << ")");
  GRASP_CHECK_ARG(j.type != JointType::kPrismatic || (std::abs(j.lower) <= kMaxLength && std::abs(j.upper) <= kMaxLength),
                  where << ": prismatic limits beyond " << kMaxLength << " m, got [" << j.lower << ", " << j.upper
                        << "]");
}

// Validates every joint, normalises its axis; returns the index of each joint name.
std::unordered_map<std::string, int> ValidateJoints(std::vector<Joint>& joints) {
  const int n = static_cast<int>(joints.size());
  std::unordered_map<std::string, int> joint_index;
  for (int i = 0; i < n; ++i) {
    Joint& j = joints[i];
    ValidateJoint(j, i, n);
    GRASP_CHECK_ARG(joint_index.emplace(j.name, i).second, "joint '" << j.name << "': duplicate name");
    j.axis_J.normalize();
  }
  return joint_index;
}

// The direct couplings θ_j = mult_j · θ_source_j + off_j (source −1: independent), at most one per joint.
struct DirectCouplings {
  std::vector<int> source;
  std::vector<double> mult, off;
};

DirectCouplings ReadCouplings(const std::vector<JointCoupling>& couplings,
                              const std::unordered_map<std::string, int>& joint_index, int n) {
  DirectCouplings d{std::vector<int>(n, -1), std::vector<double>(n, 1.0), std::vector<double>(n, 0.0)};
  for (const JointCoupling& c : couplings) {
    const std::string where = "coupling of joint '" + c.joint + "'";
    const auto jt = joint_index.find(c.joint);
    GRASP_CHECK_ARG(jt != joint_index.end(), where << ": no movable joint of that name in a finger");
    const auto st = joint_index.find(c.source_joint);
    GRASP_CHECK_ARG(st != joint_index.end(),
                    where << ": source joint '" << c.source_joint << "' is not a movable finger joint");
    GRASP_CHECK_ARG(jt->second != st->second, where << ": a joint cannot follow itself");
    GRASP_CHECK_ARG(std::isfinite(c.multiplier) && c.multiplier != 0.0,
                    where << ": expected a finite non-zero multiplier, got " << c.multiplier);
    GRASP_CHECK_ARG(std::isfinite(c.offset), where << ": expected a finite offset, got " << c.offset);
    GRASP_CHECK_ARG(d.source[jt->second] < 0, where << ": the joint is coupled twice");
    d.source[jt->second] = st->second;
    d.mult[jt->second] = c.multiplier;
    d.off[jt->second] = c.offset;
  }
  return d;
}

// Resolves chains of couplings to their independent root: sets each joint's multiplier, offset
// and variable; returns the independent joint of each variable.
std::vector<int> ResolveCouplings(std::vector<Joint>& joints, const DirectCouplings& d) {
  const int n = static_cast<int>(joints.size());
  std::vector<int> root(n, -1);
  for (int i = 0; i < n; ++i) {
    double a = 1.0, b = 0.0;
    int k = i, steps = 0;
    while (d.source[k] >= 0) {
      GRASP_CHECK_ARG(++steps <= n, "coupling of joint '" << joints[i].name << "': the couplings form a cycle");
      b = a * d.off[k] + b;  // θ_k = m_k θ_s + o_k; θ_i = a θ_k + b
      a = a * d.mult[k];
      k = d.source[k];
    }
    // The composed coupling over the source's whole range must stay finite (multipliers multiply).
    const double from = a * joints[k].lower + b, to = a * joints[k].upper + b;
    GRASP_CHECK_ARG(std::abs(from) <= kMaxJointValue && std::abs(to) <= kMaxJointValue,
                    "coupling of joint '" << joints[i].name << "': theta = " << a << " * theta('" << joints[k].name
                                          << "') + " << b << " leaves +-" << kMaxJointValue
                                          << " over the source's range");
    root[i] = k;
    joints[i].multiplier = a;
    joints[i].offset = b;
  }
  std::vector<int> variable_joint, variable_of_root(n, -1);
  for (int i = 0; i < n; ++i) {
    if (root[i] == i) {
      variable_of_root[i] = static_cast<int>(variable_joint.size());
      variable_joint.push_back(i);
    }
  }
  for (int i = 0; i < n; ++i) joints[i].variable = variable_of_root[root[i]];
  return variable_joint;
}

// Validates the fingers and fills in each chain (palm first) and its variables; returns the
// longest chain.
int BuildFingers(std::vector<Finger>& fingers, const std::vector<Joint>& joints) {
  const int n = static_cast<int>(joints.size());
  int longest = 0;
  std::unordered_map<std::string, int> finger_names;
  for (Finger& f : fingers) {
    GRASP_CHECK_ARG(!f.name.empty(), "finger: expected a name, got an empty one");
    GRASP_CHECK_ARG(finger_names.emplace(f.name, 0).second, "finger '" << f.name << "': duplicate name");
    GRASP_CHECK_ARG(f.chain.size() == 1 && f.chain[0] >= 0 && f.chain[0] < n,
                    "finger '" << f.name << "': expected the index of its last movable joint");
    GRASP_CHECK_ARG(f.p_ET.allFinite(), "finger '" << f.name << "': tip offset has a non-finite number");
    GRASP_CHECK_ARG(Bounded(f.p_ET), "finger '" << f.name << "': tip offset more than " << kMaxLength
                                                << " m away, got (" << f.p_ET.transpose() << ")");
    GRASP_CHECK_ARG(std::isfinite(f.link_radius) && f.link_radius >= 0.0 && f.link_radius <= 1.0,
                    "finger '" << f.name << "': link radius expected 0 to 1 m, got " << f.link_radius);
    std::vector<int> chain;
    for (int j = f.chain[0]; j >= 0; j = joints[j].parent) chain.push_back(j);
    std::reverse(chain.begin(), chain.end());
    f.chain = chain;
    f.variables.clear();
    for (int j : chain) f.variables.push_back(joints[j].variable);
    std::sort(f.variables.begin(), f.variables.end());
    f.variables.erase(std::unique(f.variables.begin(), f.variables.end()), f.variables.end());
    longest = std::max(longest, static_cast<int>(chain.size()));
  }
  return longest;
}

// The mean straight finger length L_R (the polyline through the joint origins to the tip at θ = 0)
// and the longest reach (straight length plus prismatic travel).
std::pair<double, double> FingerLengths(const std::vector<Finger>& fingers, const std::vector<Joint>& joints) {
  double total = 0.0, longest = 0.0;
  for (const Finger& f : fingers) {
    Eigen::Isometry3d X_LE = Eigen::Isometry3d::Identity();
    Eigen::Vector3d previous = Eigen::Vector3d::Zero();
    double length = 0.0;
    for (size_t c = 0; c < f.chain.size(); ++c) {
      X_LE = X_LE * joints[f.chain[c]].X_AJ;
      if (c > 0) length += (X_LE.translation() - previous).norm();
      previous = X_LE.translation();
    }
    length += (X_LE * f.p_ET - previous).norm();
    total += length;
    for (int j : f.chain)
      if (joints[j].type == JointType::kPrismatic) length += joints[j].upper - joints[j].lower;
    longest = std::max(longest, length);
  }
  return {total / static_cast<double>(fingers.size()), longest};
}

// Each body on an existing joint (or the palm), rigidly placed, of a finite positive size.
void ValidateBodies(const std::vector<CollisionBody>& bodies, int num_joints, const std::string& id) {
  GRASP_CHECK_ARG(bodies.size() <= static_cast<size_t>(kMaxCollisionBodies),
                  "hand '" << id << "': expected at most " << kMaxCollisionBodies << " collision bodies, got "
                           << bodies.size());
  for (const CollisionBody& b : bodies) {
    const std::string where = "hand '" + id + "': collision body of link '" + b.link + "'";
    GRASP_CHECK_ARG(b.joint >= -1 && b.joint < num_joints, where << ": no joint " << b.joint);
    GRASP_CHECK_ARG(AllFinite(b.X_JB) && IsRotation(b.X_JB.linear()) && Bounded(b.X_JB.translation()),
                    where << ": not a finite rigid placement within " << kMaxLength << " m");
    GRASP_CHECK_ARG(BodySizesUsable(b), where << ": expected sizes > 0 and at most " << kMaxBodySize << " m");
  }
}

}  // namespace

bool BodySizesUsable(const CollisionBody& body) {
  const auto usable = [](double v, bool zero_ok) {
    return std::isfinite(v) && (zero_ok ? v >= 0.0 : v > 0.0) && v <= kMaxBodySize;
  };
  switch (body.shape) {
    case BodyShape::kSphere:
      return usable(body.radius, false);
    case BodyShape::kBox:
      return usable(body.size.x(), false) && usable(body.size.y(), false) && usable(body.size.z(), false);
    case BodyShape::kCylinder:
      return usable(body.radius, false) && usable(body.length, false);
    case BodyShape::kCapsule:
      return usable(body.radius, false) && usable(body.length, true);
  }
  return false;
}

std::shared_ptr<const HandModel> HandModel::Create(HandModelSpec spec) {
  GRASP_CHECK_ARG(!spec.id.empty(), "hand: expected an id, got an empty one");
  GRASP_CHECK_ARG(!spec.palm_link.empty(), "hand '" << spec.id << "': expected a palm link name");
  GRASP_CHECK_ARG(!spec.joints.empty(), "hand '" << spec.id << "': expected movable joints, got none");
  GRASP_CHECK_ARG(!spec.fingers.empty(), "hand '" << spec.id << "': expected fingers, got none");
  GRASP_CHECK_ARG(AllFinite(spec.X_LF) && IsRotation(spec.X_LF.linear()),
                  "hand '" << spec.id << "': palm_frame is not a finite rigid transform");
  GRASP_CHECK_ARG(Bounded(spec.X_LF.translation()),
                  "hand '" << spec.id << "': palm_frame origin more than " << kMaxLength << " m away");
  const std::unordered_map<std::string, int> joint_index = ValidateJoints(spec.joints);
  ValidateBodies(spec.bodies, static_cast<int>(spec.joints.size()), spec.id);
  const DirectCouplings couplings =
      ReadCouplings(spec.couplings, joint_index, static_cast<int>(spec.joints.size()));
  auto model = std::shared_ptr<HandModel>(new HandModel());
  model->variable_joint_ = ResolveCouplings(spec.joints, couplings);
  model->max_chain_length_ = BuildFingers(spec.fingers, spec.joints);
  const auto [straight, longest] = FingerLengths(spec.fingers, spec.joints);
  model->id_ = std::move(spec.id);
  model->palm_link_ = std::move(spec.palm_link);
  model->joints_ = std::move(spec.joints);
  model->fingers_ = std::move(spec.fingers);
  model->X_LF_ = spec.X_LF;
  model->bodies_ = std::move(spec.bodies);
  std::stable_sort(model->bodies_.begin(), model->bodies_.end(),
                   [](const CollisionBody& a, const CollisionBody& b) { return a.joint < b.joint; });
  model->warnings_ = std::move(spec.warnings);
  model->straight_finger_length_ = straight;
  model->characteristic_length_ = longest;
  GRASP_CHECK_ARG(longest > 0.0, "hand '" << model->id_ << "': fingers have zero length and no travel");
  return model;
}

int HandModel::FindFinger(const std::string& name) const {
  for (size_t i = 0; i < fingers_.size(); ++i)
    if (fingers_[i].name == name) return static_cast<int>(i);
  return -1;
}

int HandModel::FindJoint(const std::string& name) const {
  for (size_t i = 0; i < joints_.size(); ++i)
    if (joints_[i].name == name) return static_cast<int>(i);
  return -1;
}

void HandModel::JointPositions(const Eigen::VectorXd& q, Eigen::VectorXd& theta) const {
  GRASP_CHECK_ARG(q.size() == num_variables(),
                  "hand '" << id_ << "': expected " << num_variables() << " variables, got " << q.size());
  theta.resize(num_joints());
  for (int i = 0; i < num_joints(); ++i) {
    const Joint& j = joints_[i];
    theta[i] = j.multiplier * q[j.variable] + j.offset;
  }
}

Eigen::VectorXd HandModel::JointPositions(const Eigen::VectorXd& q) const {
  Eigen::VectorXd theta;
  JointPositions(q, theta);
  return theta;
}

Eigen::VectorXd HandModel::MidRangeVariables() const {
  Eigen::VectorXd q(num_variables());
  for (int v = 0; v < num_variables(); ++v) q[v] = joints_[variable_joint_[v]].mid();
  return q;
}

Eigen::VectorXd HandModel::RestVariables() const {
  Eigen::VectorXd q(num_variables());
  for (int v = 0; v < num_variables(); ++v) {
    const Joint& j = joints_[variable_joint_[v]];
    q[v] = j.rest.value_or(j.mid());
  }
  return q;
}

void HandModel::VariableBounds(Eigen::VectorXd& lower, Eigen::VectorXd& upper) const {
  lower = Eigen::VectorXd::Constant(num_variables(), -std::numeric_limits<double>::infinity());
  upper = Eigen::VectorXd::Constant(num_variables(), std::numeric_limits<double>::infinity());
  for (const Joint& j : joints_) {
    double lo = (j.lower - j.offset) / j.multiplier;
    double hi = (j.upper - j.offset) / j.multiplier;
    if (lo > hi) std::swap(lo, hi);
    lower[j.variable] = std::max(lower[j.variable], lo);
    upper[j.variable] = std::min(upper[j.variable], hi);
  }
}

}  // namespace grasp
