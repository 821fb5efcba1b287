#include "test_util.h"

#include <fstream>
#include <sstream>
#include <stdexcept>

#include "grasp/dexterity.h"
#include "grasp/kinematics.h"

namespace grasp::testing {

std::string SharedPath(const std::string& relative) { return std::string(GRASP_SHARED_DIR) + "/" + relative; }

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot read " + path + " (is the shared folder beside the repository?)");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

PlanRequest PaperScenario() {
  PlanRequest r;
  const Eigen::Vector3d centre(0.0, 0.0, 0.040);
  const double radius = 0.040;
  const std::pair<const char*, double> contacts[] = {{"thumb", -90.0}, {"middle", 30.0}, {"index", 150.0}};
  for (const auto& [finger, deg] : contacts) {
    const double a = deg * M_PI / 180.0;
    r.contacts.push_back({finger, centre + radius * Eigen::Vector3d(std::cos(a), std::sin(a), 0.0), {}});
  }
  Eigen::Matrix3d R;
  R << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  const double k = 1.2;
  const Eigen::Vector3d start(0.0475, -0.028, -0.01604);
  r.human.X_WH.linear() = R;
  r.human.X_WH.translation() = (start - centre) / k + centre;  // eq. (6) solved for r_H
  r.human.finger_length = 0.072;                               // L_H (bh3's assumption)
  r.human.reach = 0.85 * 0.072;                                // k_θ = 0.85
  r.options.scale = k;
  return r;
}

Eigen::Matrix3d RandomRotation(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized().toRotationMatrix();
}

Eigen::VectorXd RandomVariables(const HandModel& model, std::mt19937_64& rng) {
  Eigen::VectorXd lo, hi;
  model.VariableBounds(lo, hi);
  Eigen::VectorXd q(model.num_variables());
  for (int v = 0; v < q.size(); ++v) q[v] = std::uniform_real_distribution<double>(lo[v], hi[v])(rng);
  return q;
}

RandomCase MakeRandomCase(const HandModel& model, std::mt19937_64& rng, double perturbation) {
  RandomCase c;
  c.q = RandomVariables(model, rng);
  c.X_WL = Eigen::Isometry3d::Identity();
  c.X_WL.linear() = RandomRotation(rng);
  std::uniform_real_distribution<double> box(-0.3, 0.3);
  c.X_WL.translation() << box(rng), box(rng), box(rng);
  const Eigen::VectorXd theta = model.JointPositions(c.q);
  c.dexterity = HandDexterity(model, theta);
  for (int f = 0; f < static_cast<int>(model.fingers().size()); ++f)
    c.request.contacts.push_back({model.fingers()[f].name, c.X_WL * FingertipPosition(model, f, theta), {}});
  std::normal_distribution<double> n(0.0, perturbation);
  const Eigen::Isometry3d X_WF = c.X_WL * model.X_LF();
  c.request.human.X_WH = X_WF;
  c.request.human.X_WH.translation() += Eigen::Vector3d(n(rng), n(rng), n(rng));
  c.request.options.scale = 1.0;  // r_R⁰ = r_H
  return c;
}

}  // namespace grasp::testing
