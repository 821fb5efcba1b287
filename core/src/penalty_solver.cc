#include "penalty_solver.h"

#include <algorithm>

#include <nlopt.hpp>

#include "grasp/dexterity.h"
#include "nlopt_driver.h"

namespace grasp {
namespace {

class PenaltyObjective {
 public:
  PenaltyObjective(const HandModel& model, const Eigen::Matrix3d& R_WL,
                   const std::vector<FingerTarget>& targets, const Eigen::VectorXd& q_seed)
      : model_(model), targets_(targets), seed_(q_seed) {
    X_WL_.linear() = R_WL;
    ik_.tolerance = 1e-12;
  }

  // F(p) = −DXT(θ(p)) + μ·[Σ_i limit excess_i² / Δθ_i² + Σ_f (residual_f / L_R)²]
  double operator()(const Eigen::Vector3d& p, double mu) {
    X_WL_.translation() = p;
    last_ = SolveFingerIk(model_, X_WL_, targets_, seed_, ik_);
    model_.JointPositions(last_.q, theta_);
    double penalty = 0.0;
    for (int i = 0; i < model_.num_joints(); ++i) {
      const Joint& j = model_.joints()[i];
      const double excess = std::max({0.0, theta_[i] - j.upper, j.lower - theta_[i]}) / j.half_range();
      penalty += excess * excess;
    }
    for (double r : last_.residual) {
      const double e = r / model_.characteristic_length();
      penalty += e * e;
    }
    return -HandDexterity(model_, theta_) + mu * penalty;
  }

  void Accept() { seed_ = last_.q; }  // warm start the next IK from the best point so far
  [[nodiscard]] const IkResult& last() const { return last_; }

 private:
  const HandModel& model_;
  const std::vector<FingerTarget>& targets_;
  Eigen::VectorXd seed_;
  Eigen::Isometry3d X_WL_ = Eigen::Isometry3d::Identity();
  IkOptions ik_;
  IkResult last_;
  Eigen::VectorXd theta_;
};

}  // namespace

SolveOutcome SolveWithPenalty(const HandModel& model, const Eigen::Matrix3d& R_WL,
                              const std::vector<FingerTarget>& targets, const PalmPoint& start,
                              const SolveLimits& limits) {
  SolveOutcome out;
  out.x = start;
  PenaltyObjective F(model, R_WL, targets, start.q);
  std::vector<double> best{start.p_WL.x(), start.p_WL.y(), start.p_WL.z()};
  bool converged = false;
  // NLopt's Nelder–Mead on the palm position, one run per penalty weight from the best point so
  // far; the objective polls the stop token and the deadline.
  struct Stage {
    PenaltyObjective* F;
    NloptStop* stop;
    double mu;
  };
  for (double mu : {10.0, 100.0, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8}) {
    nlopt::opt opt(nlopt::LN_NELDERMEAD, 3);
    NloptStop stop(opt, limits);
    Stage stage{&F, &stop, mu};
    opt.set_min_objective(
        [](unsigned, const double* x, double*, void* data) {
          auto* st = static_cast<Stage*>(data);
          st->stop->Poll();
          return (*st->F)(Eigen::Vector3d(x[0], x[1], x[2]), st->mu);
        },
        &stage);
    opt.set_initial_step(0.2 * model.characteristic_length());
    opt.set_xtol_abs(1e-9);
    opt.set_ftol_abs(1e-13);
    // NLopt counts objective evaluations, not iterations (`iterations` reports evaluations); its
    // Nelder–Mead takes more of them to converge than a hand-written simplex's iterations did, and
    // with 10 per allowed iteration the baseline ends on the benchmark's random cases as before.
    opt.set_maxeval(10 * limits.max_iterations);
    std::vector<double> x = best;
    const NloptRun run = RunNlopt(opt, x, stop);
    out.iterations += opt.get_numevals();
    // NLopt hands back the best point it evaluated, also when stopped early.
    best = x;
    F(Eigen::Vector3d(best[0], best[1], best[2]), mu);
    F.Accept();
    converged = run.converged;
    out.termination = run.termination;
    if (out.termination != Termination::kConverged) break;
  }
  out.x.p_WL = Eigen::Vector3d(best[0], best[1], best[2]);
  out.x.q = F.last().q;
  out.x.t = HandDexterity(model, model.JointPositions(out.x.q));
  out.converged = converged && out.termination == Termination::kConverged;
  return out;
}

}  // namespace grasp
