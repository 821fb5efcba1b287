// One finger's IK to a contact: graspplan's SolveFingerIk against KDL's ChainIkSolverPos_LMA
// (Debian liborocos-kdl-dev, this benchmark only) on the same chains, targets and seeds.
//
//   build/tests/bench/graspplan_ik_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//
// Per hand (BH-3 and the six real hands of tests/hands): every finger whose joints each have their
// own variable (KDL knows no couplings; a coupled finger is left out and counted), 200 targets per
// finger at the fingertip of a seeded random posture within the limits, both solvers from the
// finger's rest posture, position only (KDL's orientation weights 0), both to 1e-10 m. A target
// counts as reached when this file's own check (the core's forward kinematics at the answer) puts
// the fingertip within 1e-9 m of it; limits are not required of either answer (KDL's LMA ignores
// them). One IK per benchmark iteration, cycling through the targets.

#include <benchmark/benchmark.h>

#include <kdl/chain.hpp>
#include <kdl/chainiksolverpos_lma.hpp>
#include <kdl/frames.hpp>
#include <kdl/jntarray.hpp>
#include <map>
#include <memory>
#include <random>

#include "grasp/builtin_hands.h"
#include "grasp/inverse_kinematics.h"
#include "grasp/kinematics.h"
#include "manifest_hands.h"

namespace grasp {
namespace {

constexpr double kReached = 1e-9;  // m
constexpr int kTargetsPerFinger = 200;

KDL::Vector ToKdl(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

KDL::Frame ToKdl(const Eigen::Isometry3d& X) {
  const Eigen::Matrix3d& R = X.linear();
  return {KDL::Rotation(R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2)),
          ToKdl(X.translation())};
}

// The finger's chain as KDL segments: the palm-to-first-joint frame, then per joint a segment whose
// joint turns (or slides) about its axis at the segment's root and whose tip is the next joint's
// frame at zero motion (the last: the fingertip point).
KDL::Chain KdlChain(const HandModel& model, const Finger& finger) {
  KDL::Chain chain;
  const auto& joints = model.joints();
  chain.addSegment(KDL::Segment(KDL::Joint(KDL::Joint::None), ToKdl(joints[finger.chain[0]].X_AJ)));
  for (size_t c = 0; c < finger.chain.size(); ++c) {
    const Joint& j = joints[finger.chain[c]];
    const KDL::Joint::JointType type = j.type == JointType::kPrismatic ? KDL::Joint::TransAxis : KDL::Joint::RotAxis;
    const KDL::Frame tip = c + 1 < finger.chain.size() ? ToKdl(joints[finger.chain[c + 1]].X_AJ)
                                                       : KDL::Frame(ToKdl(finger.p_ET));
    chain.addSegment(KDL::Segment(KDL::Joint(j.name, KDL::Vector::Zero(), ToKdl(j.axis_J), type), tip));
  }
  return chain;
}

struct Target {
  int finger;
  Eigen::Vector3d p_LT;
};

struct HandSetup {
  HandModelPtr model;
  std::vector<Target> targets;
  std::vector<int> fingers;  // the fingers benchmarked
  int coupled = 0;           // fingers left out
  std::map<int, KDL::Chain> chains;
  Eigen::VectorXd rest;
};

bool Uncoupled(const HandModel& model, const Finger& finger) {
  if (finger.variables.size() != finger.chain.size()) return false;
  for (int j : finger.chain)
    if (!model.joints()[j].independent()) return false;
  return true;
}

const HandSetup& Setup(const std::string& id) {
  static std::map<std::string, std::unique_ptr<HandSetup>> setups;
  std::unique_ptr<HandSetup>& s = setups[id];
  if (s) return *s;
  s = std::make_unique<HandSetup>();
  s->model = id == "bh3" ? MakeBh3Hand() : testing::ManifestHands().Find(id);
  const HandModel& model = *s->model;
  s->rest = model.RestVariables();
  std::mt19937_64 rng(5100);
  for (size_t f = 0; f < model.fingers().size(); ++f) {
    const Finger& finger = model.fingers()[f];
    if (!Uncoupled(model, finger)) {
      ++s->coupled;
      continue;
    }
    s->fingers.push_back(static_cast<int>(f));
    s->chains.emplace(static_cast<int>(f), KdlChain(model, finger));
  }
  Eigen::VectorXd lo, hi;
  model.VariableBounds(lo, hi);
  for (int i = 0; i < kTargetsPerFinger; ++i) {
    for (int f : s->fingers) {
      Eigen::VectorXd q = s->rest;
      for (int v : model.fingers()[f].variables) q[v] = std::uniform_real_distribution<double>(lo[v], hi[v])(rng);
      s->targets.push_back({f, FingertipPosition(model, f, model.JointPositions(q))});
    }
  }
  return *s;
}

double Distance(const HandModel& model, const Target& t, const Eigen::VectorXd& q) {
  return (FingertipPosition(model, t.finger, model.JointPositions(q)) - t.p_LT).norm();
}

// The answers of the last pass over the targets are kept (no check inside the timed loop) and
// checked after it.
void Report(benchmark::State& state, const HandSetup& s, const std::vector<Eigen::VectorXd>& answers, size_t solved) {
  const size_t checked = std::min(solved, s.targets.size());
  int reached = 0;
  for (size_t k = 0; k < checked; ++k) reached += Distance(*s.model, s.targets[k], answers[k]) <= kReached;
  state.counters["reached_fraction"] = checked > 0 ? static_cast<double>(reached) / checked : 0.0;
  state.counters["fingers"] = static_cast<double>(s.fingers.size());
  state.counters["coupled_fingers_left_out"] = s.coupled;
}

void BM_OurIk(benchmark::State& state, const char* id) {
  const HandSetup& s = Setup(id);
  if (s.targets.empty()) {
    state.SkipWithError("every finger of this hand is coupled");
    return;
  }
  const HandModel& model = *s.model;
  std::vector<Eigen::VectorXd> answers(s.targets.size(), s.rest);
  size_t i = 0;
  for (auto _ : state) {
    const size_t k = i++ % s.targets.size();
    const Target& t = s.targets[k];
    answers[k] = SolveFingerIk(model, Eigen::Isometry3d::Identity(), {{t.finger, t.p_LT}}, s.rest).q;
  }
  Report(state, s, answers, i);
}

// The same with one FingerIkSolver per finger made before the loop (as KDL's solvers are made
// below): the grouping, bounds and buffers are not made per call. Its contact is the world origin
// and each call puts the palm where the origin lies at the target in L (X_WL a translation by
// −p_LT), which is how the planner's starts use it: the same contacts, another palm pose.
void BM_OurIkReused(benchmark::State& state, const char* id) {
  const HandSetup& s = Setup(id);
  if (s.targets.empty()) {
    state.SkipWithError("every finger of this hand is coupled");
    return;
  }
  const HandModel& model = *s.model;
  std::map<int, std::unique_ptr<FingerIkSolver>> solvers;
  for (const auto& [f, chain] : s.chains)
    solvers[f] = std::make_unique<FingerIkSolver>(model, std::vector<FingerTarget>{{f, Eigen::Vector3d::Zero()}});
  std::vector<Eigen::VectorXd> answers(s.targets.size(), s.rest);
  size_t i = 0;
  for (auto _ : state) {
    const size_t k = i++ % s.targets.size();
    const Target& t = s.targets[k];
    Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();
    X_WL.translation() = -t.p_LT;
    answers[k] = solvers.at(t.finger)->Solve(X_WL, s.rest).q;
  }
  Report(state, s, answers, i);
}

void BM_KdlIk(benchmark::State& state, const char* id) {
  const HandSetup& s = Setup(id);
  if (s.targets.empty()) {
    state.SkipWithError("every finger of this hand is coupled");
    return;
  }
  const HandModel& model = *s.model;
  Eigen::Matrix<double, 6, 1> weights;
  weights << 1.0, 1.0, 1.0, 0.0, 0.0, 0.0;  // position only
  std::map<int, std::unique_ptr<KDL::ChainIkSolverPos_LMA>> solvers;
  std::map<int, KDL::JntArray> seeds, outs;
  for (const auto& [f, chain] : s.chains) {
    solvers[f] = std::make_unique<KDL::ChainIkSolverPos_LMA>(chain, weights, 1e-10);
    const Finger& finger = model.fingers()[f];
    KDL::JntArray seed(static_cast<unsigned>(finger.chain.size()));
    for (size_t c = 0; c < finger.chain.size(); ++c) seed(c) = s.rest[model.joints()[finger.chain[c]].variable];
    seeds.emplace(f, seed);
    outs.emplace(f, seed);
  }
  std::vector<Eigen::VectorXd> answers(s.targets.size(), s.rest);
  size_t i = 0;
  for (auto _ : state) {
    const size_t k = i++ % s.targets.size();
    const Target& t = s.targets[k];
    KDL::JntArray& out = outs.at(t.finger);
    solvers[t.finger]->CartToJnt(seeds.at(t.finger), KDL::Frame(ToKdl(t.p_LT)), out);
    const auto& chain = model.fingers()[t.finger].chain;
    for (size_t c = 0; c < chain.size(); ++c) answers[k][model.joints()[chain[c]].variable] = out(c);
  }
  Report(state, s, answers, i);
}

#define GRASP_IK_BENCHMARK(id)                                                        \
  BENCHMARK_CAPTURE(BM_OurIk, id##_ours, #id)->Name("FingerIk/" #id "/graspplan")     \
      ->Unit(benchmark::kMicrosecond);                                                \
  BENCHMARK_CAPTURE(BM_OurIkReused, id##_reused, #id)                                 \
      ->Name("FingerIk/" #id "/graspplan_reused")                                     \
      ->Unit(benchmark::kMicrosecond);                                                \
  BENCHMARK_CAPTURE(BM_KdlIk, id##_kdl, #id)->Name("FingerIk/" #id "/kdl_lma")       \
      ->Unit(benchmark::kMicrosecond)

GRASP_IK_BENCHMARK(bh3);
GRASP_IK_BENCHMARK(allegro);
GRASP_IK_BENCHMARK(leap);
GRASP_IK_BENCHMARK(shadow);
GRASP_IK_BENCHMARK(barrett);
GRASP_IK_BENCHMARK(dclaw);
GRASP_IK_BENCHMARK(robotiq3f);

}  // namespace
}  // namespace grasp

BENCHMARK_MAIN();
