// graspplan_answer_digest: every answer of a fixed set of requests, printed to the bit, so that two
// builds can be compared answer by answer (tests/bench/compare_answers.sh). A change meant to keep
// the answers (a refactoring) must print the same lines: status, termination, DXT and bound as hex
// floats, hashes of the palm pose, variables, alternatives and message, and the solver's own counts
// (iterations, starts, certificate boxes), which any change of arithmetic order moves first.
//
// The requests: seeded random reachable cases (test_util.h) of bh3, the six manifest hands and a
// generated hand, under each back end and option that changes the search: the default, Ipopt,
// SLSQP, the interior-point path alone, the penalty baseline, the orientation free, no human hand,
// an object, several grasps, a warm start with a step bound, a palm region and an approach cone,
// the certificate; then malformed requests, whose messages are printed whole.
// Usage: graspplan_answer_digest [CASES_PER_VARIANT (default 4)]

#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <functional>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "grasp/builtin_hands.h"
#include "grasp/planner.h"
#include "manifest_hands.h"
#include "test_util.h"

namespace grasp {
namespace {

struct Hash {
  std::uint64_t h = 1469598103934665603ull;
  void Bytes(const void* p, std::size_t n) {
    const auto* b = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ull;
  }
  void Double(double x) { Bytes(&x, sizeof x); }
  void Vector(const Eigen::VectorXd& v) {
    for (Eigen::Index i = 0; i < v.size(); ++i) Double(v[i]);
  }
  void Pose(const Eigen::Isometry3d& X) {
    for (int i = 0; i < 16; ++i) Double(X.matrix().data()[i]);
  }
  void Text(const std::string& s) { Bytes(s.data(), s.size()); }
};

std::string Digest(const PlanResult& r) {
  Hash pose, vars, alts, clear, msg;
  pose.Pose(r.X_WL);
  vars.Vector(r.q);
  vars.Vector(r.theta_initial);
  vars.Double(r.initial_dexterity);
  for (const FingerOutcome& f : r.fingers) vars.Double(f.residual);
  for (const FingerClearance& c : r.clearances) clear.Double(c.clearance);
  if (r.pre_grasp) pose.Vector(r.pre_grasp->q);
  for (const GraspAlternative& a : r.alternatives) {
    alts.Double(a.dexterity);
    alts.Pose(a.X_WL);
    alts.Vector(a.q);
  }
  msg.Text(r.message);
  char line[512];
  std::snprintf(line, sizeof line,
                "status %d term %d dxt %a limiting %d bound %a boxes %d certified %d iters %d starts %d solver %s "
                "pose %016" PRIx64 " vars %016" PRIx64 " clear %016" PRIx64 " alts %zu %016" PRIx64
                " alt-stop %d msg %016" PRIx64,
                static_cast<int>(r.status), static_cast<int>(r.termination), r.dexterity, r.limiting_joint,
                r.stats.dexterity_bound.value_or(-0.0), r.stats.bound_boxes, r.stats.certified ? 1 : 0,
                r.stats.iterations, r.stats.starts, r.stats.solver.c_str(), pose.h, vars.h, clear.h,
                r.alternatives.size(), alts.h, static_cast<int>(r.stats.alternatives_stopped), msg.h);
  return line;
}

using Variant = std::function<void(PlanRequest&, const testing::RandomCase&, const HandModel&)>;

void Run(const std::string& hand, const HandModel& model, const std::string& name, int cases,
         const Variant& variant) {
  std::mt19937_64 rng(4242 + std::hash<std::string>{}(hand + name) % 1000);
  for (int i = 0; i < cases; ++i) {
    const testing::RandomCase c = testing::MakeRandomCase(model, rng);
    PlanRequest request = c.request;
    variant(request, c, model);
    std::string out;
    try {
      out = Digest(PlanGrasp(model, request));
    } catch (const std::invalid_argument& e) {
      out = std::string("invalid: ") + e.what();
    }
    std::printf("%s %s %d %s\n", hand.c_str(), name.c_str(), i, out.c_str());
    std::fflush(stdout);
  }
}

GraspObject SphereAmongContacts(const PlanRequest& request) {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const ContactPoint& c : request.contacts) centre += c.p_WC;
  centre /= static_cast<double>(request.contacts.size());
  double nearest = 1e9;
  for (const ContactPoint& c : request.contacts) nearest = std::min(nearest, (c.p_WC - centre).norm());
  GraspObject object;
  object.shapes.push_back(ObjectShape::Sphere(centre, 0.8 * nearest));
  return object;
}

void Malformed(const HandModel& model) {
  const PlanRequest good = testing::PaperScenario();
  const std::vector<std::pair<std::string, std::function<void(PlanRequest&)>>> cases = {
      {"no-contacts", [](PlanRequest& r) { r.contacts.clear(); }},
      {"unknown-finger", [](PlanRequest& r) { r.contacts[0].finger = "nope"; }},
      {"duplicate-finger", [](PlanRequest& r) { r.contacts[1].finger = r.contacts[0].finger; }},
      {"nan-contact", [](PlanRequest& r) { r.contacts[0].p_WC.x() = std::nan(""); }},
      {"far-contact", [](PlanRequest& r) { r.contacts[0].p_WC.x() = 1e7; }},
      {"zero-normal", [](PlanRequest& r) { r.contacts[0].n_W = Eigen::Vector3d::Zero(); }},
      {"negative-scale", [](PlanRequest& r) { r.options.scale = -1; }},
      {"starts", [](PlanRequest& r) { r.options.num_starts = kMaxStarts + 1; }},
      {"iterations", [](PlanRequest& r) { r.options.max_iterations = -1; }},
      {"step", [](PlanRequest& r) { r.options.max_joint_step = 1e-9; }},
      {"orientation", [](PlanRequest& r) {
         r.options.orientation = Orientation::kFree;
         r.options.max_orientation_change = 10;
       }},
      {"clearance", [](PlanRequest& r) { r.options.object_clearance = 1; }},
      {"grasps", [](PlanRequest& r) { r.options.max_grasps = 0; }},
      {"separation", [](PlanRequest& r) { r.options.min_grasp_separation_position = -1; }},
      {"region", [](PlanRequest& r) { r.options.palm_region = PalmRegion{Eigen::Vector3d(1, 1, 1), Eigen::Vector3d(0, 0, 0)}; }},
      {"cone", [](PlanRequest& r) { r.options.approach = ApproachCone{Eigen::Vector3d::Zero(), 0.5, Eigen::Vector3d::UnitZ()}; }},
      {"pre-grasp", [](PlanRequest& r) { r.options.pre_grasp_distance = 1; }},
      {"tolerance", [](PlanRequest& r) { r.options.optimality_tolerance = 0; }},
      {"boxes", [](PlanRequest& r) { r.options.max_bound_boxes = 0; }},
      {"warm-size", [](PlanRequest& r) { r.options.warm_start = WarmStart{Eigen::Vector3d::Zero(), Eigen::VectorXd::Zero(1), {}}; }},
      {"penalty-free", [](PlanRequest& r) {
         r.options.solver = Solver::kPenalty;
         r.options.orientation = Orientation::kFree;
         r.options.max_orientation_change = 0.2;
       }},
      {"no-human-scale", [](PlanRequest& r) {
         r.human.reset();
         r.options.scale = 1.2;
       }},
      {"bad-object", [](PlanRequest& r) { r.object.shapes.push_back(ObjectShape::Sphere(Eigen::Vector3d::Zero(), -1)); }},
  };
  for (const auto& [name, spoil] : cases) {
    PlanRequest r = good;
    spoil(r);
    std::printf("bh3 malformed %s %s\n", name.c_str(), testing::PlanError(model, r).c_str());
  }
}

}  // namespace
}  // namespace grasp

int main(int argc, char** argv) {
  using namespace grasp;
  const int n = argc > 1 ? std::atoi(argv[1]) : 4;
  {
    const HandModelPtr bh3 = MakeBh3Hand();
    const PlanResult paper = PlanGrasp(*bh3, testing::PaperScenario());
    std::printf("bh3 paper 0 %s\n", Digest(paper).c_str());
    PlanRequest paper_certified = testing::PaperScenario();
    paper_certified.options.certify = true;
    std::printf("bh3 paper-certified 0 %s\n", Digest(PlanGrasp(*bh3, paper_certified)).c_str());
    for (Solver s : {Solver::kIpopt, Solver::kSlsqp, Solver::kPenalty, Solver::kInteriorPoint}) {
      PlanRequest r = testing::PaperScenario();
      r.options.solver = s;
      std::printf("bh3 paper-%s 0 %s\n", std::string(ToString(s)).c_str(), Digest(PlanGrasp(*bh3, r)).c_str());
    }
    Malformed(*bh3);
  }
  std::vector<std::pair<std::string, HandModelPtr>> hands = {{"bh3", MakeBh3Hand()}};
  for (const char* name : {"allegro", "shadow", "dclaw", "leap", "barrett", "robotiq3f"})
    if (HandModelPtr m = testing::ManifestHands().Find(name)) hands.emplace_back(name, m);
  hands.emplace_back("gen-4x4", LoadHand(testing::GeneratedHand({904, 4, 4, true})));
  for (const auto& [hand, model] : hands) {
    const HandModel& m = *model;
    Run(hand, m, "auto", n, [](PlanRequest&, const testing::RandomCase&, const HandModel&) {});
    Run(hand, m, "ipopt", n, [](PlanRequest& r, const testing::RandomCase&, const HandModel&) { r.options.solver = Solver::kIpopt; });
    Run(hand, m, "slsqp", n, [](PlanRequest& r, const testing::RandomCase&, const HandModel&) { r.options.solver = Solver::kSlsqp; });
    Run(hand, m, "interior", n, [](PlanRequest& r, const testing::RandomCase&, const HandModel&) {
      r.options.solver = Solver::kInteriorPoint;
    });
    Run(hand, m, "penalty", n, [](PlanRequest& r, const testing::RandomCase&, const HandModel&) { r.options.solver = Solver::kPenalty; });
    Run(hand, m, "free", n, [](PlanRequest& r, const testing::RandomCase&, const HandModel&) {
      r.options.orientation = Orientation::kFree;
      r.options.max_orientation_change = 0.3;
    });
    Run(hand, m, "no-human", n, [](PlanRequest& r, const testing::RandomCase&, const HandModel&) {
      r.human.reset();
      r.options.scale = 0;
    });
    Run(hand, m, "object", n, [](PlanRequest& r, const testing::RandomCase&, const HandModel&) {
      r.object = SphereAmongContacts(r);
      r.options.object_clearance = 0.002;
    });
    Run(hand, m, "object-ipopt", n, [](PlanRequest& r, const testing::RandomCase&, const HandModel&) {
      r.object = SphereAmongContacts(r);
      r.options.solver = Solver::kIpopt;
    });
    Run(hand, m, "grasps", n, [](PlanRequest& r, const testing::RandomCase&, const HandModel&) {
      r.options.orientation = Orientation::kFree;
      r.options.max_orientation_change = 0.3;
      r.options.max_grasps = 4;
    });
    Run(hand, m, "warm-step", n, [](PlanRequest& r, const testing::RandomCase& c, const HandModel&) {
      Eigen::VectorXd q = c.q;
      for (Eigen::Index v = 0; v < q.size(); ++v) q[v] += (v % 2 ? 0.01 : -0.01);
      r.options.warm_start = WarmStart{c.X_WL.translation() + Eigen::Vector3d(0.002, -0.001, 0.001), q, {}};
      r.options.max_joint_step = 0.05;
    });
    Run(hand, m, "region-cone", n, [](PlanRequest& r, const testing::RandomCase& c, const HandModel& h) {
      const Eigen::Vector3d p = c.X_WL.translation();
      r.options.palm_region = PalmRegion{p - Eigen::Vector3d(0.01, 0.004, 0.02), p + Eigen::Vector3d(0.003, 0.01, 0.005)};
      r.options.orientation = Orientation::kFree;
      r.options.max_orientation_change = 0.4;
      const Eigen::Vector3d axis = (c.X_WL * h.X_LF()).linear().col(2);
      r.options.approach = ApproachCone{axis + Eigen::Vector3d(0.1, 0.0, -0.05), 0.2, Eigen::Vector3d::UnitZ()};
    });
    if (m.num_variables() <= 16)
      Run(hand, m, "certify", std::max(1, n / 2), [](PlanRequest& r, const testing::RandomCase&, const HandModel&) {
        r.options.certify = true;
        r.options.max_bound_boxes = 600;
      });
  }
  return 0;
}
