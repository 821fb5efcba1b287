// In-process benchmarks of the core (Google Benchmark). Figures go in the README, never in asserts.
//
//   build/tests/bench/graspplan_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//
// Names: FingerKinematics/<hand>/<finger>; PlanGrasp/<hand>/<solver>/<cold|warm>/<scenario>, with
// scenario `paper` (the paper's experiment) or `random` (a fixed set of 1,000 seeded random
// reachable cases, one plan per benchmark iteration, going on through them across repetitions).
// The Debian libbenchmark prints "Library was built as DEBUG": that is the benchmark library's
// own build; graspplan itself builds as Release by default.

#include <benchmark/benchmark.h>

#include <Eigen/QR>
#include <map>
#include <random>

#include "grasp/builtin_hands.h"
#include "grasp/grasp_quality.h"
#include "grasp/kinematics.h"
#include "grasp/planner.h"
#include "grasp/pre_grasp.h"
#include "manifest_hands.h"
#include "object_reference.h"
#include "test_util.h"

namespace grasp {
namespace {

const HandModelPtr& Bh3() {
  static const HandModelPtr hand = MakeBh3Hand();
  return hand;
}

const std::vector<PlanRequest>& RandomRequests() {
  static const std::vector<PlanRequest> requests = [] {
    std::mt19937_64 rng(1000);
    std::vector<PlanRequest> r;
    for (int i = 0; i < 1000; ++i) r.push_back(testing::MakeRandomCase(*Bh3(), rng).request);
    return r;
  }();
  return requests;
}

void BM_FingerKinematics(benchmark::State& state, int finger) {
  const HandModel& hand = *Bh3();
  FingerKinematics fk(hand);
  std::mt19937_64 rng(1);
  std::vector<Eigen::VectorXd> thetas;
  for (int i = 0; i < 64; ++i) thetas.push_back(hand.JointPositions(testing::RandomVariables(hand, rng)));
  size_t i = 0;
  for (auto _ : state) {
    ComputeFingerKinematics(hand, finger, thetas[i++ & 63], fk);
    benchmark::DoNotOptimize(fk.J_LT.data());
    benchmark::ClobberMemory();
  }
}

// What one interior-point iteration of the paper scenario cannot do without: the column-pivoted QR
// of Jᵀ (13 × 9: the palm position, nine joints and t against three fingertips' contact rows) and
// its orthonormal Q (the range and null-space bases), with the solver's own Eigen calls and buffers
// sized once. Jᵀ has the contact rows' structure ([I I I] over the palm, one 3 × 3 block per
// finger, a zero row for t) with random entries: the dense algorithm's cost does not depend on them.
void BM_NullSpaceFactorization(benchmark::State& state) {
  constexpr int n = 13, me = 9;
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  std::vector<Eigen::MatrixXd> jts;
  for (int i = 0; i < 16; ++i) {
    Eigen::MatrixXd Jt = Eigen::MatrixXd::Zero(n, me);
    for (int k = 0; k < 3; ++k) {
      Jt.block<3, 3>(0, 3 * k).setIdentity();
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) Jt(3 + 3 * k + r, 3 * k + c) = u(rng);
    }
    jts.push_back(Jt);
  }
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(n, me);
  Eigen::MatrixXd Q(n, n);
  Eigen::VectorXd work(n);
  size_t i = 0;
  for (auto _ : state) {
    qr.compute(jts[i++ & 15]);
    qr.householderQ().evalTo(Q, work);
    benchmark::DoNotOptimize(Q.data());
    benchmark::ClobberMemory();
  }
}

// The pre-grasp of the paper scenario's answer alone (PlanGrasp computes it for every OPTIMAL or
// FEASIBLE answer of a unary call: what it adds to a plan).
void BM_PreGrasp(benchmark::State& state) {
  const HandModel& hand = *Bh3();
  const PlanRequest request = testing::PaperScenario();
  const PlanResult r = PlanGrasp(hand, request);
  std::vector<PreGraspContact> contacts;
  for (const ContactPoint& c : request.contacts) contacts.push_back({hand.FindFinger(c.finger), c.p_WC, c.n_W});
  bool reached = false;
  for (auto _ : state) {
    const PreGrasp g = ComputePreGrasp(hand, r.X_WL, r.q, contacts, PlanOptions::kDefaultPreGraspDistance, nullptr, 0.0);
    reached = g.reached;
    benchmark::DoNotOptimize(g.q.data());
  }
  state.counters["reached"] = reached ? 1.0 : 0.0;
}

// One request planned cold per iteration; counters: its DXT, and the starts and interior-point (or
// Ipopt, SLSQP) iterations per plan: what the time per plan is made of.
void RunCold(benchmark::State& state, const PlanRequest& request) {
  double dexterity = 0.0;
  int starts = 0, iterations = 0;
  for (auto _ : state) {
    // No DoNotOptimize on a double here: libbenchmark 1.7's "+m,r" asm constraint miscompiles
    // it with GCC 12. PlanGrasp has side effects, so it cannot be optimised away anyway.
    const PlanResult r = PlanGrasp(*Bh3(), request);
    dexterity = r.dexterity;
    starts = r.stats.starts;
    iterations = r.stats.iterations;
  }
  state.counters["dxt"] = dexterity;
  state.counters["starts"] = starts;
  state.counters["solver_iterations"] = iterations;
}

// orientation_bound > 0: ORIENTATION_MODE_FREE within that angle (rad).
PlanRequest PaperRequest(double orientation_bound) {
  PlanRequest request = testing::PaperScenario();
  if (orientation_bound > 0.0) {
    request.options.orientation = Orientation::kFree;
    request.options.max_orientation_change = orientation_bound;
  }
  return request;
}

void BM_PlanPaper(benchmark::State& state, Solver solver, double orientation_bound = 0.0) {
  PlanRequest request = PaperRequest(orientation_bound);
  request.options.solver = solver;
  RunCold(state, request);
}

// The paper scenario with its 40 mm sphere as the object: every link kept outside it.
void BM_PlanPaperObject(benchmark::State& state, Solver solver) {
  PlanRequest request = PaperRequest(0.0);
  request.options.solver = solver;
  request.object.shapes.push_back(ObjectShape::Sphere(Eigen::Vector3d(0.0, 0.0, 0.040), 0.040));
  RunCold(state, request);
}

// Teleoperation-like sequence: the contacts (and the human palm) move 1 mm per frame, back and
// forth over 20 mm, each plan warm-started from the previous answer.
void RunWarm(benchmark::State& state, const HandModel& hand, const PlanRequest& base, Solver solver) {
  PlanRequest request = base;
  request.options.solver = solver;
  request.options.pre_grasp_distance = 0.0;  // a stream's frames (graspd's default for StreamPlanGrasp)
  PlanResult previous = PlanGrasp(hand, request);
  int frame = 0, optimal = 0, plans = 0, starts = 0, iterations = 0;
  for (auto _ : state) {
    ++frame;
    const int k = frame % 40;
    const Eigen::Vector3d offset(0.001 * (k < 20 ? k : 40 - k), 0.0, 0.0);
    for (size_t c = 0; c < request.contacts.size(); ++c)
      request.contacts[c].p_WC = base.contacts[c].p_WC + offset;
    request.human->X_WH.translation() = base.human->X_WH.translation() + offset;
    request.options.warm_start = WarmStart{previous.X_WL.translation(), previous.q, previous.X_WL.linear()};
    previous = PlanGrasp(hand, request);
    optimal += previous.status == PlanStatus::kOptimal;
    starts += previous.stats.starts;
    iterations += previous.stats.iterations;
    ++plans;
  }
  state.counters["optimal_fraction"] = plans > 0 ? static_cast<double>(optimal) / plans : 0.0;
  state.counters["starts_per_plan"] = plans > 0 ? static_cast<double>(starts) / plans : 0.0;
  state.counters["iterations_per_plan"] = plans > 0 ? static_cast<double>(iterations) / plans : 0.0;
}

// The paper's scenario on the BH-3.
void BM_PlanWarm(benchmark::State& state, Solver solver, double orientation_bound = 0.0) {
  RunWarm(state, *Bh3(), PaperRequest(orientation_bound), solver);
}

// Distinct random cases per repetition: 5 repetitions of the fast path cover all 1,000 cases; Ipopt
// and the penalty method, ~100× slower, the first 200 of them.
constexpr int kRandomPerRepetition = 40;
constexpr int kFastRandomPerRepetition = 200;

void BM_PlanRandom(benchmark::State& state, Solver solver) {
  const std::vector<PlanRequest>& requests = RandomRequests();
  // One cursor per solver, so that every solver sees the same cases, and repetitions go on
  // through them instead of re-running the first ones.
  static std::map<Solver, size_t> cursor;
  size_t& i = cursor[solver];
  int optimal = 0, plans = 0;
  double dexterity = 0.0;
  for (auto _ : state) {
    PlanRequest request = requests[i++ % requests.size()];
    request.options.solver = solver;
    const PlanResult r = PlanGrasp(*Bh3(), request);
    optimal += r.status == PlanStatus::kOptimal;
    dexterity += r.dexterity;
    ++plans;
  }
  state.counters["optimal_fraction"] = plans > 0 ? static_cast<double>(optimal) / plans : 0.0;
  state.counters["mean_dxt"] = plans > 0 ? dexterity / plans : 0.0;
}

// The six real hands from the project's manifests: one plan per iteration over the hand's own 200
// seeded random reachable cases (40 per repetition), the shape of TRAC-IK's table: success rate and
// median time per hand.
void BM_PlanRealHand(benchmark::State& state, const char* id, Solver solver) {
  const HandModelPtr hand = testing::ManifestHands().Find(id);
  static std::map<std::string, std::vector<PlanRequest>> cases;
  static std::map<std::string, size_t> cursor;
  std::vector<PlanRequest>& requests = cases[id];
  if (requests.empty()) {
    std::mt19937_64 rng(7000);
    for (int i = 0; i < 200; ++i) requests.push_back(testing::MakeRandomCase(*hand, rng).request);
  }
  size_t& i = cursor[std::string(id) + std::string(ToString(solver))];
  int optimal = 0, plans = 0;
  for (auto _ : state) {
    PlanRequest request = requests[i++ % requests.size()];
    request.options.solver = solver;
    optimal += PlanGrasp(*hand, request).status == PlanStatus::kOptimal;
    ++plans;
  }
  state.counters["joints"] = hand->num_joints();
  state.counters["optimal_fraction"] = plans > 0 ? static_cast<double>(optimal) / plans : 0.0;
}

// What an object costs on a real hand: its seeded random cases with an object through the contacts
// (object_reference.h: MakeObjectCase), planned without the object (kNone), with it and the link
// capsules (kCapsules) or with it and the hand's URDF collision bodies (kBodies), the default solver.
enum class ObjectGeometry { kNone, kCapsules, kBodies };
void BM_PlanRealHandObject(benchmark::State& state, const char* id, ObjectGeometry geometry) {
  const HandModelPtr hand = testing::ManifestHands().Find(id);
  static std::map<std::string, std::vector<PlanRequest>> cases;
  static std::map<std::string, size_t> cursor;
  std::vector<PlanRequest>& requests = cases[id];
  if (requests.empty()) {
    std::mt19937_64 rng(7100);
    for (int i = 0; i < 40; ++i) requests.push_back(testing::MakeObjectCase(*hand, rng, i % 2 == 0).request);
  }
  size_t& i = cursor[std::string(id) + std::to_string(static_cast<int>(geometry))];
  int optimal = 0, plans = 0;
  for (auto _ : state) {
    PlanRequest request = requests[i++ % requests.size()];
    if (geometry == ObjectGeometry::kNone) request.object.shapes.clear();
    request.options.collision_bodies = geometry == ObjectGeometry::kBodies;
    optimal += PlanGrasp(*hand, request).status == PlanStatus::kOptimal;
    ++plans;
  }
  state.counters["optimal_fraction"] = plans > 0 ? static_cast<double>(optimal) / plans : 0.0;
}

// Warm sequences on a real hand, from its first random case.
void BM_PlanRealHandWarm(benchmark::State& state, const char* id, Solver solver) {
  const HandModelPtr hand = testing::ManifestHands().Find(id);
  std::mt19937_64 rng(7000);
  RunWarm(state, *hand, testing::MakeRandomCase(*hand, rng).request, solver);
}

// The grasp-quality measure on `contacts` contacts spread evenly over a sphere (a Fibonacci
// lattice), μ = 0.5, with `edges` cone edges: what a plan with contact normals adds.
void BM_GraspQuality(benchmark::State& state, int contacts, int edges) {
  std::vector<QualityContact> grasp;
  for (int i = 0; i < contacts; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / contacts;
    const double a = i * M_PI * (3.0 - std::sqrt(5.0));
    const Eigen::Vector3d n(std::sqrt(1.0 - z * z) * std::cos(a), std::sqrt(1.0 - z * z) * std::sin(a), z);
    grasp.push_back({0.04 * n, n});
  }
  GraspQualityOptions options;
  options.cone_edges = edges;
  GraspQuality q;
  for (auto _ : state) {
    // No DoNotOptimize(q.epsilon) (see BM_PlanPaper: it miscompiled here too, epsilon came out as
    // stack garbage); the hull is computed in a shared library, which cannot be optimised away.
    q = EvaluateGraspQuality(grasp, options);
  }
  state.SetLabel(std::string(q.force_closure ? "force-closure" : "not force-closure") + ", epsilon " +
                 std::to_string(q.epsilon));
}

BENCHMARK_CAPTURE(BM_GraspQuality, c3e8, 3, 8)->Name("GraspQuality/3contacts/8edges")->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_GraspQuality, c4e8, 4, 8)->Name("GraspQuality/4contacts/8edges")->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_GraspQuality, c5e8, 5, 8)->Name("GraspQuality/5contacts/8edges")->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_GraspQuality, c5e16, 5, 16)->Name("GraspQuality/5contacts/16edges")->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_GraspQuality, c3e32, 3, 32)->Name("GraspQuality/3contacts/32edges")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_GraspQuality, c4e32, 4, 32)->Name("GraspQuality/4contacts/32edges")->Unit(benchmark::kMillisecond);
BENCHMARK(BM_NullSpaceFactorization)->Name("NullSpaceFactorization/13x9");
BENCHMARK(BM_PreGrasp)->Name("PreGrasp/bh3/paper")->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_FingerKinematics, thumb, 0)->Name("FingerKinematics/bh3/thumb");
BENCHMARK_CAPTURE(BM_FingerKinematics, index, 1)->Name("FingerKinematics/bh3/index");
BENCHMARK_CAPTURE(BM_FingerKinematics, middle, 2)->Name("FingerKinematics/bh3/middle");
BENCHMARK_CAPTURE(BM_PlanPaper, auto, Solver::kAuto) -> Name("PlanGrasp/bh3/auto/cold/paper")
    -> Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PlanPaper, ipopt, Solver::kIpopt)
    ->Name("PlanGrasp/bh3/ipopt/cold/paper")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PlanPaperObject, auto, Solver::kAuto)
    ->Name("PlanGrasp/bh3/auto/cold/paper-sphere")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PlanPaperObject, ipopt, Solver::kIpopt)
    ->Name("PlanGrasp/bh3/ipopt/cold/paper-sphere")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PlanPaper, penalty, Solver::kPenalty)
    ->Name("PlanGrasp/bh3/penalty/cold/paper")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PlanPaper, auto_free, Solver::kAuto, 0.3)
    ->Name("PlanGrasp/bh3/auto/cold/paper/free")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PlanPaper, ipopt_free, Solver::kIpopt, 0.3)
    ->Name("PlanGrasp/bh3/ipopt/cold/paper/free")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PlanWarm, auto, Solver::kAuto) -> Name("PlanGrasp/bh3/auto/warm")
    -> Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_PlanWarm, auto_free, Solver::kAuto, 0.3)
    ->Name("PlanGrasp/bh3/auto/warm/free")
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_PlanWarm, ipopt, Solver::kIpopt)
    ->Name("PlanGrasp/bh3/ipopt/warm")
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_PlanRandom, auto, Solver::kAuto) -> Name("PlanGrasp/bh3/auto/cold/random")
    -> Unit(benchmark::kMillisecond) -> Iterations(kFastRandomPerRepetition);
BENCHMARK_CAPTURE(BM_PlanRandom, ipopt, Solver::kIpopt)
    ->Name("PlanGrasp/bh3/ipopt/cold/random")
    ->Unit(benchmark::kMillisecond)
    ->Iterations(kRandomPerRepetition);
BENCHMARK_CAPTURE(BM_PlanRandom, penalty, Solver::kPenalty)
    ->Name("PlanGrasp/bh3/penalty/cold/random")
    ->Unit(benchmark::kMillisecond)
    ->Iterations(kRandomPerRepetition);

#define GRASP_REAL_HAND_BENCHMARK(id)                                 \
  BENCHMARK_CAPTURE(BM_PlanRealHand, id##_auto, #id, Solver::kAuto)   \
      ->Name("PlanGrasp/" #id "/auto/cold")                           \
      ->Unit(benchmark::kMillisecond)                                 \
      ->Iterations(kRandomPerRepetition);                             \
  BENCHMARK_CAPTURE(BM_PlanRealHand, id##_ipopt, #id, Solver::kIpopt) \
      ->Name("PlanGrasp/" #id "/ipopt/cold")                          \
      ->Unit(benchmark::kMillisecond)                                 \
      ->Iterations(kRandomPerRepetition)
#define GRASP_REAL_HAND_WARM_BENCHMARK(id)                                    \
  BENCHMARK_CAPTURE(BM_PlanRealHandWarm, id##_auto, #id, Solver::kAuto)       \
      ->Name("PlanGrasp/" #id "/auto/warm")                                   \
      ->Unit(benchmark::kMicrosecond);                                        \
  BENCHMARK_CAPTURE(BM_PlanRealHandWarm, id##_ipopt, #id, Solver::kIpopt)     \
      ->Name("PlanGrasp/" #id "/ipopt/warm")                                  \
      ->Unit(benchmark::kMicrosecond)
GRASP_REAL_HAND_BENCHMARK(allegro);
#define GRASP_OBJECT_BENCHMARK(id)                                                        \
  BENCHMARK_CAPTURE(BM_PlanRealHandObject, id##_none, #id, ObjectGeometry::kNone)         \
      ->Name("PlanGrasp/" #id "/object/none")                                             \
      ->Unit(benchmark::kMillisecond);                                                    \
  BENCHMARK_CAPTURE(BM_PlanRealHandObject, id##_capsules, #id, ObjectGeometry::kCapsules) \
      ->Name("PlanGrasp/" #id "/object/capsules")                                         \
      ->Unit(benchmark::kMillisecond);                                                    \
  BENCHMARK_CAPTURE(BM_PlanRealHandObject, id##_bodies, #id, ObjectGeometry::kBodies)     \
      ->Name("PlanGrasp/" #id "/object/bodies")                                           \
      ->Unit(benchmark::kMillisecond)
GRASP_OBJECT_BENCHMARK(allegro);
GRASP_OBJECT_BENCHMARK(leap);
GRASP_REAL_HAND_WARM_BENCHMARK(allegro);
GRASP_REAL_HAND_WARM_BENCHMARK(shadow);
GRASP_REAL_HAND_BENCHMARK(leap);
GRASP_REAL_HAND_BENCHMARK(shadow);
GRASP_REAL_HAND_BENCHMARK(barrett);
GRASP_REAL_HAND_BENCHMARK(dclaw);
GRASP_REAL_HAND_BENCHMARK(robotiq3f);

}  // namespace
}  // namespace grasp

BENCHMARK_MAIN();
