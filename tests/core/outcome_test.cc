// Every answer's status and termination say what happened, on every back end: a search cut short
// (a stop token that trips after a counted number of polls, so that where it stops is decided by
// counting, not by the clock) is never OPTIMAL, UNREACHABLE or LIMITS_VIOLATED; a failed solve
// never counts as converged.

#include <gtest/gtest.h>

#include <Eigen/SVD>

#include <atomic>
#include <chrono>
#include <iostream>
#include <random>
#include <vector>

#include "grasp/builtin_hands.h"
#include "grasp/dexterity.h"
#include "grasp/planner.h"
#include "grasp_problem.h"
#include "interior_point_solver.h"
#include "ipopt_solver.h"
#include "penalty_solver.h"
#include "sanitized.h"
#include "slsqp_solver.h"
#include "test_util.h"

namespace grasp {
namespace {

// Says stop from its `polls`-th poll on (the solvers poll once an iteration).
class StopAfter final : public StopToken {
 public:
  explicit StopAfter(long long polls) : left_(polls) {}
  [[nodiscard]] bool StopRequested() const override { return left_.fetch_sub(1) <= 0; }

 private:
  mutable std::atomic<long long> left_;
};

constexpr Solver kSolvers[] = {Solver::kAuto, Solver::kIpopt, Solver::kSlsqp, Solver::kInteriorPoint,
                               Solver::kPenalty};

bool OnContactsWithinLimits(const HandModel& hand, const PlanResult& r) {
  for (const FingerOutcome& f : r.fingers)
    if (!f.reached) return false;
  for (int i = 0; i < hand.num_joints(); ++i)
    if (r.theta[i] < hand.joints()[i].lower || r.theta[i] > hand.joints()[i].upper) return false;
  return true;
}

// The promise of the labels, whatever stopped the search.
void ExpectHonest(const HandModel& hand, const PlanResult& r, const std::string& what) {
  const bool cut_short =
      r.termination == Termination::kTimeBudget || r.termination == Termination::kCancelled;
  const bool good = OnContactsWithinLimits(hand, r);
  bool all_reached = true;
  for (const FingerOutcome& f : r.fingers) all_reached = all_reached && f.reached;
  switch (r.status) {
    case PlanStatus::kOptimal:
      EXPECT_EQ(r.termination, Termination::kConverged) << what << ": " << r.message;
      EXPECT_TRUE(good) << what << ": " << r.message;
      break;
    case PlanStatus::kFeasible:
      EXPECT_TRUE(good) << what << ": " << r.message;
      break;
    case PlanStatus::kIncomplete:
      EXPECT_TRUE(cut_short) << what << ": " << r.message;
      EXPECT_FALSE(good) << what << ": " << r.message;
      break;
    case PlanStatus::kUnreachable:
      EXPECT_FALSE(cut_short) << what << ": " << r.message;
      EXPECT_FALSE(all_reached) << what << ": " << r.message;
      break;
    case PlanStatus::kColliding:
      EXPECT_FALSE(cut_short) << what << ": " << r.message;
      EXPECT_TRUE(all_reached) << what << ": " << r.message;
      break;
    case PlanStatus::kLimitsViolated:
      EXPECT_FALSE(cut_short) << what << ": " << r.message;
      EXPECT_TRUE(all_reached && !good) << what << ": " << r.message;
      break;
  }
}

TEST(Outcome, ASearchStoppedAtEveryPointSaysSoOnEveryBackEnd) {
  const HandModelPtr hand = MakeBh3Hand();
  for (Solver solver : kSolvers) {
    int incomplete = 0, feasible = 0, finished = 0;
    for (long long polls : {0LL,  1LL,   2LL,   3LL,   5LL,   8LL,   13LL,   21LL,   34LL,    55LL,
                            89LL, 144LL, 233LL, 377LL, 610LL, 987LL, 1597LL, 4181LL, 10946LL, 1000000LL}) {
      PlanRequest request = testing::PaperScenario();
      request.options.solver = solver;
      StopAfter stop(polls);
      request.options.stop = &stop;
      const PlanResult r = PlanGrasp(*hand, request);
      const std::string what = std::string(ToString(solver)) + " stopped at poll " + std::to_string(polls);
      ExpectHonest(*hand, r, what);
      if (r.termination == Termination::kCancelled) {
        EXPECT_TRUE(r.status == PlanStatus::kFeasible || r.status == PlanStatus::kIncomplete) << what;
        (r.status == PlanStatus::kIncomplete ? incomplete : feasible) += 1;
      } else {
        ++finished;
      }
    }
    // The paper's start is outside the limits (DXT₀ < 0): stopped before any solve, the answer is
    // that start, INCOMPLETE; some later stop comes after a posture within limits was found.
    EXPECT_GE(incomplete, 1) << ToString(solver);
    EXPECT_GE(feasible + finished, 1) << ToString(solver);
  }
}

TEST(Outcome, AStopBeforeAnySolveIsIncompleteNotAStatementAboutTheProblem) {
  const HandModelPtr hand = MakeBh3Hand();
  for (Solver solver : kSolvers) {
    // Contacts far out of reach: a finished search would say UNREACHABLE; a search that never ran
    // cannot know.
    PlanRequest far = testing::PaperScenario();
    far.options.solver = solver;
    far.contacts[0].p_WC.x() += 1.0;
    far.options.deadline = std::chrono::steady_clock::now() - std::chrono::seconds(1);
    const PlanResult r = PlanGrasp(*hand, far);
    EXPECT_EQ(r.termination, Termination::kTimeBudget) << ToString(solver);
    EXPECT_EQ(r.status, PlanStatus::kIncomplete) << ToString(solver) << ": " << r.message;
    EXPECT_EQ(r.stats.starts, 0) << ToString(solver);
    StopToken stop;
    stop.RequestStop();
    far.options.deadline.reset();
    far.options.stop = &stop;
    const PlanResult cancelled = PlanGrasp(*hand, far);
    EXPECT_EQ(cancelled.termination, Termination::kCancelled) << ToString(solver);
    EXPECT_EQ(cancelled.status, PlanStatus::kIncomplete) << ToString(solver) << ": " << cancelled.message;
    // Run to its end, the same request is UNREACHABLE.
    far.options.stop = nullptr;
    const PlanResult finished = PlanGrasp(*hand, far);
    EXPECT_EQ(finished.status, PlanStatus::kUnreachable) << ToString(solver) << ": " << finished.message;
    EXPECT_NE(finished.termination, Termination::kTimeBudget) << ToString(solver);
    EXPECT_NE(finished.termination, Termination::kCancelled) << ToString(solver);
  }
}

TEST(Outcome, RandomCasesStoppedAnywhereKeepTheirLabels) {
  const HandModelPtr hand = MakeBh3Hand();
  std::mt19937_64 rng(1701);
  std::mt19937_64 pick(7);
  for (int c = 0; c < 40; ++c) {
    testing::RandomCase rc = testing::MakeRandomCase(*hand, rng);
    const Solver solver = kSolvers[c % 5];
    rc.request.options.solver = solver;
    StopAfter stop(static_cast<long long>(pick() % 400));
    rc.request.options.stop = &stop;
    const PlanResult r = PlanGrasp(*hand, rc.request);
    ExpectHonest(*hand, r, "case " + std::to_string(c) + " " + std::string(ToString(solver)));
  }
}

// Counts its polls and never says stop.
class CountPolls final : public StopToken {
 public:
  [[nodiscard]] bool StopRequested() const override {
    polls_.fetch_add(1);
    return false;
  }
  [[nodiscard]] long long polls() const { return polls_.load(); }

 private:
  mutable std::atomic<long long> polls_{0};
};

// options.max_grasps: a stop that ends the search for alternatives after the answer is OPTIMAL
// leaves fewer alternatives, and the answer says so (stats.alternatives_stopped, the message); an
// answer that says the search ran to its end lists the alternatives of the search never stopped.
// The stops sweep the whole search of a seeded bh3 case with alternatives, by polls counted.
TEST(Outcome, AlternativesCutShortSaySo) {
  const HandModelPtr hand = MakeBh3Hand();
  testing::CaseWithAlternatives c = testing::FirstCaseWithAlternatives(*hand, 31);
  PlanRequest& request = c.request;
  const PlanResult& full = c.result;
  ASSERT_FALSE(full.alternatives.empty()) << "no seeded case with alternatives";
  ASSERT_EQ(full.status, PlanStatus::kOptimal) << full.message;
  EXPECT_EQ(full.stats.alternatives_stopped, Termination::kConverged) << full.message;
  EXPECT_EQ(full.message.find("the search for more stopped"), std::string::npos) << full.message;
  CountPolls count;
  request.options.stop = &count;
  const PlanResult counted = PlanGrasp(*hand, request);
  ASSERT_EQ(counted.alternatives.size(), full.alternatives.size());
  const long long total = count.polls();
  ASSERT_GT(total, 100);
  int optimal_cut = 0, optimal_whole = 0;
  const int stops = testing::kSanitized ? 8 : 24;  // fewer under a sanitizer (each plan ~100 x slower)
  for (int k = 1; k <= stops; ++k) {
    StopAfter stop(total * k / stops);  // k = stops: the poll after the last
    request.options.stop = &stop;
    const PlanResult r = PlanGrasp(*hand, request);
    const std::string what = "stopped at poll " + std::to_string(total * k / stops) + " of " + std::to_string(total);
    ExpectHonest(*hand, r, what);
    if (r.status != PlanStatus::kOptimal) continue;
    if (r.stats.alternatives_stopped == Termination::kConverged) {
      ++optimal_whole;
      EXPECT_EQ(r.message.find("the search for more stopped"), std::string::npos) << what << ": " << r.message;
      ASSERT_EQ(r.alternatives.size(), full.alternatives.size()) << what << ": " << r.message;
      for (size_t a = 0; a < r.alternatives.size(); ++a)
        EXPECT_EQ(r.alternatives[a].dexterity, full.alternatives[a].dexterity) << what << ", alternative " << a;
    } else {
      ++optimal_cut;
      EXPECT_EQ(r.stats.alternatives_stopped, Termination::kCancelled) << what;
      EXPECT_NE(r.message.find("alternative grasp(s) (the search for more stopped: cancelled)"), std::string::npos)
          << what << ": " << r.message;
    }
  }
  EXPECT_GE(optimal_cut, 1) << "no stop fell between the OPTIMAL answer and the end of the alternatives";
  EXPECT_GE(optimal_whole, 1);  // the last: the search ran to its end
}

TEST(Outcome, AnIterationLimitIsNeverOptimal) {
  const HandModelPtr hand = MakeBh3Hand();
  for (Solver solver : kSolvers) {
    PlanRequest request = testing::PaperScenario();
    request.options.solver = solver;
    request.options.max_iterations = 1;
    const PlanResult r = PlanGrasp(*hand, request);
    ExpectHonest(*hand, r, std::string(ToString(solver)) + " with 1 iteration");
    EXPECT_NE(r.status, PlanStatus::kOptimal) << ToString(solver) << ": " << r.message;
    EXPECT_NE(r.termination, Termination::kConverged) << ToString(solver) << ": " << r.message;
  }
}

// The interior-point method given a start it cannot take (outside a step row: a joint further
// from its reference than the step bound allows) reports a failure, not convergence.
TEST(Outcome, AnInteriorPointStartItCannotTakeIsASolverFailure) {
  const HandModelPtr hand = MakeBh3Hand();
  const PlanRequest request = testing::PaperScenario();
  std::vector<FingerTarget> targets;
  for (const ContactPoint& c : request.contacts) targets.push_back({hand->FindFinger(c.finger), c.p_WC});
  const Eigen::VectorXd q_ref = hand->MidRangeVariables();
  const double step = 0.01;
  GraspProblemOptions options;
  options.q_ref = &q_ref;
  options.step = step;
  GraspProblem problem(*hand, Eigen::Matrix3d::Identity(), targets, q_ref, options);
  PalmPoint start;
  start.p_WL = Eigen::Vector3d(0.0, 0.0, 0.1);
  start.q = q_ref;
  start.q[0] += 10 * step;
  start.t = HandDexterity(*hand, hand->JointPositions(start.q));
  const SolveOutcome out = SolveWithInteriorPoint(problem, start, SolveLimits{}, InteriorPointOptions{});
  EXPECT_FALSE(out.converged);
  EXPECT_EQ(out.termination, Termination::kSolverFailure);
}

// The interior point's rank test reads a column-pivoted QR. Jᵀ here is upper triangular with unit
// diagonal and −2 above it (30 contact rows): an unpivoted QR of it is itself, every diagonal
// entry 1, so a test on that diagonal passed it; its smallest singular value is below 1e-13 (the
// rows are nearly dependent), and the pivoted test says so. A well-conditioned J and an exactly
// dependent one (two equal rows) are told apart as well.
TEST(Outcome, TheRankTestRevealsNearlyDependentContactRows) {
  const int me = 30, n = 34;
  Eigen::MatrixXd Jt = Eigen::MatrixXd::Zero(n, me);
  for (int j = 0; j < me; ++j) {
    Jt(j, j) = 1.0;
    for (int i = 0; i < j; ++i) Jt(i, j) = -2.0;
  }
  const Eigen::HouseholderQR<Eigen::MatrixXd> unpivoted(Jt);
  EXPECT_GT(unpivoted.matrixQR().diagonal().head(me).cwiseAbs().minCoeff(), 0.99);  // the old test's view
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(Jt);
  const Eigen::VectorXd sv = svd.singularValues();
  ASSERT_LT(sv[me - 1], 1e-13 * sv[0]);
  EXPECT_FALSE(FullRowRank(Eigen::ColPivHouseholderQR<Eigen::MatrixXd>(Jt), me));

  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd random(n, me);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < me; ++j) random(i, j) = normal(rng);
  EXPECT_TRUE(FullRowRank(Eigen::ColPivHouseholderQR<Eigen::MatrixXd>(random), me));
  random.col(7) = random.col(3);
  EXPECT_FALSE(FullRowRank(Eigen::ColPivHouseholderQR<Eigen::MatrixXd>(random), me));
}

// Each back end's own verdict: converged exactly when its termination says so, on reachable
// contacts and on contacts a metre out of reach (where the solvers cannot meet them: a failure or
// a limit, never "converged").
TEST(Outcome, EveryBackEndIsConvergedExactlyWhenItsTerminationSaysSo) {
  const HandModelPtr hand = MakeBh3Hand();
  std::mt19937_64 rng(31);
  int failures = 0, converged = 0;
  for (int c = 0; c < 12; ++c) {
    testing::RandomCase rc = testing::MakeRandomCase(*hand, rng);
    if (c % 2 == 1) rc.request.contacts[0].p_WC.x() += 1.0;
    std::vector<FingerTarget> targets;
    for (const ContactPoint& p : rc.request.contacts) targets.push_back({hand->FindFinger(p.finger), p.p_WC});
    const Eigen::Matrix3d R = rc.X_WL.linear();
    GraspProblem problem(*hand, R, targets, hand->MidRangeVariables());
    PalmPoint start;
    start.p_WL = rc.X_WL.translation() + Eigen::Vector3d(0.01, -0.01, 0.01);
    start.q = hand->MidRangeVariables();
    start.t = HandDexterity(*hand, hand->JointPositions(start.q));
    const SolveLimits limits;
    const std::vector<std::pair<const char*, SolveOutcome>> outcomes = {
        {"interior-point", SolveWithInteriorPoint(problem, start, limits)},
        {"ipopt", SolveWithIpopt(problem, start, limits)},
        {"slsqp", SolveWithSlsqp(problem, start, limits)},
        {"penalty", SolveWithPenalty(*hand, R, targets, start, limits)}};
    for (const auto& [name, out] : outcomes) {
      EXPECT_EQ(out.converged, out.termination == Termination::kConverged)
          << name << " case " << c << ": termination " << ToString(out.termination);
      failures += out.termination == Termination::kSolverFailure;
      converged += out.converged;
    }
  }
  std::cout << "solves converged " << converged << ", failed " << failures << " of 48\n";
  EXPECT_GE(converged, 1);
}

}  // namespace
}  // namespace grasp
