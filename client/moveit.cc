#include "moveit.h"

#include "conversions.h"

#include <cmath>
#include <cstdio>
#include <map>
#include <sstream>

namespace grasp::client {
namespace {

namespace v1 = ::graspplan::v1;

// PlanGrasp's pre-grasp distance when the request leaves it unset (PlanOptions).
constexpr double kDefaultPreGraspDistance = 0.02;

// A double that YAML reads back as the same double, and as a float (a decimal point always).
std::string Number(double v) {
  char buffer[40];
  std::snprintf(buffer, sizeof buffer, "%.17g", v);
  std::string s = buffer;
  const size_t e = s.find_first_of("eE");
  if (s.find('.') == std::string::npos) s.insert(e == std::string::npos ? s.size() : e, ".0");
  return s;
}

// A double-quoted YAML scalar.
std::string Quoted(const std::string& text) {
  std::string out = "\"";
  for (const char c : text) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char buffer[8];
      std::snprintf(buffer, sizeof buffer, "\\x%02x", static_cast<unsigned char>(c));
      out += buffer;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

std::string Header(const std::string& frame_id) {
  return "{stamp: {sec: 0, nanosec: 0}, frame_id: " + Quoted(frame_id) + "}";
}

std::string Vector(double x, double y, double z) {
  return "{x: " + Number(x) + ", y: " + Number(y) + ", z: " + Number(z) + "}";
}

struct Grasp {
  const v1::Pose* pose;
  double quality;
  const google::protobuf::RepeatedPtrField<v1::JointState>* joints;
  const v1::PreGrasp* pre_grasp;  // null: none
};

class Writer {
 public:
  Writer(const v1::HandInfo& hand, const MoveItOptions& options, double distance)
      : hand_(hand), options_(options), distance_(distance) {
    for (const v1::JointInfo& j : hand.joints())
      if (j.source_joint().empty()) independent_.push_back(j.name());
  }

  bool Add(int k, const Grasp& g, std::string* error) {
    std::vector<double> grasp, pre;
    if (!Positions(*g.joints, "joints", &grasp, error)) return false;
    if (g.pre_grasp != nullptr && !Positions(g.pre_grasp->joints(), "pre_grasp.joints", &pre, error)) return false;
    const v1::Vector3 zero;
    const v1::Vector3& w = g.pre_grasp != nullptr ? g.pre_grasp->approach_direction() : zero;
    const double d = g.pre_grasp != nullptr ? distance_ : 0.0;
    // The withdrawal in the palm link frame: Rᵀ w, R the palm's orientation (graspd's own reading
    // of the pose: the quaternion normalised, identity when unset).
    const Eigen::Vector3d w_L = wire::FromProto(*g.pose).linear().transpose() * wire::FromProto(w);
    const v1::Quaternion& q = g.pose->orientation();

    out_ << "- id: " << Quoted(hand_.id() + "/" + std::to_string(k)) << "\n";
    Posture("pre_grasp_posture", pre, g.pre_grasp != nullptr);
    Posture("grasp_posture", grasp, true);
    const v1::Vector3& p = g.pose->position();
    out_ << "  grasp_pose:\n    header: " << Header(options_.frame_id) << "\n    pose:\n      position: "
         << Vector(p.x(), p.y(), p.z()) << "\n      orientation: {x: " << Number(q.x()) << ", y: " << Number(q.y())
         << ", z: " << Number(q.z()) << ", w: " << Number(q.w()) << "}\n";
    out_ << "  grasp_quality: " << Number(g.quality) << "\n";
    Translation("pre_grasp_approach", options_.frame_id, -w.x(), -w.y(), -w.z(), d);
    Translation("post_grasp_retreat", options_.frame_id, w.x(), w.y(), w.z(), d);
    Translation("post_place_retreat", hand_.palm_link(), w_L[0], w_L[1], w_L[2], d);
    out_ << "  max_contact_force: 0.0\n  allowed_touch_objects: [";
    for (size_t i = 0; i < options_.allowed_touch_objects.size(); ++i)
      out_ << (i > 0 ? ", " : "") << Quoted(options_.allowed_touch_objects[i]);
    out_ << "]\n";
    ++count_;
    return true;
  }

  [[nodiscard]] std::string Text() const { return count_ == 0 ? "[]\n" : out_.str(); }

 private:
  // The independent joints' positions from `joints` (every joint of the hand exactly once).
  bool Positions(const google::protobuf::RepeatedPtrField<v1::JointState>& joints, const std::string& where,
                 std::vector<double>* out, std::string* error) const {
    std::map<std::string, double> by_name;
    for (const v1::JointState& j : joints) by_name[j.name()] = j.position();
    for (const v1::JointInfo& j : hand_.joints()) {
      if (!by_name.count(j.name())) {
        *error = where + ": no joint '" + j.name() + "' of hand '" + hand_.id() + "'";
        return false;
      }
    }
    if (by_name.size() != static_cast<size_t>(hand_.joints_size()) ||
        joints.size() != hand_.joints_size()) {
      *error = where + ": " + std::to_string(joints.size()) + " joints where hand '" + hand_.id() + "' has " +
               std::to_string(hand_.joints_size());
      return false;
    }
    for (const std::string& name : independent_) out->push_back(by_name[name]);
    return true;
  }

  void Posture(const char* field, const std::vector<double>& positions, bool with_point) {
    out_ << "  " << field << ":\n    header: " << Header(options_.frame_id) << "\n    joint_names: [";
    for (size_t i = 0; i < independent_.size(); ++i) out_ << (i > 0 ? ", " : "") << Quoted(independent_[i]);
    out_ << "]\n";
    if (!with_point) {
      out_ << "    points: []\n";
      return;
    }
    const double t = options_.posture_time;
    const long long sec = static_cast<long long>(std::floor(t));
    const long long nanosec = static_cast<long long>(std::llround((t - static_cast<double>(sec)) * 1e9));
    out_ << "    points:\n      - positions: [";
    for (size_t i = 0; i < positions.size(); ++i) out_ << (i > 0 ? ", " : "") << Number(positions[i]);
    out_ << "]\n        velocities: []\n        accelerations: []\n        effort: []\n"
         << "        time_from_start: {sec: " << sec << ", nanosec: " << nanosec << "}\n";
  }

  void Translation(const char* field, const std::string& frame, double x, double y, double z, double d) {
    out_ << "  " << field << ":\n    direction:\n      header: " << Header(frame) << "\n      vector: "
         << Vector(x, y, z) << "\n    desired_distance: " << Number(d) << "\n    min_distance: " << Number(0.5 * d)
         << "\n";
  }

  const v1::HandInfo& hand_;
  const MoveItOptions& options_;
  const double distance_;
  std::vector<std::string> independent_;
  std::ostringstream out_;
  int count_ = 0;
};

}  // namespace

bool MoveItGraspsYaml(const v1::PlanGraspRequest& request, const v1::PlanGraspResponse& response,
                      const v1::HandInfo& hand, const MoveItOptions& options, std::string* yaml,
                      std::string* error) {
  const double distance = request.options().has_pre_grasp_distance() ? request.options().pre_grasp_distance()
                                                                     : kDefaultPreGraspDistance;
  Writer writer(hand, options, distance);
  if (response.status() == v1::PLAN_STATUS_OPTIMAL || response.status() == v1::PLAN_STATUS_FEASIBLE) {
    const Grasp g{&response.palm_pose(), response.dexterity(), &response.joints(),
                  response.has_pre_grasp() ? &response.pre_grasp() : nullptr};
    if (!writer.Add(0, g, error)) return false;
    for (int i = 0; i < response.alternatives_size(); ++i) {
      const v1::GraspAlternative& a = response.alternatives(i);
      const Grasp alt{&a.palm_pose(), a.dexterity(), &a.joints(), a.has_pre_grasp() ? &a.pre_grasp() : nullptr};
      if (!writer.Add(i + 1, alt, error)) {
        *error = "alternatives[" + std::to_string(i) + "]." + *error;
        return false;
      }
    }
  }
  *yaml = writer.Text();
  return true;
}

}  // namespace grasp::client
