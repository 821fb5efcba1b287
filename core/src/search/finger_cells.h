#pragma once

// One finger's joint space cut into cells, each with a rigorous enclosure of where the fingertip
// can be over the cell and the exact range of the dexterity its joints can have there: the
// per-finger half of the certified bound (certified_search.h).
//
// A cell is a box of the finger's hand variables q_f (HandModel::Finger::variables) within
// HandModel::VariableBounds. Over it:
//   - dexterity: every joint the finger's variables drive (coupled joints anywhere in the hand
//     included) has θ_i = m_i·q_v + o_i in an interval; its largest dxt there is exact,
//     1 − dist(mid_i, interval)/half_range_i, and the cell's bound is the least of them;
//   - the fingertip p_LT(q) lies within a Taylor enclosure around the cell's centre q_c:
//       p_LT(q) − p_LT(q_c) − J(q_c)·(q − q_c)  has norm ≤ ½ Σ_uv M_uv h_u h_v     (second order)
//       |p_LT(q) − p_LT(q_c)| ≤ Σ_u L_u h_u                                          (first order)
//     with h the cell's half widths, L_u a bound on |∂p/∂q_u| and M_uv on |∂²p/∂q_u∂q_v| over the
//     whole joint space, taken from the chain's link lengths (kinematics.cc's derivative formulas:
//     a revolute joint's column is w × (p − o) with |p − o| at most the links after it).
// Floating point: every radius is widened by kEnclosureMargin plus a relative part, far above the
// rounding of the few dozen operations that give p_LT(q_c) and J(q_c).
//
// Cells are split in two along their widest variable (scaled by its reach) on demand and kept:
// one FingerCells serves every palm box of one request. Not thread-safe; one per request.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "grasp/hand_model.h"
#include "grasp/kinematics.h"

namespace grasp::search {

/// The widening of every fingertip enclosure (m): the contact tolerance (a posture whose tip is
/// within kContactTolerance of its contact counts as on it) plus 1e-9 m for rounding.
inline constexpr double kEnclosureMargin = 1e-6 + 1e-9;
/// The most variables a finger may have for the certified search (the real hands have ≤ 5).
inline constexpr int kMaxFingerVariables = 8;

using CellVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxFingerVariables, 1>;
using CellJacobian = Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, kMaxFingerVariables>;

struct Cell {
  CellVector lo, hi;     ///< the box of the finger's variables
  Eigen::Vector3d p_L;   ///< fingertip at the centre, palm link frame
  CellJacobian J_L;      ///< ∂p_LT/∂q_f at the centre (3 × n_f)
  double r2 = 0.0;       ///< second-order remainder bound (m)
  double r1 = 0.0;       ///< first-order (Lipschitz) radius (m)
  double dxt_ub = 0.0;   ///< the largest DXT of the finger's joints over the cell (exact, rounded up)
  std::int32_t child = -1;  ///< index of the first of its two children, -1 while a leaf
  std::int16_t depth = 0;
  std::int16_t split = -1;  ///< the variable split
};

class FingerCells {
 public:
  /// The cells of finger `finger` of `model`; the root is the whole variable box. Throws
  /// std::invalid_argument when the finger has more than kMaxFingerVariables variables.
  FingerCells(const HandModel& model, int finger, int max_cells);

  [[nodiscard]] int finger() const { return finger_; }
  [[nodiscard]] int num_variables() const { return static_cast<int>(vars_.size()); }
  /// The finger's variables (indices into q), ascending.
  [[nodiscard]] const std::vector<int>& variables() const { return vars_; }
  [[nodiscard]] const Cell& cell(int i) const { return cells_[i]; }
  [[nodiscard]] int size() const { return static_cast<int>(cells_.size()); }
  /// Whether another split is allowed (the cell budget, the depth limit).
  [[nodiscard]] bool CanSplit(int i) const;
  /// The index of cell i's first child (the second is one after), splitting it first if needed.
  /// Precondition: CanSplit(i) or already split.
  int Children(int i);
  /// The largest distance from the palm link origin any fingertip of cell i can have (m).
  [[nodiscard]] double Reach(int i) const { return cells_[i].p_L.norm() + cells_[i].r1 + kEnclosureMargin; }
  /// Radius per world axis of the enclosure of cell i turned by R (world from L), margin included.
  [[nodiscard]] Eigen::Vector3d WorldRadius(int i, const Eigen::Matrix3d& R) const;
  /// The cell's centre as a full q (entries of other variables from `q`).
  void CentreInto(int i, Eigen::VectorXd& q) const;
  /// The largest DXT the finger's joints can have over the box [lo, hi] of its variables (exact,
  /// rounded up): per joint, 1 − dist(mid, θ interval)/half_range, the least over the joints.
  [[nodiscard]] double DexterityUpper(const CellVector& lo, const CellVector& hi) const;

  /// Interval Newton (Krawczyk) on cell i for fingertip targets y in the box y_c ± y_r (palm link
  /// frame): every q of the cell with p_LT(q) = y for some such y lies in the returned box
  /// [lo, hi] ⊆ cell. A square subsystem (the best-conditioned min(n, 3) rows and columns of J at
  /// the centre) is solved for; the finger's other variables stay intervals. Returns false when
  /// no such q exists in the cell (proven); `unique` is set when the Krawczyk image lies inside
  /// the cell (the solution set is enclosed tightly: no need to split further).
  bool Contract(const Cell& cell, const Eigen::Vector3d& y_c, const Eigen::Vector3d& y_r, CellVector& lo,
                CellVector& hi, bool& unique) const;
  /// A cell of the box [lo, hi] (not kept): its centre's fingertip, Jacobian and radii.
  [[nodiscard]] Cell MakeCell(const CellVector& lo, const CellVector& hi) const;

 private:
  void Evaluate(Cell& c) const;

  const HandModel& model_;
  int finger_;
  int max_cells_;
  std::vector<int> vars_;            // finger's variables
  std::vector<int> var_of_chain_;    // chain position → index into vars_
  std::vector<int> dxt_joints_;      // every joint the finger's variables drive
  std::vector<int> dxt_var_;         // and the index into vars_ of the variable driving it
  Eigen::VectorXd lip_;              // L_u per variable of the finger
  Eigen::MatrixXd hess_;             // M_uv
  Eigen::VectorXd scale_;            // split priority per variable (its reach)
  std::vector<Cell> cells_;
  mutable FingerKinematics fk_;  // scratch
  mutable Eigen::VectorXd theta_;
};

}  // namespace grasp::search
