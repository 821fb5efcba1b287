// The planner's optimum against one found without any of its formulation. The other references
// (Ipopt, SLSQP, the interior-point path) all solve the planner's own NLP (core/src/grasp_problem.h),
// so a fault in that formulation would be shared by the answer and its check. Here the raw problem
// is written out again from Li, Zhang and Guo's Def. 1 and 2 and solved by NLopt's SLSQP on the
// URDF reference (tests/support/urdf_reference.h: urdfdom and KDL, none of grasp::core):
//   variables: the palm link's position p (its orientation fixed: the human palm's), every joint θ
//              of the contacting fingers, and t;
//   maximise t subject to t ≤ 1 − (θ_j − mid_j)/half_j and t ≤ 1 + (θ_j − mid_j)/half_j for every
//              joint (two linear inequalities), p + R·tip_f(θ) = c_f for every contact (KDL's forward
//              kinematics, its derivatives by central finite differences), lower_j ≤ θ_j ≤ upper_j;
// from 64 random starts (joints uniform within the URDF's limits, the palm placed so that the
// tips' centroid is the contacts'), keeping the best posture that KDL puts on every contact within
// 1e-6 m and that lies within the URDF's limits, its DXT recomputed from those limits.

#include <gtest/gtest.h>
#include <nlopt.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <iostream>
#include <limits>
#include <map>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "grasp/builtin_hands.h"
#include "grasp/planner.h"
#include "manifest_hands.h"
#include "sanitized.h"
#include "test_util.h"
#include "urdf_reference.h"

namespace grasp {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kStarts = 64;  // the raw problem's random starts per case (the default planner's: 16)

// The raw problem with the palm orientation fixed, on the reference's joints alone.
class RawProblem {
 public:
  RawProblem(const testing::UrdfReference& ref, const Eigen::Matrix3d& R_WP, const std::vector<ContactPoint>& contacts)
      : ref_(ref), R_(R_WP) {
    for (const std::string& j : ref.joints()) {
      const auto [lower, upper] = ref.Limits(j);
      q_[j] = 0.5 * (lower + upper);  // fingers without a contact stay at mid-range (dxt 1)
    }
    for (const ContactPoint& c : contacts) {
      const int f = ref.FindFinger(c.finger);
      if (f < 0) throw std::invalid_argument("no finger " + c.finger + " in the reference");
      fingers_.push_back(f);
      targets_.push_back(c.p_WC);
      std::vector<int> vars;
      for (const std::string& j : ref.FingerJoints(f)) {
        const auto at = std::find(joints_.begin(), joints_.end(), j);
        vars.push_back(static_cast<int>(at - joints_.begin()));
        if (at == joints_.end()) joints_.push_back(j);
      }
      finger_vars_.push_back(vars);
    }
    for (const std::string& j : joints_) {
      const auto [lower, upper] = ref.Limits(j);
      lower_.push_back(lower);
      upper_.push_back(upper);
    }
  }

  struct Posture {
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    std::map<std::string, double> q;
    double dexterity = -kInf;  // DXT by the reference; −∞ when not on the contacts within limits
  };

  // The best posture SLSQP reaches from `starts` random starts (dexterity −∞ if none is feasible).
  Posture Solve(int starts, std::mt19937_64& rng) {
    const int nv = static_cast<int>(joints_.size());
    Posture best;
    for (int s = 0; s < starts; ++s) {
      std::vector<double> x(3 + nv + 1);
      for (int v = 0; v < nv; ++v) x[3 + v] = std::uniform_real_distribution<double>(lower_[v], upper_[v])(rng);
      SetJoints(x.data());
      Eigen::Vector3d p = Eigen::Vector3d::Zero();
      for (size_t k = 0; k < fingers_.size(); ++k)
        p += (targets_[k] - R_ * LocalTip(k)) / static_cast<double>(fingers_.size());
      for (int k = 0; k < 3; ++k) x[k] = p[k];
      Posture end = Run(x);
      if (end.dexterity > best.dexterity) best = end;
    }
    return best;
  }

  // SLSQP from the palm position p and the joints q (by name): where a local search of the raw
  // problem goes from there.
  Posture From(const Eigen::Vector3d& p, const std::map<std::string, double>& q) {
    std::vector<double> x(3 + joints_.size() + 1);
    for (int k = 0; k < 3; ++k) x[k] = p[k];
    for (size_t v = 0; v < joints_.size(); ++v) x[3 + v] = q.at(joints_[v]);
    return Run(x);
  }

  // SLSQP from x (t is set to the start's DXT), the end judged.
  Posture Run(std::vector<double> x) {
    const int nv = static_cast<int>(joints_.size()), n = 3 + nv + 1;
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (const Eigen::Vector3d& c : targets_) centroid += c / static_cast<double>(targets_.size());
    std::vector<double> lb(n), ub(n);
    for (int k = 0; k < 3; ++k) lb[k] = centroid[k] - 1.0, ub[k] = centroid[k] + 1.0;
    for (int v = 0; v < nv; ++v) lb[3 + v] = lower_[v], ub[3 + v] = upper_[v];
    lb[n - 1] = -1.0, ub[n - 1] = 1.0;
    for (int k = 0; k < n - 1; ++k) x[k] = std::clamp(x[k], lb[k], ub[k]);
    x[n - 1] = Dxt(x.data());
    nlopt::opt opt(nlopt::LD_SLSQP, static_cast<unsigned>(n));
    opt.set_lower_bounds(lb);
    opt.set_upper_bounds(ub);
    opt.set_min_objective(&RawProblem::Objective, nullptr);
    opt.add_inequality_mconstraint(&RawProblem::Limits, this, std::vector<double>(2 * nv, 1e-12));
    opt.add_equality_mconstraint(&RawProblem::Contacts, this, std::vector<double>(3 * fingers_.size(), 1e-10));
    opt.set_xtol_rel(1e-12);
    opt.set_maxeval(1000);
    double f = 0.0;
    try {
      opt.optimize(x, f);
    } catch (const std::exception&) {  // roundoff or a failed line search: the end point is still judged
    }
    return Judge(x);
  }

  // The reference's own verdict on a posture: KDL's fingertips on every contact within 1e-6 m and
  // every joint within the URDF's limits, then its DXT; else −∞.
  Posture Judge(const std::vector<double>& x) {
    Posture out;
    out.p = Eigen::Vector3d(x[0], x[1], x[2]);
    SetJoints(x.data());
    out.q = q_;
    Eigen::Isometry3d X_WP = Eigen::Isometry3d::Identity();
    X_WP.linear() = R_;
    X_WP.translation() = out.p;
    for (size_t k = 0; k < fingers_.size(); ++k)
      if ((ref_.Fingertip(X_WP, fingers_[k], out.q) - targets_[k]).norm() > kContactTolerance) return out;
    if (ref_.LimitViolation(out.q) > 0.0) return out;
    out.dexterity = ref_.Dexterity(out.q);
    return out;
  }

 private:
  void SetJoints(const double* x) {
    for (size_t v = 0; v < joints_.size(); ++v) q_[joints_[v]] = x[3 + v];
  }
  Eigen::Vector3d LocalTip(size_t k) const { return ref_.Fingertip(Eigen::Isometry3d::Identity(), fingers_[k], q_); }
  double Dxt(const double* x) const {
    double dxt = kInf;
    for (size_t v = 0; v < joints_.size(); ++v) {
      const double mid = 0.5 * (lower_[v] + upper_[v]), half = 0.5 * (upper_[v] - lower_[v]);
      dxt = std::min(dxt, 1.0 - std::abs(x[3 + v] - mid) / half);
    }
    return dxt;
  }

  // minimise −t
  static double Objective(unsigned n, const double* x, double* grad, void*) {
    if (grad != nullptr) {
      std::fill(grad, grad + n, 0.0);
      grad[n - 1] = -1.0;
    }
    return -x[n - 1];
  }
  // t − 1 ± (θ_v − mid_v)/half_v ≤ 0: rows 2v (+) and 2v + 1 (−).
  static void Limits(unsigned m, double* result, unsigned n, const double* x, double* grad, void* data) {
    const auto* self = static_cast<const RawProblem*>(data);
    if (grad != nullptr) std::fill(grad, grad + static_cast<size_t>(m) * n, 0.0);
    for (size_t v = 0; v < self->joints_.size(); ++v) {
      const double mid = 0.5 * (self->lower_[v] + self->upper_[v]), half = 0.5 * (self->upper_[v] - self->lower_[v]);
      for (int sign = 0; sign < 2; ++sign) {
        const double s = sign == 0 ? 1.0 : -1.0;
        const size_t row = 2 * v + static_cast<size_t>(sign);
        result[row] = x[n - 1] - 1.0 + s * (x[3 + v] - mid) / half;
        if (grad != nullptr) {
          grad[row * n + 3 + v] = s / half;
          grad[row * n + n - 1] = 1.0;
        }
      }
    }
  }
  // p + R·tip_k(θ) − c_k = 0: rows 3k .. 3k + 2; ∂/∂θ by central differences of KDL's tip.
  static void Contacts(unsigned m, double* result, unsigned n, const double* x, double* grad, void* data) {
    auto* self = static_cast<RawProblem*>(data);
    self->SetJoints(x);
    if (grad != nullptr) std::fill(grad, grad + static_cast<size_t>(m) * n, 0.0);
    const Eigen::Vector3d p(x[0], x[1], x[2]);
    constexpr double h = 1e-6;
    for (size_t k = 0; k < self->fingers_.size(); ++k) {
      const Eigen::Vector3d e = p + self->R_ * self->LocalTip(k) - self->targets_[k];
      for (int i = 0; i < 3; ++i) result[3 * k + i] = e[i];
      if (grad == nullptr) continue;
      for (int i = 0; i < 3; ++i) grad[(3 * k + i) * n + i] = 1.0;
      for (int v : self->finger_vars_[k]) {
        double& theta = self->q_[self->joints_[v]];
        const double theta0 = theta;
        theta = theta0 + h;
        const Eigen::Vector3d plus = self->LocalTip(k);
        theta = theta0 - h;
        const Eigen::Vector3d minus = self->LocalTip(k);
        theta = theta0;
        const Eigen::Vector3d d = self->R_ * (plus - minus) / (2.0 * h);
        for (int i = 0; i < 3; ++i) grad[(3 * k + i) * n + 3 + v] = d[i];
      }
    }
  }

  const testing::UrdfReference& ref_;
  Eigen::Matrix3d R_;
  std::vector<int> fingers_;                 // reference finger of each contact
  std::vector<Eigen::Vector3d> targets_;     // each contact, world
  std::vector<std::vector<int>> finger_vars_;  // each contact's finger's joints, indices into joints_
  std::vector<std::string> joints_;          // the joints of the contacting fingers
  std::vector<double> lower_, upper_;        // their URDF limits
  std::map<std::string, double> q_;          // every reference joint (the others at mid-range)
};

std::map<std::string, double> ByName(const HandModel& model, const Eigen::VectorXd& theta) {
  std::map<std::string, double> q;
  for (int j = 0; j < model.num_joints(); ++j) q[model.joints()[j].name] = theta[j];
  return q;
}

struct Tally {
  int cases = 0, agree = 0, planner_above = 0, bounded = 0;
  int beaten = 0;  // the raw problem's best above the planner's by more than 1e-6
  double largest_shortfall = -kInf;  // reference − planner
  double largest_polish_gain = -kInf;
};

// One seeded random case, the planner's answer (default options, orientation fixed) against the
// raw problem: in its terms (KDL's tips on the contacts, the URDF's limits, the fixed orientation,
// its DXT recomputed) and a local optimum of it (SLSQP started at the answer gains at most 1e-6);
// below the best of its random starts by more than 1e-6 is counted (the caller's allowance). With `certify`, the certificate's bound
// (certified search on the same request) above every feasible posture the raw problem found.
void CompareOnCase(const std::string& what, const HandModel& model, const testing::UrdfReference& ref,
                   const testing::RandomCase& c, std::uint64_t seed, bool certify, Tally& tally) {
  const PlanResult r = PlanGrasp(model, c.request);
  ASSERT_EQ(r.status, PlanStatus::kOptimal) << what << ": " << r.message;
  const std::map<std::string, double> q = ByName(model, r.theta);
  for (const ContactPoint& p : c.request.contacts)
    EXPECT_LE((ref.Fingertip(r.X_WL, ref.FindFinger(p.finger), q) - p.p_WC).norm(), kContactTolerance)
        << what << ": " << p.finger << " by the URDF";
  EXPECT_LE(ref.LimitViolation(q), 1e-9) << what << ": outside the URDF's limits";
  EXPECT_LE((r.X_WL.linear() - c.X_WL.linear()).norm(), 1e-9) << what << ": not the fixed orientation";
  const double planner = ref.Dexterity(q);
  EXPECT_NEAR(planner, r.dexterity, 1e-9) << what << ": DXT by the URDF's limits";

  RawProblem raw(ref, c.X_WL.linear(), c.request.contacts);
  const RawProblem::Posture polished = raw.From(r.X_WL.translation(), q);
  EXPECT_GT(polished.dexterity, -kInf) << what << ": SLSQP from the answer left the contacts or the limits";
  EXPECT_LE(polished.dexterity, planner + 1e-6) << what << ": not a local optimum of the raw problem";
  std::mt19937_64 rng(seed);
  const RawProblem::Posture best = raw.Solve(kStarts, rng);
  ASSERT_GT(best.dexterity, -kInf) << what << ": no start of the raw problem ended on the contacts within limits";
  if (planner < best.dexterity - 1e-6) {
    ++tally.beaten;
    std::cout << what << ": the raw problem found DXT " << best.dexterity << " at p = " << best.p.transpose()
              << ", the planner " << planner << "\n";
  }
  ++tally.cases;
  tally.agree += std::abs(planner - best.dexterity) <= 1e-4 ? 1 : 0;
  tally.planner_above += planner > best.dexterity + 1e-4 ? 1 : 0;
  tally.largest_shortfall = std::max(tally.largest_shortfall, best.dexterity - planner);
  tally.largest_polish_gain = std::max(tally.largest_polish_gain, polished.dexterity - planner);
  if (!certify) return;
  PlanRequest certifying = c.request;
  certifying.options.certify = true;
  if (testing::kSanitized) certifying.options.max_bound_boxes = 400;
  const PlanResult bounded = PlanGrasp(model, certifying);
  ASSERT_TRUE(bounded.stats.dexterity_bound.has_value()) << what << ": no certificate: " << bounded.message;
  ++tally.bounded;
  const double bound = *bounded.stats.dexterity_bound;
  EXPECT_LE(best.dexterity, bound + 1e-9) << what << ": the raw problem's best above the proven bound";
  EXPECT_LE(polished.dexterity, bound + 1e-9) << what << ": the polished answer above the proven bound";
}

// At most 1 in 20 cases (rounded up) where the raw problem's best is above the answer.
int AllowedMisses(int cases) { return (cases + 19) / 20; }

void Print(const std::string& hand, const Tally& t, std::chrono::steady_clock::time_point since) {
  std::cout << hand << ": the planner and the raw problem's best of " << kStarts << " starts agree within 1e-4 in "
            << t.agree << " of " << t.cases << " cases, the planner above in " << t.planner_above
            << ", below in " << t.beaten
            << "; largest reference − planner " << t.largest_shortfall << ", largest gain of SLSQP from the answer "
            << t.largest_polish_gain << "; bound checked on " << t.bounded << "; "
            << std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count() << " s\n";
}

// bh3 on 24 seeded random reachable cases (contacts at the fingertips of a random admissible
// posture and palm), the certificate on every fourth. Independent of the planner's NLP: the raw
// problem's own variables and constraints, KDL's kinematics on the bh3 URDF the test writes from
// the documented geometry, the DXT from that URDF's limits. (The default search is a multi-start
// local method: on 200 cases of this seed, the raw problem's best is above it by more than 1e-6 in
// 3, cases 42, 46 and 111, each a local optimum of the raw problem in another basin; the 24 here
// are a fixed sample.) A local method may miss the global optimum: the cases where the raw
// problem's best is above the answer are counted, at most 1 in 20 (rounded up) allowed, 3 times the
// rate of those 200; each such answer must still be a local optimum of the raw problem.
TEST(ReferenceOptimum, Bh3AnswersAreOptimaOfTheRawProblem) {
  const auto start = std::chrono::steady_clock::now();
  const HandModelPtr model = MakeBh3Hand();
  std::mt19937_64 rng(7300);
  const int cases = testing::kSanitized ? 4 : 24;  // the same first cases, fewer under a sanitizer
  Tally tally;
  for (int i = 0; i < cases; ++i) {
    const testing::RandomCase c = testing::MakeRandomCase(*model, rng);
    CompareOnCase("bh3 case " + std::to_string(i), *model, testing::Bh3Reference(), c, 73000 + i, i % 4 == 0, tally);
  }
  Print("bh3", tally, start);
  EXPECT_LE(tally.beaten, AllowedMisses(cases)) << "answers below the raw problem's best of " << kStarts << " starts";
}

// The same on a real hand, the Allegro (its URDF and manifest: four fingers of four joints, no
// couplings, so the URDF's joints are the hand's variables), on 6 seeded random cases, the
// certificate on every third.
TEST(ReferenceOptimum, AllegroAnswersAreOptimaOfTheRawProblem) {
  const auto start = std::chrono::steady_clock::now();
  const HandModelPtr model = testing::ManifestHands().Find("allegro");
  ASSERT_NE(model, nullptr);
  const testing::UrdfReference& ref =
      testing::ManifestReference(std::string(GRASP_TEST_DATA_DIR) + "/hands", "allegro");
  std::mt19937_64 rng(7400);
  const int cases = testing::kSanitized ? 1 : 6;
  Tally tally;
  for (int i = 0; i < cases; ++i) {
    const testing::RandomCase c = testing::MakeRandomCase(*model, rng);
    CompareOnCase("allegro case " + std::to_string(i), *model, ref, c, 74000 + i, i % 3 == 0, tally);
  }
  Print("allegro", tally, start);
  EXPECT_LE(tally.beaten, AllowedMisses(cases)) << "answers below the raw problem's best of " << kStarts << " starts";
}

}  // namespace
}  // namespace grasp
