// The certificate (SolveStats::dexterity_bound, certified): a proven upper bound on the DXT of any
// posture on the contacts within limits, tested the way it could be falsified — against every
// posture the test can find by other means:
//   - the generating posture of each random case (a posture on the contacts known to exist);
//   - NLopt's SLSQP from 64 starts (another solver, another seed of the start generator);
//   - 1,000 postures per case sampled near the best of those: the palm moved by up to 5 mm (and,
//     with a free orientation, turned by up to 0.05 rad within the bound), each finger re-solved to
//     its contact by the test's own damped least squares on the URDF's forward kinematics, kept
//     only when on every contact and within limits;
//   - with GRASP_CERTIFY_FULL=1 also Ipopt from 64 starts (README: the full run).
// No such posture may have a DXT above the bound (+1e-9). A case whose bound is −∞ (proven
// UNREACHABLE) may have none at all. On bh3, the six real hands and four generated hands, with
// the orientation fixed and free.

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <limits>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "grasp/builtin_hands.h"
#include "grasp/dexterity.h"
#include "grasp/kinematics.h"
#include "grasp/planner.h"
#include "manifest_hands.h"
#include "sanitized.h"
#include "test_util.h"

namespace grasp {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

HandModelPtr Hand(const std::string& name) {
  if (name == "bh3") return MakeBh3Hand();
  const std::map<std::string, testing::GeneratedHandSpec> generated = {
      {"gen-4x3", {911, 4, 3, true}},
      {"gen-5x4", {912, 5, 4, true}},
      {"gen-3x3", {913, 3, 3, true}},
      {"gen-4x4", {914, 4, 4, true}},
  };
  if (const auto g = generated.find(name); g != generated.end()) return LoadHand(testing::GeneratedHand(g->second));
  return testing::ManifestHands().Find(name);
}

bool Full() {
  const char* full = std::getenv("GRASP_CERTIFY_FULL");
  return full != nullptr && std::string(full) == "1";
}

// The certificate asked for, with the default tolerance; fewer boxes under a sanitizer.
PlanRequest Certifying(PlanRequest r) {
  r.options.certify = true;
  if (testing::kSanitized) r.options.max_bound_boxes = 400;
  if (const char* b = std::getenv("GRASP_CERTIFY_BOXES")) r.options.max_bound_boxes = std::atoi(b);
  return r;
}

int Cases() {
  if (const char* n = std::getenv("GRASP_CERTIFY_CASES")) return std::atoi(n);
  return Full() ? 200 : (testing::kSanitized ? 1 : 4);
}

// The answer's DXT if it is one (on every contact, within limits), else −∞.
double Answered(const PlanResult& r) {
  return r.status == PlanStatus::kOptimal || r.status == PlanStatus::kFeasible ? r.dexterity : -kInf;
}

// A posture on the contacts: the palm pose and every hand variable.
struct Posture {
  Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();
  Eigen::VectorXd q;
};

// Puts each contacting finger's tip on its contact at the palm pose X_WL by damped least squares
// on the finger's own variables (finite-difference Jacobian of FingertipPosition: the test's own
// solver, not the planner's IK), from q. True when every tip ends within 1e-7 m and every joint
// within its limits.
bool ResolveFingers(const HandModel& model, const Eigen::Isometry3d& X_WL, const std::vector<ContactPoint>& contacts,
                    Eigen::VectorXd& q) {
  Eigen::VectorXd lo, hi;
  model.VariableBounds(lo, hi);
  for (const ContactPoint& c : contacts) {
    const int f = model.FindFinger(c.finger);
    const std::vector<int>& vars = model.fingers()[f].variables;
    const Eigen::Vector3d target = X_WL.inverse() * c.p_WC;
    double lambda = 1e-3;
    for (int it = 0; it < 100; ++it) {
      const Eigen::Vector3d e = target - FingertipPosition(model, f, model.JointPositions(q));
      if (e.norm() < 1e-9) break;
      Eigen::MatrixXd J(3, vars.size());
      for (size_t u = 0; u < vars.size(); ++u) {
        Eigen::VectorXd qh = q;
        const double h = 1e-7;
        qh[vars[u]] += h;
        J.col(u) = (FingertipPosition(model, f, model.JointPositions(qh)) -
                    FingertipPosition(model, f, model.JointPositions(q))) / h;
      }
      const Eigen::MatrixXd A = J * J.transpose() + lambda * Eigen::Matrix3d::Identity();
      const Eigen::VectorXd step = J.transpose() * A.ldlt().solve(e);
      Eigen::VectorXd trial = q;
      for (size_t u = 0; u < vars.size(); ++u)
        trial[vars[u]] = std::clamp(q[vars[u]] + step[u], lo[vars[u]], hi[vars[u]]);
      const double err = (target - FingertipPosition(model, f, model.JointPositions(trial))).norm();
      if (err < e.norm()) {
        q = trial;
        lambda = std::max(1e-9, lambda * 0.3);
      } else {
        lambda *= 10.0;
        if (lambda > 1e3) break;
      }
    }
    if ((target - FingertipPosition(model, f, model.JointPositions(q))).norm() > 1e-7) return false;
  }
  return WithinLimits(model, model.JointPositions(q));
}

double Dxt(const HandModel& model, const Eigen::VectorXd& q) { return HandDexterity(model, model.JointPositions(q)); }

struct Tally {
  int cases = 0, certified = 0, unreachable_certified = 0, violations = 0, misses = 0, postures = 0;
  std::vector<double> gaps, times_ms;
  double worst_violation = -kInf;
};

// Checks one request's bound against every posture the test finds; returns the best reference DXT.
double CheckCase(const HandModel& model, const PlanRequest& request, const Posture* generating, std::mt19937_64& rng,
                 const std::string& label, Tally& tally, const std::vector<Posture>& more = {}) {
  const auto t0 = std::chrono::steady_clock::now();
  const PlanResult answer = PlanGrasp(model, request);
  tally.times_ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  ++tally.cases;
  if (std::getenv("GRASP_CERTIFY_VERBOSE") != nullptr)
    std::cout << "  " << label << " (" << tally.times_ms.back() << " ms, " << answer.stats.bound_boxes
              << " boxes): " << answer.message << "\n";
  EXPECT_TRUE(answer.stats.dexterity_bound.has_value()) << label << ": " << answer.message;
  if (!answer.stats.dexterity_bound) return -kInf;
  const double bound = *answer.stats.dexterity_bound;
  // Without a human hand every orientation is in the searched space.
  const bool free = request.options.orientation == Orientation::kFree || !request.human;
  std::vector<Posture> references;
  auto violates = [&](double dxt, const std::string& what) {
    ++tally.postures;
    if (dxt > bound + 1e-9) {
      ++tally.violations;
      tally.worst_violation = std::max(tally.worst_violation, dxt - bound);
      ADD_FAILURE() << label << ": " << what << " has DXT " << dxt << " above the bound " << bound;
    }
  };
  if (std::isfinite(Answered(answer))) {
    violates(answer.dexterity, "the answer");
    references.push_back({answer.X_WL, answer.q});
  }
  if (generating != nullptr) {
    violates(Dxt(model, generating->q), "the generating posture");
    references.push_back(*generating);
  }
  for (const Posture& p : more) {
    violates(Dxt(model, p.q), "a posture given by the test");
    references.push_back(p);
  }
  std::vector<Solver> solvers{Solver::kSlsqp};
  if (Full()) solvers.push_back(Solver::kIpopt);
  for (Solver s : solvers) {
    PlanRequest r = request;
    r.options.solver = s;
    r.options.certify = false;  // the reference is the solver's own answer
    r.options.num_starts = 64;
    r.options.seed = 0xabcdef + rng() % 1000;
    const PlanResult ref = PlanGrasp(model, r);
    if (std::isfinite(Answered(ref))) {
      violates(ref.dexterity, std::string(ToString(s)) + " from 64 starts");
      references.push_back({ref.X_WL, ref.q});
    }
  }
  double best = -kInf;
  const Posture* best_posture = nullptr;
  for (const Posture& p : references) {
    const double d = Dxt(model, p.q);
    if (d > best) {
      best = d;
      best_posture = &p;
    }
  }
  if (bound == -kInf) {
    EXPECT_EQ(best_posture, nullptr) << label << ": proven unreachable, yet a posture exists";
    return best;
  }
  // 1,000 postures near the best one: palm moved, fingers re-solved.
  if (best_posture != nullptr) {
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    const int samples = testing::kSanitized ? 50 : 1000;
    for (int s = 0; s < samples; ++s) {
      Posture p = *best_posture;
      const double reach = (s % 4 == 0) ? 5e-3 : 1e-3;  // most near, some farther
      p.X_WL.translation() += reach * Eigen::Vector3d(u(rng), u(rng), u(rng));
      if (free) {
        const Eigen::Vector3d axis = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
        const Eigen::Matrix3d R = p.X_WL.linear() * Eigen::AngleAxisd(0.05 * std::abs(u(rng)), axis).toRotationMatrix();
        // Within the bound of the human palm's (the answer's reference).
        const Eigen::Matrix3d R_h = answer.X_WL_initial.linear();
        if (request.human &&
            Eigen::AngleAxisd(Eigen::Matrix3d(R_h.transpose() * R)).angle() > request.options.max_orientation_change)
          continue;
        p.X_WL.linear() = R;
      }
      if (request.options.palm_region) {
        const Eigen::Vector3d& t = p.X_WL.translation();
        if ((t.array() < request.options.palm_region->lower.array()).any() ||
            (t.array() > request.options.palm_region->upper.array()).any())
          continue;
      }
      if (!ResolveFingers(model, p.X_WL, request.contacts, p.q)) continue;
      violates(Dxt(model, p.q), "a sampled posture");
    }
  }
  if (answer.stats.certified) {
    ++tally.certified;
    tally.gaps.push_back(answer.stats.optimality_gap);
  }
  if (std::isfinite(best) && Answered(answer) < best - 1e-3) {
    ++tally.misses;
    std::cout << "  " << label << ": answer " << Answered(answer) << ", a reference " << best << "\n";
  }
  return best;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

void Print(const std::string& name, const Tally& t) {
  std::vector<double> sorted = t.times_ms;
  std::sort(sorted.begin(), sorted.end());
  const double p95 = sorted.empty() ? 0.0 : sorted[std::min(sorted.size() - 1, sorted.size() * 95 / 100)];
  std::cout << name << ": " << t.cases << " cases, certified " << t.certified << ", misses " << t.misses
            << ", postures checked " << t.postures << ", violations " << t.violations << "; plan median "
            << Median(t.times_ms) << " ms, p95 " << p95 << " ms; median certified gap " << Median(t.gaps) << "\n";
}

class Certificate : public ::testing::TestWithParam<const char*> {};

TEST_P(Certificate, NoPostureAboveTheBoundFixed) {
  const std::string name = GetParam();
  const HandModelPtr model = Hand(name);
  ASSERT_NE(model, nullptr) << name;
  std::mt19937_64 rng(47000 + std::hash<std::string>{}(name) % 1000);
  Tally tally;
  for (int i = 0; i < Cases(); ++i) {
    const testing::RandomCase c = testing::MakeRandomCase(*model, rng);
    const Posture generating{c.X_WL, c.q};
    CheckCase(*model, Certifying(c.request), &generating, rng, name + " fixed case " + std::to_string(i), tally);
  }
  Print(name + " fixed", tally);
  EXPECT_EQ(tally.violations, 0);
}

TEST_P(Certificate, NoPostureAboveTheBoundFree) {
  const std::string name = GetParam();
  const HandModelPtr model = Hand(name);
  ASSERT_NE(model, nullptr) << name;
  std::mt19937_64 rng(48000 + std::hash<std::string>{}(name) % 1000);
  Tally tally;
  for (int i = 0; i < std::max(1, Cases() / 2); ++i) {
    testing::RandomCase c = testing::MakeRandomCase(*model, rng);
    c.request.options.orientation = Orientation::kFree;
    c.request.options.max_orientation_change = 0.3;
    const Posture generating{c.X_WL, c.q};
    // The generating palm is the human palm's orientation (MakeRandomCase): within the bound.
    CheckCase(*model, Certifying(c.request), &generating, rng, name + " free case " + std::to_string(i), tally);
  }
  Print(name + " free", tally);
  EXPECT_EQ(tally.violations, 0);
}

// An arm planner's request (no human hand): every orientation is searched. The references are the
// generating posture, SLSQP from 64 starts and the teleoperation answer to the same contacts with
// the orientation free within 3 rad of the human palm's (each a posture of the searched space);
// the answer is compared with that teleoperation answer.
TEST_P(Certificate, NoPostureAboveTheBoundWithoutAHuman) {
  const std::string name = GetParam();
  const HandModelPtr model = Hand(name);
  ASSERT_NE(model, nullptr) << name;
  std::mt19937_64 rng(49000 + std::hash<std::string>{}(name) % 1000);
  Tally tally;
  int below_teleoperation = 0, answered = 0;
  for (int i = 0; i < std::max(1, Cases() / 2); ++i) {
    testing::RandomCase c = testing::MakeRandomCase(*model, rng);
    PlanRequest teleoperation = c.request;
    teleoperation.options.orientation = Orientation::kFree;
    teleoperation.options.max_orientation_change = kMaxOrientationChange;
    const PlanResult human = PlanGrasp(*model, teleoperation);
    std::vector<Posture> more;
    if (std::isfinite(Answered(human))) more.push_back({human.X_WL, human.q});
    PlanRequest arm = Certifying(c.request);
    arm.human.reset();
    arm.options.scale = 0.0;  // k belongs to the human hand
    const Posture generating{c.X_WL, c.q};
    const std::string label = name + " no-human case " + std::to_string(i);
    CheckCase(*model, arm, &generating, rng, label, tally, more);
    const PlanResult answer = PlanGrasp(*model, arm);
    if (std::isfinite(Answered(answer))) ++answered;
    if (Answered(answer) < Answered(human) - 1e-3) {
      ++below_teleoperation;
      std::cout << "  " << label << ": " << Answered(answer) << ", teleoperation " << Answered(human) << "\n";
    }
  }
  Print(name + " without a human", tally);
  std::cout << name << " without a human: " << answered << " answered, " << below_teleoperation
            << " below the teleoperation answer\n";
  EXPECT_EQ(tally.violations, 0);
  EXPECT_GT(answered, 0);  // every case is made feasible: some answer must be found
}

// The paper's experiment keeps its DXT, and its bound is printed.
TEST(CertificateOnThePaper, KeepsItsDexterityWithABound) {
  const HandModelPtr model = MakeBh3Hand();
  const PlanResult r = PlanGrasp(*model, Certifying(testing::PaperScenario()));
  std::cout << "paper: " << r.message << "\n";
  EXPECT_EQ(r.status, PlanStatus::kOptimal);
  EXPECT_GE(r.dexterity, 0.688114 - 1e-6);
  ASSERT_TRUE(r.stats.dexterity_bound.has_value());
  EXPECT_GE(*r.stats.dexterity_bound, r.dexterity);
  EXPECT_NEAR(r.stats.optimality_gap, *r.stats.dexterity_bound - r.dexterity, 1e-12);
  if (!testing::kSanitized) {
    EXPECT_TRUE(r.stats.certified) << r.message;  // within the default 4,000 boxes
  }
  // Without the option: no certificate, the answer as before.
  const PlanResult plain = PlanGrasp(*model, testing::PaperScenario());
  EXPECT_FALSE(plain.stats.dexterity_bound.has_value());
  EXPECT_FALSE(plain.stats.certified);
  EXPECT_NEAR(plain.dexterity, 0.688114, 1e-6);
}

// Contacts spread until no palm pose can serve them: proven UNREACHABLE, the finger (or the pair)
// named, and no other solver finds a posture either.
TEST(CertificateOnThePaper, SpreadContactsAreProvenUnreachable) {
  const HandModelPtr model = MakeBh3Hand();
  // One contact 0.5 m away: that finger alone can reach it from some palm pose, but never with
  // the others on theirs; with a palm region around the others' palms it cannot at all.
  struct Spread {
    double factor;  // contacts scaled about their centroid
    bool together;  // a pair is to blame (no single finger)
  };
  for (const Spread spread : {Spread{6.0, true}, Spread{20.0, true}}) {
    PlanRequest r = Certifying(testing::PaperScenario());
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (const ContactPoint& c : r.contacts) centroid += c.p_WC / static_cast<double>(r.contacts.size());
    for (ContactPoint& c : r.contacts) c.p_WC = centroid + spread.factor * (c.p_WC - centroid);
    const PlanResult answer = PlanGrasp(*model, r);
    std::cout << "spread x" << spread.factor << ": " << answer.message << "\n";
    EXPECT_EQ(answer.status, PlanStatus::kUnreachable);
    ASSERT_TRUE(answer.stats.dexterity_bound.has_value());
    EXPECT_EQ(*answer.stats.dexterity_bound, -kInf);
    EXPECT_TRUE(answer.stats.certified);
    EXPECT_EQ(answer.stats.unreachable_together, spread.together);
    EXPECT_EQ(answer.stats.unreachable_fingers.size(), 2u);
    EXPECT_NE(answer.message.find("cannot both reach"), std::string::npos) << answer.message;
    PlanRequest reference = r;
    reference.options.certify = false;
    reference.options.solver = Solver::kSlsqp;
    reference.options.num_starts = 64;
    EXPECT_FALSE(std::isfinite(Answered(PlanGrasp(*model, reference))));
  }
  // A palm region far from every contact: each finger alone is out of reach.
  PlanRequest r = Certifying(testing::PaperScenario());
  r.options.palm_region = PalmRegion{Eigen::Vector3d(1.0, 1.0, 1.0), Eigen::Vector3d(1.1, 1.1, 1.1)};
  const PlanResult far = PlanGrasp(*model, r);
  std::cout << "far region: " << far.message << "\n";
  EXPECT_EQ(far.status, PlanStatus::kUnreachable);
  EXPECT_TRUE(far.stats.certified);
  EXPECT_EQ(far.stats.unreachable_fingers.size(), 3u);
  EXPECT_FALSE(far.stats.unreachable_together);
  // The proof comes before the local search and does not need it: with a time budget too short
  // for any search, the answer is still the proven UNREACHABLE (not INCOMPLETE).
  r.options.time_budget = std::chrono::microseconds(1);
  const PlanResult hurried = PlanGrasp(*model, r);
  std::cout << "far region, 1 us budget: " << hurried.message << "\n";
  EXPECT_EQ(hurried.status, PlanStatus::kUnreachable);
  EXPECT_TRUE(hurried.stats.certified);
  ASSERT_TRUE(hurried.stats.dexterity_bound.has_value());
  EXPECT_EQ(*hurried.stats.dexterity_bound, -kInf);
  EXPECT_NE(hurried.message.find("proven: no posture"), std::string::npos) << hurried.message;
}

INSTANTIATE_TEST_SUITE_P(ElevenHands, Certificate,
                         ::testing::Values("bh3", "allegro", "leap", "shadow", "barrett", "dclaw", "robotiq3f",
                                           "gen-4x3", "gen-5x4", "gen-3x3", "gen-4x4"),
                         [](const ::testing::TestParamInfo<const char*>& param_info) {
                           std::string n = param_info.param;
                           std::replace(n.begin(), n.end(), '-', '_');
                           return n;
                         });

}  // namespace
}  // namespace grasp
