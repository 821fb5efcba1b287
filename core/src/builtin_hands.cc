#include "grasp/builtin_hands.h"

#include <cmath>
#include <optional>

namespace grasp {
namespace {

constexpr double kDeg = M_PI / 180.0;

// One finger of a BH-3: a lateral joint at the root, then two flexion joints about one axis, a
// proximal link between them and a distal link to the fingertip, both along the root frame's y.
struct ThreeJointFinger {
  std::string name;
  Eigen::Isometry3d X_LK = Eigen::Isometry3d::Identity();  ///< the root frame in the palm link
  Eigen::Vector3d lateral_axis, flexion_axis;               ///< in the root frame
  double lateral_limit = 0.0, flexion_limit = 0.0;          ///< ± (rad)
  double proximal = 0.0, distal = 0.0;                      ///< m
  std::optional<double> distal_rest;                        ///< rad; mid-range when not given
};

void AddFinger(const ThreeJointFinger& f, HandModelSpec& spec) {
  const int base = static_cast<int>(spec.joints.size());
  Joint lateral;
  lateral.name = f.name + "_lateral";
  lateral.parent = -1;
  lateral.X_AJ = f.X_LK;
  lateral.axis_J = f.lateral_axis;
  lateral.lower = -f.lateral_limit;
  lateral.upper = f.lateral_limit;
  spec.joints.push_back(lateral);

  Joint flex1;
  flex1.name = f.name + "_flex1";
  flex1.parent = base;
  flex1.axis_J = f.flexion_axis;
  flex1.lower = -f.flexion_limit;
  flex1.upper = f.flexion_limit;
  spec.joints.push_back(flex1);

  Joint flex2 = flex1;
  flex2.name = f.name + "_flex2";
  flex2.parent = base + 1;
  flex2.X_AJ.translation() = Eigen::Vector3d(0.0, f.proximal, 0.0);
  flex2.rest = f.distal_rest;
  spec.joints.push_back(flex2);

  Finger finger;
  finger.name = f.name;
  finger.chain = {base + 2};
  finger.p_ET = Eigen::Vector3d(0.0, f.distal, 0.0);
  spec.fingers.push_back(finger);
}

}  // namespace

HandModelPtr MakeBh3Hand(const Bh3Geometry& g) {
  HandModelSpec spec;
  spec.id = "bh3";
  spec.palm_link = "palm";
  const std::pair<const char*, double> fingers[] = {
      {"thumb", g.thumb_azimuth_deg}, {"index", g.index_azimuth_deg}, {"middle", g.middle_azimuth_deg}};
  for (const auto& [name, azimuth_deg] : fingers) {
    const double a = azimuth_deg * kDeg;
    const Eigen::Vector3d u(std::cos(a), 0.0, std::sin(a));  // radial direction in L
    const Eigen::Vector3d y = Eigen::Vector3d::UnitY();      // straight finger direction
    ThreeJointFinger f;
    f.name = name;
    f.X_LK.linear() << u, y, u.cross(y);  // finger root frame K: x radial, y along the finger, z flexion axis
    f.X_LK.translation() = g.root_radius * u;
    f.lateral_axis = Eigen::Vector3d::UnitX();
    f.flexion_axis = Eigen::Vector3d::UnitZ();
    f.lateral_limit = g.lateral_limit_deg * kDeg;
    f.flexion_limit = g.flexion_limit_deg * kDeg;
    f.proximal = g.proximal_length;
    f.distal = g.distal_length;
    AddFinger(f, spec);
  }
  return HandModel::Create(std::move(spec));
}

HandModelPtr MakeBh3PaperHand() {
  // The fitted geometry (tests/core/paper_fit_test.cc repeats the fit and checks these numbers).
  constexpr double kIndexRootX = -0.0400005504, kIndexRootZ = -0.02881033;  // m
  constexpr double kProximal = 0.0749982845, kDistal = 0.0861118177;        // index and middle, m
  constexpr double kThumbProximal = 0.0749006533, kThumbDistal = 0.0865531029;
  constexpr double kLateralOffsetDeg = 1.79698148;  // index; the middle's is its mirror image
  struct PaperFinger {
    const char* name;
    Eigen::Vector3d root;  // palm frame, m
    double proximal, distal, lateral_offset_deg;
  };
  const PaperFinger fingers[] = {
      {"thumb", {0.0, 0.0, -2.0 * kIndexRootZ}, kThumbProximal, kThumbDistal, 0.0},
      {"index", {kIndexRootX, 0.0, kIndexRootZ}, kProximal, kDistal, kLateralOffsetDeg},
      {"middle", {-kIndexRootX, 0.0, kIndexRootZ}, kProximal, kDistal, -kLateralOffsetDeg}};
  HandModelSpec spec;
  spec.id = "bh3-paper";
  spec.palm_link = "palm";
  for (const PaperFinger& pf : fingers) {
    ThreeJointFinger f;
    f.name = pf.name;
    // The lateral joint turns about the palm's z, from a zero turned by the fitted offset; the
    // flexion axes are the turned palm x (positive flexion takes the finger's +y towards +z).
    f.X_LK.linear() = Eigen::AngleAxisd(pf.lateral_offset_deg * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    f.X_LK.translation() = pf.root;
    f.lateral_axis = Eigen::Vector3d::UnitZ();
    f.flexion_axis = Eigen::Vector3d::UnitX();
    f.lateral_limit = 20.0 * kDeg;
    f.flexion_limit = 120.0 * kDeg;
    f.proximal = pf.proximal;
    f.distal = pf.distal;
    // At rest the distal joint is bent 30° towards the palm's x axis, the line between the thumb
    // and the fingers (a closing hand): the start IK then lands on the elbow branch the paper's
    // start angles are on (from straight it would put the index on its other one).
    f.distal_rest = (pf.root.z() > 0.0 ? -30.0 : 30.0) * kDeg;
    AddFinger(f, spec);
  }
  return HandModel::Create(std::move(spec));
}

}  // namespace grasp
