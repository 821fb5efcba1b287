// The NLP the solvers see (core/src/grasp_problem.h), tested directly: constraint Jacobian and
// Lagrangian Hessian against central differences, structure consistent with values, with the palm
// orientation fixed and free.

#include "grasp_problem.h"

#include <gtest/gtest.h>

#include <random>
#include <set>

#include "grasp/builtin_hands.h"
#include "grasp/kinematics.h"
#include "grasp/urdf_loader.h"
#include "test_util.h"

namespace grasp {
namespace {

// A finger whose joints are coupled (θ_c2 = −0.6 θ_c1 + 0.1) next to an independent one, so that
// two chain entries share one variable.
HandModelPtr CoupledHand() {
  HandModelSpec s;
  s.id = "coupled";
  s.palm_link = "palm";
  const Eigen::Vector3d axes[] = {{0, 0, 1}, {1, 0, 0}, {1, 0.2, 0}, {0, 1, 0.3}};
  for (int i = 0; i < 4; ++i) {
    Joint j;
    j.name = "c" + std::to_string(i);
    j.parent = i - 1;
    j.X_AJ.translation() = Eigen::Vector3d(0.01 * i, 0.03, -0.005 * i);
    j.X_AJ.linear() = Eigen::AngleAxisd(0.2 * i, Eigen::Vector3d::UnitX()).toRotationMatrix();
    j.axis_J = axes[i];
    j.type = i == 3 ? JointType::kPrismatic : JointType::kRevolute;
    j.lower = -1.0;
    j.upper = 1.0;
    s.joints.push_back(j);
  }
  Finger f;
  f.name = "f";
  f.chain = {3};
  f.p_ET = Eigen::Vector3d(0, 0.02, 0.01);
  s.fingers.push_back(f);
  s.couplings.push_back({"c2", "c1", -0.6, 0.1});
  return HandModel::Create(s);
}

// orientation_bound > 0: the free orientation's rotation parameters v (|v| < 0.6 < 1) and slack u too.
// With `object`, the object rows too (every finger targeted, so each distal capsule has its exempt
// tip end): their Jacobian is the envelope theorem's, their Hessian a difference of it.
// With `palm`, the region rows and (free orientation only) the approach row and its slack too.
// With `step` > 0, the step rows about a random reference posture too.
// With `bodies`, the object rows are the hand's collision bodies' (ObjectConstraint::bodies).
void CheckProblem(const HandModel& hand, std::mt19937_64& rng, double orientation_bound = 0.0,
                  const GraspObject* object = nullptr, const PalmConstraint* palm = nullptr,
                  double step = 0.0, bool bodies = false) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<FingerTarget> targets;
  for (int f = 0; f < static_cast<int>(hand.fingers().size()); ++f)
    targets.push_back({f, Eigen::Vector3d(u(rng), u(rng), u(rng)) * 0.1});
  const Eigen::Matrix3d R = testing::RandomRotation(rng);
  ObjectConstraint constraint{object, 0.002, std::vector<bool>(hand.fingers().size(), true), bodies};
  GraspProblemOptions options;
  options.orientation_bound = orientation_bound;
  options.object = object != nullptr ? &constraint : nullptr;
  options.palm = palm;
  const Eigen::VectorXd q_ref = hand.MidRangeVariables() + 0.1 * Eigen::VectorXd::Random(hand.num_variables());
  options.q_ref = &q_ref;
  options.step = step;
  GraspProblem problem(hand, R, targets, hand.MidRangeVariables(), options);
  const int n = problem.num_x(), m = problem.num_g();
  ASSERT_EQ(problem.num_step_rows() > 0, step > 0.0);
  ASSERT_EQ(problem.free_orientation(), orientation_bound > 0.0);
  // Every finger touches: with bodies, each body not on a distal link and each distal capsule.
  int per_shape = static_cast<int>(LinkCapsules(hand).size());
  if (bodies) {
    std::set<int> distal_joints;
    for (const Finger& f : hand.fingers()) distal_joints.insert(f.chain.back());
    per_shape = 0;
    for (const CollisionBody& b : hand.bodies()) per_shape += distal_joints.count(b.joint) == 0 ? 1 : 0;
    for (const LinkCapsule& c : LinkCapsules(hand))
      per_shape += c.distal(hand) && c.length > 2.0 * c.radius ? 1 : 0;
  }
  ASSERT_EQ(problem.num_object_rows(),
            object != nullptr ? per_shape * static_cast<int>(object->shapes.size()) : 0);
  const int approach_rows = palm != nullptr && palm->approach && orientation_bound > 0.0 ? 1 : 0;
  ASSERT_EQ(problem.num_approach_rows(), approach_rows);
  ASSERT_EQ(problem.num_region_rows(), palm != nullptr && palm->region ? 6 : 0);
  ASSERT_EQ(problem.num_equalities(),
            3 * problem.num_targets() + (orientation_bound > 0.0 ? 1 : 0) + problem.num_object_rows() + approach_rows);

  std::vector<int> jr(problem.nnz_jacobian()), jc(problem.nnz_jacobian());
  problem.JacobianStructure(jr.data(), jc.data());
  std::vector<int> hr(problem.nnz_hessian()), hc(problem.nnz_hessian());
  problem.HessianStructure(hr.data(), hc.data());
  std::set<std::pair<int, int>> jac_entries, hess_entries;
  for (size_t e = 0; e < jr.size(); ++e)
    EXPECT_TRUE(jac_entries.insert({jr[e], jc[e]}).second) << "repeated entry";
  for (size_t e = 0; e < hr.size(); ++e) {
    EXPECT_GE(hr[e], hc[e]) << "Hessian entries must be in the lower triangle";
    EXPECT_TRUE(hess_entries.insert({hr[e], hc[e]}).second) << "repeated entry";
  }

  for (int sample = 0; sample < 10; ++sample) {
    std::vector<double> x(n), lambda(m);
    for (double& v : x) v = u(rng);
    if (orientation_bound > 0.0)
      for (int i = 3; i < 6; ++i) x[i] *= 0.34;  // |v| < 0.6
    for (double& v : lambda) v = u(rng);
    std::vector<double> jv(jr.size()), hv(hr.size());
    problem.JacobianValues(x.data(), jv.data());
    problem.HessianValues(x.data(), lambda.data(), hv.data());
    Eigen::MatrixXd J = Eigen::MatrixXd::Zero(m, n), H = Eigen::MatrixXd::Zero(n, n);
    for (size_t e = 0; e < jr.size(); ++e) J(jr[e], jc[e]) += jv[e];
    for (size_t e = 0; e < hr.size(); ++e) H(hr[e], hc[e]) += hv[e];
    H.triangularView<Eigen::StrictlyUpper>() = H.transpose().triangularView<Eigen::StrictlyUpper>();

    const double h = 1e-6;
    Eigen::MatrixXd J_fd(m, n);
    Eigen::MatrixXd H_fd(n, n);
    for (int k = 0; k < n; ++k) {
      std::vector<double> xp = x, xm = x;
      xp[k] += h;
      xm[k] -= h;
      Eigen::VectorXd gp(m), gm(m);
      problem.Constraints(xp.data(), gp.data());
      problem.Constraints(xm.data(), gm.data());
      J_fd.col(k) = (gp - gm) / (2 * h);
      // ∇ₓ(λᵀg) by the analytic Jacobian at x ± h e_k, differenced: a column of the Hessian.
      std::vector<double> jp(jr.size()), jm(jr.size());
      problem.JacobianValues(xp.data(), jp.data());
      problem.JacobianValues(xm.data(), jm.data());
      Eigen::VectorXd grad_p = Eigen::VectorXd::Zero(n), grad_m = Eigen::VectorXd::Zero(n);
      for (size_t e = 0; e < jr.size(); ++e) {
        grad_p[jc[e]] += lambda[jr[e]] * jp[e];
        grad_m[jc[e]] += lambda[jr[e]] * jm[e];
      }
      H_fd.col(k) = (grad_p - grad_m) / (2 * h);
    }
    EXPECT_LT((J - J_fd).cwiseAbs().maxCoeff(), 1e-7) << hand.id();
    Eigen::Index wr = 0, wc = 0;
    const double worst = (H - H_fd).cwiseAbs().maxCoeff(&wr, &wc);
    EXPECT_LT(worst, 1e-6) << hand.id() << " at (" << wr << ", " << wc << "): " << H(wr, wc) << " vs " << H_fd(wr, wc);
    // Entries outside the declared structure must be zero in the differenced Hessian.
    for (int r = 0; r < n; ++r) {
      for (int c = 0; c <= r; ++c) {
        if (!hess_entries.count({r, c})) {
          EXPECT_LT(std::abs(H_fd(r, c)), 1e-6) << r << "," << c;
        }
      }
    }
  }
}

TEST(GraspProblem, DerivativesMatchCentralDifferences) {
  std::mt19937_64 rng(11);
  CheckProblem(*MakeBh3Hand(), rng);
  CheckProblem(*CoupledHand(), rng);
}

TEST(GraspProblem, FreeOrientationDerivativesMatchCentralDifferences) {
  std::mt19937_64 rng(13);
  CheckProblem(*MakeBh3Hand(), rng, 0.7);
  CheckProblem(*CoupledHand(), rng, 2.5);
}

// The object rows (one per link capsule and shape) with a sphere, a turned box and a capsule,
// fixed and free orientation, on bh3 and a hand with a coupled joint.
TEST(GraspProblem, ObjectRowDerivativesMatchCentralDifferences) {
  std::mt19937_64 rng(17);
  GraspObject object;
  object.shapes.push_back(ObjectShape::Sphere(Eigen::Vector3d(0.1, -0.2, 0.3), 0.15));
  Eigen::Isometry3d X_WB = Eigen::Isometry3d::Identity();
  X_WB.linear() = testing::RandomRotation(rng);
  X_WB.translation() << -0.3, 0.2, 0.1;
  object.shapes.push_back(ObjectShape::Box(X_WB, Eigen::Vector3d(0.3, 0.2, 0.4)));
  object.shapes.push_back(ObjectShape::Capsule(Eigen::Vector3d(0.4, 0.4, -0.4), Eigen::Vector3d(-0.2, 0.5, -0.3), 0.1));
  for (const double bound : {0.0, 0.7}) {
    CheckProblem(*MakeBh3Hand(), rng, bound, &object);
    CheckProblem(*CoupledHand(), rng, bound, &object);
  }
}

HandModelPtr UrdfHand(const char* id, const char* urdf, const char* palm,
                      std::initializer_list<const char*> tips) {
  HandDescription d;
  d.id = id;
  d.urdf = testing::ReadFile(testing::SharedPath(urdf));
  d.palm_link = palm;
  for (const char* tip : tips) d.fingers.push_back({tip, tip, Eigen::Vector3d::Zero()});
  return LoadHand(d);
}

// The object rows of the hands' own collision bodies (ObjectConstraint::bodies): the Allegro hand's
// boxes and the Shadow hand's boxes, spheres and cylinders (and its coupled joints), against a
// sphere, a turned box and a capsule about the hand, fixed and free orientation.
TEST(GraspProblem, BodyRowDerivativesMatchCentralDifferences) {
  std::mt19937_64 rng(38);
  GraspObject object;
  object.shapes.push_back(ObjectShape::Sphere(Eigen::Vector3d(0.05, -0.02, 0.1), 0.04));
  Eigen::Isometry3d X_WB = Eigen::Isometry3d::Identity();
  X_WB.linear() = testing::RandomRotation(rng);
  X_WB.translation() << -0.03, 0.02, 0.05;
  object.shapes.push_back(ObjectShape::Box(X_WB, Eigen::Vector3d(0.06, 0.03, 0.05)));
  object.shapes.push_back(
      ObjectShape::Capsule(Eigen::Vector3d(0.04, 0.04, -0.04), Eigen::Vector3d(-0.02, 0.05, 0.1), 0.02));
  const HandModelPtr allegro = UrdfHand("allegro", "hands/allegro_hand/allegro_hand_right.urdf", "base_link",
                                        {"link_3.0_tip", "link_7.0_tip", "link_11.0_tip", "link_15.0_tip"});
  const HandModelPtr shadow = UrdfHand("shadow", "hands/shadow_hand/shadow_hand_right.urdf", "palm",
                                       {"fftip", "mftip", "rftip", "lftip", "thtip"});
  ASSERT_GT(allegro->bodies().size(), 10u);
  ASSERT_GT(shadow->bodies().size(), 20u);
  for (const double bound : {0.0, 0.7}) {
    CheckProblem(*allegro, rng, bound, &object, nullptr, 0.0, true);
    CheckProblem(*shadow, rng, bound, &object, nullptr, 0.0, true);
  }
}

// A palm region (20 mm thin on z) and a 0.4 rad approach cone about a tilted direction.
PalmConstraint RegionAndCone() {
  PalmConstraint palm;
  palm.region = PalmRegion{Eigen::Vector3d(-0.3, -0.1, 0.05), Eigen::Vector3d(0.2, 0.4, 0.07)};
  palm.approach = true;
  palm.direction = Eigen::Vector3d(0.3, -0.5, 0.8).normalized();
  palm.axis_L = Eigen::Vector3d(-0.2, 0.9, 0.4).normalized();
  palm.cos_max_angle = std::cos(0.4);
  return palm;
}

// The palm region's six linear rows and the approach cone's row with its slack (a free orientation
// only: a fixed one has no row), with and without an object, on bh3 and the coupled hand.
TEST(GraspProblem, PalmRegionAndApproachRowDerivativesMatchCentralDifferences) {
  std::mt19937_64 rng(19);
  GraspObject object;
  object.shapes.push_back(ObjectShape::Sphere(Eigen::Vector3d(0.1, -0.2, 0.3), 0.15));
  const PalmConstraint palm = RegionAndCone();
  for (const double bound : {0.0, 0.7}) {
    for (const GraspObject* o : std::vector<const GraspObject*>{nullptr, &object}) {
      CheckProblem(*MakeBh3Hand(), rng, bound, o, &palm);
      CheckProblem(*CoupledHand(), rng, bound, o, &palm);
    }
  }
}

// The step rows of a stream's warm start (±(q_v − q_ref,v)/b ≤ 1), alone and with every other row
// family at once (object, region, approach cone, free orientation).
TEST(GraspProblem, StepRowDerivativesMatchCentralDifferences) {
  std::mt19937_64 rng(23);
  GraspObject object;
  object.shapes.push_back(ObjectShape::Sphere(Eigen::Vector3d(0.1, -0.2, 0.3), 0.15));
  const PalmConstraint palm = RegionAndCone();
  for (const double bound : {0.0, 0.7}) {
    CheckProblem(*MakeBh3Hand(), rng, bound, nullptr, nullptr, 0.05);
    CheckProblem(*CoupledHand(), rng, bound, &object, &palm, 0.2);
  }
}

// The order of g's rows as grasp_problem.h states it, read from the values rather than from the
// problem's own offsets: equalities (contacts, angle, object, approach), then inequalities
// (dexterity, step, object slacks, approach slack, region), with every family present.
TEST(GraspProblem, RowsComeInTheDocumentedOrder) {
  std::mt19937_64 rng(29);
  const HandModelPtr hand = CoupledHand();
  GraspObject object;
  object.shapes.push_back(ObjectShape::Sphere(Eigen::Vector3d(0.1, -0.2, 0.3), 0.15));
  object.shapes.push_back(ObjectShape::Sphere(Eigen::Vector3d(-0.1, 0.2, 0.1), 0.05));
  PalmConstraint palm;
  palm.region = PalmRegion{Eigen::Vector3d(-0.3, -0.1, 0.05), Eigen::Vector3d(0.2, 0.4, 0.07)};
  palm.approach = true;
  palm.axis_L = Eigen::Vector3d(-0.2, 0.9, 0.4).normalized();
  palm.cos_max_angle = std::cos(0.4);
  const std::vector<FingerTarget> targets{{0, Eigen::Vector3d(0.05, 0.02, -0.01)}};
  const Eigen::VectorXd q_ref = hand->MidRangeVariables() + 0.1 * Eigen::VectorXd::Ones(hand->num_variables());
  ObjectConstraint constraint{&object, 0.002, std::vector<bool>(hand->fingers().size(), true)};
  GraspProblemOptions options;
  options.q_ref = &q_ref;
  options.step = 0.3;
  options.orientation_bound = 0.7;
  options.object = &constraint;
  options.palm = &palm;
  const Eigen::Matrix3d R = testing::RandomRotation(rng);
  GraspProblem problem(*hand, R, targets, hand->MidRangeVariables(), options);
  const int active = hand->num_variables();  // the one finger moves every variable
  const int joints = hand->num_joints(), objects = problem.num_object_rows();
  ASSERT_GT(objects, 0);
  // x = [p (3) | v (3), u | q_a | σ_object | σ_approach | t]
  ASSERT_EQ(problem.num_x(), 7 + active + objects + 1 + 1);
  ASSERT_EQ(problem.num_equalities(), 3 + 1 + objects + 1);
  ASSERT_EQ(problem.num_g(), problem.num_equalities() + 2 * joints + 2 * active + objects + 1 + 6);
  std::vector<double> g_l(problem.num_g()), g_u(problem.num_g());
  problem.ConstraintBounds(g_l.data(), g_u.data(), 1e19);
  for (int r = 0; r < problem.num_g(); ++r) {
    EXPECT_EQ(g_l[r], r < problem.num_equalities() ? 0.0 : -1e19) << r;
    EXPECT_EQ(g_u[r], r < problem.num_equalities() ? 0.0 : 1.0) << r;
  }
  std::uniform_real_distribution<double> u(-0.3, 0.3);
  std::vector<double> x(problem.num_x()), g(problem.num_g());
  for (double& v : x) v = u(rng);
  problem.Constraints(x.data(), g.data());
  const double t = x.back();
  const int q0 = 7, sigma0 = q0 + active, sigma_a = sigma0 + objects;
  // The angle row, from v and u.
  const double most = std::sin(0.35);
  EXPECT_NEAR(g[3], (x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6]) / (most * most) - 1.0, 1e-12);
  int r = problem.num_equalities();
  // The dexterity rows: each pair sums to 2t.
  for (int d = 0; d < joints; ++d, r += 2) EXPECT_NEAR(g[r] + g[r + 1], 2.0 * t, 1e-12) << "dexterity " << d;
  for (int v = 0; v < active; ++v, r += 2) {
    EXPECT_NEAR(g[r], (x[q0 + v] - q_ref[v]) / 0.3, 1e-12) << "step " << v;
    EXPECT_NEAR(g[r + 1], -g[r], 1e-12);
  }
  for (int k = 0; k < objects; ++k, ++r) EXPECT_NEAR(g[r], 1.0 - x[sigma0 + k], 1e-12) << "object slack " << k;
  EXPECT_NEAR(g[r++], 1.0 - x[sigma_a], 1e-12) << "approach slack";
  for (int a = 0; a < 3; ++a, r += 2) {
    const double c = 0.5 * (palm.region->lower[a] + palm.region->upper[a]);
    const double h = 0.5 * (palm.region->upper[a] - palm.region->lower[a]);
    EXPECT_NEAR(g[r], (x[a] - c) / h, 1e-12) << "region " << a;
    EXPECT_NEAR(g[r + 1], -g[r], 1e-12);
  }
  EXPECT_EQ(r, problem.num_g());
  // The approach row: dᵀ R(v) b_L − cos α − σ_a, after the object rows.
  const Eigen::Matrix3d R_v = RotationFromParameter(R, Eigen::Vector3d(x[3], x[4], x[5]));
  EXPECT_NEAR(g[4 + objects], palm.direction.dot(R_v * palm.axis_L) - std::cos(0.4) - x[sigma_a], 1e-12);
}

// R(v) = R_ref · Q(v) is a rotation at angle 2·asin|v| from R_ref; RotationParameter inverts it;
// the packed start satisfies the angle row, with v scaled onto the bound when beyond it.
TEST(GraspProblem, RotationParameterIsAMinimalParametrisationAboutTheReference) {
  std::mt19937_64 rng(14);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  for (int i = 0; i < 50; ++i) {
    const Eigen::Matrix3d R_ref = testing::RandomRotation(rng);
    const Eigen::Vector3d v(u(rng), u(rng), u(rng));
    const Eigen::Matrix3d R = RotationFromParameter(R_ref, v);
    EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
    EXPECT_NEAR(Eigen::AngleAxisd(Eigen::Matrix3d(R_ref.transpose() * R)).angle(), 2.0 * std::asin(v.norm()), 1e-12);
    EXPECT_LT((RotationParameter(R_ref, R) - v).norm(), 1e-12);
  }
  const HandModelPtr hand = MakeBh3Hand();
  const std::vector<FingerTarget> targets = {{0, Eigen::Vector3d(0.1, 0, 0)}};
  const double bound = 0.4;
  GraspProblemOptions options;
  options.orientation_bound = bound;
  GraspProblem problem(*hand, Eigen::Matrix3d::Identity(), targets, hand->MidRangeVariables(), options);
  PalmPoint start;
  start.q = hand->MidRangeVariables();
  start.rotation = Eigen::Vector3d(1.0, 1.0, 0.0);  // beyond the bound
  std::vector<double> x(problem.num_x()), g(problem.num_g());
  problem.Pack(start, x.data());
  problem.Constraints(x.data(), g.data());
  EXPECT_NEAR(g[3], 0.0, 1e-12) << "angle row";
  // Brought strictly inside the bound, not onto it: there the slack u would be 0, where the angle
  // row's derivative in u (2u / sin²(b/2)) vanishes and a solve started there stays on the bound.
  EXPECT_GT(x[6], 0.1 * std::sin(0.5 * bound)) << "slack u";
  PalmPoint back;
  problem.Unpack(x.data(), back);
  const double angle = 2.0 * std::asin(back.rotation.norm());
  EXPECT_LT(angle, bound);
  EXPECT_GT(angle, 0.95 * bound);
  EXPECT_NEAR(back.rotation.x(), back.rotation.y(), 1e-15);
}

TEST(GraspProblem, SharedJointAcrossFingers) {
  // Two fingers hanging from one shared spread joint (a tree below the palm).
  HandModelSpec s;
  s.id = "shared";
  s.palm_link = "palm";
  Joint spread;
  spread.name = "spread";
  spread.lower = -0.5;
  spread.upper = 0.5;
  s.joints.push_back(spread);
  for (int f = 0; f < 2; ++f) {
    Joint a;
    a.name = "a" + std::to_string(f);
    a.parent = 0;
    a.X_AJ.translation() = Eigen::Vector3d(f == 0 ? -0.02 : 0.02, 0.01, 0);
    a.axis_J = Eigen::Vector3d::UnitX();
    a.lower = -1;
    a.upper = 1;
    Joint b = a;
    b.name = "b" + std::to_string(f);
    b.parent = static_cast<int>(s.joints.size());
    b.X_AJ.translation() = Eigen::Vector3d(0, 0.04, 0);
    s.joints.push_back(a);
    s.joints.push_back(b);
    Finger finger;
    finger.name = "f" + std::to_string(f);
    finger.chain = {static_cast<int>(s.joints.size()) - 1};
    finger.p_ET = Eigen::Vector3d(0, 0.03, 0);
    s.fingers.push_back(finger);
  }
  const HandModelPtr hand = HandModel::Create(s);
  EXPECT_EQ(hand->fingers()[0].chain, (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(hand->fingers()[1].chain, (std::vector<int>{0, 3, 4}));
  std::mt19937_64 rng(12);
  CheckProblem(*hand, rng);
}

}  // namespace
}  // namespace grasp
