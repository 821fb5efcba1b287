// Does the default search find the best basin? The default (SOLVER_AUTO: the interior-point fast
// path's 16 starts, ranked at a tight barrier, the best two solved to the end) against a reference
// that shares neither its ranking nor its start points (the same start generator, another seed):
// NLopt's SLSQP from 64 starts, every one solved to its end, the best kept, or the generating
// posture where it is better. On 200 seeded random reachable cases (contacts at the fingertips of a
// random posture) of each of the six real hands, bh3 and four generated hands of
// our own (tests/support/test_util.h: 3 to 5 fingers of 3 or 4 joints, couplings, joint offsets,
// unequal lengths). The ranking was chosen on the first seven; the four generated hands were made
// after it, so it was never tuned on them.
//
// A case is missed when the default's DXT is more than 1e-3 below the reference's (a default above
// the reference is not a miss). The miss counts are printed (README's table); the test holds each
// hand to the count measured when the ranking was last changed, so that a change that loses basins
// fails. The goal (≤ 1 in 200 per hand) is not reached on every hand yet: README says which.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>
#include <map>
#include <random>
#include <string>

#include "grasp/builtin_hands.h"
#include "grasp/planner.h"
#include "manifest_hands.h"
#include "sanitized.h"
#include "test_util.h"

namespace grasp {
namespace {

struct HandCase {
  const char* name;
  int allowed_misses;  ///< of 200: the count measured at the last ranking change
};

void PrintTo(const HandCase& c, std::ostream* os) { *os << c.name; }

HandModelPtr Hand(const std::string& name) {
  if (name == "bh3") return MakeBh3Hand();
  // Generated hands: {seed, fingers, joints per finger} (4-joint fingers coupled).
  const std::map<std::string, testing::GeneratedHandSpec> generated = {
      {"gen-4x3", {901, 4, 3, true}},
      {"gen-5x4", {902, 5, 4, true}},
      {"gen-3x3", {903, 3, 3, true}},
      {"gen-4x4", {904, 4, 4, true}},
  };
  if (const auto g = generated.find(name); g != generated.end()) return LoadHand(testing::GeneratedHand(g->second));
  return testing::ManifestHands().Find(name);
}

// The answer's DXT if it is one (on every contact, within limits), else −∞.
double Answered(const PlanResult& r) {
  return r.status == PlanStatus::kOptimal || r.status == PlanStatus::kFeasible
             ? r.dexterity
             : -std::numeric_limits<double>::infinity();
}

class BestBasin : public ::testing::TestWithParam<HandCase> {};

TEST_P(BestBasin, DefaultAgainstSixtyFourSlsqpStarts) {
  const std::string name = GetParam().name;
  const HandModelPtr model = Hand(name);
  ASSERT_NE(model, nullptr) << name;
  std::mt19937_64 rng(31000 + std::hash<std::string>{}(name) % 1000);
  const int cases = testing::kSanitized ? 5 : 200;  // the same first cases, fewer under a sanitizer
  int missed = 0, optimal = 0, references = 0;
  double worst = 0.0;
  for (int i = 0; i < cases; ++i) {
    const testing::RandomCase c = testing::MakeRandomCase(*model, rng);
    const PlanResult fast = PlanGrasp(*model, c.request);
    PlanRequest thorough = c.request;
    thorough.options.solver = Solver::kSlsqp;
    thorough.options.num_starts = 64;
    thorough.options.seed = 0xabcdef + static_cast<std::uint64_t>(i);
    const PlanResult reference = PlanGrasp(*model, thorough);
    // The generating posture is an answer: both must find one, the default OPTIMAL.
    EXPECT_EQ(fast.status, PlanStatus::kOptimal) << name << " case " << i << ": " << fast.message;
    optimal += fast.status == PlanStatus::kOptimal;
    // The reference: the best of SLSQP's answer and the generating posture (an answer known to
    // exist, though not a local optimum), both independent of the default.
    if (std::isfinite(Answered(reference))) ++references;
    const double ref = std::max(Answered(reference), c.dexterity);
    if (Answered(fast) < ref - 1e-3) {
      ++missed;
      std::cout << "  " << name << " case " << i << ": default DXT " << fast.dexterity << ", reference " << ref
                << "\n";
    }
    worst = std::max(worst, ref - Answered(fast));
  }
  std::cout << name << ": default missed the reference's basin in " << missed << " of " << cases
            << " cases (largest shortfall " << worst << "); " << optimal << " OPTIMAL; SLSQP answered "
            << references << "\n";
  // Under a sanitizer, the allowance at the same rate on its 5 cases, rounded up (1 where the 200
  // allow any, 0 where they allow none): 5 cases against the 200's allowance could not fail.
  const int allowed = (GetParam().allowed_misses * cases + 199) / 200;
  EXPECT_LE(missed, allowed) << name << ": " << missed << " of " << cases << " missed";
}

INSTANTIATE_TEST_SUITE_P(ElevenHands, BestBasin,
                         ::testing::Values(HandCase{"bh3", 1}, HandCase{"allegro", 0}, HandCase{"leap", 12},
                                           HandCase{"shadow", 4}, HandCase{"barrett", 0}, HandCase{"dclaw", 6},
                                           HandCase{"robotiq3f", 3}, HandCase{"gen-4x3", 3},
                                           HandCase{"gen-5x4", 3}, HandCase{"gen-3x3", 1},
                                           HandCase{"gen-4x4", 1}),
                         [](const ::testing::TestParamInfo<HandCase>& param_info) {
                           std::string n = param_info.param.name;
                           std::replace(n.begin(), n.end(), '-', '_');
                           return n;
                         });

}  // namespace
}  // namespace grasp
