#include "grasp/planner.h"

#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <sstream>
#include <unordered_set>

#include "check.h"
#include "contact_jacobian.h"
#include "fit_solver.h"
#include "grasp/dexterity.h"
#include "grasp/inverse_kinematics.h"
#include "interior_point_solver.h"
#include "ipopt_solver.h"
#include "penalty_solver.h"
#include "slsqp_solver.h"

namespace grasp {
namespace {

using Clock = std::chrono::steady_clock;

// Starts per subset when finding which contacts cannot be reached.
constexpr int kDiagnosisStarts = 2;
// The interior-point fast path's coarse-to-fine search (MultiStart): every start is solved until
// the barrier parameter is down to kCoarseMu, the starts are ranked by t there, and the best
// kRefined go on to the end. At 1e-3 the coarse solves stop at μ ≈ 1.5e-4; at 1e-2 they stopped
// at μ ≈ 2.8e-3, where t sat below the converged DXT by a barrier gap that differs
// between basins, and the default missed the best basin ~2× as often (tests/hands/best_basin_test.cc,
// README) for ~20 % fewer iterations.
constexpr double kCoarseMu = 1e-3;
constexpr int kRefined = 2;
// Levenberg–Marquardt iterations (per phase) of the IK that makes each start.
constexpr int kStartIkIterations = 30;

// SplitMix64: a tiny generator whose sequence is the same on every platform and library.
class Random {
 public:
  explicit Random(std::uint64_t seed) : state_(seed) {}
  std::uint64_t Next() {
    std::uint64_t z = (state_ += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  double Uniform() { return static_cast<double>(Next() >> 11) * 0x1.0p-53; }  // [0, 1)
  double Normal() {                                                           // Box–Muller
    const double u = 1.0 - Uniform();
    return std::sqrt(-2.0 * std::log(u)) * std::cos(2.0 * M_PI * Uniform());
  }

 private:
  std::uint64_t state_;
};

// The farthest from the world origin (m) a contact, the human palm or a warm start may be, and
// the largest warm-start variable and scale: finite but huge numbers (1e308) overflow the
// mapping, the solvers and the residuals (non-finite answers, a limiting joint of -1).
constexpr double kMaxCoordinate = 1e6;

bool Bounded(const Eigen::Vector3d& v) { return v.cwiseAbs().maxCoeff() <= kMaxCoordinate; }

void ValidateRequest(const HandModel& model, const PlanRequest& request) {
  GRASP_CHECK_ARG(!request.contacts.empty(), "contacts: expected at least one contact, got none");
  std::unordered_set<std::string> seen;
  for (size_t i = 0; i < request.contacts.size(); ++i) {
    const ContactPoint& c = request.contacts[i];
    const std::string where = "contacts[" + std::to_string(i) + "]";
    if (model.FindFinger(c.finger) < 0) {
      std::ostringstream names;
      for (const Finger& f : model.fingers()) names << (names.tellp() > 0 ? ", " : "") << f.name;
      GRASP_CHECK_ARG(false, where << ".finger: unknown finger '" << c.finger << "' (hand '" << model.id()
                                   << "' has " << names.str() << ")");
    }
    GRASP_CHECK_ARG(seen.insert(c.finger).second,
                    where << ".finger: finger '" << c.finger << "' has two contacts");
    GRASP_CHECK_ARG(c.p_WC.allFinite(), where << ".position: not finite");
    GRASP_CHECK_ARG(!c.n_W || c.n_W->allFinite(), where << ".normal: not finite");
    GRASP_CHECK_ARG(Bounded(c.p_WC), where << ".position: more than " << kMaxCoordinate << " m from the origin");
    GRASP_CHECK_ARG(!c.n_W || Bounded(*c.n_W), where << ".normal: a component beyond " << kMaxCoordinate);
  }
  GRASP_CHECK_ARG(request.human.X_WH.matrix().allFinite(), "human.palm_pose: not finite");
  GRASP_CHECK_ARG(Bounded(request.human.X_WH.translation()),
                  "human.palm_pose.position: more than " << kMaxCoordinate << " m from the origin");
  GRASP_CHECK_ARG(IsRotation(request.human.X_WH.linear()), "human.palm_pose.orientation: not a rotation");
  const PlanOptions& o = request.options;
  GRASP_CHECK_ARG(o.num_starts >= 0 && o.num_starts <= kMaxStarts,
                  "options.num_starts: expected 0 (default) to " << kMaxStarts << ", got " << o.num_starts);
  GRASP_CHECK_ARG(o.max_iterations >= 1 && o.max_iterations <= 100000,
                  "options.max_iterations: expected 1 to 100000, got " << o.max_iterations);
  if (o.warm_start) {
    GRASP_CHECK_ARG(o.warm_start->q.size() == model.num_variables(),
                    "options.warm_start: expected " << model.num_variables() << " hand variables, got "
                                                    << o.warm_start->q.size());
    GRASP_CHECK_ARG(o.warm_start->p_WL.allFinite() && o.warm_start->q.allFinite(),
                    "options.warm_start: not finite");
    GRASP_CHECK_ARG(Bounded(o.warm_start->p_WL),
                    "options.warm_start.palm_pose.position: more than " << kMaxCoordinate << " m from the origin");
    GRASP_CHECK_ARG(o.warm_start->q.size() == 0 || o.warm_start->q.cwiseAbs().maxCoeff() <= kMaxCoordinate,
                    "options.warm_start.joints: a position beyond " << kMaxCoordinate);
  }
  // The step rows scale by 1/max_joint_step: a bound below kMinJointStep (a subnormal, say) would
  // make them infinite.
  GRASP_CHECK_ARG(std::isfinite(o.max_joint_step) && (o.max_joint_step == 0.0 || o.max_joint_step >= kMinJointStep),
                  "options.max_joint_step: expected 0 (none) or a bound >= " << kMinJointStep << ", got "
                                                                            << o.max_joint_step);
  GRASP_CHECK_ARG(std::isfinite(o.max_orientation_change) && o.max_orientation_change >= 0.0 &&
                      o.max_orientation_change <= kMaxOrientationChange,
                  "options.max_orientation_change: expected 0 to " << kMaxOrientationChange << " rad, got "
                                                                   << o.max_orientation_change);
  GRASP_CHECK_ARG(o.orientation == Orientation::kFixed || o.solver != Solver::kPenalty,
                  "options.orientation_mode: a free orientation needs an NLP solver (the penalty baseline "
                  "optimises the palm position only)");
  GRASP_CHECK_ARG(!o.warm_start || !o.warm_start->R_WL || IsRotation(*o.warm_start->R_WL),
                  "options.warm_start.palm_pose.orientation: not a rotation");
  GRASP_CHECK_ARG(
      !o.time_budget || o.time_budget->count() > 0,
      "options.time_budget: expected a positive duration, got " << o.time_budget->count() << " ns");
}

// One evaluated answer.
struct Candidate {
  bool valid = false;
  Eigen::Vector3d p_WL = Eigen::Vector3d::Zero();
  Eigen::Matrix3d R_WL = Eigen::Matrix3d::Identity();
  Eigen::VectorXd q;
  double max_residual = 0.0;
  double dexterity = 0.0;
  bool converged = false;
  Termination termination = Termination::kConverged;
  const char* solver = "";  ///< the back end that found it

  [[nodiscard]] bool reached() const { return max_residual <= kContactTolerance; }
  [[nodiscard]] bool BetterThan(const Candidate& o) const {
    if (!o.valid) return valid;
    if (reached() != o.reached()) return reached();
    if (reached()) return dexterity > o.dexterity + 1e-12;
    return max_residual < o.max_residual;
  }
};

// Gauss–Newton with minimum-norm steps at a fixed palm position: removes the last bit of contact
// residual a solver leaves without moving the joints more than it must.
void PolishContacts(ContactJacobian& cj, Eigen::VectorXd& q) {
  cj.Evaluate(q);
  for (int it = 0; it < 8 && cj.MaxResidual() > 1e-13; ++it) {
    const double before = cj.MaxResidual();
    const Eigen::VectorXd trial = q - cj.J.completeOrthogonalDecomposition().solve(cj.r);
    cj.Evaluate(trial);
    if (!(cj.MaxResidual() < before)) {
      cj.Evaluate(q);
      return;
    }
    q = trial;
  }
}

// The step bound's reference posture (the warm start) when PlanOptions::max_joint_step applies.
const Eigen::VectorXd* StepReference(const PlanOptions& options) {
  return options.max_joint_step > 0.0 && options.warm_start ? &options.warm_start->q : nullptr;
}

// q within `bound` of q_ref, per variable (only where `only` is true, when given).
void ClampToStep(Eigen::VectorXd& q, const Eigen::VectorXd& q_ref, double bound,
                 const std::vector<bool>* only = nullptr) {
  for (Eigen::Index v = 0; v < q.size(); ++v)
    if (only == nullptr || (*only)[v]) q[v] = std::clamp(q[v], q_ref[v] - bound, q_ref[v] + bound);
}

// With a step bound (q_ref, step), the polish may not take the posture outside it.
Candidate Evaluate(const HandModel& model, const Eigen::Matrix3d& R_WL,
                   const std::vector<FingerTarget>& targets, const SolveOutcome& outcome,
                   const Eigen::VectorXd* q_ref = nullptr, double step = 0.0) {
  Candidate c;
  c.p_WL = outcome.x.p_WL;
  c.R_WL = R_WL;
  c.q = outcome.x.q;
  c.converged = outcome.converged;
  c.termination = outcome.termination;
  if (!c.p_WL.allFinite() || !c.q.allFinite()) return c;  // a solver failure: not a candidate
  Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();
  X_WL.linear() = R_WL;
  X_WL.translation() = c.p_WL;
  ContactJacobian cj(model, targets, X_WL);
  const Eigen::VectorXd solved = c.q;
  PolishContacts(cj, c.q);
  if (q_ref != nullptr && (c.q - *q_ref).cwiseAbs().maxCoeff() > step * (1.0 + 1e-12)) {
    c.q = solved;
    cj.Evaluate(c.q);
  }
  c.max_residual = cj.MaxResidual();
  c.dexterity = HandDexterity(model, model.JointPositions(c.q));
  c.valid = std::isfinite(c.dexterity) && std::isfinite(c.max_residual);
  // A solver stopped early (Ipopt's and SLSQP's iterates need not be feasible) may be outside the
  // step bound: then it is no answer.
  if (q_ref != nullptr && (c.q - *q_ref).cwiseAbs().maxCoeff() > step * (1.0 + 1e-9)) c.valid = false;
  return c;
}

// The variables that move the targeted fingers.
std::vector<bool> UsedVariables(const HandModel& model, const std::vector<FingerTarget>& targets) {
  std::vector<bool> used(model.num_variables(), false);
  for (const FingerTarget& t : targets)
    for (int v : model.fingers()[t.finger].variables) used[v] = true;
  return used;
}

// More contact equations than unknowns (the palm position, with a free orientation its three
// parameters, and the variables that move the contacting fingers): the contacts fix the posture
// (fit_solver.h).
bool FixesPosture(const HandModel& model, const std::vector<FingerTarget>& targets, bool free_orientation) {
  const std::vector<bool> used = UsedVariables(model, targets);
  return 3 * targets.size() >
         (free_orientation ? 6u : 3u) + static_cast<size_t>(std::count(used.begin(), used.end(), true));
}

// The multi-start search of one set of contacts (see planner.h): returns the best answer found and
// why the search stopped; adds its iterations and starts to `stats`.
struct SearchOutcome {
  Candidate best;
  Termination stopped = Termination::kConverged;
};

enum class Backend { kInteriorPoint, kSlsqp, kIpopt, kPenalty, kContactFit };

const char* BackendName(Backend b) {
  switch (b) {
    case Backend::kInteriorPoint:
      return "interior-point";
    case Backend::kSlsqp:
      return "slsqp";
    case Backend::kIpopt:
      return "ipopt";
    case Backend::kPenalty:
      return "penalty";
    case Backend::kContactFit:
      return "contact-fit";
  }
  return "";
}

// `first`, when given, replaces start 0 (a warm start, or the mapping's start already solved).
// orientation_bound > 0: the orientation is free within that angle of X_WL_start's (the NLP back
// ends; where the contacts fix even the free palm, the contact fit keeps it fixed).
SearchOutcome MultiStart(const HandModel& model, const Eigen::Isometry3d& X_WL_start,
                         const std::vector<FingerTarget>& targets, const PlanOptions& options,
                         const SolveLimits& limits, int num_starts, Backend requested, SolveStats& stats,
                         double orientation_bound, const PalmPoint* first = nullptr, bool warm = false) {
  const bool penalty = requested == Backend::kPenalty;
  const Eigen::Matrix3d R_ref = X_WL_start.linear();
  const Eigen::VectorXd q_mid = model.MidRangeVariables();
  const Eigen::VectorXd q_rest = model.RestVariables();
  Eigen::VectorXd lo, hi;
  model.VariableBounds(lo, hi);
  Random random(options.seed);
  // A step bound about the warm start (streams): the problem's step rows, and starts inside them.
  const Eigen::VectorXd* q_ref = StepReference(options);
  const bool free = !penalty && orientation_bound > 0.0;
  const bool fit = !penalty && FixesPosture(model, targets, free);
  GraspProblem problem(model, R_ref, targets, q_mid, q_ref, q_ref != nullptr ? options.max_joint_step : 0.0,
                       free && !fit ? orientation_bound : 0.0);
  const std::vector<bool> used = UsedVariables(model, targets);
  const double sigma = 0.25 * model.characteristic_length();
  const Backend backend = fit ? Backend::kContactFit : requested;

  // Start s (called in order, s = 0, 1, ...). Start 0: the mapping's palm with IK from the rest posture
  // (or `first`). Every later start is a seeded perturbation: IK from a random posture of the
  // contacting fingers (another IK branch), and on odd starts at a moved palm too (turned as well,
  // uniformly within the bound, when its orientation is free).
  IkOptions start_ik;  // a start need not be polished: a few iterations put it near enough
  start_ik.max_iterations = kStartIkIterations;
  const auto make_start = [&](int s) {
    PalmPoint start;
    if (s == 0 && first != nullptr) {
      start = *first;
      start.rotation = problem.WithinBound(start.rotation);
    } else {
      Eigen::Isometry3d X_WL = X_WL_start;
      Eigen::VectorXd seed = q_rest;
      if (s > 0) {
        if (s % 2 == 1) {
          X_WL.translation() += sigma * Eigen::Vector3d(random.Normal(), random.Normal(), random.Normal());
          if (problem.free_orientation()) {  // an angle uniform in [0, b] about a random axis
            const Eigen::Vector3d axis =
                Eigen::Vector3d(random.Normal(), random.Normal(), random.Normal()).normalized();
            start.rotation = std::sin(0.5 * orientation_bound * random.Uniform()) * axis;
            X_WL.linear() = problem.Orientation(start.rotation);
          }
        }
        for (int v = 0; v < model.num_variables(); ++v)
          if (used[v] && lo[v] <= hi[v]) seed[v] = lo[v] + (hi[v] - lo[v]) * random.Uniform();
      }
      start.p_WL = X_WL.translation();
      start.q = SolveFingerIk(model, X_WL, targets, seed, start_ik).q;
    }
    if (q_ref != nullptr) ClampToStep(start.q, *q_ref, 0.9 * options.max_joint_step, &used);
    start.t = HandDexterity(model, model.JointPositions(start.q));
    return start;
  };
  SearchOutcome out;
  const auto consider = [&](const SolveOutcome& outcome) {
    stats.iterations += outcome.iterations;
    const Eigen::Matrix3d R_WL = problem.Orientation(problem.WithinBound(outcome.x.rotation));
    Candidate c = Evaluate(model, R_WL, targets, outcome, q_ref, options.max_joint_step);
    c.solver = BackendName(backend);
    if (c.BetterThan(out.best)) out.best = c;
  };
  // An answer outside the limits (or off a contact) may be a local optimum: then keep trying, up
  // to kExtraStartFactor times as many starts, until one is within limits. (Extra starts only for
  // answers that reach every contact outside the limits: an unreachable contact is diagnosed by
  // the caller instead.)
  const int max_starts = penalty ? num_starts : num_starts * PlanOptions::kExtraStartFactor;
  const auto want_more = [&] {
    const Candidate& best = out.best;
    return best.valid && best.reached() && best.dexterity < 0.0;
  };

  if (backend != Backend::kInteriorPoint) {
    for (int s = 0; s < max_starts; ++s) {
      if (s >= num_starts && !want_more()) break;
      out.stopped = limits.Check();
      if (out.stopped != Termination::kConverged) break;
      const PalmPoint start = make_start(s);
      ++stats.starts;
      switch (backend) {
        case Backend::kSlsqp:
          consider(SolveWithSlsqp(problem, start, limits));
          break;
        case Backend::kIpopt:
          consider(SolveWithIpopt(problem, start, limits));
          break;
        case Backend::kPenalty:
          consider(SolveWithPenalty(model, R_ref, targets, start, limits));
          break;
        case Backend::kContactFit:
          consider(SolveByContactFit(problem, start, limits));
          break;
        case Backend::kInteriorPoint:
          break;
      }
    }
    return out;
  }

  // The interior-point fast path, coarse to fine: every start is solved only until the barrier
  // parameter is down to kCoarseMu (most of a full solve's iterations), where t ranks
  // the starts' basins; only the best kRefined go on to the end.
  if (warm) {  // a previous answer: near the end of the central path, one full solve
    InteriorPointOptions o;
    o.initial_mu = 1e-3;
    o.initial_slack = 1e-2;
    ++stats.starts;
    out.stopped = limits.Check();
    if (out.stopped == Termination::kConverged) consider(SolveWithInteriorPoint(problem, make_start(0), limits, o));
    return out;
  }
  InteriorPointOptions coarse;
  coarse.stop_mu = kCoarseMu;
  struct Coarse {
    double score;
    SolveOutcome outcome;
    InteriorPointState state;
  };
  std::vector<Coarse> ranked;
  for (int s = 0; s < max_starts; s += num_starts) {
    if (s > 0 && !want_more()) break;
    ranked.clear();
    for (int k = s; k < s + num_starts; ++k) {
      out.stopped = limits.Check();
      if (out.stopped != Termination::kConverged) {
        // Out of time (or cancelled) among the coarse solves: their points are the answers there are.
        for (const Coarse& c : ranked) consider(c.outcome);
        return out;
      }
      Coarse c;
      c.outcome = SolveWithInteriorPoint(problem, make_start(k), limits, coarse, nullptr, &c.state);
      ++stats.starts;
      stats.iterations += c.outcome.iterations;
      c.outcome.iterations = 0;
      // A start that failed before kCoarseMu ranks below every one that got there.
      c.score = c.outcome.x.t - (c.state.valid || c.outcome.converged ? 0.0 : 1e6);
      ranked.push_back(std::move(c));
    }
    std::stable_sort(ranked.begin(), ranked.end(),
                     [](const Coarse& a, const Coarse& b) { return a.score > b.score; });
    for (size_t k = 0; k < ranked.size() && k < static_cast<size_t>(kRefined); ++k) {
      out.stopped = limits.Check();
      if (out.stopped != Termination::kConverged) return out;
      if (ranked[k].outcome.converged) {
        consider(ranked[k].outcome);
        continue;
      }
      consider(SolveWithInteriorPoint(problem, ranked[k].outcome.x, limits, InteriorPointOptions{},
                                      &ranked[k].state));
    }
  }
  return out;
}

}  // namespace

PlanResult PlanGrasp(const HandModel& model, const PlanRequest& request) {
  const Clock::time_point started = Clock::now();
  ValidateRequest(model, request);
  const PlanOptions& options = request.options;

  SolveLimits limits;
  limits.stop = options.stop;
  limits.max_iterations = options.max_iterations;
  if (options.deadline) limits.deadline = *options.deadline;
  if (options.time_budget) limits.deadline = std::min(limits.deadline, started + *options.time_budget);

  std::vector<FingerTarget> targets;
  std::vector<Eigen::Vector3d> points;
  for (const ContactPoint& c : request.contacts) {
    targets.push_back({model.FindFinger(c.finger), c.p_WC});
    points.push_back(c.p_WC);
  }
  const MappingResult mapping = MapHumanToRobot(model, points, request.human, options.scale);
  const Eigen::Matrix3d R_WL = mapping.X_WL.linear();

  PlanResult result;
  result.X_WL_initial = mapping.X_WL;
  result.stats.scale = mapping.scale;
  const IkResult start_ik = SolveFingerIk(model, mapping.X_WL, targets, model.RestVariables());
  result.theta_initial = model.JointPositions(start_ik.q);
  result.initial_dexterity = HandDexterity(model, result.theta_initial);
  result.initial_joint_dexterity.resize(model.num_joints());
  for (int i = 0; i < model.num_joints(); ++i) {
    const Joint& j = model.joints()[i];
    result.initial_joint_dexterity[i] = JointDexterity(result.theta_initial[i], j.lower, j.upper);
  }

  const bool penalty = options.solver == Solver::kPenalty;
  const Backend primary = penalty                            ? Backend::kPenalty
                          : options.solver == Solver::kIpopt ? Backend::kIpopt
                          : options.solver == Solver::kSlsqp ? Backend::kSlsqp
                                                             : Backend::kInteriorPoint;
  // The paper's method starts once, from the mapping; the NLP gets several starts by default.
  const int num_starts = options.num_starts > 0       ? options.num_starts
                         : penalty                    ? 1
                         : primary == Backend::kIpopt ? PlanOptions::kDefaultStarts
                         : primary == Backend::kSlsqp ? PlanOptions::kDefaultSlsqpStarts
                                                      : PlanOptions::kDefaultFastStarts;
  // A warm start (a previous answer, e.g. the last frame of a stream) is tried alone first; when
  // it ends converged, on every contact and within limits, that is the answer.
  const auto good = [](const Candidate& c) {
    return c.valid && c.reached() && c.dexterity >= 0.0 && c.converged;
  };
  // Orientation::kFree: the free search starts from the fixed answer and the better answer wins,
  // so a free orientation is never worse than the fixed one on the same request.
  const bool free = options.orientation == Orientation::kFree && options.max_orientation_change > 0.0;
  const double bound = free ? options.max_orientation_change : 0.0;
  SearchOutcome search;
  if (options.warm_start) {
    PalmPoint first;
    first.p_WL = options.warm_start->p_WL;
    first.q = options.warm_start->q;
    if (free && options.warm_start->R_WL) first.rotation = RotationParameter(R_WL, *options.warm_start->R_WL);
    search =
        MultiStart(model, mapping.X_WL, targets, options, limits, 1, primary, result.stats, bound, &first, true);
  }
  // The cold multi-start from `first` (with the orientation free within orientation_bound, or fixed).
  // SOLVER_AUTO: where the fast path does not end converged, on every contact and within limits,
  // Ipopt searches too and the better answer wins. A free search's answer replaces a good fixed
  // one only if it is good too (a more dexterous answer from a solve stopped by its iteration
  // limit would turn OPTIMAL into FEASIBLE).
  const auto search_cold = [&](double orientation_bound, const PalmPoint& first) {
    SearchOutcome cold = MultiStart(model, mapping.X_WL, targets, options, limits, num_starts, primary,
                                    result.stats, orientation_bound, &first);
    const bool keep_good = orientation_bound > 0.0 && good(search.best) && !good(cold.best);
    if (!keep_good && (cold.best.BetterThan(search.best) || !search.best.valid)) search.best = cold.best;
    search.stopped = cold.stopped;
    if (options.solver == Solver::kAuto && !good(search.best) && search.stopped == Termination::kConverged &&
        search.best.solver != std::string_view("contact-fit")) {
      const int ipopt_starts = options.num_starts > 0 ? options.num_starts : PlanOptions::kDefaultStarts;
      SearchOutcome fallback = MultiStart(model, mapping.X_WL, targets, options, limits, ipopt_starts,
                                          Backend::kIpopt, result.stats, orientation_bound, &first);
      if (fallback.best.BetterThan(search.best) || (good(fallback.best) && !good(search.best)))
        search.best = fallback.best;
      search.stopped = fallback.stopped;
    }
  };
  // Start 0 of a cold search is the mapping's palm with IK from the rest posture: start_ik, above.
  PalmPoint mapped;
  mapped.p_WL = mapping.X_WL.translation();
  mapped.q = start_ik.q;
  if (!options.warm_start || (!good(search.best) && search.stopped == Termination::kConverged)) {
    search_cold(0.0, mapped);
    if (free && search.stopped == Termination::kConverged) {
      PalmPoint fixed = mapped;
      if (search.best.valid) {
        fixed.p_WL = search.best.p_WL;
        fixed.q = search.best.q;
      }
      search_cold(bound, fixed);
    }
  }
  Candidate best = search.best;
  Termination stopped = search.stopped;

  // Unreachable: find which contacts are at fault. Drop, one at a time, the contact whose removal
  // helps most (all the rest reached first, then the best DXT), until the rest are reached; the
  // answer is then the grasp of the reachable contacts, and each dropped finger reports how far
  // its closest fingertip point is from its contact at that palm pose.
  std::vector<bool> dropped(targets.size(), false);
  if (best.valid && !best.reached() && targets.size() > 1 && stopped == Termination::kConverged) {
    std::vector<size_t> kept(targets.size());
    for (size_t k = 0; k < kept.size(); ++k) kept[k] = k;
    while (kept.size() > 1) {
      Candidate best_subset;
      size_t best_drop = 0;
      for (size_t d = 0; d < kept.size(); ++d) {
        std::vector<FingerTarget> subset;
        for (size_t k : kept)
          if (k != kept[d]) subset.push_back(targets[k]);
        const SearchOutcome o = MultiStart(model, mapping.X_WL, subset, options, limits,
                                           std::min(num_starts, kDiagnosisStarts), primary, result.stats, 0.0);
        if (o.stopped != Termination::kConverged) stopped = o.stopped;
        if (o.best.BetterThan(best_subset)) {
          best_subset = o.best;
          best_drop = d;
        }
      }
      if (!best_subset.valid) break;
      dropped[kept[best_drop]] = true;
      kept.erase(kept.begin() + static_cast<std::ptrdiff_t>(best_drop));
      best = best_subset;
      if (best.reached() || stopped != Termination::kConverged) break;
    }
    // The dropped fingers reach as close as they can at the palm pose found.
    std::vector<FingerTarget> far;
    for (size_t k = 0; k < targets.size(); ++k)
      if (dropped[k]) far.push_back(targets[k]);
    Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();
    X_WL.linear() = best.R_WL;
    X_WL.translation() = best.p_WL;
    best.q = SolveFingerIk(model, X_WL, far, best.q).q;
    if (const Eigen::VectorXd* q_ref = StepReference(options))  // as close as the step bound allows
      ClampToStep(best.q, *q_ref, options.max_joint_step);
    best.converged = false;
  }
  if (!best.valid) {  // nothing solved (time up before the first start, or solver failures)
    SolveOutcome from_start;
    const Eigen::VectorXd* q_ref = StepReference(options);  // a step bound: stay where it was
    from_start.x.p_WL = q_ref != nullptr ? options.warm_start->p_WL : mapping.X_WL.translation();
    from_start.x.q = q_ref != nullptr ? *q_ref : start_ik.q;
    // ... at the warm start's orientation too, as near as the bound allows, when it is free.
    Eigen::Matrix3d R_start = R_WL;
    if (q_ref != nullptr && free && options.warm_start->R_WL)
      R_start = RotationFromParameter(
          R_WL, ClampRotationParameter(RotationParameter(R_WL, *options.warm_start->R_WL), bound));
    best = Evaluate(model, R_start, targets, from_start, q_ref, options.max_joint_step);
    best.converged = false;
    best.termination = Termination::kSolverFailure;  // unless the search was cut short (below)
  }

  result.stats.solver = best.solver[0] != '\0' ? best.solver : BackendName(primary);
  result.X_WL.linear() = best.R_WL;
  result.X_WL.translation() = best.p_WL;
  result.orientation_change = Eigen::AngleAxisd(Eigen::Matrix3d(R_WL.transpose() * best.R_WL)).angle();
  result.q = best.q;
  result.theta = model.JointPositions(best.q);
  result.dexterity = HandDexterity(model, result.theta, &result.limiting_joint);
  result.joint_dexterity.resize(model.num_joints());
  bool within_limits = true;
  for (int i = 0; i < model.num_joints(); ++i) {
    const Joint& j = model.joints()[i];
    result.joint_dexterity[i] = JointDexterity(result.theta[i], j.lower, j.upper);
    within_limits = within_limits && result.theta[i] >= j.lower && result.theta[i] <= j.upper;
  }
  bool all_reached = true;
  for (size_t k = 0; k < targets.size(); ++k) {
    FingerOutcome f;
    f.name = request.contacts[k].finger;
    f.p_WT = result.X_WL * FingertipPosition(model, targets[k].finger, result.theta);
    const Eigen::Vector3d d = f.p_WT - targets[k].p_WC;
    f.residual = d.norm();
    if (std::isinf(f.residual)) f.residual = d.stableNorm();  // norm() overflows beyond ~1e154 m
    f.reached = f.residual <= kContactTolerance;
    all_reached = all_reached && f.reached;
    result.fingers.push_back(f);
  }
  // The search's own stop (time budget, cancelled) first; else how the best start's solve ended.
  result.termination = stopped != Termination::kConverged ? stopped
                       : best.converged                   ? Termination::kConverged
                                                          : best.termination;
  const bool cut_short =
      result.termination == Termination::kTimeBudget || result.termination == Termination::kCancelled;
  if (cut_short) {  // no statement about the problem: the search did not end
    result.status = all_reached && within_limits ? PlanStatus::kFeasible : PlanStatus::kIncomplete;
  } else if (!all_reached) {
    result.status = PlanStatus::kUnreachable;
  } else if (!within_limits) {
    result.status = PlanStatus::kLimitsViolated;
  } else {
    result.status = best.converged ? PlanStatus::kOptimal : PlanStatus::kFeasible;  // not cut short: converged
  }
  result.stats.solve_time = std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - started);

  std::ostringstream msg;
  msg << ToString(result.status) << ": DXT " << result.dexterity << " (limiting joint '"
      << (result.limiting_joint >= 0 ? model.joints()[result.limiting_joint].name : std::string("none"))
      << "'), start DXT " << result.initial_dexterity;
  if (!all_reached) {
    msg << "; not reached:";
    for (const FingerOutcome& f : result.fingers) {
      if (f.reached) continue;
      msg << " " << f.name << " by " << f.residual << " m (closest fingertip point " << f.p_WT.transpose()
          << ");";
    }
  }
  if (!within_limits) {
    msg << "; outside limits:";
    for (int i = 0; i < model.num_joints(); ++i) {
      const Joint& j = model.joints()[i];
      const double excess = std::max(result.theta[i] - j.upper, j.lower - result.theta[i]);
      if (excess > 0.0)
        msg << " " << j.name << " by " << excess << (j.type == JointType::kRevolute ? " rad;" : " m;");
    }
  }
  if (free) msg << "; palm turned " << result.orientation_change << " rad from the human palm";
  msg << "; " << result.stats.starts << " start(s), " << result.stats.iterations << " iterations";
  if (result.termination == Termination::kSolverFailure) {
    msg << ", the best start's solver failed";
  } else if (result.termination != Termination::kConverged) {
    msg << ", stopped: " << ToString(result.termination);
  }
  result.message = msg.str();
  return result;
}

}  // namespace grasp
