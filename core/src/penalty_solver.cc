#include "penalty_solver.h"

#include <algorithm>
#include <array>
#include <numeric>

#include "grasp/dexterity.h"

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
  Eigen::Vector3d best = start.p_WL;
  const double step0 = 0.2 * model.characteristic_length();
  bool converged = false;
  for (double mu : {10.0, 100.0, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8}) {
    // Nelder–Mead on the palm position from the best point so far.
    std::array<Eigen::Vector3d, 4> s;
    std::array<double, 4> f{};
    s[0] = best;
    for (int a = 0; a < 3; ++a) s[a + 1] = best + step0 * Eigen::Vector3d::Unit(a);
    for (int i = 0; i < 4; ++i) f[i] = F(s[i], mu);
    converged = false;
    for (int it = 0; it < limits.max_iterations; ++it) {
      out.termination = limits.Check();
      if (out.termination != Termination::kConverged) break;
      ++out.iterations;
      std::array<int, 4> order{0, 1, 2, 3};
      std::sort(order.begin(), order.end(), [&](int a, int b) { return f[a] < f[b]; });
      const int lo = order[0], hi = order[3], second = order[2];
      double size = 0.0;
      for (int i = 1; i < 4; ++i) size = std::max(size, (s[order[i]] - s[lo]).norm());
      if (size < 1e-9 || f[hi] - f[lo] < 1e-13) {
        converged = true;
        break;
      }
      const Eigen::Vector3d centroid = (s[0] + s[1] + s[2] + s[3] - s[hi]) / 3.0;
      const Eigen::Vector3d xr = centroid + (centroid - s[hi]);
      const double fr = F(xr, mu);
      if (fr < f[lo]) {
        const Eigen::Vector3d xe = centroid + 2.0 * (centroid - s[hi]);
        const double fe = F(xe, mu);
        if (fe < fr) {
          s[hi] = xe, f[hi] = fe;
        } else {
          s[hi] = xr, f[hi] = fr;
        }
      } else if (fr < f[second]) {
        s[hi] = xr, f[hi] = fr;
      } else {
        const bool outside = fr < f[hi];
        const Eigen::Vector3d xc =
            outside ? centroid + 0.5 * (xr - centroid) : centroid + 0.5 * (s[hi] - centroid);
        const double fc = F(xc, mu);
        if (fc < std::min(fr, f[hi])) {
          s[hi] = xc, f[hi] = fc;
        } else {
          for (int i = 0; i < 4; ++i) {
            if (i == lo) continue;
            s[i] = s[lo] + 0.5 * (s[i] - s[lo]);
            f[i] = F(s[i], mu);
          }
        }
      }
    }
    const int arg = static_cast<int>(std::min_element(f.begin(), f.end()) - f.begin());
    best = s[arg];
    F(best, mu);
    F.Accept();
    if (out.termination != Termination::kConverged) break;
  }
  out.x.p_WL = best;
  out.x.q = F.last().q;
  out.x.t = HandDexterity(model, model.JointPositions(out.x.q));
  out.converged = converged && out.termination == Termination::kConverged;
  if (!converged && out.termination == Termination::kConverged)
    out.termination = Termination::kIterationLimit;
  return out;
}

}  // namespace grasp
