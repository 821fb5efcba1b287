#include "test_util.h"

#include <stdlib.h>  // mkdtemp

#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "grasp/dexterity.h"
#include "grasp/kinematics.h"
#include "grasp/landmarks.h"

namespace grasp::testing {

std::string SharedPath(const std::string& relative) { return std::string(GRASP_SHARED_DIR) + "/" + relative; }

namespace {

// The whole file into *text; false when it cannot be opened.
bool Slurp(const std::string& path, std::string* text) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  std::ostringstream s;
  s << in.rdbuf();
  *text = s.str();
  return true;
}

}  // namespace

std::string ReadFileIfPresent(const std::string& path) {
  std::string text;
  return Slurp(path, &text) ? text : std::string();
}

std::string ReadFile(const std::string& path) {
  std::string text;
  if (!Slurp(path, &text)) throw std::runtime_error("cannot read " + path);
  return text;
}

void WriteFile(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  if (!out.flush()) throw std::runtime_error("cannot write " + path);
}

std::string MakeTempDir() {
  const char* tmp = std::getenv("TMPDIR");
  std::string pattern = std::string(tmp != nullptr && *tmp != '\0' ? tmp : "/tmp") + "/graspplan-test-XXXXXX";
  if (mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp failed under " + pattern);
  return pattern;
}

// The file is a JSON array [frame][21][x, y, z]: its numbers, in order, are all it holds.
std::vector<std::vector<Eigen::Vector3d>> MediaPipeFrames() {
  const std::string s = ReadFile(SharedPath("data/mediapipe/asl_hand_3d.full.json"));
  std::vector<double> numbers;
  for (const char* p = s.c_str(); *p != '\0';) {
    if (*p == '-' || (*p >= '0' && *p <= '9')) {
      char* end = nullptr;
      numbers.push_back(std::strtod(p, &end));
      p = end;
    } else {
      ++p;
    }
  }
  std::vector<std::vector<Eigen::Vector3d>> frames;
  for (size_t i = 0; i + 3 * kNumLandmarks <= numbers.size(); i += 3 * kNumLandmarks) {
    std::vector<Eigen::Vector3d> f;
    for (int k = 0; k < kNumLandmarks; ++k)
      f.emplace_back(numbers[i + 3 * k], numbers[i + 3 * k + 1], numbers[i + 3 * k + 2]);
    frames.push_back(f);
  }
  return frames;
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
  r.human->X_WH.linear() = R;
  r.human->X_WH.translation() = (start - centre) / k + centre;  // eq. (6) solved for r_H
  r.human->finger_length = 0.072;                               // L_H (bh3's assumption)
  r.human->reach = 0.85 * 0.072;                                // k_θ = 0.85
  r.options.scale = k;
  return r;
}

CaseWithAlternatives FirstCaseWithAlternatives(const HandModel& model, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  CaseWithAlternatives c;
  for (int i = 0; i < 40 && c.result.alternatives.empty(); ++i) {
    c.request = MakeRandomCase(model, rng).request;
    c.request.options.orientation = Orientation::kFree;
    c.request.options.max_orientation_change = 0.3;
    c.request.options.max_grasps = 5;
    c.result = PlanGrasp(model, c.request);
  }
  return c;
}

std::string PlanError(const HandModel& model, const PlanRequest& request) {
  try {
    (void)PlanGrasp(model, request);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "accepted";
}

Eigen::Matrix3d RandomRotation(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  // Drawn one by one, last component first: the order GCC gives the four arguments of one call,
  // which C++ leaves open (Clang goes first to last); so the cases are the same from every compiler.
  const double z = n(rng), y = n(rng), x = n(rng), w = n(rng);
  Eigen::Quaterniond q(w, x, y, z);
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
  c.request.human->X_WH = X_WF;
  const double dz = n(rng), dy = n(rng), dx = n(rng);  // in this order (see RandomRotation)
  c.request.human->X_WH.translation() += Eigen::Vector3d(dx, dy, dz);
  c.request.options.scale = 1.0;  // r_R⁰ = r_H
  return c;
}

HandDescription GeneratedHand(const GeneratedHandSpec& spec) {
  // Every number is drawn in a fixed order (never two draws in one argument list, whose order of
  // evaluation C++ leaves open): the same hand from every compiler.
  std::mt19937_64 rng(spec.seed);
  const auto uniform = [&](double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); };
  const auto vec = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    Eigen::Vector3d v;
    for (int k = 0; k < 3; ++k) v[k] = uniform(a[k], b[k]);
    return v;
  };
  const Eigen::Vector3d twist(0.1, 0.1, 0.1);  // small rpy twists of every joint, ±
  HandDescription d;
  d.id = "generated-" + std::to_string(spec.seed);
  d.palm_link = "palm";
  std::ostringstream u;
  u.precision(17);
  u << "<robot name='" << d.id << "'>\n<link name='palm'/>\n";
  struct Revolute {
    std::string name, parent, child;
    Eigen::Vector3d xyz, rpy;
    const char* axis;
    double lower, upper;
    std::string mimic;
    double multiplier = 1.0, offset = 0.0;
  };
  const auto write = [&](const Revolute& j) {
    u << "<link name='" << j.child << "'/>\n<joint name='" << j.name << "' type='revolute'><parent link='"
      << j.parent << "'/><child link='" << j.child << "'/><origin xyz='" << j.xyz.x() << " " << j.xyz.y() << " "
      << j.xyz.z() << "' rpy='" << j.rpy.x() << " " << j.rpy.y() << " " << j.rpy.z() << "'/><axis xyz='"
      << j.axis << "'/><limit lower='" << j.lower << "' upper='" << j.upper << "' effort='1' velocity='1'/>";
    if (!j.mimic.empty())
      u << "<mimic joint='" << j.mimic << "' multiplier='" << j.multiplier << "' offset='" << j.offset << "'/>";
    u << "</joint>\n";
  };
  for (int f = 0; f < spec.fingers; ++f) {
    const std::string n = "f" + std::to_string(f);
    // Fingers along palm +z, roots across x; the thumb's lower and turned across the palm.
    Revolute root;
    root.name = n + "_j0";
    root.parent = "palm";
    root.child = n + "_l0";
    if (f == 0) {
      root.xyz = vec({0.02, 0.01, 0.0}, {0.04, 0.03, 0.03});
      root.rpy = vec({-0.3, 0.6, -0.3}, {0.3, 1.2, 0.3});
    } else {
      const double x = -0.03 + 0.022 * (f - 1);
      root.xyz = vec({x - 0.004, -0.005, 0.07}, {x + 0.004, 0.005, 0.10});
      root.rpy = vec(-twist, twist);
    }
    root.axis = "0 1 0";  // abduction
    root.lower = uniform(-0.6, -0.2);
    root.upper = uniform(0.2, 0.6);
    write(root);
    std::string parent = root.child;
    const int flexion = spec.joints_per_finger - 1;
    Eigen::Vector3d at = vec({-0.003, -0.003, 0.0}, {0.003, 0.003, 0.01});  // the first flexion axis's offset
    for (int k = 1; k <= flexion; ++k) {
      Revolute j;
      j.name = n + "_j" + std::to_string(k);
      j.parent = parent;
      j.child = n + "_l" + std::to_string(k);
      j.xyz = at;
      j.rpy = vec(-twist, twist);
      j.axis = "1 0 0";  // flexion
      j.lower = uniform(-0.35, 0.0);
      j.upper = uniform(1.2, 1.7);
      j.multiplier = uniform(0.6, 1.0);
      j.offset = uniform(-0.1, 0.1);
      if (spec.coupled && flexion >= 3 && k == flexion) j.mimic = n + "_j" + std::to_string(k - 1);
      write(j);
      at = vec({-0.002, -0.002, 0.02}, {0.002, 0.002, 0.06});  // the next link: 20–60 mm
      parent = j.child;
    }
    u << "<link name='" << n << "_tip'/>\n<joint name='" << n << "_tip_joint' type='fixed'><parent link='"
      << parent << "'/><child link='" << n << "_tip'/><origin xyz='" << at.x() << " " << at.y() << " " << at.z()
      << "'/></joint>\n";
    d.fingers.push_back({n, n + "_tip", Eigen::Vector3d::Zero()});
  }
  u << "</robot>\n";
  d.urdf = u.str();
  return d;
}

HandModelPtr CartesianHand(double a) {
  HandModelSpec s;
  s.id = "cartesian";
  s.palm_link = "palm";
  for (int f = 0; f < 2; ++f) {
    for (int axis = 0; axis < 3; ++axis) {
      Joint j;
      j.name = std::string(f == 0 ? "l" : "r") + "xyz"[axis];
      j.type = JointType::kPrismatic;
      j.parent = axis == 0 ? -1 : static_cast<int>(s.joints.size()) - 1;
      if (axis == 0) j.X_AJ.translation() = Eigen::Vector3d(f == 0 ? -a : a, 0, 0);
      j.axis_J = Eigen::Vector3d::Unit(axis);
      j.lower = -0.05;
      j.upper = 0.05;
      s.joints.push_back(j);
    }
    Finger finger;
    finger.name = f == 0 ? "left" : "right";
    finger.chain = {static_cast<int>(s.joints.size()) - 1};
    s.fingers.push_back(finger);
  }
  return HandModel::Create(s);
}

}  // namespace grasp::testing
