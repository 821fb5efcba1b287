// The BH-3 geometry of Li, Zhang and Guo's experiment, recovered from the numbers the paper prints
// (its experiment section): the palm at O_R⁰ = (47.5, −28, −16.04) mm with rotation
// R = [[1,0,0],[0,0,−1],[0,1,0]], the start angles there, the optimum angles at an unprinted
// palm position O_R*, and three contacts evenly spaced on the great circle z = 40 mm of a sphere of
// radius 40 mm (thumb at −90°, index at 150°, middle at 30° about +z).
//
// Assumptions (the paper gives none of the link lengths):
// - each finger is a lateral joint about the palm's z followed by two flexion joints about the
//   (laterally turned) palm x, the lateral and first flexion axes meeting at the finger root, the
//   finger straight along the palm's y at zero flexion, up to a zero offset δ of its lateral joint;
// - the finger roots lie in the palm plane y = 0 and the palm frame's origin is their centroid (the
//   paper's palm frame);
// - index and middle are mirror images across the plane x = 0 of the palm (their printed lateral
//   angles are ∓7.26° and ∓3.79°), the thumb lies in it (its lateral angle is 0 at both postures),
//   so the sphere's centre lies in it too and the palm does not move along x between the postures.
// Unknowns (10): the sphere centre's y, the index root's x and z (the thumb root's z is −2× the
// index's), the index and thumb link lengths (2 each), δ, and O_R*'s y and z. Equations (10): the
// thumb tip's y and z and the index tip's x, y and z on their contacts at both postures (the middle
// finger's follow by the mirror, the thumb's x by the plane).

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <array>
#include <cmath>
#include <iostream>
#include <iomanip>
#include <random>

#include "grasp/builtin_hands.h"
#include "grasp/dexterity.h"
#include "grasp/inverse_kinematics.h"
#include "grasp/kinematics.h"
#include "grasp/planner.h"

namespace grasp {
namespace {

constexpr double kDeg = M_PI / 180.0;
constexpr double kRadius = 0.040;
const Eigen::Vector3d kStartPalm(0.0475, -0.028, -0.01604);

struct Posture {
  std::array<double, 3> thumb, index;  ///< lateral, flexion 1, flexion 2 (degrees, as printed)
};
const Posture kPrintedStart{{0.0, -18.15, -81.92}, {-7.26, -112.62, 104.01}};
const Posture kPrintedOptimum{{0.0, -17.46, 0.0}, {-3.79, -24.15, 29.93}};

// The fingertip in the palm frame: root (x, 0, z), links a and b, lateral offset δ (rad).
Eigen::Vector3d Fingertip(double x, double z, double a, double b, double delta, const std::array<double, 3>& deg) {
  const double lateral = deg[0] * kDeg + delta, f1 = deg[1] * kDeg, f12 = (deg[1] + deg[2]) * kDeg;
  const double along = a * std::cos(f1) + b * std::cos(f12);  // in the finger's plane: along y
  const double across = a * std::sin(f1) + b * std::sin(f12);  // and along the palm's z
  return {x - along * std::sin(lateral), along * std::cos(lateral), z + across};
}

// World from palm: p_W = O + R·p_L with R's columns x_L = (1,0,0), y_L = (0,0,1), z_L = (0,−1,0).
Eigen::Vector3d ToWorld(const Eigen::Vector3d& O, const Eigen::Vector3d& p_L) {
  return O + Eigen::Vector3d(p_L.x(), -p_L.z(), p_L.y());
}

using Params = Eigen::Matrix<double, 10, 1>;  // yc, x_i, z_i, a, b, a_t, b_t, δ, O*_y, O*_z

Eigen::Matrix<double, 10, 1> Residual(const Params& p) {
  const double yc = p[0], xi = p[1], zi = p[2], a = p[3], b = p[4], at = p[5], bt = p[6], delta = p[7];
  const Eigen::Vector3d centre(kStartPalm.x(), yc, 0.040);
  const Eigen::Vector3d thumb_contact = centre + kRadius * Eigen::Vector3d(0.0, -1.0, 0.0);
  const Eigen::Vector3d index_contact =
      centre + kRadius * Eigen::Vector3d(std::cos(150.0 * kDeg), std::sin(150.0 * kDeg), 0.0);
  const Eigen::Vector3d optimum_palm(kStartPalm.x(), p[8], p[9]);
  Eigen::Matrix<double, 10, 1> r;
  int k = 0;
  for (const auto& [O, posture] : {std::pair{kStartPalm, kPrintedStart}, std::pair{optimum_palm, kPrintedOptimum}}) {
    const Eigen::Vector3d thumb = ToWorld(O, Fingertip(0.0, -2.0 * zi, at, bt, 0.0, posture.thumb)) - thumb_contact;
    const Eigen::Vector3d index = ToWorld(O, Fingertip(xi, zi, a, b, delta, posture.index)) - index_contact;
    r.segment<2>(k) = thumb.tail<2>();
    r.segment<3>(k + 2) = index;
    k += 5;
  }
  return r;
}

Eigen::Matrix<double, 10, 10> NumericJacobian(const Params& p) {
  Eigen::Matrix<double, 10, 10> J;
  for (int j = 0; j < 10; ++j) {
    const double h = 1e-7 * std::max(1.0, std::abs(p[j]));
    Params plus = p, minus = p;
    plus[j] += h;
    minus[j] -= h;
    J.col(j) = (Residual(plus) - Residual(minus)) / (2.0 * h);
  }
  return J;
}

// Levenberg–Marquardt from p; returns the final residual norm.
double Fit(Params& p) {
  double lambda = 1e-3;
  Eigen::Matrix<double, 10, 1> r = Residual(p);
  for (int it = 0; it < 500 && r.norm() > 1e-15; ++it) {
    const Eigen::Matrix<double, 10, 10> J = NumericJacobian(p);
    const Eigen::Matrix<double, 10, 10> A = J.transpose() * J;
    const Eigen::Matrix<double, 10, 1> g = J.transpose() * r;
    bool improved = false;
    while (lambda < 1e12 && !improved) {
      Eigen::Matrix<double, 10, 10> M = A;
      M.diagonal() += lambda * (A.diagonal().array() + 1e-12).matrix();
      const Params trial = p - M.ldlt().solve(g);
      const Eigen::Matrix<double, 10, 1> r_trial = Residual(trial);
      if (r_trial.norm() < r.norm()) {
        p = trial;
        r = r_trial;
        lambda = std::max(lambda / 3.0, 1e-12);
        improved = true;
      } else {
        lambda *= 4.0;
      }
    }
    if (!improved) break;
  }
  return r.norm();
}

TEST(PaperGeometry, PrintedAnglesFixOneExactGeometry) {
  // From 40 seeded starts over a box of plausible hands: every fit that ends on the contacts with
  // positive links is the same geometry, the system is square and well-conditioned there.
  std::mt19937_64 rng(2003);
  const auto uniform = [&](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); };
  std::vector<Params> exact;
  for (int s = 0; s < 40; ++s) {
    Params p;
    p << uniform(-0.05, 0.1), uniform(-0.06, 0.06), uniform(-0.05, 0.05), uniform(0.03, 0.1), uniform(0.03, 0.1),
        uniform(0.03, 0.1), uniform(0.03, 0.1), uniform(-0.2, 0.2), uniform(-0.1, 0.1), uniform(-0.15, 0.0);
    if (Fit(p) < 1e-12 && (p.segment<4>(3).array() > 0.0).all()) exact.push_back(p);
  }
  ASSERT_GE(exact.size(), 5u) << "the fit should end on the contacts from many starts";
  for (const Params& p : exact) EXPECT_LT((p - exact.front()).cwiseAbs().maxCoeff(), 1e-9) << p.transpose();
  const Params& p = exact.front();
  const Eigen::JacobiSVD<Eigen::Matrix<double, 10, 10>> svd(NumericJacobian(p));
  const double condition = svd.singularValues()(0) / svd.singularValues()(9);
  std::cout << std::setprecision(9) << "paper BH-3 geometry (mm): sphere centre (47.5, " << 1e3 * p[0] << ", 40); index root ("
            << 1e3 * p[1] << ", 0, " << 1e3 * p[2] << "), middle root (" << -1e3 * p[1] << ", 0, " << 1e3 * p[2]
            << "), thumb root (0, 0, " << -2e3 * p[2] << "); links index/middle " << 1e3 * p[3] << " + "
            << 1e3 * p[4] << ", thumb " << 1e3 * p[5] << " + " << 1e3 * p[6] << "; lateral zero offset "
            << p[7] / kDeg << " deg; optimum palm (47.5, " << 1e3 * p[8] << ", " << 1e3 * p[9]
            << "); Jacobian condition number " << condition << " (" << exact.size() << "/40 starts)\n";
  EXPECT_LT(condition, 1e4);
  // What the fit finds, to the printed digits' precision: round numbers for the index and middle
  // fingers (roots 80 mm apart, a 75 mm proximal link).
  EXPECT_NEAR(std::abs(p[1]), 0.040, 5e-5);
  EXPECT_NEAR(p[3], 0.075, 5e-5);

  // Both printed DXTs follow from the printed angles with a flexion half-range of 120° about
  // straight (and a lateral half-range of at least 15.2°), neither with ±80°.
  const auto dxt = [](double deg, double half_range) { return 1.0 - std::abs(deg) / half_range; };
  EXPECT_NEAR(dxt(-112.62, 120.0), 0.06142, 1e-3);
  EXPECT_NEAR(dxt(29.93, 120.0), 0.75062, 1e-4);
  EXPECT_LT(dxt(-112.62, 80.0), 0.0);
  EXPECT_GE(dxt(-3.79, 15.2), 0.75062 - 1e-4);
}

// A start in the box of plausible hands (every start of the seeded test above ends on one geometry).
Params PlausibleStart() {
  Params p;
  p << 0.06, -0.04, -0.03, 0.07, 0.08, 0.07, 0.08, 0.0, 0.03, -0.1;
  return p;
}

// The contact at `deg` about +z on the sphere's great circle z = 40 mm.
Eigen::Vector3d ContactAt(const Eigen::Vector3d& centre, double deg) {
  return centre + kRadius * Eigen::Vector3d(std::cos(deg * kDeg), std::sin(deg * kDeg), 0.0);
}

TEST(PaperGeometry, BuiltInHandIsTheFittedGeometry) {
  // The built-in "bh3-paper" carries the fitted numbers: roots, links and lateral offsets agree with
  // a fit from a plausible start to well below the printed digits' precision.
  Params p = PlausibleStart();
  ASSERT_LT(Fit(p), 1e-12);
  const HandModelPtr hand = MakeBh3PaperHand();
  ASSERT_EQ(hand->id(), "bh3-paper");
  const auto root = [&](const char* finger) {
    return hand->joints()[hand->FindJoint(std::string(finger) + "_lateral")].X_AJ.translation();
  };
  const auto proximal = [&](const char* finger) {
    return hand->joints()[hand->FindJoint(std::string(finger) + "_flex2")].X_AJ.translation().norm();
  };
  const auto distal = [&](const char* finger) { return hand->fingers()[hand->FindFinger(finger)].p_ET.norm(); };
  const auto offset = [&](const char* finger) {
    const Eigen::Matrix3d R = hand->joints()[hand->FindJoint(std::string(finger) + "_lateral")].X_AJ.linear();
    return std::atan2(R(1, 0), R(0, 0));
  };
  constexpr double kLength = 1e-7, kAngle = 1e-6 * kDeg;
  EXPECT_LT((root("index") - Eigen::Vector3d(p[1], 0.0, p[2])).norm(), kLength);
  EXPECT_LT((root("middle") - Eigen::Vector3d(-p[1], 0.0, p[2])).norm(), kLength);
  EXPECT_LT((root("thumb") - Eigen::Vector3d(0.0, 0.0, -2.0 * p[2])).norm(), kLength);
  for (const char* f : {"index", "middle"}) {
    EXPECT_NEAR(proximal(f), p[3], kLength) << f;
    EXPECT_NEAR(distal(f), p[4], kLength) << f;
  }
  EXPECT_NEAR(proximal("thumb"), p[5], kLength);
  EXPECT_NEAR(distal("thumb"), p[6], kLength);
  EXPECT_NEAR(offset("index"), p[7], kAngle);
  EXPECT_NEAR(offset("middle"), -p[7], kAngle);
  EXPECT_NEAR(offset("thumb"), 0.0, kAngle);
  for (const Joint& j : hand->joints()) {
    const bool lateral = j.name.find("_lateral") != std::string::npos;
    EXPECT_NEAR(j.half_range(), (lateral ? 20.0 : 120.0) * kDeg, 1e-12) << j.name;
    EXPECT_NEAR(j.mid(), 0.0, 1e-12) << j.name;
  }
}

// The built-in hand at the two printed postures, with the world frame of the paper's request: every
// fingertip on its contact (so the hand's axes and signs are the fit's), the printed DXTs, and the
// printed optimum not a maximum: within 0.1 mm of its palm there are palm positions, every fingertip
// still on its contact, with a higher DXT.
TEST(PaperGeometry, PrintedOptimumIsNotAMaximumOfTheFittedHand) {
  Params p = PlausibleStart();
  ASSERT_LT(Fit(p), 1e-12);
  const HandModelPtr hand = MakeBh3PaperHand();
  const Eigen::Vector3d centre(kStartPalm.x(), p[0], 0.040);
  std::vector<FingerTarget> targets;
  for (const auto& [finger, deg] : {std::pair{"thumb", -90.0}, std::pair{"index", 150.0}, std::pair{"middle", 30.0}})
    targets.push_back({hand->FindFinger(finger), ContactAt(centre, deg)});
  const auto theta_of = [&](const Posture& posture) {
    Eigen::VectorXd theta(9);
    const std::array<double, 3>& t = posture.thumb;
    const std::array<double, 3>& i = posture.index;
    theta << t[0], t[1], t[2], i[0], i[1], i[2], -i[0], i[1], i[2];
    return Eigen::VectorXd(theta * kDeg);
  };
  Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();
  X_WL.linear() << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  X_WL.translation() = kStartPalm;
  const Eigen::VectorXd start = theta_of(kPrintedStart), optimum = theta_of(kPrintedOptimum);
  for (const FingerTarget& t : targets)
    EXPECT_LT((X_WL * FingertipPosition(*hand, t.finger, start) - t.p_WC).norm(), 1e-7) << t.finger;
  EXPECT_NEAR(HandDexterity(*hand, start), 0.06142, 1e-3);
  X_WL.translation() = Eigen::Vector3d(kStartPalm.x(), p[8], p[9]);
  for (const FingerTarget& t : targets)
    EXPECT_LT((X_WL * FingertipPosition(*hand, t.finger, optimum) - t.p_WC).norm(), 1e-7) << t.finger;
  const double printed = HandDexterity(*hand, optimum);
  EXPECT_NEAR(printed, 0.75062, 1e-4);
  EXPECT_NEAR(optimum[2], 0.0, 1e-12);  // the thumb straight: its fingertip at full reach

  // Palm positions 0.1 mm away in 200 seeded directions, the fingers solved onto their contacts from
  // the printed optimum: count those on every contact and the best DXT among them.
  std::mt19937_64 rng(75062);
  std::normal_distribution<double> normal;
  int on_contacts = 0;
  double best = -1.0;
  for (int k = 0; k < 200; ++k) {
    Eigen::Vector3d d;
    for (int c = 0; c < 3; ++c) d[c] = normal(rng);
    Eigen::Isometry3d X = X_WL;
    X.translation() += 1e-4 * d.normalized();
    const IkResult ik = SolveFingerIk(*hand, X, targets, optimum);  // θ = q: no couplings
    if (!ik.reached) continue;
    ++on_contacts;
    best = std::max(best, HandDexterity(*hand, hand->JointPositions(ik.q)));
  }
  std::cout << "printed optimum: DXT " << printed << "; " << on_contacts
            << "/200 palm positions 0.1 mm away keep every contact, the best DXT among them " << best << "\n";
  EXPECT_GT(on_contacts, 0);
  EXPECT_GT(best, printed + 1e-5);
}

// The rest posture seeds only the contacting fingers' IK: a finger without a contact is at
// mid-range (its most dexterous posture) at the start and in the answer, as on every other hand.
TEST(PaperGeometry, FingerWithoutContactIsAtMidRangeNotAtRest) {
  Params p = PlausibleStart();
  ASSERT_LT(Fit(p), 1e-12);
  const HandModelPtr hand = MakeBh3PaperHand();
  const Eigen::Vector3d centre(kStartPalm.x(), p[0], 0.040);
  PlanRequest request;
  request.contacts = {{"thumb", ContactAt(centre, -90.0), {}}, {"index", ContactAt(centre, 150.0), {}}};
  request.human->X_WH.linear() << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  request.human->X_WH.translation() = Eigen::Vector3d(0.0475, -0.0128448, -0.0067);
  request.options.scale = 1.2;
  const PlanResult r = PlanGrasp(*hand, request);
  EXPECT_EQ(r.status, PlanStatus::kOptimal) << r.message;
  for (const char* joint : {"middle_lateral", "middle_flex1", "middle_flex2"}) {
    EXPECT_EQ(r.theta_initial[hand->FindJoint(joint)], 0.0) << joint;
    EXPECT_EQ(r.theta[hand->FindJoint(joint)], 0.0) << joint;
  }
  // The contacting fingers' start IK began at rest: the index on the printed start's branch
  // (distal flexion positive, towards the thumb), the thumb on its own (negative).
  EXPECT_GT(r.theta_initial[hand->FindJoint("index_flex2")], 0.0);
  EXPECT_LT(r.theta_initial[hand->FindJoint("thumb_flex2")], 0.0);
}

}  // namespace
}  // namespace grasp
