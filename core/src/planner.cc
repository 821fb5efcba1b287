#include "grasp/planner.h"

#include <Eigen/Geometry>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <optional>
#include <sstream>
#include <unordered_set>

#include "check.h"
#include "contact_jacobian.h"
#include "fit_solver.h"
#include "grasp/dexterity.h"
#include "grasp/inverse_kinematics.h"
#include "grasp/kinematics.h"
#include "grasp/validate.h"
#include "interior_point_solver.h"
#include "ipopt_solver.h"
#include "penalty_solver.h"
#include "search/certified_search.h"
#include "search/finger_cells.h"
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
// Starts of the object-blind search that looks for a COLLIDING answer's least-penetrating posture
// on the contacts (when the object-aware search found none clear on every contact).
constexpr int kBlindStarts = 4;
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

// The back end that found an answer (stats.solver): a Solver's name (plan_types.h), or the
// contact fit's, which no option selects.
enum class Backend { kInteriorPoint, kSlsqp, kIpopt, kPenalty, kContactFit };

std::string_view BackendName(Backend b) {
  switch (b) {
    case Backend::kInteriorPoint:
      return ToString(Solver::kInteriorPoint);
    case Backend::kSlsqp:
      return ToString(Solver::kSlsqp);
    case Backend::kIpopt:
      return ToString(Solver::kIpopt);
    case Backend::kPenalty:
      return ToString(Solver::kPenalty);
    case Backend::kContactFit:
      return "contact-fit";
  }
  return "";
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
  std::optional<Backend> backend;  ///< the back end that found it
  /// With an object: the least link clearance minus the required one (m; +∞ without an object).
  double margin = std::numeric_limits<double>::infinity();
  /// How far the palm origin is outside PlanOptions::palm_region (m) and its approach axis outside
  /// PlanOptions::approach's cone (rad); 0 inside or without them.
  double region_excess = 0.0;
  double approach_excess = 0.0;

  [[nodiscard]] bool reached() const { return max_residual <= kContactTolerance; }
  [[nodiscard]] bool clear() const { return margin >= -kClearanceTolerance; }
  [[nodiscard]] bool inside() const {
    return region_excess <= kRegionTolerance && approach_excess <= kRegionTolerance;
  }
  /// Inside the palm region and the approach cone first (an arm planner cannot use an answer
  /// outside them); then on every contact; then clear of the object; then the larger DXT (clear)
  /// or the smaller penetration (not clear); off a contact, the smaller residual; outside the
  /// region or cone, the nearer.
  [[nodiscard]] bool BetterThan(const Candidate& o) const {
    if (!o.valid) return valid;
    if (inside() != o.inside()) return inside();
    if (!inside() && region_excess + approach_excess != o.region_excess + o.approach_excess)
      return region_excess + approach_excess < o.region_excess + o.approach_excess;
    if (reached() != o.reached()) return reached();
    if (reached() && clear() != o.clear()) return clear();
    if (reached() && !clear()) return margin > o.margin + 1e-12;
    if (reached()) return dexterity > o.dexterity + 1e-12;
    return max_residual < o.max_residual;
  }
};

// Converged, on every contact, within limits and inside the palm region and approach cone.
bool Good(const Candidate& c) {
  return c.valid && c.reached() && c.clear() && c.inside() && c.dexterity >= 0.0 && c.converged;
}

// The approach cone's direction (unit, world) and the palm's approach axis in L (unit).
Eigen::Vector3d ApproachDirection(const ApproachCone& cone) { return cone.direction.normalized(); }
Eigen::Vector3d ApproachAxisL(const HandModel& model, const ApproachCone& cone) {
  return model.X_LF().linear() * cone.palm_axis.normalized();
}

// The angle (rad) between the palm's approach axis at R_WL and the cone's direction.
double ApproachAngle(const HandModel& model, const ApproachCone& cone, const Eigen::Matrix3d& R_WL) {
  const double c = std::clamp(ApproachDirection(cone).dot(R_WL * ApproachAxisL(model, cone)), -1.0, 1.0);
  return std::acos(c);
}

// How far the palm origin p lies outside the box (m, the largest per axis; 0 inside).
double RegionExcess(const PalmRegion& region, const Eigen::Vector3d& p) {
  return std::max(0.0, std::max((region.lower - p).maxCoeff(), (p - region.upper).maxCoeff()));
}

// True when the palm at X_WL lies on the boundary of PlanOptions::palm_region (within
// kBoundaryBand of a face) or has its approach axis on the cone's edge: a constraint of the
// region or the cone is active there.
constexpr double kBoundaryBand = 1e-5;
bool OnTheBoundary(const HandModel& model, const PlanOptions& options, const Eigen::Isometry3d& X_WL) {
  if (options.palm_region) {
    const Eigen::Vector3d p = X_WL.translation();
    const double inner = std::min((p - options.palm_region->lower).minCoeff(), (options.palm_region->upper - p).minCoeff());
    if (inner <= kBoundaryBand) return true;
  }
  return options.approach &&
         ApproachAngle(model, *options.approach, X_WL.linear()) >= options.approach->max_angle - kBoundaryBand;
}

// The palm pose's region and approach excesses (PlanOptions::palm_region, approach).
void CheckPalm(const HandModel& model, const PlanOptions& options, Candidate& c) {
  c.region_excess = options.palm_region ? RegionExcess(*options.palm_region, c.p_WL) : 0.0;
  c.approach_excess =
      options.approach ? std::max(0.0, ApproachAngle(model, *options.approach, c.R_WL) - options.approach->max_angle)
                       : 0.0;
}

// Which fingers of the model the targets name.
std::vector<bool> ContactingFingers(const HandModel& model, const std::vector<FingerTarget>& targets) {
  std::vector<bool> contacting(model.fingers().size(), false);
  for (const FingerTarget& t : targets) contacting[t.finger] = true;
  return contacting;
}

// The object a search keeps the links out of (or none) and the clearance it requires.
struct ObjectCheck {
  const GraspObject* object = nullptr;
  double clearance = 0.0;
  bool bodies = false;  // PlanOptions::collision_bodies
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
                   const std::vector<FingerTarget>& targets, const SolveOutcome& outcome, const ObjectCheck& object,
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
  if (c.valid && object.object != nullptr && !object.object->empty()) {
    for (const FingerClearance& f : FingerClearances(model, X_WL, model.JointPositions(c.q), *object.object,
                                                     ContactingFingers(model, targets), object.bodies))
      c.margin = std::min(c.margin, f.clearance - object.clearance);
    if (std::isnan(c.margin)) c.valid = false;
  }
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
  std::optional<Termination> stopped;  // the limit that cut the search short; none: it ran to its end
  std::vector<Candidate> good;  // with PlanOptions::max_grasps > 1: every Good answer found
  bool warm = false;  // the answer is the warm start's own solve
};

// What one multi-start search runs. `first`, when given, replaces start 0 (a warm start, or the
// mapping's start already solved). orientation_bound > 0: the orientation is free within that
// angle of X_WL_start's (the NLP back ends; where the contacts fix even the free palm, the contact
// fit keeps it fixed). `warm`: `first` is a previous answer, solved alone.
struct SearchSpec {
  const HandModel& model;
  const Eigen::Isometry3d& X_WL_start;
  const std::vector<FingerTarget>& targets;
  const PlanOptions& options;
  const SolveLimits& limits;
  int num_starts = 1;
  Backend backend = Backend::kInteriorPoint;
  double orientation_bound = 0.0;
  const PalmPoint* first = nullptr;
  bool warm = false;
  ObjectCheck object;   // every answer is checked against it
  bool keep_out = true;  // and the NLP keeps the links out of it
  bool alternatives = false;  // collect every Good answer (PlanOptions::max_grasps > 1)
  // No human hand: the perturbed starts' palms are fitted to the contacts from random postures
  // (FitPalm) rather than moved about the start's.
  bool fitted_starts = false;
};

PalmConstraint MakePalmConstraint(const HandModel& model, const PlanOptions& options) {
  PalmConstraint c;
  c.region = options.palm_region;
  if (options.approach && options.approach->max_angle < M_PI) {
    c.approach = true;
    c.direction = ApproachDirection(*options.approach);
    c.axis_L = ApproachAxisL(model, *options.approach);
    c.cos_max_angle = std::cos(options.approach->max_angle);
  }
  return c;
}

// A start's palm is moved well inside the region (90% of its half-size), not onto its edge: the
// start's IK reaches from there, and the NLP begins away from the region rows' bounds.
constexpr double kStartInRegion = 0.9;

// The contacting fingertips at joint positions theta (palm frame) against their contacts (world):
// their means, and the rotation that best turns the one set onto the other in least squares
// (Umeyama/Kabsch, no scaling; identity with fewer than two contacts, which leave it free).
struct TipFit {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d tips_L = Eigen::Vector3d::Zero();
  Eigen::Vector3d contacts_W = Eigen::Vector3d::Zero();
  /// The palm origin that puts the tips' mean on the contacts' with the palm turned by R_WL.
  [[nodiscard]] Eigen::Vector3d Origin(const Eigen::Matrix3d& R_WL) const { return contacts_W - R_WL * tips_L; }
};

TipFit FitTips(const HandModel& model, const std::vector<FingerTarget>& targets, const Eigen::VectorXd& theta) {
  const Eigen::Index n = static_cast<Eigen::Index>(targets.size());
  Eigen::Matrix3Xd tips_L(3, n), contacts_W(3, n);
  for (Eigen::Index k = 0; k < n; ++k) {
    tips_L.col(k) = FingertipPosition(model, targets[k].finger, theta);
    contacts_W.col(k) = targets[k].p_WC;
  }
  TipFit fit;
  fit.tips_L = tips_L.rowwise().mean();
  fit.contacts_W = contacts_W.rowwise().mean();
  if (n >= 2) fit.R = Eigen::umeyama(tips_L, contacts_W, false).topLeftCorner<3, 3>();
  return fit;
}

class MultiStartSearch {
 public:
  MultiStartSearch(const SearchSpec& spec, SolveStats& stats)
      : spec_(spec),
        model_(spec.model),
        stats_(stats),
        penalty_(spec.backend == Backend::kPenalty),
        q_seed_(IkSeed(model_, spec.targets)),
        random_(spec.options.seed),
        q_ref_(StepReference(spec.options)),
        fit_(!penalty_ && FixesPosture(model_, spec.targets, !penalty_ && spec.orientation_bound > 0.0)),
        object_constraint_{spec.object.object, spec.object.clearance, ContactingFingers(model_, spec.targets),
                           spec.object.bodies},
        palm_constraint_(MakePalmConstraint(model_, spec.options)),
        problem_(model_, spec.X_WL_start.linear(), spec.targets, model_.MidRangeVariables(),
                 GraspProblemOptions{
                     q_ref_,
                     q_ref_ != nullptr ? spec.options.max_joint_step : 0.0,
                     !penalty_ && spec.orientation_bound > 0.0 && !fit_ ? spec.orientation_bound : 0.0,
                     // The NLP back ends keep the links out of the object; the contact fit has no
                     // freedom left to, and the penalty baseline stays the paper's (object-blind).
                     !penalty_ && !fit_ && spec.keep_out ? &object_constraint_ : nullptr,
                     // The palm region and approach cone: rows of the NLP back ends (the contact
                     // fit is checked against them, not constrained).
                     !penalty_ && !fit_ ? &palm_constraint_ : nullptr,
                 }),
        used_(UsedVariables(model_, spec.targets)),
        sigma_(0.25 * model_.characteristic_length()),
        backend_(fit_ ? Backend::kContactFit : spec.backend),
        // An answer outside the limits (or off a contact) may be a local optimum: then keep trying,
        // up to kExtraStartFactor times as many starts, until one is within limits.
        // With an object the extra rounds are not run: there an answer outside the limits is most
        // often the object's doing (every posture within them passes through it), which more starts
        // do not change, and each start costs several times an object-free one.
        max_starts_(penalty_ || object_constraint_.object != nullptr
                        ? spec.num_starts
                        : spec.num_starts * PlanOptions::kExtraStartFactor) {
    model_.VariableBounds(lo_, hi_);
    start_ik_.max_iterations = kStartIkIterations;  // a start need not be polished: near enough
  }

  SearchOutcome Run() {
    if (backend_ != Backend::kInteriorPoint) {
      SolveEachStart();
    } else if (spec_.warm) {
      SolveWarm();
    } else {
      SolveCoarseToFine();
    }
    return out_;
  }

 private:
  // Start s (called in order, s = 0, 1, ...). Start 0: the mapping's palm with IK from the rest
  // posture (or `first`). Every later start is a seeded perturbation: IK from a random posture of
  // the contacting fingers (another IK branch), and on odd starts at a moved palm too (turned as
  // well, uniformly within the bound, when its orientation is free).
  PalmPoint MakeStart(int s) {
    PalmPoint start;
    if (s == 0 && spec_.first != nullptr) {
      start = *spec_.first;
      start.rotation = problem_.WithinBound(start.rotation);
    } else {
      Eigen::Isometry3d X_WL = spec_.X_WL_start;
      Eigen::VectorXd seed = q_seed_;
      if (s > 0) {
        if (s % 2 == 1 && !spec_.fitted_starts) MovePalm(X_WL, start);
        for (int v = 0; v < model_.num_variables(); ++v)
          if (used_[v] && lo_[v] <= hi_[v]) seed[v] = lo_[v] + (hi_[v] - lo_[v]) * random_.Uniform();
        if (s % 2 == 1 && spec_.fitted_starts) FitPalm(seed, X_WL, start);
      }
      start.p_WL = X_WL.translation();
      if (!penalty_ && spec_.options.palm_region) {
        const PalmRegion& region = *spec_.options.palm_region;
        start.p_WL = ClampIntoBox(start.p_WL, 0.5 * (region.lower + region.upper), 0.5 * (region.upper - region.lower),
                                  kStartInRegion);
        X_WL.translation() = start.p_WL;
      }
      if (!start_solver_) start_solver_.emplace(model_, spec_.targets);
      start.q = start_solver_->Solve(X_WL, seed, start_ik_).q;
    }
    if (q_ref_ != nullptr) ClampToStep(start.q, *q_ref_, 0.9 * spec_.options.max_joint_step, &used_);
    start.t = HandDexterity(model_, model_.JointPositions(start.q));
    return start;
  }

  // A perturbed palm: moved by a normal step of sigma_ per axis and, when the orientation is free,
  // turned by an angle uniform in [0, bound] about a random axis.
  void MovePalm(Eigen::Isometry3d& X_WL, PalmPoint& start) {
    X_WL.translation() += sigma_ * Eigen::Vector3d(random_.Normal(), random_.Normal(), random_.Normal());
    if (!problem_.free_orientation()) return;
    const Eigen::Vector3d axis = Eigen::Vector3d(random_.Normal(), random_.Normal(), random_.Normal()).normalized();
    start.rotation = std::sin(0.5 * spec_.orientation_bound * random_.Uniform()) * axis;
    X_WL.linear() = problem_.Orientation(start.rotation);
  }

  // The palm that best fits the contacting fingertips at posture q onto their contacts (Kabsch;
  // with the orientation fixed, the translation alone), its turn kept within the bound.
  void FitPalm(const Eigen::VectorXd& q, Eigen::Isometry3d& X_WL, PalmPoint& start) {
    const TipFit fit = FitTips(model_, spec_.targets, model_.JointPositions(q));
    if (problem_.free_orientation() && spec_.targets.size() >= 2) {
      start.rotation = problem_.WithinBound(RotationParameter(spec_.X_WL_start.linear(), fit.R));
      X_WL.linear() = problem_.Orientation(start.rotation);
    }
    X_WL.translation() = fit.Origin(X_WL.linear());
  }

  // alternative_only: a solve run for PlanOptions::max_grasps alone, kept out of this search's best.
  void Consider(const SolveOutcome& outcome, bool alternative_only = false) {
    stats_.iterations += outcome.iterations;
    const Eigen::Matrix3d R_WL = problem_.Orientation(problem_.WithinBound(outcome.x.rotation));
    Candidate c =
        Evaluate(model_, R_WL, spec_.targets, outcome, spec_.object, q_ref_, spec_.options.max_joint_step);
    CheckPalm(model_, spec_.options, c);
    c.backend = backend_;
    if (spec_.alternatives && Good(c)) out_.good.push_back(c);
    if (!alternative_only && c.BetterThan(out_.best)) out_.best = c;
  }

  // Extra starts only for answers that reach every contact outside the limits: an unreachable
  // contact is diagnosed by the caller instead.
  [[nodiscard]] bool WantMore() const {
    return out_.best.valid && out_.best.reached() && out_.best.dexterity < 0.0;
  }

  // SLSQP, Ipopt, the penalty baseline and the contact fit: every start solved to its end.
  void SolveEachStart() {
    for (int s = 0; s < max_starts_; ++s) {
      if (s >= spec_.num_starts && !WantMore()) break;
      if ((out_.stopped = spec_.limits.Check())) break;
      const PalmPoint start = MakeStart(s);
      ++stats_.starts;
      switch (backend_) {
        case Backend::kSlsqp:
          Consider(SolveWithSlsqp(problem_, start, spec_.limits));
          break;
        case Backend::kIpopt:
          Consider(SolveWithIpopt(problem_, start, spec_.limits));
          break;
        case Backend::kPenalty:
          Consider(SolveWithPenalty(model_, spec_.X_WL_start.linear(), spec_.targets, start, spec_.limits));
          break;
        case Backend::kContactFit:
          Consider(SolveByContactFit(problem_, start, spec_.limits));
          break;
        case Backend::kInteriorPoint:
          break;
      }
    }
  }

  // A previous answer: near the end of the central path, one full interior-point solve.
  void SolveWarm() {
    InteriorPointOptions o;
    o.initial_mu = 1e-3;
    o.initial_slack = 1e-2;
    ++stats_.starts;
    out_.stopped = spec_.limits.Check();
    if (!out_.stopped) Consider(SolveWithInteriorPoint(problem_, MakeStart(0), spec_.limits, o));
  }

  // The interior-point fast path, coarse to fine: every start is solved only until the barrier
  // parameter is down to kCoarseMu (most of a full solve's iterations), where t ranks the starts'
  // basins; only the best kRefined go on to the end. Rounds of num_starts while WantMore().
  void SolveCoarseToFine() {
    for (int s = 0; s < max_starts_; s += spec_.num_starts) {
      if (s > 0 && !WantMore()) break;
      std::vector<Coarse> ranked;
      if (!SolveCoarse(s, ranked)) {
        // Out of time (or cancelled) among the coarse solves: their points are the answers there are.
        for (const Coarse& c : ranked) Consider(c.outcome);
        return;
      }
      std::stable_sort(ranked.begin(), ranked.end(), [](const Coarse& a, const Coarse& b) { return a.score > b.score; });
      for (size_t k = 0; k < ranked.size() && k < static_cast<size_t>(kRefined); ++k) {
        if ((out_.stopped = spec_.limits.Check())) return;
        if (ranked[k].outcome.converged) {
          Consider(ranked[k].outcome);
          continue;
        }
        Consider(SolveWithInteriorPoint(problem_, ranked[k].outcome.x, spec_.limits, InteriorPointOptions{},
                                        &ranked[k].state));
      }
      if (spec_.alternatives) RefineAlternatives(ranked);
    }
  }

  struct Coarse {
    double score;
    SolveOutcome outcome;
    InteriorPointState state;
  };

  // PlanOptions::max_grasps > 1: every other coarse start that got to kCoarseMu is refined too
  // (distinct optima cannot be told apart before), apart from the search: it goes on from the
  // default's answer as it would (a free search starts from the fixed one), and PlanGrasp takes a
  // better optimum found here as the answer at the end. A limit (time budget, cancellation) ends the
  // alternatives, not the answer.
  void RefineAlternatives(std::vector<Coarse>& ranked) {
    for (size_t k = kRefined; k < ranked.size(); ++k) {
      if (!ranked[k].outcome.paused && !ranked[k].outcome.converged) return;  // failed early: ranked last
      if (const std::optional<Termination> limit = spec_.limits.Check()) {
        stats_.alternatives_stopped = *limit;
        return;
      }
      Consider(ranked[k].outcome.converged
                   ? ranked[k].outcome
                   : SolveWithInteriorPoint(problem_, ranked[k].outcome.x, spec_.limits, InteriorPointOptions{},
                                            &ranked[k].state),
               true);
    }
  }

  // Starts s .. s + num_starts − 1 solved to kCoarseMu into `ranked`; false when the limits stopped it.
  bool SolveCoarse(int s, std::vector<Coarse>& ranked) {
    InteriorPointOptions coarse;
    coarse.stop_mu = kCoarseMu;
    for (int k = s; k < s + spec_.num_starts; ++k) {
      if ((out_.stopped = spec_.limits.Check())) return false;
      Coarse c;
      c.outcome = SolveWithInteriorPoint(problem_, MakeStart(k), spec_.limits, coarse, nullptr, &c.state);
      ++stats_.starts;
      stats_.iterations += c.outcome.iterations;
      c.outcome.iterations = 0;
      // A start that failed before kCoarseMu ranks below every one that got there.
      c.score = c.outcome.x.t - (c.outcome.paused || c.outcome.converged ? 0.0 : 1e6);
      ranked.push_back(std::move(c));
    }
    return true;
  }

  const SearchSpec& spec_;
  const HandModel& model_;
  SolveStats& stats_;
  const bool penalty_;
  const Eigen::VectorXd q_seed_;  // IkSeed: the contacting fingers at rest, the others at mid-range
  Eigen::VectorXd lo_, hi_;
  Random random_;
  const Eigen::VectorXd* q_ref_;  // the step bound's reference (streams), or null
  const bool fit_;
  const ObjectConstraint object_constraint_;
  const PalmConstraint palm_constraint_;
  GraspProblem problem_;
  const std::vector<bool> used_;
  const double sigma_;
  const Backend backend_;
  const int max_starts_;
  IkOptions start_ik_;
  std::optional<FingerIkSolver> start_solver_;  // the starts' IK, made at the first
  SearchOutcome out_;
};

SearchOutcome MultiStart(const SearchSpec& spec, SolveStats& stats) { return MultiStartSearch(spec, stats).Run(); }

// Everything the phases of one PlanGrasp share.
struct PlanContext {
  const HandModel& model;
  const PlanRequest& request;
  const PlanOptions& options;
  SolveLimits limits;
  std::vector<FingerTarget> targets;
  MappingResult mapping;
  IkResult start_ik;  // the mapping's palm with IK from the rest posture: start 0 of a cold search
  Backend primary = Backend::kInteriorPoint;
  int num_starts = 1;
  bool human = true;   // PlanRequest::human given (else the start is FitPalmToContacts)
  bool free = false;   // Orientation::kFree with a positive bound, or no human hand
  double bound = 0.0;  // the orientation bound when free, else 0
  ObjectCheck object;  // the request's object, when it has one
  bool keep_out = true;  // false: an object-blind search (whose answers are still checked)

  // `with`: options other than the request's (they must outlive the spec).
  [[nodiscard]] SearchSpec Spec(const std::vector<FingerTarget>& of, int starts, Backend backend,
                                double orientation_bound, const PalmPoint* first = nullptr,
                                bool warm = false, const PlanOptions* with = nullptr) const {
    SearchSpec spec{model, mapping.X_WL, of,   with != nullptr ? *with : options, limits, starts, backend, orientation_bound,
                    first, warm,         object, keep_out};
    spec.fitted_starts = !human;
    return spec;
  }
};

Backend PrimaryBackend(Solver solver) {
  switch (solver) {
    case Solver::kPenalty:
      return Backend::kPenalty;
    case Solver::kIpopt:
      return Backend::kIpopt;
    case Solver::kSlsqp:
      return Backend::kSlsqp;
    case Solver::kAuto:
    case Solver::kInteriorPoint:
      break;
  }
  return Backend::kInteriorPoint;
}

// The paper's method starts once, from the mapping; the NLP gets several starts by default.
int StartsFor(const PlanOptions& options, Backend primary) {
  if (options.num_starts > 0) return options.num_starts;
  switch (primary) {
    case Backend::kPenalty:
      return 1;
    case Backend::kIpopt:
      return PlanOptions::kDefaultStarts;
    case Backend::kSlsqp:
      return PlanOptions::kDefaultSlsqpStarts;
    default:
      return PlanOptions::kDefaultFastStarts;
  }
}

// Without a human hand (an arm planner's request): the start's palm pose is the rigid motion that
// best fits the contacting fingertips at the search's seed posture (the contacting fingers at
// rest, IkSeed) onto their contacts, in least squares (Umeyama/Kabsch, no scaling). With one or two
// contacts the fit leaves a rotation free, which the free orientation search then explores.
MappingResult FitPalmToContacts(const HandModel& model, const std::vector<FingerTarget>& targets) {
  const TipFit fit = FitTips(model, targets, model.JointPositions(IkSeed(model, targets)));
  MappingResult m;
  m.p_WC = fit.contacts_W;
  m.scale = 1.0;
  m.X_WL.linear() = fit.R;
  m.X_WL.translation() = fit.Origin(fit.R);
  m.X_WF = m.X_WL * model.X_LF();
  return m;
}

PlanContext MakeContext(const HandModel& model, const PlanRequest& request, Clock::time_point started) {
  const PlanOptions& options = request.options;
  PlanContext p{model, request, options, {}, {}, {}, {}, Backend::kInteriorPoint, 1, true, false, 0.0, {}};
  p.limits.stop = options.stop;
  p.limits.max_iterations = options.max_iterations;
  if (options.deadline) p.limits.deadline = *options.deadline;
  if (options.time_budget) p.limits.deadline = std::min(p.limits.deadline, started + *options.time_budget);
  std::vector<Eigen::Vector3d> points;
  for (const ContactPoint& c : request.contacts) {
    p.targets.push_back({model.FindFinger(c.finger), c.p_WC});
    points.push_back(c.p_WC);
  }
  p.mapping = request.human ? MapHumanToRobot(model, points, *request.human, options.scale)
                            : FitPalmToContacts(model, p.targets);
  p.start_ik = SolveFingerIk(model, p.mapping.X_WL, p.targets, IkSeed(model, p.targets));
  p.primary = PrimaryBackend(options.solver);
  p.num_starts = StartsFor(options, p.primary);
  p.human = request.human.has_value();
  p.free = !p.human || (options.orientation == Orientation::kFree && options.max_orientation_change > 0.0);
  p.bound = !p.human ? kMaxOrientationChange : p.free ? options.max_orientation_change : 0.0;
  if (!request.object.empty())
    p.object = {&request.object, options.object_clearance, options.collision_bodies};
  // The palm's approach axis turns at most p.bound from the human palm's: a cone beyond that is a
  // contradiction in the request (with the orientation fixed, every finger could reach and the
  // answer would still be UNREACHABLE), refused before any search.
  if (options.approach && p.human) {
    const double angle = ApproachAngle(model, *options.approach, p.mapping.X_WL.linear());
    std::ostringstream allowed;
    if (p.free) {
      allowed << " plus options.max_orientation_change " << p.bound;
    } else {
      allowed << " with the orientation fixed";
    }
    GRASP_CHECK_ARG(angle <= options.approach->max_angle + p.bound + kRegionTolerance,
                    "options.approach: the palm's approach axis at the human palm's orientation is "
                        << angle << " rad from options.approach.direction, beyond max_angle " << options.approach->max_angle
                        << allowed.str()
                        << ": no orientation allowed meets the cone (use ORIENTATION_MODE_FREE with a larger "
                           "max_orientation_change, or widen the cone)");
  }
  return p;
}

bool AllReached(const PlanResult& result) {
  return std::all_of(result.fingers.begin(), result.fingers.end(), [](const FingerOutcome& f) { return f.reached; });
}

// The cold multi-start from `first` (with the orientation free within orientation_bound, or fixed).
// SOLVER_AUTO: where the fast path does not end converged, on every contact and within limits,
// Ipopt searches too and the better answer wins. A free search's answer replaces a good fixed one
// only if it is good too (a more dexterous answer from a solve stopped by its iteration limit
// would turn OPTIMAL into FEASIBLE).
void SearchCold(const PlanContext& p, double orientation_bound, const PalmPoint& first, SearchOutcome& search,
                SolveStats& stats) {
  // With the orientation free, the fixed search's optima are not the free problem's: only the free
  // search looks for alternatives (the fixed one would refine its coarse starts for nothing).
  const bool alternatives = p.options.max_grasps > 1 && (!p.free || orientation_bound > 0.0);
  SearchSpec spec = p.Spec(p.targets, p.num_starts, p.primary, orientation_bound, &first);
  spec.alternatives = alternatives;
  const SearchOutcome cold = MultiStart(spec, stats);
  search.good.insert(search.good.end(), cold.good.begin(), cold.good.end());
  const bool keep_good = orientation_bound > 0.0 && Good(search.best) && !Good(cold.best);
  if (!keep_good && (cold.best.BetterThan(search.best) || !search.best.valid)) search.best = cold.best;
  search.stopped = cold.stopped;
  // Nor where the fast path's best is on every contact but not clear of the object: its 16 starts
  // found no clear posture, and Ipopt's 8 on the same rows cost several times as much for the same
  // infeasibility. (The object-blind search for a COLLIDING answer needs no second back end either:
  // it looks only for the least-penetrating posture on the contacts.)
  const bool blocked_by_object = search.best.valid && search.best.reached() && !search.best.clear();
  if (p.options.solver != Solver::kAuto || Good(search.best) || search.stopped ||
      search.best.backend == Backend::kContactFit || !p.keep_out || blocked_by_object)
    return;
  SearchSpec fallback_spec =
      p.Spec(p.targets, StartsFor(p.options, Backend::kIpopt), Backend::kIpopt, orientation_bound, &first);
  fallback_spec.alternatives = alternatives;
  const SearchOutcome fallback = MultiStart(fallback_spec, stats);
  search.good.insert(search.good.end(), fallback.good.begin(), fallback.good.end());
  if (fallback.best.BetterThan(search.best) || (Good(fallback.best) && !Good(search.best))) search.best = fallback.best;
  search.stopped = fallback.stopped;
}

// A warm start (a previous answer, e.g. the last frame of a stream) is tried alone first; when it
// ends good, that is the answer. Else the cold search, fixed and then (Orientation::kFree) free
// from the fixed answer, so a free orientation is never worse than the fixed one.
SearchOutcome Search(const PlanContext& p, SolveStats& stats) {
  SearchOutcome search;
  if (p.options.warm_start) {
    PalmPoint first;
    first.p_WL = p.options.warm_start->p_WL;
    first.q = p.options.warm_start->q;
    if (p.free && p.options.warm_start->R_WL)
      first.rotation = RotationParameter(p.mapping.X_WL.linear(), *p.options.warm_start->R_WL);
    search = MultiStart(p.Spec(p.targets, 1, p.primary, p.bound, &first, true), stats);
    search.warm = true;
    if (Good(search.best) || search.stopped) return search;
    search.warm = false;
  }
  PalmPoint mapped;
  mapped.p_WL = p.mapping.X_WL.translation();
  mapped.q = p.start_ik.q;
  SearchCold(p, 0.0, mapped, search, stats);
  if (p.free && !search.stopped) {
    PalmPoint fixed = mapped;
    if (search.best.valid) {
      fixed.p_WL = search.best.p_WL;
      fixed.q = search.best.q;
    }
    SearchCold(p, p.bound, fixed, search, stats);
  }
  return search;
}

// Unreachable: find which contacts are at fault. Drop, one at a time, the contact whose removal
// helps most (all the rest reached first, then the best DXT), until the rest are reached; the
// answer is then the grasp of the reachable contacts, and each dropped finger reaches as close as
// it can at that palm pose.
void DiagnoseUnreachable(const PlanContext& p, Candidate& best, std::optional<Termination>& stopped,
                         SolveStats& stats) {
  std::vector<bool> dropped(p.targets.size(), false);
  std::vector<size_t> kept(p.targets.size());
  for (size_t k = 0; k < kept.size(); ++k) kept[k] = k;
  while (kept.size() > 1) {
    Candidate best_subset;
    size_t best_drop = 0;
    for (size_t d = 0; d < kept.size(); ++d) {
      std::vector<FingerTarget> subset;
      for (size_t k : kept)
        if (k != kept[d]) subset.push_back(p.targets[k]);
      const SearchOutcome o =
          MultiStart(p.Spec(subset, std::min(p.num_starts, kDiagnosisStarts), p.primary, 0.0), stats);
      if (o.stopped) stopped = o.stopped;
      if (o.best.BetterThan(best_subset)) {
        best_subset = o.best;
        best_drop = d;
      }
    }
    if (!best_subset.valid) break;
    dropped[kept[best_drop]] = true;
    kept.erase(kept.begin() + static_cast<std::ptrdiff_t>(best_drop));
    best = best_subset;
    if (best.reached() || stopped) break;
  }
  std::vector<FingerTarget> far;
  for (size_t k = 0; k < p.targets.size(); ++k)
    if (dropped[k]) far.push_back(p.targets[k]);
  Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();
  X_WL.linear() = best.R_WL;
  X_WL.translation() = best.p_WL;
  best.q = SolveFingerIk(p.model, X_WL, far, best.q).q;
  if (const Eigen::VectorXd* q_ref = StepReference(p.options))  // as close as the step bound allows
    ClampToStep(best.q, *q_ref, p.options.max_joint_step);
  best.converged = false;
}

// Nothing solved (time up before the first start, or solver failures): the start itself.
Candidate StayAtStart(const PlanContext& p) {
  SolveOutcome from_start;
  const Eigen::VectorXd* q_ref = StepReference(p.options);  // a step bound: stay where it was
  from_start.x.p_WL = q_ref != nullptr ? p.options.warm_start->p_WL : p.mapping.X_WL.translation();
  from_start.x.q = q_ref != nullptr ? *q_ref : p.start_ik.q;
  // ... at the warm start's orientation too, as near as the bound allows, when it is free.
  const Eigen::Matrix3d R_WL = p.mapping.X_WL.linear();
  Eigen::Matrix3d R_start = R_WL;
  if (q_ref != nullptr && p.free && p.options.warm_start->R_WL)
    R_start = RotationFromParameter(
        R_WL, ClampRotationParameter(RotationParameter(R_WL, *p.options.warm_start->R_WL), p.bound));
  Candidate best = Evaluate(p.model, R_start, p.targets, from_start, p.object, q_ref, p.options.max_joint_step);
  CheckPalm(p.model, p.options, best);
  best.converged = false;
  best.termination = Termination::kSolverFailure;  // unless the search was cut short
  return best;
}

// The mapping's start: its posture and dexterity.
void AssembleStart(const PlanContext& p, PlanResult& result) {
  result.X_WL_initial = p.mapping.X_WL;
  result.stats.scale = p.mapping.scale;
  result.theta_initial = p.model.JointPositions(p.start_ik.q);
  result.initial_dexterity = HandDexterity(p.model, result.theta_initial);
  result.initial_joint_dexterity = JointDexterities(p.model, result.theta_initial);
}

// The answer `best`: pose, posture, dexterity, fingers, termination and status.
void AssembleAnswer(const PlanContext& p, const Candidate& best, std::optional<Termination> stopped,
                    PlanResult& result) {
  const HandModel& model = p.model;
  result.stats.solver = std::string(BackendName(best.backend.value_or(p.primary)));
  result.X_WL.linear() = best.R_WL;
  result.X_WL.translation() = best.p_WL;
  result.orientation_change =
      Eigen::AngleAxisd(Eigen::Matrix3d(p.mapping.X_WL.linear().transpose() * best.R_WL)).angle();
  result.q = best.q;
  result.theta = model.JointPositions(best.q);
  result.dexterity = HandDexterity(model, result.theta, &result.limiting_joint);
  result.joint_dexterity = JointDexterities(model, result.theta);
  for (size_t k = 0; k < p.targets.size(); ++k) {
    FingerOutcome f;
    f.name = p.request.contacts[k].finger;
    f.p_WT = result.X_WL * FingertipPosition(model, p.targets[k].finger, result.theta);
    const Eigen::Vector3d d = f.p_WT - p.targets[k].p_WC;
    f.residual = d.norm();
    if (std::isinf(f.residual)) f.residual = d.stableNorm();  // norm() overflows beyond ~1e154 m
    f.reached = f.residual <= kContactTolerance;
    result.fingers.push_back(f);
  }
  bool clear = true;
  if (p.object.object != nullptr) {
    result.clearances = FingerClearances(model, result.X_WL, result.theta, *p.object.object,
                                         ContactingFingers(model, p.targets), p.object.bodies);
    for (size_t k = 0; k < p.targets.size(); ++k)
      result.fingers[k].clearance = result.clearances[p.targets[k].finger].clearance;
    for (const FingerClearance& c : result.clearances)
      clear = clear && c.clearance >= p.object.clearance - kClearanceTolerance;
  }
  // The search's own stop (time budget, cancelled) first; else how the best start's solve ended.
  result.termination = stopped          ? *stopped
                       : best.converged ? Termination::kConverged
                                        : best.termination;
  const bool all_reached = AllReached(result);
  const bool within_limits = WithinLimits(model, result.theta);
  const bool inside = best.inside();  // CheckPalm'd where every candidate is made (Consider, StayAtStart)
  const bool cut_short =
      result.termination == Termination::kTimeBudget || result.termination == Termination::kCancelled;
  if (cut_short) {  // no statement about the problem: the search did not end
    result.status =
        all_reached && within_limits && clear && inside ? PlanStatus::kFeasible : PlanStatus::kIncomplete;
  } else if (!all_reached || !inside) {  // outside the region or cone: unreachable from where it may be
    result.status = PlanStatus::kUnreachable;
  } else if (!clear) {
    result.status = PlanStatus::kColliding;
  } else if (!within_limits) {
    // On every contact only outside the limits. Where the palm region or the approach cone holds
    // the palm on its boundary, the region is what keeps the fingers from their contacts within
    // limits: not reachable from inside (as PlanOptions promises), UNREACHABLE; else the limits.
    result.status = OnTheBoundary(model, p.options, result.X_WL) ? PlanStatus::kUnreachable : PlanStatus::kLimitsViolated;
  } else {
    result.status = best.converged ? PlanStatus::kOptimal : PlanStatus::kFeasible;  // not cut short: converged
  }
}

// The pre-grasp of a grasp at X_WL, q (PlanOptions::pre_grasp_distance).
PreGrasp PreGraspOf(const PlanContext& p, const Eigen::Isometry3d& X_WL, const Eigen::VectorXd& q) {
  std::vector<PreGraspContact> contacts;
  for (size_t k = 0; k < p.targets.size(); ++k)
    contacts.push_back({p.targets[k].finger, p.targets[k].p_WC, p.request.contacts[k].n_W});
  // With an approach cone the hand withdraws against the axis the cone constrains (the way it
  // approached), not from the contacts' centroid.
  std::optional<Eigen::Vector3d> approach_axis_W;
  if (p.options.approach) approach_axis_W = X_WL.linear() * ApproachAxisL(p.model, *p.options.approach);
  return ComputePreGrasp(p.model, X_WL, q, contacts, p.options.pre_grasp_distance, p.object.object,
                         p.object.clearance, approach_axis_W);
}

// Two palm poses at least the separation apart, in position or in orientation.
bool Distinct(const PlanOptions& o, const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  if ((a.translation() - b.translation()).norm() >= o.min_grasp_separation_position) return true;
  const double angle = Eigen::AngleAxisd(Eigen::Matrix3d(a.linear().transpose() * b.linear())).angle();
  return angle >= o.min_grasp_separation_orientation;
}

// The alternatives: the search's Good answers, best DXT first, each OPTIMAL by the answer's own
// assembly and distinct from the answer and from every alternative taken before it.
void AssembleAlternatives(const PlanContext& p, std::vector<Candidate> good, PlanResult& result) {
  std::stable_sort(good.begin(), good.end(),
                   [](const Candidate& a, const Candidate& b) { return a.dexterity > b.dexterity; });
  std::vector<Eigen::Isometry3d> taken{result.X_WL};
  for (const Candidate& c : good) {
    if (static_cast<int>(result.alternatives.size()) + 1 >= p.options.max_grasps) break;
    PlanResult r;
    AssembleAnswer(p, c, std::nullopt, r);
    if (r.status != PlanStatus::kOptimal) continue;
    if (!std::all_of(taken.begin(), taken.end(), [&](const Eigen::Isometry3d& t) { return Distinct(p.options, t, r.X_WL); }))
      continue;
    taken.push_back(r.X_WL);
    GraspAlternative a;
    a.X_WL = r.X_WL;
    a.q = r.q;
    a.theta = r.theta;
    a.joint_dexterity = r.joint_dexterity;
    a.dexterity = r.dexterity;
    a.limiting_joint = r.limiting_joint;
    a.orientation_change = r.orientation_change;
    a.fingers = std::move(r.fingers);
    a.clearances = std::move(r.clearances);
    if (p.options.pre_grasp_distance > 0.0) a.pre_grasp = PreGraspOf(p, a.X_WL, a.q);
    result.alternatives.push_back(std::move(a));
  }
}

// Starts of each local search beside a grasp (BesideTheAnswer), and the grasps searched beside.
constexpr int kBesideStarts = 4;
constexpr int kBesideCentres = 3;

bool Distinct(const PlanOptions& o, const Eigen::Isometry3d& a, const Eigen::Isometry3d& b);

// PlanOptions::max_grasps > 1: the best grasp beyond each face of the cube of half-side
// min_grasp_separation_position about the answer's palm origin. Six local searches, each with the
// palm region a box there (a slab from the face outwards, 5 separations deep and wide, within the
// request's own palm region), the first start the grasp moved onto the face; every posture there is
// distinct from that grasp by position. While fewer distinct grasps than asked for are known, the
// same beside the best new one (kBesideCentres grasps at most). Their Good answers join `good`.
void BesideTheAnswer(const PlanContext& p, const PlanResult& result, std::vector<Candidate>& good, SolveStats& stats) {
  const double sep = p.options.min_grasp_separation_position;
  if (!(sep > 0.0) || p.options.solver == Solver::kPenalty) return;
  const double width = 5.0 * std::max(sep, kMinRegionSize);
  struct Centre {
    Eigen::Isometry3d X_WL;
    Eigen::VectorXd q;
  };
  std::vector<Centre> centres{{result.X_WL, result.q}};
  std::vector<Eigen::Isometry3d> taken{result.X_WL};
  const size_t first_new = good.size();
  const auto stopped = [&stats](std::optional<Termination> limit) {  // a limit ends it, saying which
    if (limit) stats.alternatives_stopped = *limit;
    return limit.has_value();
  };
  auto pose = [](const Candidate& c) {
    Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
    X.linear() = c.R_WL;
    X.translation() = c.p_WL;
    return X;
  };
  for (size_t centre = 0; centre < centres.size() && centre < static_cast<size_t>(kBesideCentres); ++centre) {
    const Eigen::Vector3d t = centres[centre].X_WL.translation();
    for (int axis = 0; axis < 3; ++axis) {
      for (const double side : {1.0, -1.0}) {
        if (stopped(p.limits.Check())) return;
        PalmRegion box{t.array() - width, t.array() + width};
        if (side > 0.0) {
          box.lower[axis] = t[axis] + sep;
          box.upper[axis] = t[axis] + sep + width;
        } else {
          box.lower[axis] = t[axis] - sep - width;
          box.upper[axis] = t[axis] - sep;
        }
        if (p.options.palm_region) {
          box.lower = box.lower.cwiseMax(p.options.palm_region->lower);
          box.upper = box.upper.cwiseMin(p.options.palm_region->upper);
        }
        if (((box.upper - box.lower).array() < kMinRegionSize).any()) continue;
        PlanOptions options = p.options;
        options.palm_region = box;
        options.max_grasps = 1;
        options.warm_start.reset();
        PalmPoint first;
        first.p_WL = t;
        first.p_WL[axis] += side * sep;
        first.q = centres[centre].q;
        if (p.free) first.rotation = RotationParameter(p.mapping.X_WL.linear(), centres[centre].X_WL.linear());
        const SearchOutcome o =
            MultiStart(p.Spec(p.targets, kBesideStarts, p.primary, p.bound, &first, false, &options), stats);
        if (Good(o.best)) good.push_back(o.best);
        if (stopped(o.stopped)) return;
      }
    }
    // Distinct grasps known so far (greedy, best first, as the alternatives are taken).
    std::vector<size_t> order(good.size() - first_new);
    for (size_t k = 0; k < order.size(); ++k) order[k] = first_new + k;
    std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return good[a].dexterity > good[b].dexterity; });
    taken.resize(1);
    std::vector<size_t> fresh;
    for (size_t k : order) {
      const Eigen::Isometry3d X = pose(good[k]);
      if (!std::all_of(taken.begin(), taken.end(), [&](const Eigen::Isometry3d& o) { return Distinct(p.options, o, X); }))
        continue;
      taken.push_back(X);
      fresh.push_back(k);
    }
    if (static_cast<int>(taken.size()) >= p.options.max_grasps) return;
    // The next centre: the best distinct grasp not searched beside yet.
    for (size_t k : fresh) {
      const Eigen::Isometry3d X = pose(good[k]);
      const bool searched = std::any_of(centres.begin(), centres.end(), [&](const Centre& c) {
        return (c.X_WL.translation() - X.translation()).norm() < 1e-9;
      });
      if (!searched) {
        centres.push_back({X, good[k].q});
        break;
      }
    }
  }
}

// Local solves the certificate asks for (promising palm boxes) at most.
constexpr int kCertifySeeds = 8;

// The space the certificate searches: the request's contacts, the human palm's orientation (free
// within the bound or fixed), the palm region, the tolerance.
search::CertifyProblem CertifyProblemOf(const PlanContext& p) {
  search::CertifyProblem cp;
  cp.model = &p.model;
  cp.targets = p.targets;
  cp.R_ref = p.mapping.X_WL.linear();
  cp.orientation_bound = p.human ? p.bound : M_PI;  // without a human hand, every rotation
  if (p.options.palm_region) cp.region = Eigen::AlignedBox3d(p.options.palm_region->lower, p.options.palm_region->upper);
  cp.tolerance = p.options.optimality_tolerance;
  return cp;
}

// The certificate of the answer (planner.h, SolveStats::dexterity_bound): a branch-and-bound over
// palm poses (search/certified_search.h) with the answer's DXT as its lower bound. Where it finds
// a box whose bound is above the answer, a local solve from there may find a better posture, which
// then becomes the answer. Returns whether `best` changed.
bool Certifiable(const PlanContext& p) {
  for (const FingerTarget& t : p.targets)
    if (p.model.fingers()[t.finger].variables.size() > static_cast<size_t>(search::kMaxFingerVariables)) return false;
  return true;
}

// Palm boxes the proof of an empty space gets before the local search: the derived palm box and a
// few splits, milliseconds (the full search comes after the local one, with the answer's DXT).
constexpr int kEmptinessBoxes = 16;

// Before the local search: is the searched space proven empty (no posture within limits puts every
// fingertip on its contact)? Then the answer is UNREACHABLE whatever the local search finds, and
// it only needs the closest posture, not every start's basin.
bool ProvenEmpty(const PlanContext& p, SolveStats& stats) {
  if (!Certifiable(p)) return false;
  search::CertifyProblem cp = CertifyProblemOf(p);
  cp.max_boxes = std::min(kEmptinessBoxes, p.options.max_bound_boxes);
  const search::Certificate cert = search::Certify(cp, p.limits, -std::numeric_limits<double>::infinity());
  if (!cert.infeasible) return false;
  stats.dexterity_bound = cert.bound;
  stats.bound_boxes = cert.boxes;
  stats.certified = true;
  return true;
}

bool CertifyAnswer(const PlanContext& p, const PlanResult& result, Candidate& best, SolveStats& stats) {
  search::CertifyProblem cp = CertifyProblemOf(p);
  cp.max_boxes = p.options.max_bound_boxes;
  if (!Certifiable(p)) return false;
  const bool answered = result.status == PlanStatus::kOptimal || result.status == PlanStatus::kFeasible;
  const double lower = answered ? result.dexterity : -std::numeric_limits<double>::infinity();
  bool changed = false;
  auto improve = [&](const search::Seed& seed) {
    PalmPoint first;
    first.p_WL = seed.p_WL;
    first.q = seed.q;
    const double angle = seed.rotation.norm();
    if (angle > 0.0) first.rotation = std::sin(0.5 * angle) / angle * seed.rotation;
    const SearchOutcome o = MultiStart(p.Spec(p.targets, 1, Backend::kInteriorPoint, p.bound, &first), stats);
    if (!Good(o.best)) return -std::numeric_limits<double>::infinity();
    if (!Good(best) || o.best.dexterity > best.dexterity + 1e-12) {
      best = o.best;
      changed = true;
    }
    return o.best.dexterity;
  };
  const search::Certificate cert = search::Certify(cp, p.limits, lower, improve, kCertifySeeds);
  stats.dexterity_bound = cert.bound;
  stats.bound_boxes = cert.boxes;
  stats.certified = cert.infeasible;
  return changed;
}

// The certificate's verdict on the assembled answer: the gap, whether it is certified, and for a
// proven-empty space the fingers to blame.
void ApplyCertificate(const PlanContext& p, PlanResult& result) {
  if (!result.stats.dexterity_bound) return;
  const double bound = *result.stats.dexterity_bound;
  const bool answered = result.status == PlanStatus::kOptimal || result.status == PlanStatus::kFeasible;
  if (bound == -std::numeric_limits<double>::infinity()) {
    result.stats.optimality_gap = std::numeric_limits<double>::infinity();
    // A posture on every contact within limits contradicts the proof: then it proves nothing.
    if (answered || result.status == PlanStatus::kColliding) result.stats.certified = false;
    // No posture at all in the searched space: what the answer is, the certificate proves.
    if (result.stats.certified && result.status == PlanStatus::kUnreachable) {
      const search::Blame blame = search::ExplainInfeasible(CertifyProblemOf(p), p.limits);
      result.stats.unreachable_fingers = blame.fingers;
      result.stats.unreachable_together = blame.together;
    }
    return;
  }
  result.stats.certified = false;
  if (!answered) return;
  result.stats.optimality_gap = std::max(0.0, bound - result.dexterity);
  result.stats.certified = result.status == PlanStatus::kOptimal && bound - result.dexterity <= p.options.optimality_tolerance;
}

// A point as "(x, y, z)".
std::string Point(const Eigen::Vector3d& v) {
  std::ostringstream out;
  out << "(" << v.x() << ", " << v.y() << ", " << v.z() << ")";
  return out.str();
}

// Message's parts, each appended to `msg` ("; " before each clause): the fingers off their
// contacts and the joints outside their limits;
void MessageReachAndLimits(const HandModel& model, const PlanResult& result, std::ostringstream& msg) {
  if (!AllReached(result)) {
    msg << "; not reached:";
    const char* separator = " ";
    for (const FingerOutcome& f : result.fingers) {
      if (f.reached) continue;
      msg << separator << f.name << " by " << f.residual << " m (closest fingertip point " << Point(f.p_WT) << ")";
      separator = ", ";
    }
  }
  if (!WithinLimits(model, result.theta)) {
    msg << "; outside limits:";
    const char* separator = " ";
    for (int i = 0; i < model.num_joints(); ++i) {
      const Joint& j = model.joints()[i];
      const double excess = std::max(result.theta[i] - j.upper, j.lower - result.theta[i]);
      if (excess <= 0.0) continue;
      msg << separator << j.name << " by " << excess << (j.type == JointType::kRevolute ? " rad" : " m");
      separator = ", ";
    }
  }
}

// the object: the deepest link or the least clearance, and contacts off its surface;
void MessageObject(const PlanContext& p, const PlanResult& result, std::ostringstream& msg) {
  const HandModel& model = p.model;
  if (result.clearances.empty()) return;
  int deepest = 0;
  for (size_t f = 0; f < result.clearances.size(); ++f)
    if (result.clearances[f].clearance < result.clearances[deepest].clearance) deepest = static_cast<int>(f);
  const FingerClearance& c = result.clearances[deepest];
  const int num_fingers = static_cast<int>(model.fingers().size());
  const std::string who = deepest < num_fingers ? model.fingers()[deepest].name : std::string("palm");
  if (c.clearance < p.object.clearance - kClearanceTolerance) {
    msg << "; " << (c.clearance < 0.0 ? "into" : "nearer") << " the object: " << who;
    if (c.body >= 0) {
      msg << "'s link '" << model.bodies()[c.body].link << "'";
    } else {
      const LinkCapsule link = LinkCapsules(model)[c.capsule];
      msg << "'s link from joint '" << model.joints()[model.fingers()[deepest].chain[link.from]].name << "'";
    }
    msg << " by " << (p.object.clearance - c.clearance) << " m at " << Point(c.p_W) << ", object.shapes["
        << c.shape << "]";
  } else {
    msg << "; least clearance " << c.clearance << " m (" << who << ")";
  }
  for (size_t k = 0; k < p.targets.size(); ++k) {
    const double signed_distance = SignedDistance(*p.object.object, p.targets[k].p_WC);
    if (signed_distance > kSurfaceTolerance)
      msg << "; warning: contacts[" << k << "] is " << signed_distance << " m outside the object (from its surface)";
    else if (signed_distance < -kSurfaceTolerance)
      msg << "; warning: contacts[" << k << "] is inside the object, " << -signed_distance << " m below its surface";
  }
}

// the palm: its turn, the region and the approach cone;
void MessagePalm(const PlanContext& p, const PlanResult& result, std::ostringstream& msg) {
  const HandModel& model = p.model;
  if (!p.human) {
    msg << "; no human hand: palm turned " << result.orientation_change
        << " rad from the fit of the fingertips onto the contacts (orientation free)";
  } else if (p.free) {
    msg << "; palm turned " << result.orientation_change << " rad from the human palm";
  }
  const PlanOptions& o = p.options;
  if (o.palm_region) {
    const double excess = RegionExcess(*o.palm_region, result.X_WL.translation());
    if (excess > kRegionTolerance) {
      msg << "; palm origin " << excess << " m outside options.palm_region";
    } else if (result.status == PlanStatus::kUnreachable) {
      msg << (AllReached(result) ? "; not reachable within the joint limits with the palm origin inside options.palm_region"
                                 : "; not reachable with the palm origin inside options.palm_region");
    } else {
      msg << "; palm origin inside options.palm_region";
    }
    msg << " " << Point(o.palm_region->lower) << " to " << Point(o.palm_region->upper);
  }
  if (o.approach) {
    const double angle = ApproachAngle(model, *o.approach, result.X_WL.linear());
    msg << "; approach axis " << angle << " rad from options.approach.direction (max_angle " << o.approach->max_angle
        << ")";
    if (angle - o.approach->max_angle > kRegionTolerance) {
      msg << ": outside the cone" << (p.free ? "" : " (the orientation is fixed at the human palm's)");
    } else if (result.status == PlanStatus::kUnreachable) {
      msg << (AllReached(result) ? ": not reachable within the joint limits with the approach axis inside the cone"
                                 : ": not reachable with the approach axis inside the cone");
    }
  }
}

// the certificate's bound, or its proof that no posture exists.
void MessageBound(const PlanResult& result, std::ostringstream& msg) {
  if (const auto& bound = result.stats.dexterity_bound) {
    if (std::isinf(*bound) && *bound < 0.0) {
      msg << "; proven: no posture within limits puts every fingertip on its contact";
      const auto& names = result.stats.unreachable_fingers;
      if (result.stats.unreachable_together) {
        msg << " ('" << names[0] << "' and '" << names[1] << "' cannot both reach theirs)";
      } else if (!names.empty()) {
        msg << " (from no palm pose searched can";
        for (size_t i = 0; i < names.size(); ++i) msg << (i == 0 ? " '" : i + 1 < names.size() ? ", '" : " or '") << names[i] << "'";
        msg << " reach its contact)";
      }
    } else {
      msg << "; DXT bound " << *bound;
      if (std::isfinite(result.stats.optimality_gap)) msg << " (gap " << result.stats.optimality_gap << ")";
      msg << (result.stats.certified ? ", certified" : ", not certified");
    }
  }
}

std::string Message(const PlanContext& p, const PlanResult& result) {
  const HandModel& model = p.model;
  std::ostringstream msg;
  msg << ToString(result.status) << ": DXT " << result.dexterity << " (limiting joint '"
      << (result.limiting_joint >= 0 ? model.joints()[result.limiting_joint].name : std::string("none"))
      << "'), start DXT " << result.initial_dexterity;
  MessageReachAndLimits(model, result, msg);
  MessageObject(p, result, msg);
  MessagePalm(p, result, msg);
  MessageBound(result, msg);
  msg << "; " << result.stats.starts << " start(s), " << result.stats.iterations << " iterations";
  if (p.options.max_grasps > 1) {
    msg << ", " << result.alternatives.size() << " alternative grasp(s)";
    if (result.stats.alternatives_stopped != Termination::kConverged)
      msg << " (the search for more stopped: " << ToString(result.stats.alternatives_stopped) << ")";
  }
  if (result.termination == Termination::kSolverFailure) {
    msg << ", the best start's solver failed";
  } else if (result.termination != Termination::kConverged) {
    msg << ", stopped: " << ToString(result.termination);
  }
  return msg.str();
}

// The answer assembled anew from a better candidate found after the first assembly (beside the
// answer, or by the certificate's local solves), keeping `stats` (the counts of every solve so far)
// but the back end that found it.
void Reassemble(const PlanContext& p, const Candidate& best, std::optional<Termination> stopped, SolveStats stats,
                PlanResult& result) {
  result = PlanResult{};
  AssembleStart(p, result);
  AssembleAnswer(p, best, stopped, result);
  stats.solver = std::move(result.stats.solver);
  result.stats = std::move(stats);
}

}  // namespace

PlanResult PlanGrasp(const HandModel& model, const PlanRequest& request) {
  const Clock::time_point started = Clock::now();
  ValidateRequest(model, request);
  PlanContext p = MakeContext(model, request, started);
  PlanResult result;
  AssembleStart(p, result);
  // A space proven empty needs no more than the closest posture from the local search.
  SolveStats proof;
  const bool empty = p.options.certify && ProvenEmpty(p, proof);
  if (empty) p.num_starts = std::min(p.num_starts, kBlindStarts);
  const SearchOutcome search = Search(p, result.stats);
  Candidate best = search.best;
  std::optional<Termination> stopped = search.stopped;
  // With an object, no clear answer on every contact: the object-blind search too. Its answers
  // reach the contacts where the object rows kept the solves from them, and the least
  // penetrating of them is the COLLIDING answer (or, rarely, one that happens to be clear).
  if (p.object.object != nullptr && !stopped && !(best.valid && best.reached() && best.clear())) {
    PlanContext blind = p;
    blind.keep_out = false;
    blind.num_starts = std::min(p.num_starts, kBlindStarts);
    const SearchOutcome through = Search(blind, result.stats);
    if (through.best.BetterThan(best)) best = through.best;
    stopped = through.stopped;
  }
  if (best.valid && !best.reached() && p.targets.size() > 1 && !stopped)
    DiagnoseUnreachable(p, best, stopped, result.stats);
  if (!best.valid) best = StayAtStart(p);
  // The coarse starts refined for alternatives alone may have found a better optimum than the
  // default's two: then it is the answer (and the default's an alternative).
  if (!stopped && Good(best))
    for (const Candidate& c : search.good)
      if (c.dexterity > best.dexterity + 1e-12) best = c;
  AssembleAnswer(p, best, stopped, result);
  // Several grasps: the search's own optima and the best beside the answer, which may be better
  // than the answer (then it is the answer, and the answer an alternative).
  std::vector<Candidate> good = search.good;
  if (p.options.max_grasps > 1 && result.status == PlanStatus::kOptimal && !stopped) {
    const size_t before = good.size();
    BesideTheAnswer(p, result, good, result.stats);
    const Candidate answer = best;
    for (size_t k = before; k < good.size(); ++k)
      if (good[k].dexterity > best.dexterity + 1e-12) best = good[k];
    if (best.dexterity > answer.dexterity) {
      good.push_back(answer);
      Reassemble(p, best, stopped, SolveStats(result.stats), result);
    }
  }
  // The certificate, when asked for: not for a stream's warm-started answer (the previous frame's
  // neighbourhood, kept at its speed), nor for a search cut short.
  if (empty) {
    result.stats.dexterity_bound = proof.dexterity_bound;
    result.stats.bound_boxes = proof.bound_boxes;
    result.stats.certified = proof.certified;
    // Cut short or not, no search could have found a posture: the proof says so.
    if (result.status == PlanStatus::kIncomplete) result.status = PlanStatus::kUnreachable;
    ApplyCertificate(p, result);
  } else if (p.options.certify && !search.warm && !stopped) {
    SolveStats stats = result.stats;
    if (CertifyAnswer(p, result, best, stats)) {
      Reassemble(p, best, stopped, std::move(stats), result);
    } else {
      stats.solver = result.stats.solver;
      result.stats = std::move(stats);
    }
    ApplyCertificate(p, result);
  }
  if ((result.status == PlanStatus::kOptimal || result.status == PlanStatus::kFeasible) &&
      p.options.pre_grasp_distance > 0.0)
    result.pre_grasp = PreGraspOf(p, result.X_WL, result.q);
  if (p.options.max_grasps > 1 && result.status == PlanStatus::kOptimal) AssembleAlternatives(p, std::move(good), result);
  result.stats.solve_time = std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - started);
  result.message = Message(p, result);
  return result;
}

}  // namespace grasp
