#pragma once

// The immutable kinematic description of a multi-fingered hand.
//
// Frames (monogram notation): L is the palm link, the frame every finger hangs from; J_i is the frame
// of movable joint i at θ_i = 0, expressed in the child frame of its parent joint (or in L); F is
// the paper's palm frame (origin at the centre of the finger roots), expressed in L by X_LF.
//
// Joint angles θ (one per movable joint, radians or metres) are driven by hand variables q (one per
// independent joint): θ_i = multiplier_i · q[variable_i] + offset_i. An independent joint has
// multiplier 1 and offset 0; a coupled joint (URDF <mimic> or a manifest coupling) follows its
// source's variable. Every joint, coupled or not, counts in the dexterity DXT with its own limits.
//
// A HandModel is built once (HandModel::Create validates the spec) and shared read-only by every
// request: `std::shared_ptr<const HandModel>`. Per-call scratch space lives in Workspace types
// (kinematics.h), never in the model.

#include <Eigen/Geometry>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace grasp {

enum class JointType { kRevolute, kPrismatic };

/// One movable joint of a finger chain.
struct Joint {
  std::string name;
  JointType type = JointType::kRevolute;
  /// Index of the parent movable joint in HandModel::joints(), or -1 if the parent is the palm link.
  int parent = -1;
  /// X_AJ: the joint frame at θ = 0 in frame A, the child frame of the parent joint (or L).
  /// Fixed URDF joints between two movable joints are folded into it.
  Eigen::Isometry3d X_AJ = Eigen::Isometry3d::Identity();
  /// Unit joint axis, expressed in J (revolute: rotation axis; prismatic: translation direction).
  Eigen::Vector3d axis_J = Eigen::Vector3d::UnitZ();
  double lower = 0.0;       ///< lower limit (rad or m), finite, lower < upper
  double upper = 0.0;       ///< upper limit (rad or m)
  int variable = -1;        ///< index into q of the variable that drives this joint
  double multiplier = 1.0;  ///< θ = multiplier · q[variable] + offset
  double offset = 0.0;
  /// The hand's rest posture for this joint: where the start IK begins (within the limits;
  /// ignored on a coupled joint, which follows its source). Mid-range when not given.
  std::optional<double> rest;

  [[nodiscard]] double mid() const { return 0.5 * (upper + lower); }
  [[nodiscard]] double half_range() const { return 0.5 * (upper - lower); }
  [[nodiscard]] bool independent() const { return multiplier == 1.0 && offset == 0.0; }
};

/// The link radius of a finger whose description states none (m): a 16 mm wide finger, the size
/// of a human adult's (and of most of the robot fingers in tests/hands).
inline constexpr double kDefaultLinkRadius = 0.008;

/// A finger: the chain of movable joints from the palm link to its last joint, and the fingertip.
struct Finger {
  std::string name;
  /// Joint indices (into HandModel::joints()) in chain order, palm first; at least one.
  std::vector<int> chain;
  /// Variable indices (into q) that move this fingertip, ascending, without repeats.
  std::vector<int> variables;
  /// p_ET: the fingertip point in the child frame E of the last joint of the chain (metres).
  Eigen::Vector3d p_ET = Eigen::Vector3d::Zero();
  /// Radius of the capsules standing for the finger's links in collision checks (collision.h), m.
  double link_radius = kDefaultLinkRadius;
};

/// What a collision body is: a URDF <collision> primitive, or a capsule (the finger's link capsule
/// standing in for a mesh whose file is not available).
enum class BodyShape { kSphere, kBox, kCylinder, kCapsule };

/// A rigid collision body of the hand, on the frame of the movable joint whose child link carries
/// it (J_i moved by θ_i: the URDF child link frame of joint i), or on the palm link L.
struct CollisionBody {
  std::string link;  ///< the URDF link it belongs to
  int joint = -1;    ///< index into HandModel::joints(), or -1: the palm link L
  /// X_JB: the body's frame in the joint's child frame (or L); the URDF <origin>, fixed joints
  /// folded in. Cylinders and capsules lie along the body's z, centred on its origin.
  Eigen::Isometry3d X_JB = Eigen::Isometry3d::Identity();
  BodyShape shape = BodyShape::kSphere;
  double radius = 0.0;                             ///< sphere, cylinder, capsule (m)
  double length = 0.0;                             ///< cylinder, capsule: along z (m; a capsule's may be 0)
  Eigen::Vector3d size = Eigen::Vector3d::Zero();  ///< box: full edge lengths (m)
  /// A capsule standing in for a mesh that could not be read (HandModel::warnings says which).
  bool stand_in = false;
};

/// The largest collision body edge, radius or length a hand may have (m), and the most bodies.
inline constexpr double kMaxBodySize = 2.0;
inline constexpr int kMaxCollisionBodies = 1024;

/// Whether a body's sizes are usable: each finite, > 0 and at most kMaxBodySize (a capsule's
/// length may be 0). The loader skips a URDF primitive without them; HandModel::Create refuses one.
[[nodiscard]] bool BodySizesUsable(const CollisionBody& body);

/// A coupling θ_joint = multiplier · θ_source + offset (a URDF <mimic> or a manifest entry).
struct JointCoupling {
  std::string joint;
  std::string source_joint;
  double multiplier = 1.0;
  double offset = 0.0;
};

/// What HandModel::Create needs. Joints are listed parents first; couplings name joints by name.
struct HandModelSpec {
  std::string id;
  std::string palm_link;
  /// Joints with `variable`, `multiplier`, `offset` left at their defaults: Create fills them in.
  std::vector<Joint> joints;
  /// Fingers with `chain` holding only the last joint's index; Create fills in the chain and variables.
  std::vector<Finger> fingers;
  std::vector<JointCoupling> couplings;
  /// X_LF: the paper's palm frame in the palm link frame.
  Eigen::Isometry3d X_LF = Eigen::Isometry3d::Identity();
  /// The hand's collision bodies (none: the fingers' link capsules only, collision.h).
  std::vector<CollisionBody> bodies;
  /// What the builder of the spec could not honour (a mesh not available, a malformed
  /// <collision>), each a sentence for the operator.
  std::vector<std::string> warnings;
};

class HandModel {
 public:
  /// Validates `spec` and builds the model. Throws std::invalid_argument naming the offending
  /// joint, finger or coupling (non-finite numbers, empty or duplicate names, lower ≥ upper,
  /// zero axis, unknown or cyclic couplings, a finger with no joint).
  [[nodiscard]] static std::shared_ptr<const HandModel> Create(HandModelSpec spec);

  [[nodiscard]] const std::string& id() const { return id_; }
  [[nodiscard]] const std::string& palm_link() const { return palm_link_; }
  [[nodiscard]] const std::vector<Joint>& joints() const { return joints_; }
  [[nodiscard]] const std::vector<Finger>& fingers() const { return fingers_; }
  [[nodiscard]] int num_joints() const { return static_cast<int>(joints_.size()); }
  [[nodiscard]] int num_variables() const { return static_cast<int>(variable_joint_.size()); }
  /// The independent joint that owns variable v (its θ equals q[v]).
  [[nodiscard]] int variable_joint(int v) const { return variable_joint_[v]; }
  /// X_LF: the paper's palm frame F in the palm link frame L.
  [[nodiscard]] const Eigen::Isometry3d& X_LF() const { return X_LF_; }
  /// L_R: mean over fingers of the straight finger length, the polyline from the finger's first
  /// joint through its joint origins to the fingertip (at θ = 0), metres. Used for k_L = L_R / L_H;
  /// 0 for a hand of prismatic joints only, whose scale k must then be given.
  [[nodiscard]] double straight_finger_length() const { return straight_finger_length_; }
  /// A length scale for numerics (perturbations, normalised residuals): the longest reach of any
  /// finger, its straight length plus the full travel of its prismatic joints; positive (m).
  [[nodiscard]] double characteristic_length() const { return characteristic_length_; }
  /// The most movable joints of any finger (sizes per-call workspaces).
  [[nodiscard]] int max_chain_length() const { return max_chain_length_; }
  /// The collision bodies, palm first, then by joint (HandModelSpec::bodies).
  [[nodiscard]] const std::vector<CollisionBody>& bodies() const { return bodies_; }
  /// HandModelSpec::warnings.
  [[nodiscard]] const std::vector<std::string>& warnings() const { return warnings_; }

  /// Index of the finger or joint with that name, or -1.
  [[nodiscard]] int FindFinger(const std::string& name) const;
  [[nodiscard]] int FindJoint(const std::string& name) const;

  /// θ (size num_joints) from q (size num_variables).
  void JointPositions(const Eigen::VectorXd& q, Eigen::VectorXd& theta) const;
  [[nodiscard]] Eigen::VectorXd JointPositions(const Eigen::VectorXd& q) const;
  /// q at which every independent joint sits at the middle of its range.
  [[nodiscard]] Eigen::VectorXd MidRangeVariables() const;
  /// q of the hand's rest posture: each independent joint's `rest`, or its mid-range. The IK that
  /// puts the fingertips on the contacts at the mapped palm (the initial posture) starts here for
  /// the contacting fingers (IkSeed in inverse_kinematics.h).
  [[nodiscard]] Eigen::VectorXd RestVariables() const;
  /// Lower and upper bounds on q implied by every joint driven by each variable (intersection).
  /// A variable whose coupled joints cannot all be within limits gets lower > upper.
  void VariableBounds(Eigen::VectorXd& lower, Eigen::VectorXd& upper) const;

 private:
  HandModel() = default;

  std::string id_;
  std::string palm_link_;
  std::vector<Joint> joints_;
  std::vector<Finger> fingers_;
  std::vector<int> variable_joint_;
  Eigen::Isometry3d X_LF_ = Eigen::Isometry3d::Identity();
  double straight_finger_length_ = 0.0;
  double characteristic_length_ = 0.0;
  int max_chain_length_ = 0;
  std::vector<CollisionBody> bodies_;
  std::vector<std::string> warnings_;
};

using HandModelPtr = std::shared_ptr<const HandModel>;

}  // namespace grasp
