#include "grasp/builtin_hands.h"

#include <cmath>

namespace grasp {

HandModelPtr MakeBh3Hand(const Bh3Geometry& g) {
  constexpr double kDeg = M_PI / 180.0;
  HandModelSpec spec;
  spec.id = "bh3";
  spec.palm_link = "palm";
  const std::pair<const char*, double> fingers[] = {
      {"thumb", g.thumb_azimuth_deg}, {"index", g.index_azimuth_deg}, {"middle", g.middle_azimuth_deg}};
  for (const auto& [name, azimuth_deg] : fingers) {
    const double a = azimuth_deg * kDeg;
    const Eigen::Vector3d u(std::cos(a), 0.0, std::sin(a));  // radial direction in L
    const Eigen::Vector3d y = Eigen::Vector3d::UnitY();      // straight finger direction
    Eigen::Matrix3d R_LK;  // finger root frame K: x radial, y along the finger, z flexion axis
    R_LK << u, y, u.cross(y);

    const std::string n(name);
    const int base = static_cast<int>(spec.joints.size());
    Joint lateral;
    lateral.name = n + "_lateral";
    lateral.parent = -1;
    lateral.X_AJ.linear() = R_LK;
    lateral.X_AJ.translation() = g.root_radius * u;
    lateral.axis_J = Eigen::Vector3d::UnitX();
    lateral.lower = -g.lateral_limit_deg * kDeg;
    lateral.upper = g.lateral_limit_deg * kDeg;
    spec.joints.push_back(lateral);

    Joint flex1;
    flex1.name = n + "_flex1";
    flex1.parent = base;
    flex1.axis_J = Eigen::Vector3d::UnitZ();
    flex1.lower = -g.flexion_limit_deg * kDeg;
    flex1.upper = g.flexion_limit_deg * kDeg;
    spec.joints.push_back(flex1);

    Joint flex2 = flex1;
    flex2.name = n + "_flex2";
    flex2.parent = base + 1;
    flex2.X_AJ.translation() = Eigen::Vector3d(0.0, g.proximal_length, 0.0);
    spec.joints.push_back(flex2);

    Finger f;
    f.name = n;
    f.chain = {base + 2};
    f.p_ET = Eigen::Vector3d(0.0, g.distal_length, 0.0);
    spec.fingers.push_back(f);
  }
  return HandModel::Create(std::move(spec));
}

}  // namespace grasp
