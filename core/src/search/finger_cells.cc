#include "search/finger_cells.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace grasp::search {
namespace {

// The deepest a cell may be: 2^-40 of a variable's range is far below any encoder.
constexpr int kMaxDepth = 40;
// Rounding of the dexterity bound: ulps of the few operations behind it.
constexpr double kDexterityRounding = 1e-12;

}  // namespace

FingerCells::FingerCells(const HandModel& model, int finger, int max_cells)
    : model_(model), finger_(finger), max_cells_(max_cells), fk_(model), theta_(model.MidRangeVariables()) {
  const Finger& f = model.fingers()[finger];
  vars_ = f.variables;
  if (static_cast<int>(vars_.size()) > kMaxFingerVariables)
    throw std::invalid_argument("finger '" + f.name + "' has more than 8 variables: no certified bound");
  const auto& joints = model.joints();
  theta_ = model.JointPositions(model.MidRangeVariables());
  const int n = static_cast<int>(vars_.size());
  auto index_of = [&](int v) {
    return static_cast<int>(std::find(vars_.begin(), vars_.end(), v) - vars_.begin());
  };
  for (int c : f.chain) var_of_chain_.push_back(index_of(joints[c].variable));
  for (int i = 0; i < model.num_joints(); ++i)
    if (std::find(vars_.begin(), vars_.end(), joints[i].variable) != vars_.end()) {
      dxt_joints_.push_back(i);
      dxt_var_.push_back(index_of(joints[i].variable));
    }

  // arm[c]: an upper bound on |p_T − o_c| over every posture — the links after joint c, the tip
  // offset and the travel of every prismatic joint from c on.
  const int m = static_cast<int>(f.chain.size());
  std::vector<double> arm(m, 0.0);
  for (int c = 0; c < m; ++c) {
    double a = f.p_ET.norm();
    for (int k = c + 1; k < m; ++k) a += joints[f.chain[k]].X_AJ.translation().norm();
    for (int k = c; k < m; ++k) {
      const Joint& j = joints[f.chain[k]];
      if (j.type == JointType::kPrismatic) a += std::max(std::abs(j.lower), std::abs(j.upper));
    }
    arm[c] = a * (1.0 + 1e-12);
  }
  // |∂p/∂θ_c| ≤ arm[c] (revolute) or 1 (prismatic); |∂²p/∂θ_c∂θ_d| for c ≤ d: 0 when c is
  // prismatic, 1 when d is, else arm[d] (kinematics.cc, FingertipSecondDerivative).
  auto first = [&](int c) { return joints[f.chain[c]].type == JointType::kRevolute ? arm[c] : 1.0; };
  auto second = [&](int c, int d) {
    if (c > d) std::swap(c, d);
    if (joints[f.chain[c]].type == JointType::kPrismatic) return 0.0;
    return joints[f.chain[d]].type == JointType::kPrismatic ? 1.0 : arm[d];
  };
  lip_ = Eigen::VectorXd::Zero(n);
  hess_ = Eigen::MatrixXd::Zero(n, n);
  for (int c = 0; c < m; ++c) {
    const double mc = std::abs(joints[f.chain[c]].multiplier);
    lip_[var_of_chain_[c]] += mc * first(c);
    for (int d = 0; d < m; ++d)
      hess_(var_of_chain_[c], var_of_chain_[d]) += mc * std::abs(joints[f.chain[d]].multiplier) * second(c, d);
  }
  scale_ = lip_.cwiseMax(1e-6);

  Eigen::VectorXd lo, hi;
  model.VariableBounds(lo, hi);
  Cell root;
  root.lo.resize(n);
  root.hi.resize(n);
  for (int u = 0; u < n; ++u) {
    // Widened by a few ulps: VariableBounds divides, so a joint at its limit maps within them.
    const double pad = 1e-12 * std::max(1.0, std::max(std::abs(lo[vars_[u]]), std::abs(hi[vars_[u]])));
    root.lo[u] = lo[vars_[u]] - pad;
    root.hi[u] = hi[vars_[u]] + pad;
  }
  Evaluate(root);
  cells_.reserve(std::min(max_cells_, 4096));
  cells_.push_back(root);
}

void FingerCells::Evaluate(Cell& c) const {
  const Finger& f = model_.fingers()[finger_];
  const auto& joints = model_.joints();
  const int n = num_variables();
  const CellVector qc = 0.5 * (c.lo + c.hi);
  const CellVector h = 0.5 * (c.hi - c.lo);
  for (int k = 0; k < static_cast<int>(f.chain.size()); ++k) {
    const Joint& j = joints[f.chain[k]];
    theta_[f.chain[k]] = j.multiplier * qc[var_of_chain_[k]] + j.offset;
  }
  ComputeFingerKinematics(model_, finger_, theta_, fk_);
  c.p_L = fk_.p_LT;
  c.J_L = CellJacobian::Zero(3, n);
  for (int k = 0; k < fk_.size; ++k) c.J_L.col(var_of_chain_[k]) += joints[f.chain[k]].multiplier * fk_.J_LT.col(k);
  double r2 = 0.0, r1 = 0.0;
  for (int u = 0; u < n; ++u) {
    r1 += lip_[u] * h[u];
    for (int v = 0; v < n; ++v) r2 += hess_(u, v) * h[u] * h[v];
  }
  c.r1 = r1 * (1.0 + 1e-12);
  c.r2 = 0.5 * r2 * (1.0 + 1e-12);
  c.dxt_ub = DexterityUpper(c.lo, c.hi);
}

double FingerCells::DexterityUpper(const CellVector& lo, const CellVector& hi) const {
  const auto& joints = model_.joints();
  double ub = std::numeric_limits<double>::infinity();
  for (size_t k = 0; k < dxt_joints_.size(); ++k) {
    const Joint& j = joints[dxt_joints_[k]];
    const int u = dxt_var_[k];
    double a = j.multiplier * lo[u] + j.offset, b = j.multiplier * hi[u] + j.offset;
    if (a > b) std::swap(a, b);
    const double mid = j.mid();
    const double dist = mid < a ? a - mid : (mid > b ? mid - b : 0.0);
    ub = std::min(ub, 1.0 - dist / j.half_range() + kDexterityRounding);
  }
  return ub;
}

Cell FingerCells::MakeCell(const CellVector& lo, const CellVector& hi) const {
  Cell c;
  c.lo = lo;
  c.hi = hi;
  Evaluate(c);
  return c;
}

namespace {

// The square subsystem of the cell's Jacobian J_L (3 × n) that Contract solves for: rows `rows`,
// solved-for columns `cols` (m of each, m = min(n, 3)), the largest |det| there relative to the
// columns' norms. False when even that is below 1e-9 (singular at the cell's centre).
bool BestSquareSubsystem(const Cell& c, int n, int m, int rows[3], int cols[3]) {
  double best = 0.0;
  int rsel[3] = {0, 1, 2};
  const int row_sets = m == 3 ? 1 : (m == 2 ? 3 : 3);
  for (int rs = 0; rs < row_sets; ++rs) {
    if (m == 2) {
      const int pairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
      rsel[0] = pairs[rs][0];
      rsel[1] = pairs[rs][1];
    } else if (m == 1) {
      rsel[0] = rs;
    }
    // Every m-subset of the n columns.
    int idx[3] = {0, 1, 2};
    while (true) {
      Eigen::Matrix3d A = Eigen::Matrix3d::Identity();
      double scale = 1.0;
      for (int a = 0; a < m; ++a) {
        for (int b = 0; b < m; ++b) A(a, b) = c.J_L(rsel[a], idx[b]);
        scale *= std::max(1e-300, c.J_L.col(idx[a]).norm());
      }
      const double det = std::abs(A.determinant()) / scale;
      if (det > best) {
        best = det;
        for (int a = 0; a < m; ++a) {
          rows[a] = rsel[a];
          cols[a] = idx[a];
        }
      }
      int k = m - 1;
      while (k >= 0 && idx[k] == n - m + k) --k;
      if (k < 0) break;
      ++idx[k];
      for (int l = k + 1; l < m; ++l) idx[l] = idx[l - 1] + 1;
    }
  }
  return best >= 1e-9;
}

}  // namespace

bool FingerCells::Contract(const Cell& c, const Eigen::Vector3d& y_c, const Eigen::Vector3d& y_r, CellVector& lo,
                           CellVector& hi, bool& unique) const {
  const int n = num_variables();
  lo = c.lo;
  hi = c.hi;
  unique = false;
  const int m = std::min(n, 3);
  int rows[3] = {0, 1, 2}, cols[3] = {0, 1, 2};
  if (!BestSquareSubsystem(c, n, m, rows, cols)) return true;  // singular at the centre: no contraction
  Eigen::Matrix3d A = Eigen::Matrix3d::Identity();
  for (int a = 0; a < m; ++a)
    for (int b = 0; b < m; ++b) A(a, b) = c.J_L(rows[a], cols[b]);
  Eigen::Matrix3d C = A.inverse();
  for (int a = m; a < 3; ++a) C.row(a).setZero();
  bool solved[kMaxFingerVariables] = {false};
  for (int a = 0; a < m; ++a) solved[cols[a]] = true;
  const CellVector qc = 0.5 * (c.lo + c.hi);
  const Eigen::Vector3d resid = c.p_L - y_c;
  const double margin = 1e-12 * (c.p_L.norm() + y_c.norm()) + 1e-15;
  for (int pass = 0; pass < 3; ++pass) {
    CellVector d(n), e(n);
    for (int u = 0; u < n; ++u) d[u] = std::max(qc[u] - lo[u], hi[u] - qc[u]);
    for (int v = 0; v < n; ++v) {
      double ev = 0.0;
      for (int u = 0; u < n; ++u) ev += hess_(u, v) * d[u];
      e[v] = ev;
    }
    bool inside = true;
    for (int a = 0; a < m; ++a) {
      const int s = cols[a];
      double centre = qc[s];
      double rad = 0.0, c1 = 0.0;
      for (int r = 0; r < m; ++r) {
        centre -= C(a, r) * resid[rows[r]];
        rad += std::abs(C(a, r)) * (y_r[rows[r]] + margin);
        c1 += std::abs(C(a, r));
      }
      for (int v = 0; v < n; ++v) {
        double cj = 0.0;  // (C · J_{rows, v}(q_c))_a
        for (int r = 0; r < m; ++r) cj += C(a, r) * c.J_L(rows[r], v);
        const double linear = solved[v] ? std::abs((v == s ? 1.0 : 0.0) - cj) : std::abs(cj);
        rad += (linear + c1 * e[v]) * d[v];
      }
      rad = rad * (1.0 + 1e-10) + 1e-15 * (1.0 + std::abs(centre));
      const double klo = centre - rad, khi = centre + rad;
      if (klo > hi[s] || khi < lo[s]) return false;
      inside = inside && klo > lo[s] && khi < hi[s];
      lo[s] = std::max(lo[s], klo);
      hi[s] = std::min(hi[s], khi);
    }
    if (pass == 0) unique = inside;
  }
  return true;
}

bool FingerCells::CanSplit(int i) const {
  return cells_[i].child >= 0 || (cells_[i].depth < kMaxDepth && size() + 2 <= max_cells_);
}

int FingerCells::Children(int i) {
  if (cells_[i].child >= 0) return cells_[i].child;
  const Cell parent = cells_[i];
  int u = 0;
  double widest = -1.0;
  for (int k = 0; k < num_variables(); ++k) {
    const double w = (parent.hi[k] - parent.lo[k]) * scale_[k];
    if (w > widest) {
      widest = w;
      u = k;
    }
  }
  const double mid = 0.5 * (parent.lo[u] + parent.hi[u]);
  Cell a = parent, b = parent;
  a.hi[u] = mid;
  b.lo[u] = mid;
  for (Cell* c : {&a, &b}) {
    c->child = -1;
    c->depth = static_cast<std::int16_t>(parent.depth + 1);
    c->split = -1;
    Evaluate(*c);
    // A child's dexterity range lies within its parent's.
    c->dxt_ub = std::min(c->dxt_ub, parent.dxt_ub);
  }
  const int first = size();
  cells_.push_back(a);
  cells_.push_back(b);
  cells_[i].child = first;
  cells_[i].split = static_cast<std::int16_t>(u);
  return first;
}

Eigen::Vector3d FingerCells::WorldRadius(int i, const Eigen::Matrix3d& R) const {
  const Cell& c = cells_[i];
  const CellVector h = 0.5 * (c.hi - c.lo);
  const Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, kMaxFingerVariables> RJ = R * c.J_L;
  Eigen::Vector3d r;
  const double margin = kEnclosureMargin + 1e-12 * c.p_L.norm();
  for (int a = 0; a < 3; ++a) {
    double lin = 0.0;
    for (int u = 0; u < num_variables(); ++u) lin += std::abs(RJ(a, u)) * h[u];
    r[a] = std::min(lin * (1.0 + 1e-12) + c.r2, c.r1) + margin;
  }
  return r;
}

void FingerCells::CentreInto(int i, Eigen::VectorXd& q) const {
  const Cell& c = cells_[i];
  for (int u = 0; u < num_variables(); ++u) q[vars_[u]] = 0.5 * (c.lo[u] + c.hi[u]);
}

}  // namespace grasp::search
