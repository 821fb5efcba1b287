#pragma once

// The epigraph NLP (private to the core): maximise t ≤ dxt_i for every joint i, the smooth form of
// max min_i dxt_i, with the palm orientation fixed or free:
//
//   x = [p_WL (3) | v (3), u (1): free orientation only | q_a (active variables) | t],  minimise −t
//   contact rows (3 per target):   p_WL + R(v) · p_LT(q) − p_WC = 0
//   angle row (free orientation):  (vᵀv + u²) / sin²(b/2) − 1 = 0
//   dexterity rows (2 per joint):  t + (θ_i − θ_m,i)/Δθ_i ≤ 1,  t − (θ_i − θ_m,i)/Δθ_i ≤ 1
//   step rows (2 per active variable, only with a step bound b about q_ref, for streams):
//                                  ±(q_v − q_ref,v)/b ≤ 1
//   object rows (with an object: 1 per link capsule and shape, collision.h, or per collision body
//   and shape, ObjectConstraint::bodies), each with a slack σ_r in x (after q_a, before t):
//                                  (d_r(x) − radius_r − clearance)/ℓ − σ_r = 0,  1 − σ_r ≤ 1
//   approach row (free orientation, PlanOptions::approach), with a slack σ_a after the object ones:
//                                  dᵀ R(v) b_L − cos α − σ_a = 0,  1 − σ_a ≤ 1
//   (d the cone's unit direction, b_L the palm's approach axis in L, α the cone's half-angle)
//   region rows (PlanOptions::palm_region, 2 per axis):  ±(p_WL,a − c_a)/h_a ≤ 1
//   (c the box's centre, h its half-size)
//   where d_r is the signed distance of capsule r's checked centre line to shape r (a body's row:
//   d_r − radius_r is the body's distance to the shape, body_distance.h) and ℓ the hand's
//   characteristic length. The slack keeps every inequality row linear (the distance is not);
//   d_r's gradient is exact (object.h: the envelope theorem), its second derivatives central
//   differences of that gradient.
//
// R(v) = R_ref · Q(v): R_ref is the given orientation (the human palm's, through the palm frame),
// Q(v) the rotation whose unit quaternion is (w, v), w = √(1 − vᵀv) > 0 — a minimal parametrisation
// about R_ref, smooth for |v| < 1, with angle(Q) = 2·asin|v|. So angle(Q) ≤ b ⟺ |v| ≤ sin(b/2),
// written as an equality with the slack u so that every inequality row stays linear (the dense
// interior-point method relies on it). With the orientation fixed, v and u are absent and R = R_ref.
//
// Active variables are those that move a targeted finger; the others stay fixed (their joints
// are evaluated in DXT afterwards). Joint limits are not bounds: DXT < 0 outside them, so
// maximising t drives every joint inside when it can, and an infeasible start can recover.

#include <Eigen/Core>
#include <array>
#include <optional>
#include <utility>
#include <vector>

#include "grasp/body_distance.h"
#include "grasp/collision.h"
#include "grasp/inverse_kinematics.h"
#include "grasp/kinematics.h"
#include "grasp/object.h"
#include "grasp/palm_constraints.h"
#include "solver_common.h"

namespace grasp {

/// R_ref · Q(v) (|v| ≤ 1).
[[nodiscard]] Eigen::Matrix3d RotationFromParameter(const Eigen::Matrix3d& R_ref, const Eigen::Vector3d& v);
/// The v with R = R_ref · Q(v), w ≥ 0 (the shorter way from R_ref).
[[nodiscard]] Eigen::Vector3d RotationParameter(const Eigen::Matrix3d& R_ref, const Eigen::Matrix3d& R);
/// v scaled back onto the bound angle(Q(v)) ≤ bound (|v| ≤ sin(bound/2)) when beyond it.
[[nodiscard]] Eigen::Vector3d ClampRotationParameter(const Eigen::Vector3d& v, double bound);

/// What keeps the links outside the object: the object (non-empty), the least clearance every
/// capsule must keep (m) and which fingers touch it at their tip (model order, collision.h).
/// With `bodies` and a hand that has collision bodies (hand_model.h), each body and shape makes the
/// row instead of the capsules (body_distance.h), but for the distal link of a finger that touches
/// the object: its capsule's row, whose tip end is exempt, stands in for that link's bodies.
struct ObjectConstraint {
  const GraspObject* object = nullptr;
  double clearance = 0.0;
  std::vector<bool> contacting;
  bool bodies = false;
};

/// Where the palm may be (PlanOptions::palm_region, PlanOptions::approach), in the problem's terms.
struct PalmConstraint {
  std::optional<PalmRegion> region;
  bool approach = false;
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();  ///< world, unit
  Eigen::Vector3d axis_L = Eigen::Vector3d::UnitZ();     ///< the approach axis in L, unit
  double cos_max_angle = -1.0;
};

/// What a GraspProblem constrains beyond the contacts and the limits; each part off by default.
/// The pointed-to objects must outlive the problem.
struct GraspProblemOptions {
  /// With step > 0, every active variable stays within `step` of *q_ref (size num_variables).
  const Eigen::VectorXd* q_ref = nullptr;
  double step = 0.0;
  /// > 0 (rad, at most kMaxOrientationChange: Q(v) is singular at π): the orientation is free
  /// within that angle of R_ref.
  double orientation_bound = 0.0;
  const ObjectConstraint* object = nullptr;  ///< the links kept out of an object
  const PalmConstraint* palm = nullptr;      ///< the palm region and approach cone
};

class GraspProblem {
 public:
  /// The palm at R_ref (the reference of a free orientation), the fingers of `targets` on their
  /// contacts, every other variable at q_fixed (size num_variables); `options` adds the rest.
  GraspProblem(const HandModel& model, const Eigen::Matrix3d& R_ref, const std::vector<FingerTarget>& targets,
               const Eigen::VectorXd& q_fixed, const GraspProblemOptions& options = {});

  [[nodiscard]] bool free_orientation() const { return orientation_bound_ > 0.0; }
  [[nodiscard]] int num_x() const { return sigma0_ + num_object_rows() + num_approach_rows() + 1; }
  /// Equality rows first: 3 per target, the angle row of a free orientation, the object rows, the
  /// approach row.
  [[nodiscard]] int num_equalities() const { return num_equalities_; }
  [[nodiscard]] int num_g() const { return num_g_; }
  /// 1 with an approach cone and a free orientation (a fixed one cannot turn into it), else 0.
  [[nodiscard]] int num_approach_rows() const { return approach_ ? 1 : 0; }
  [[nodiscard]] int num_region_rows() const { return region_ ? 6 : 0; }
  /// One per link capsule and object shape (0 without an object).
  [[nodiscard]] int num_object_rows() const { return static_cast<int>(object_rows_.size()); }
  [[nodiscard]] int num_step_rows() const { return step_ > 0.0 ? 2 * static_cast<int>(active_.size()) : 0; }
  [[nodiscard]] int num_targets() const { return static_cast<int>(targets_.size()); }
  [[nodiscard]] int nnz_jacobian() const { return static_cast<int>(jac_rows_.size()); }
  [[nodiscard]] int nnz_hessian() const { return static_cast<int>(hess_rows_.size()); }
  [[nodiscard]] const HandModel& model() const { return model_; }
  [[nodiscard]] const Eigen::Matrix3d& R_ref() const { return R_ref_; }
  [[nodiscard]] const std::vector<FingerTarget>& targets() const { return targets_; }
  /// The palm orientation at rotation parameter v: R_ref · Q(v) (R_ref when fixed).
  [[nodiscard]] Eigen::Matrix3d Orientation(const Eigen::Vector3d& v) const;
  /// v scaled back onto the bound |v| ≤ sin(b/2) when beyond it (0 when the orientation is fixed).
  [[nodiscard]] Eigen::Vector3d WithinBound(const Eigen::Vector3d& v) const;

  /// A start's rotation parameter outside the bound is scaled back onto it; each object slack is
  /// the start's scaled clearance margin, at least kStartSlack (so a penetrating start begins
  /// off its object rows, strictly inside their slack bounds); likewise the approach slack; a palm
  /// position outside the region is moved inside it (kStartInside of the half-size from the centre).
  void Pack(const PalmPoint& point, double* x);
  /// q gets every variable (fixed ones from q_fixed); rotation is 0 when the orientation is fixed.
  void Unpack(const double* x, PalmPoint& point) const;

  void ConstraintBounds(double* g_l, double* g_u, double infinity) const;
  void Constraints(const double* x, double* g);
  void JacobianStructure(int* rows, int* cols) const;
  void JacobianValues(const double* x, double* values);
  void HessianStructure(int* rows, int* cols) const;  ///< lower triangle
  /// Hessian of the Lagrangian σ·f + λᵀg (f is linear, so σ drops out).
  void HessianValues(const double* x, const double* lambda, double* values);

 private:
  // The rows of g come in families (the table at the top), each with its own structure, values
  // and Hessian terms in grasp_problem.cc. Layout() gives each family its equality rows, its
  // inequality rows and (with its structure) its Jacobian entries, once.
  enum Family { kContacts, kAngle, kDexterity, kStep, kObject, kApproach, kRegion, kNumFamilies };
  struct Span {
    int first = 0;
    int count = 0;
  };
  struct Block {
    Span equalities, inequalities, entries;
  };
  using Entries = std::vector<std::pair<int, int>>;  // (row, x slot) in the order of the values
  struct RowCount {
    int equalities = 0;
    int inequalities = 0;
  };
  [[nodiscard]] RowCount RowsOf(Family f) const;
  void Layout();
  void AssignVariables();
  void BuildObjectRows(const ObjectConstraint& object);
  void BuildJacobianStructure();
  void BuildHessianStructure();
  void Update(const double* x);  // θ, fingertip kinematics and the orientation at x
  int approach_slot() const { return sigma0_ + num_object_rows(); }

  // Each family: its Jacobian entries (appended), its rows of g, its entries' values (from the
  // family's first entry; returns how many it wrote) and its terms of the Lagrangian's Hessian.
  void ContactStructure(Entries& e) const;
  void ContactValues(const double* x, double* g) const;
  int ContactJacobian(double* values) const;
  void ContactHessian(const double* lambda, double* values);
  void AngleStructure(Entries& e) const;
  void AngleValues(const double* x, double* g) const;
  int AngleJacobian(const double* x, double* values) const;
  void AngleHessian(const double* lambda, double* values) const;
  void DexterityStructure(Entries& e) const;
  void DexterityValues(const double* x, double* g) const;
  int DexterityJacobian(double* values) const;
  void StepStructure(Entries& e) const;
  void StepValues(const double* x, double* g) const;
  int StepJacobian(double* values) const;
  void ObjectStructure(Entries& e) const;
  void ObjectValues(const double* x, double* g);
  int ObjectJacobian(const double* x, double* values);
  void ObjectHessian(const double* x, const double* lambda, double* values);
  void ApproachStructure(Entries& e) const;
  void ApproachValues(const double* x, double* g) const;
  int ApproachJacobian(double* values) const;
  void ApproachHessian(const double* lambda, double* values) const;
  void RegionStructure(Entries& e) const;
  void RegionValues(const double* x, double* g) const;
  int RegionJacobian(double* values) const;

  /// dᵀ R(v) b_L − cos α (after Update).
  [[nodiscard]] double ApproachMargin() const;
  /// Every object row's closest approach at x (after Update); only `rows` when given.
  void EvaluateObject(const double* x, const std::vector<int>* rows = nullptr);
  /// ∂(chain point k of finger f)/∂θ_chain[c] (after Update).
  [[nodiscard]] Eigen::Vector3d ChainPointDerivative(int f, int k, int c) const;
  /// ∂d_r/∂x over slots [0, sigma0_) into `out` (scaled by 1/ℓ, times `weight`, added).
  void AddObjectGradient(int r, double weight, Eigen::Ref<Eigen::VectorXd> out) const;

  struct ObjectRow {
    int capsule = -1;  // into capsules_, or -1: a body's row
    int body = -1;     // into model_.bodies()
    int shape = 0;
    double exempt = 0.0;  // the tip end's exempt fraction
    std::vector<int> slots;  // the x slots of the active variables that move it, in Jacobian order
    SegmentApproach hit;     // at the last EvaluateObject (a capsule's row)
    BodyApproach body_hit;   // at the last EvaluateObject (a body's row)
    Eigen::Vector3d p_L = Eigen::Vector3d::Zero();  // body_hit.p_body in L
  };
  /// The margin d_r − radius_r − clearance of object row r (m, after EvaluateObject).
  [[nodiscard]] double ObjectMargin(int r) const;
  /// Adds n · ∂p_body/∂x (n in world) of a body's row: p_body held on the body, moved by the palm
  /// pose and by the joint that carries the body and its ancestors.
  void AddBodyGradient(const ObjectRow& row, const Eigen::Vector3d& n, Eigen::Ref<Eigen::VectorXd> out) const;

  const HandModel& model_;
  Eigen::Matrix3d R_ref_;
  double orientation_bound_ = 0.0;
  double max_v_ = 0.0;           // sin(b/2)
  int q0_ = 3;                   // x index of the first active variable
  Eigen::Matrix3d R_;            // R(v) at the last x
  Eigen::Vector3d v_ = Eigen::Vector3d::Zero();
  double w_ = 1.0;
  std::vector<FingerTarget> targets_;
  std::vector<int> active_;      // hand variable of each x slot q0_..
  std::vector<int> x_of_var_;    // x index of each hand variable, or -1
  std::vector<int> dex_joints_;  // joints driven by active variables
  Eigen::VectorXd q_;            // every variable
  Eigen::VectorXd theta_;
  Eigen::VectorXd theta_fk_;        // θ each finger's kinematics was last computed at (NaN: never)
  std::vector<char> finger_moved_;  // per finger, in the last Update
  std::vector<FingerKinematics> fk_;
  std::vector<Eigen::Matrix3Xd> J_q_;  // per target, ∂p_LT/∂q (kinematics.h: AddVariableJacobian)
  Eigen::MatrixXd H_chain_;
  std::array<Block, kNumFamilies> blocks_;
  int num_equalities_ = 0;
  int num_g_ = 0;
  std::vector<int> jac_rows_, jac_cols_;
  std::vector<int> hess_rows_, hess_cols_;
  Eigen::MatrixXi hess_index_;  // (row ≥ col) → position in values, or -1
  Eigen::VectorXd x_last_;       // the point θ, fk_ and R_ were computed at (slots 3 .. t)
  Eigen::VectorXd q_ref_;        // step rows: the reference posture
  int sigma0_ = 3;               // x index of the first object slack
  const GraspObject* object_ = nullptr;
  double clearance_ = 0.0;
  double inv_length_ = 1.0;      // 1/ℓ
  std::vector<LinkCapsule> capsules_;
  std::vector<ObjectRow> object_rows_;
  std::vector<FingerKinematics> fk_all_;  // every finger's, with an object
  bool body_rows_ = false;                // some object row is a body's
  std::vector<Eigen::Isometry3d> X_LJ_;   // every joint's child frame (kinematics.h), with body rows
  Eigen::VectorXd grad_plus_, grad_minus_, x_shift_;
  std::vector<std::vector<int>> rows_of_slot_;  // the object rows that depend on x slot j < sigma0_
  Eigen::MatrixXd fd_hessian_;
  double step_ = 0.0;
  bool have_x_ = false;
  bool approach_ = false;
  Eigen::Vector3d approach_direction_ = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d approach_axis_L_ = Eigen::Vector3d::UnitZ();
  double approach_cos_ = -1.0;
  bool region_ = false;
  Eigen::Vector3d region_centre_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d region_inverse_half_ = Eigen::Vector3d::Ones();
};

}  // namespace grasp
