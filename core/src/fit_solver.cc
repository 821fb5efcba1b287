#include "fit_solver.h"

#include <optional>
#include <vector>

#include "check.h"
#include "grasp/dexterity.h"
#include "levenberg_marquardt.h"

namespace grasp {

SolveOutcome SolveByContactFit(GraspProblem& problem, const PalmPoint& start, const SolveLimits& limits) {
  GRASP_CHECK_LOGIC(!problem.free_orientation(), "the contact fit keeps the orientation fixed");
  const int n = problem.num_x() - 1;  // every unknown but t
  const int m = 3 * problem.num_targets();
  std::vector<int> rows(problem.nnz_jacobian()), cols(problem.nnz_jacobian());
  problem.JacobianStructure(rows.data(), cols.data());
  std::vector<double> x(problem.num_x()), trial(problem.num_x()), g(problem.num_g()), values(rows.size());
  problem.Pack(start, x.data());

  Eigen::VectorXd r(m);
  Eigen::MatrixXd J(m, n);
  auto residual = [&](const std::vector<double>& at) {
    problem.Constraints(at.data(), g.data());
    r = Eigen::Map<const Eigen::VectorXd>(g.data(), m);
    return r.squaredNorm();
  };
  double cost = residual(x);
  MarquardtDamping damping;
  MarquardtBuffers buffers(n);
  Eigen::MatrixXd A(n, n);
  Eigen::VectorXd gradient(n);
  SolveOutcome out;
  std::optional<Termination> stopped;  // the limit that ended the fit early
  for (int it = 0; it < limits.max_iterations && cost > 1e-24; ++it) {
    if ((stopped = limits.Check())) break;
    ++out.iterations;
    problem.JacobianValues(x.data(), values.data());
    J.setZero();
    AddTriplets(rows, cols, values.data(), 0, J);
    gradient.noalias() = J.transpose() * r;
    A.noalias() = J.transpose() * J;
    const bool improved = MarquardtStep(A, gradient, damping, buffers, [&](const Eigen::VectorXd& step) {
      trial = x;
      for (int k = 0; k < n; ++k) trial[k] -= step[k];
      const double trial_cost = residual(trial);
      if (!(trial_cost < cost)) return false;
      x = trial;
      cost = trial_cost;
      return true;
    });
    residual(x);
    if (!improved) break;
  }
  problem.Unpack(x.data(), out.x);
  out.x.t = HandDexterity(problem.model(), problem.model().JointPositions(out.x.q));
  // The fit has no optimality of its own: it converged when the contacts are met. Otherwise it
  // ran out of iterations, or found no step that lowers the residual (a least-squares minimum off
  // the contacts: the planner then answers UNREACHABLE, the search having run to its end).
  out.converged = !stopped && std::sqrt(cost) <= 1e-9;
  out.termination = stopped                                   ? *stopped
                    : out.converged                           ? Termination::kConverged
                    : out.iterations >= limits.max_iterations ? Termination::kIterationLimit
                                                              : Termination::kSolverFailure;
  return out;
}

}  // namespace grasp
