#pragma once

// PlanGrasp: the robot hand's palm pose and joint angles that put the fingertips exactly on the
// chosen contacts with the hand's dexterity DXT as large as it can be (Li, Zhang and Guo 2003,
// solved in a smooth epigraph form: maximise t subject to t ≤ dxt_i for every joint; core/src/grasp_problem.h).
//
// Thread safety: PlanGrasp may be called from any number of threads at once with shared models.
// Ipopt 3.11.9 + MUMPS is not reentrant, so Ipopt solves are serialised process-wide inside the
// library; the interior-point fast path, SLSQP, the contact fit and the penalty solver run without
// a lock.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <chrono>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "grasp/collision.h"
#include "grasp/hand_model.h"
#include "grasp/human_mapping.h"
#include "grasp/object.h"
#include "grasp/palm_constraints.h"
#include "grasp/plan_types.h"
#include "grasp/pre_grasp.h"
#include "grasp/status.h"
#include "grasp/stop_token.h"

namespace grasp {

/// One contact: the finger that must touch it and where, in world.
struct ContactPoint {
  std::string finger;
  Eigen::Vector3d p_WC = Eigen::Vector3d::Zero();  ///< contact position, world (m)
  std::optional<Eigen::Vector3d> n_W;              ///< outward surface normal, world (optional)
};

/// A previous answer to start from (the last frame of a stream, say): the palm link position in
/// world and every hand variable (PlanResult::X_WL.translation() and PlanResult::q), and its palm
/// orientation (used with Orientation::kFree; the fixed orientation is the human palm's).
struct WarmStart {
  Eigen::Vector3d p_WL = Eigen::Vector3d::Zero();
  Eigen::VectorXd q;
  std::optional<Eigen::Matrix3d> R_WL;
};

enum class Orientation {
  kFixed,  ///< the paper: the robot palm frame's orientation is the human palm's
  kFree,   ///< optimised too, within PlanOptions::max_orientation_change of the human palm's
};

/// The most PlanOptions::num_starts accepted (graspd's --max-starts may only lower it).
inline constexpr int kMaxStarts = 1000;
/// The smallest PlanOptions::max_joint_step accepted (rad or m): finer than any joint encoder.
inline constexpr double kMinJointStep = 1e-6;

struct PlanOptions {
  double scale = 0.0;  ///< k of eq. (4); 0 = derive k = k_θ·k_L from the human hand
  Solver solver = Solver::kAuto;
  /// Wall-clock budget for the whole call (steady clock); none = no limit but `deadline`.
  std::optional<std::chrono::nanoseconds> time_budget;
  /// Absolute deadline; whichever of it and `time_budget` comes first applies.
  std::optional<std::chrono::steady_clock::time_point> deadline;
  const StopToken* stop = nullptr;  ///< polled every iteration; may be null
  /// 0 = the back end's default: kDefaultFastStarts (kAuto, kInteriorPoint), kDefaultSlsqpStarts,
  /// kDefaultStarts (kIpopt, and kAuto's Ipopt fallback); the penalty baseline: 1.
  int num_starts = 0;
  int max_iterations = 200;         ///< per start (SLSQP: objective evaluations; penalty: 10× as many per weight)
  std::uint64_t seed = 0x5eed;      ///< for the perturbed starts; same seed, same answer
  /// Tried alone first; the cold multi-start runs only if it does not end converged, on every
  /// contact and within limits.
  std::optional<WarmStart> warm_start;
  /// With a warm start: no hand variable may move more than this from the warm start's (rad or m;
  /// 0 = no bound), for smooth streams. Honoured by the NLP back ends (not the penalty baseline);
  /// contacts that cannot be followed within it come back UNREACHABLE.
  double max_joint_step = 0.0;  ///< 0 or at least kMinJointStep
  /// kFree: the palm orientation is optimised with the position, within max_orientation_change
  /// (rad, 0 to kMaxOrientationChange; 0 = the same as kFixed) of the human palm's. The answer is
  /// never worse than kFixed's: the free search starts from the fixed answer and keeps the better.
  /// Not with the penalty baseline (position only).
  Orientation orientation = Orientation::kFixed;
  double max_orientation_change = 0.0;
  /// With an object: the least distance every link capsule must keep from it (m, 0 to
  /// kMaxObjectClearance; 0 = it may touch).
  double object_clearance = 0.0;
  /// With an object and a hand that has collision bodies (HandModel::bodies: its URDF's): keep
  /// those bodies, the palm's among them, outside it instead of the link capsules, in the NLP and in
  /// every check of the answer (collision.h: FingerClearances with bodies; a contacting finger's
  /// distal link keeps its capsule, whose tip end is exempt). The answer's clearances then have one
  /// entry more, the palm's. Not yet on the wire.
  bool collision_bodies = false;
  /// Up to this many distinct grasps (1 to kMaxGrasps): the answer and up to max_grasps − 1
  /// PlanResult::alternatives, each OPTIMAL like the answer (on every contact, within limits,
  /// clear of the object), ranked by DXT. More than 1: the interior-point fast path refines every
  /// coarse start, not only the best two (with the orientation free, only the free search's optima
  /// count), and the best grasp beyond each face of the cube of half-side
  /// min_grasp_separation_position about the answer's palm origin is searched for (six local
  /// searches with the palm region there; while too few are distinct, the same about the best new
  /// grasp, three at most). The answer is the one of max_grasps 1 unless one of those found a more
  /// dexterous grasp, which is then the answer.
  int max_grasps = 1;
  /// Two grasps are distinct when their palm origins are at least min_grasp_separation_position
  /// apart (m) or their palm orientations at least min_grasp_separation_orientation (rad).
  double min_grasp_separation_position = kDefaultGraspSeparationPosition;
  double min_grasp_separation_orientation = kDefaultGraspSeparationOrientation;

  /// Where the palm may be, for an arm that reaches only part of the space: the palm link origin
  /// within a box (world) and the palm's approach axis within a cone (the approach constrains the
  /// orientation, so it acts through Orientation::kFree; with the orientation fixed the human
  /// palm's axis must already lie in it). Rows of the NLP on every back end but the penalty
  /// baseline (std::invalid_argument there). Contacts that cannot be reached from inside answer
  /// UNREACHABLE, the message naming the region or the cone; so does an answer outside them (the
  /// contact fit, which has no freedom left, is checked, not constrained).
  std::optional<PalmRegion> palm_region;
  std::optional<ApproachCone> approach;

  /// The pre-grasp of every OPTIMAL or FEASIBLE grasp (pre_grasp.h): each fingertip this far back
  /// from its contact (m, 0 = none, at most kMaxPreGraspDistance).
  double pre_grasp_distance = kDefaultPreGraspDistance;

  /// Compute the certificate (SolveStats::dexterity_bound, optimality_gap, certified) after a cold
  /// search: a branch-and-bound over palm poses (core/src/search/certified_search.h) that may also
  /// find a better answer than the search did. Its cost is bounded by max_bound_boxes (and the
  /// time budget); the bound holds whenever it stops. Not for a warm-started answer.
  bool certify = false;
  /// The answer is certified when its DXT is within this of the proven bound (unit-free,
  /// kMinOptimalityTolerance to 1).
  double optimality_tolerance = kDefaultOptimalityTolerance;
  /// The palm boxes the certificate may split (1 to kMaxBoundBoxes).
  int max_bound_boxes = kDefaultBoundBoxes;
  static constexpr double kDefaultOptimalityTolerance = 1e-3;
  static constexpr double kMinOptimalityTolerance = 1e-6;
  static constexpr int kDefaultBoundBoxes = 4000;
  static constexpr int kMaxBoundBoxes = 20000;

  static constexpr double kDefaultPreGraspDistance = 0.02;  ///< m
  static constexpr double kMaxPreGraspDistance = 0.1;       ///< m
  static constexpr int kMaxGrasps = 32;
  static constexpr double kDefaultGraspSeparationPosition = 0.01;    ///< m
  static constexpr double kDefaultGraspSeparationOrientation = 0.1;  ///< rad
  static constexpr int kDefaultStarts = 8;        ///< Ipopt (also kAuto's fallback)
  static constexpr int kDefaultFastStarts = 16;   ///< the interior-point fast path (coarse to fine)
  static constexpr int kDefaultSlsqpStarts = 24;  ///< SLSQP: each start costs ~1/50 of an Ipopt one
  /// When the best start reaches every contact but not within limits, the planner runs up to this
  /// many times as many starts in all (not the penalty baseline, nor with an object).
  static constexpr int kExtraStartFactor = 4;
};

/// The largest PlanOptions::object_clearance accepted (m).
inline constexpr double kMaxObjectClearance = 0.1;

struct PlanRequest {
  std::vector<ContactPoint> contacts;  ///< one per finger in contact, a subset allowed
  /// The human hand that chose the contacts (teleoperation: the paper's master–slave start). Unset
  /// (an arm planner's request, no glove): the start is the palm pose that best fits the hand's rest
  /// fingertips onto the contacts, and the orientation is free — every rotation within
  /// kMaxOrientationChange of that fit for the local search, every rotation for the certificate;
  /// options.orientation is not read, and options.scale and max_orientation_change must be 0.
  std::optional<HumanHand> human = HumanHand{};
  PlanOptions options;
  /// The grasped object (world). Empty: planning ignores the rest of the hand, as the paper does.
  /// Else every link capsule keeps options.object_clearance from it (collision.h) in the NLP back
  /// ends; the penalty baseline and the contact fit ignore it, and their answers are checked.
  GraspObject object;
};

/// Per contacting finger, in request order.
struct FingerOutcome {
  std::string name;
  Eigen::Vector3d p_WT = Eigen::Vector3d::Zero();  ///< fingertip reached, world (m)
  double residual = 0.0;                           ///< |p_WT − p_WC| (m)
  bool reached = false;                            ///< residual ≤ kContactTolerance
  /// With an object: the least clearance of the finger's link capsules to it (m, negative:
  /// penetration; the tip end exempt, collision.h).
  std::optional<double> clearance;
};

struct SolveStats {
  std::string solver;  ///< "interior-point", "ipopt", "slsqp", "penalty" or "contact-fit"
  int iterations = 0;  ///< summed over starts (the NLopt back ends, slsqp and penalty: objective evaluations)
  int starts = 0;      ///< every start run (may exceed num_starts: see SolveStats.starts in the proto)
  std::chrono::nanoseconds solve_time{0};
  double scale = 0.0;  ///< k used
  /// The certificate (core/src/search/certified_search.h): a proven upper bound on the DXT of any
  /// posture with every contacting fingertip on its contact (within kContactTolerance), every joint
  /// within its limits, the palm origin within PlanOptions::palm_region (else the box derived from
  /// the fingers' reachable sets) and, with Orientation::kFree, the palm orientation within
  /// max_orientation_change of the human palm's (else the human palm's; without PlanRequest::human,
  /// any orientation). It relaxes the object,
  /// the approach cone and the step bound. −∞: no such posture exists (proven). Unset when no
  /// bound was computed (PlanOptions::certify false, a warm-started answer, a search cut short, a
  /// finger with more than 8 variables).
  std::optional<double> dexterity_bound;
  /// dexterity_bound − DXT of the answer (+∞ when the answer is not on every contact within limits).
  double optimality_gap = std::numeric_limits<double>::infinity();
  /// The answer is proven within PlanOptions::optimality_tolerance of the best DXT (gap ≤
  /// tolerance), or proven UNREACHABLE (no posture, bound −∞).
  bool certified = false;
  int bound_boxes = 0;  ///< palm boxes the certificate split
  /// A proven UNREACHABLE: the fingers whose contact no palm pose of the searched space lets them
  /// reach (each alone), else the pair that cannot both; empty when not narrowed down.
  std::vector<std::string> unreachable_fingers;
  bool unreachable_together = false;  ///< unreachable_fingers is a pair that cannot both reach
  /// PlanOptions::max_grasps > 1: kConverged when the search for alternatives ran to its end; the
  /// limit (time budget, deadline, cancellation) that ended it early otherwise: fewer alternatives
  /// may then be listed than the search would have found.
  Termination alternatives_stopped = Termination::kConverged;
};

/// Another grasp the search found (PlanOptions::max_grasps > 1), with the answer's own fields.
struct GraspAlternative {
  PlanStatus status = PlanStatus::kOptimal;  ///< always kOptimal: only such grasps are listed
  Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();
  Eigen::VectorXd q, theta, joint_dexterity;
  double dexterity = 0.0;
  int limiting_joint = -1;
  double orientation_change = 0.0;
  std::vector<FingerOutcome> fingers;
  std::vector<FingerClearance> clearances;
  std::optional<PreGrasp> pre_grasp;
};

struct PlanResult {
  PlanStatus status = PlanStatus::kUnreachable;
  Termination termination = Termination::kConverged;
  Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();          ///< palm link in world
  Eigen::Isometry3d X_WL_initial = Eigen::Isometry3d::Identity();  ///< the mapping's start, eq. (6)
  Eigen::VectorXd q;                                               ///< hand variables at the answer
  Eigen::VectorXd theta;          ///< every joint at the answer (size num_joints)
  Eigen::VectorXd theta_initial;  ///< every joint at the start (finger IK at X_WL_initial)
  Eigen::VectorXd joint_dexterity, initial_joint_dexterity;
  double dexterity = 0.0;          ///< DXT at the answer
  double initial_dexterity = 0.0;  ///< DXT at the start (negative where a joint is outside limits)
  int limiting_joint = -1;         ///< joint whose dxt equals DXT
  /// Angle between the answer's palm frame orientation and the human palm's (rad; 0 when fixed;
  /// without PlanRequest::human, from the fitted start's).
  double orientation_change = 0.0;
  std::vector<FingerOutcome> fingers;
  /// With an object: every finger's (contacting or not; model order) least clearance and where.
  std::vector<FingerClearance> clearances;
  SolveStats stats;
  std::string message;  ///< one-line human-readable summary
  /// OPTIMAL or FEASIBLE with PlanOptions::pre_grasp_distance > 0: the answer's pre-grasp.
  std::optional<PreGrasp> pre_grasp;
  /// PlanOptions::max_grasps > 1 and an OPTIMAL answer: the other distinct OPTIMAL grasps found,
  /// best DXT first (each at most the answer's), at most max_grasps − 1.
  std::vector<GraspAlternative> alternatives;
};

/// Plans a grasp. Fingers without a contact are kept at their most dexterous posture (mid-range)
/// and still count in DXT. Deterministic: the same model and request give the same answer.
/// Throws std::invalid_argument for malformed input (unknown or duplicate finger, non-finite
/// number, no contacts, no way to get the scale, bad options); expected outcomes (unreachable,
/// limits, time up, cancelled) come back as status and termination.
[[nodiscard]] PlanResult PlanGrasp(const HandModel& model, const PlanRequest& request);

}  // namespace grasp
