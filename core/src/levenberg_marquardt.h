#pragma once

// The Levenberg–Marquardt step the core's least-squares solvers share (private to the core): the
// finger IK (inverse_kinematics.cc, over the contacting fingers' variables) and the contact fit
// (fit_solver.cc, over the palm position and the variables). Each keeps its own outer loop — what
// it linearises, when it stops — and takes its damped steps here.

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>

namespace grasp {

/// Damping of a run: λ starts at kInitial; divided by kDecrease after an accepted step (never
/// below kFloor), multiplied by kIncrease after a rejected one; no step once it passes kCeiling.
struct MarquardtDamping {
  static constexpr double kInitial = 1e-3;
  static constexpr double kDecrease = 3.0;
  static constexpr double kIncrease = 4.0;
  static constexpr double kFloor = 1e-12;
  static constexpr double kCeiling = 1e12;
  double lambda = kInitial;
};

/// Buffers of the step, sized once per problem (no allocation per iteration).
struct MarquardtBuffers {
  explicit MarquardtBuffers(Eigen::Index n) : M(n, n), diag(n), step(n), ldlt(n) {}
  Eigen::MatrixXd M;
  Eigen::VectorXd diag, step;
  Eigen::LDLT<Eigen::MatrixXd> ldlt;
};

/// One Levenberg–Marquardt step on ½‖r‖² with Marquardt's scaling: for A = JᵀJ and g = Jᵀr, solves
/// (A + λ·(diag A + 1e-9)) s = g and offers the descent −s to `try_step`, which evaluates the cost
/// there and returns true when it is lower (and then keeps that point). On a rejection λ grows and
/// the step is solved again. Returns whether a step was accepted (false: λ passed its ceiling).
template <class TryStep>
bool MarquardtStep(const Eigen::MatrixXd& A, const Eigen::VectorXd& g, MarquardtDamping& damping,
                   MarquardtBuffers& b, TryStep&& try_step) {
  b.diag = A.diagonal();
  while (damping.lambda < MarquardtDamping::kCeiling) {
    b.M = A;
    b.M.diagonal() += damping.lambda * (b.diag.array() + 1e-9).matrix();
    b.ldlt.compute(b.M);
    b.step = b.ldlt.solve(g);
    if (try_step(static_cast<const Eigen::VectorXd&>(b.step))) {
      damping.lambda = std::max(damping.lambda / MarquardtDamping::kDecrease, MarquardtDamping::kFloor);
      return true;
    }
    damping.lambda *= MarquardtDamping::kIncrease;
  }
  return false;
}

}  // namespace grasp
