#include "grasp/inverse_kinematics.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>

#include "check.h"
#include "contact_jacobian.h"
#include "levenberg_marquardt.h"

namespace grasp {
namespace {

// Levenberg–Marquardt on ½‖r(q)‖² over the variables `vars` only, optionally projecting every
// iterate onto [lo, hi]. Stops when reached, when the cost stalls (an unreachable target within
// the limits makes the projected iteration creep), or after max_iterations.
// One group of targets that share variables (IndependentGroups) and the buffers of its iteration,
// sized once.
struct Group {
  Group(const HandModel& model, const std::vector<FingerTarget>& targets, const Eigen::Isometry3d& X_WL)
      : cj(model, targets, X_WL) {
    for (int v = 0; v < model.num_variables(); ++v)
      if (cj.uses_variable(v)) vars.push_back(v);
    const auto n = static_cast<Eigen::Index>(vars.size());
    Jc.resize(cj.r.size(), n);
    A.resize(n, n);
    g.resize(n);
    trial.resize(model.num_variables());
    marquardt.emplace(n);
  }
  ContactJacobian cj;
  std::vector<int> vars;
  Eigen::MatrixXd Jc, A;
  Eigen::VectorXd g, trial;
  std::optional<MarquardtBuffers> marquardt;
};

void LevenbergMarquardt(Group& group, const Eigen::VectorXd& lo, const Eigen::VectorXd& hi, bool project,
                        const IkOptions& options, Eigen::VectorXd& q) {
  ContactJacobian& cj = group.cj;
  const std::vector<int>& vars = group.vars;
  Eigen::MatrixXd &Jc = group.Jc, &A = group.A;
  Eigen::VectorXd &g = group.g, &trial = group.trial;
  const auto n = static_cast<Eigen::Index>(vars.size());
  const auto clamp = [&](Eigen::VectorXd& v) {
    if (!project) return;
    for (int k : vars) v[k] = std::clamp(v[k], lo[k], hi[k]);
  };
  clamp(q);
  cj.Evaluate(q);
  double cost = cj.r.squaredNorm();
  MarquardtDamping damping;
  trial = q;
  int stalled = 0;
  for (int it = 0; it < options.max_iterations; ++it) {
    if (cj.MaxResidual() <= options.tolerance) return;
    for (Eigen::Index k = 0; k < n; ++k) Jc.col(k) = cj.J.col(vars[k]);
    A.noalias() = Jc.transpose() * Jc;
    g.noalias() = Jc.transpose() * cj.r;
    bool improved = false;
    const bool stepped = MarquardtStep(A, g, damping, *group.marquardt, [&](const Eigen::VectorXd& step) {
      trial = q;
      for (Eigen::Index k = 0; k < n; ++k) trial[vars[k]] -= step[k];
      clamp(trial);
      cj.Evaluate(trial);
      const double trial_cost = cj.r.squaredNorm();
      if (!(trial_cost < cost)) return false;
      double moved = 0.0;
      for (int k : vars) moved = std::max(moved, std::abs(trial[k] - q[k]));
      // Creeping along the limits: the free phase takes over from here.
      stalled = project && cost - trial_cost < 1e-2 * cost ? stalled + 1 : 0;
      q = trial;
      cost = trial_cost;
      improved = moved > 1e-15 && stalled < 3;
      return true;
    });
    if (!stepped || !improved) break;
  }
  cj.Evaluate(q);
}

// Targets that share no variable are independent problems: group them (union–find by variable).
std::vector<std::vector<FingerTarget>> IndependentGroups(const HandModel& model,
                                                         const std::vector<FingerTarget>& targets) {
  std::vector<size_t> parent(targets.size());
  for (size_t k = 0; k < parent.size(); ++k) parent[k] = k;
  const auto root = [&](size_t k) {
    while (parent[k] != k) k = parent[k] = parent[parent[k]];
    return k;
  };
  std::vector<int> owner(model.num_variables(), -1);
  for (size_t k = 0; k < targets.size(); ++k) {
    for (int v : model.fingers()[targets[k].finger].variables) {
      if (owner[v] < 0)
        owner[v] = static_cast<int>(k);
      else
        parent[root(k)] = root(static_cast<size_t>(owner[v]));
    }
  }
  std::vector<std::vector<FingerTarget>> groups;
  std::vector<int> group_of(targets.size(), -1);
  for (size_t k = 0; k < targets.size(); ++k) {
    const size_t r = root(k);
    if (group_of[r] < 0) {
      group_of[r] = static_cast<int>(groups.size());
      groups.emplace_back();
    }
    groups[group_of[r]].push_back(targets[k]);
  }
  return groups;
}

// The free iteration can wind a revolute joint by whole turns: a variable that drives only revolute
// joints with multiplier ±1 is brought to within half a turn of the middle of its range (the same
// fingertip, a better start).
std::vector<bool> PeriodicVariables(const HandModel& model) {
  std::vector<bool> periodic(model.num_variables(), true);
  for (const Joint& j : model.joints())
    if (j.type != JointType::kRevolute || std::abs(j.multiplier) != 1.0) periodic[j.variable] = false;
  return periodic;
}

void UnwindRevolutes(const std::vector<bool>& periodic, const Eigen::VectorXd& lo, const Eigen::VectorXd& hi,
                     Eigen::VectorXd& q) {
  for (Eigen::Index v = 0; v < q.size(); ++v) {
    if (!periodic[v] || !(lo[v] <= hi[v])) continue;
    const double mid = 0.5 * (lo[v] + hi[v]);
    q[v] -= 2.0 * M_PI * std::round((q[v] - mid) / (2.0 * M_PI));
  }
}

}  // namespace

Eigen::VectorXd IkSeed(const HandModel& model, const std::vector<FingerTarget>& targets) {
  Eigen::VectorXd seed = model.MidRangeVariables();
  const Eigen::VectorXd rest = model.RestVariables();
  for (const FingerTarget& t : targets) {
    GRASP_CHECK_ARG(t.finger >= 0 && t.finger < static_cast<int>(model.fingers().size()),
                    "finger index " << t.finger << " out of range");
    for (int v : model.fingers()[t.finger].variables) seed[v] = rest[v];
  }
  return seed;
}

struct FingerIkSolver::Impl {
  Impl(const HandModel& m, const std::vector<FingerTarget>& t)
      : model(m), targets(t), all(m, t, Eigen::Isometry3d::Identity()), periodic(PeriodicVariables(m)) {
    model.VariableBounds(lo, hi);
    for (const std::vector<FingerTarget>& group : IndependentGroups(model, targets))
      groups.emplace_back(model, group, Eigen::Isometry3d::Identity());
  }
  const HandModel& model;
  const std::vector<FingerTarget> targets;
  ContactJacobian all;  // checks the finger indices
  std::vector<Group> groups;
  Eigen::VectorXd lo, hi;
  const std::vector<bool> periodic;
};

FingerIkSolver::FingerIkSolver(const HandModel& model, const std::vector<FingerTarget>& targets)
    : impl_(std::make_unique<Impl>(model, targets)) {}

FingerIkSolver::~FingerIkSolver() = default;

IkResult FingerIkSolver::Solve(const Eigen::Isometry3d& X_WL, const Eigen::VectorXd& q_seed,
                               const IkOptions& options) {
  Impl& s = *impl_;
  GRASP_CHECK_ARG(q_seed.size() == s.model.num_variables(),
                  "ik seed: expected " << s.model.num_variables() << " variables, got " << q_seed.size());
  GRASP_CHECK_ARG(q_seed.allFinite(), "ik seed: not finite");
  Eigen::VectorXd q = q_seed;
  // Each group of fingers first within the limits (projected); if some contact cannot be reached
  // that way, again without limits.
  for (Group& group : s.groups) {
    group.cj.SetPalm(X_WL);
    LevenbergMarquardt(group, s.lo, s.hi, true, options, q);
    if (options.unbounded_phase && group.cj.MaxResidual() > options.tolerance)
      LevenbergMarquardt(group, s.lo, s.hi, false, options, q);
  }
  UnwindRevolutes(s.periodic, s.lo, s.hi, q);

  IkResult result;
  result.q = q;
  s.all.SetPalm(X_WL);
  s.all.Evaluate(q);
  result.reached = s.all.MaxResidual() <= options.tolerance;
  for (size_t t = 0; t < s.targets.size(); ++t) {
    // norm() squares the components: infinite for a finite distance beyond ~1e154 m (a contact that
    // far away); stableNorm() rescales, at a cost paid only then.
    const Eigen::Vector3d r = s.all.r.segment<3>(static_cast<Eigen::Index>(3 * t));
    const double distance = r.norm();
    result.residual.push_back(std::isinf(distance) ? r.stableNorm() : distance);
    result.p_WT.push_back(X_WL * s.all.p_LT[t]);
  }
  const Eigen::VectorXd& theta = s.all.theta;  // at q
  result.within_limits = true;
  for (int i = 0; i < s.model.num_joints(); ++i) {
    const Joint& j = s.model.joints()[i];
    if (theta[i] < j.lower || theta[i] > j.upper) result.within_limits = false;
  }
  return result;
}

IkResult SolveFingerIk(const HandModel& model, const Eigen::Isometry3d& X_WL,
                       const std::vector<FingerTarget>& targets, const Eigen::VectorXd& q_seed,
                       const IkOptions& options) {
  GRASP_CHECK_ARG(q_seed.size() == model.num_variables(),
                  "ik seed: expected " << model.num_variables() << " variables, got " << q_seed.size());
  GRASP_CHECK_ARG(q_seed.allFinite(), "ik seed: not finite");
  return FingerIkSolver(model, targets).Solve(X_WL, q_seed, options);
}

}  // namespace grasp
