#include "grasp/urdf_loader.h"

#include <console_bridge/console.h>
#include <urdf_parser/urdf_parser.h>

#include <algorithm>
#include <cmath>
#include <mutex>
#include <unordered_map>

#include "check.h"

namespace grasp {
namespace {

// urdfdom reports parse errors through console_bridge. This handler keeps the errors of the
// calling thread instead of printing them, so that they end up in the exception message.
class CapturingOutputHandler final : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_ERROR) {
      std::string& buffer = Buffer();
      if (!buffer.empty()) buffer += "; ";
      buffer += text;
    }
  }
  static std::string& Buffer() {
    thread_local std::string buffer;
    return buffer;
  }
};

urdf::ModelInterfaceSharedPtr ParseUrdf(const std::string& xml) {
  static CapturingOutputHandler handler;
  static std::once_flag once;
  std::call_once(once, [] { console_bridge::useOutputHandler(&handler); });
  CapturingOutputHandler::Buffer().clear();
  urdf::ModelInterfaceSharedPtr model;
  try {
    model = urdf::parseURDF(xml);
  } catch (const std::exception& e) {
    GRASP_CHECK_ARG(false, "urdf: malformed: " << e.what());
  }
  GRASP_CHECK_ARG(model != nullptr, "urdf: malformed: " << (CapturingOutputHandler::Buffer().empty()
                                                                ? std::string("the parser rejected it")
                                                                : CapturingOutputHandler::Buffer()));
  return model;
}

Eigen::Isometry3d ToIsometry(const urdf::Pose& pose) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  const Eigen::Quaterniond q(pose.rotation.w, pose.rotation.x, pose.rotation.y, pose.rotation.z);
  X.linear() = q.norm() > 0.0 ? q.normalized().toRotationMatrix() : Eigen::Matrix3d::Constant(NAN);
  X.translation() << pose.position.x, pose.position.y, pose.position.z;
  return X;
}

const char* JointTypeName(int type) {
  switch (type) {
    case urdf::Joint::REVOLUTE:
      return "revolute";
    case urdf::Joint::CONTINUOUS:
      return "continuous";
    case urdf::Joint::PRISMATIC:
      return "prismatic";
    case urdf::Joint::FLOATING:
      return "floating";
    case urdf::Joint::PLANAR:
      return "planar";
    case urdf::Joint::FIXED:
      return "fixed";
    default:
      return "unknown";
  }
}

}  // namespace

HandModelPtr LoadHand(const HandDescription& d) {
  GRASP_CHECK_ARG(!d.id.empty(), "id: expected a hand id, got an empty one");
  GRASP_CHECK_ARG(!d.urdf.empty(), "urdf: expected URDF XML text, got an empty string");
  GRASP_CHECK_ARG(!d.fingers.empty(), "fingers: expected at least one finger, got none");
  const urdf::ModelInterfaceSharedPtr urdf = ParseUrdf(d.urdf);
  GRASP_CHECK_ARG(urdf->getLink(d.palm_link) != nullptr,
                  "palm_link: no link '" << d.palm_link << "' in robot '" << urdf->getName() << "'");

  HandModelSpec spec;
  spec.id = d.id;
  spec.palm_link = d.palm_link;
  spec.X_LF = d.palm_frame;
  std::unordered_map<std::string, int> joint_index;
  std::vector<std::pair<std::string, urdf::JointMimicSharedPtr>> mimics;

  for (size_t fi = 0; fi < d.fingers.size(); ++fi) {
    const FingerDescription& fd = d.fingers[fi];
    const std::string where = "fingers[" + std::to_string(fi) + "] ('" + fd.name + "')";
    GRASP_CHECK_ARG(urdf->getLink(fd.tip_link) != nullptr,
                    where << ".tip_link: no link '" << fd.tip_link << "' in the URDF");
    // Walk from the tip up to the palm link.
    std::vector<urdf::JointSharedPtr> path;
    for (urdf::LinkConstSharedPtr link = urdf->getLink(fd.tip_link); link->name != d.palm_link;
         link = link->getParent()) {
      GRASP_CHECK_ARG(
          link->parent_joint != nullptr && link->getParent() != nullptr,
          where << ".tip_link: link '" << fd.tip_link << "' is not below palm link '" << d.palm_link << "'");
      path.push_back(link->parent_joint);
    }
    std::reverse(path.begin(), path.end());

    int parent = -1;
    Eigen::Isometry3d X_fixed = Eigen::Isometry3d::Identity();  // since the last movable joint
    for (const urdf::JointSharedPtr& uj : path) {
      const Eigen::Isometry3d X = ToIsometry(uj->parent_to_joint_origin_transform);
      GRASP_CHECK_ARG(X.matrix().allFinite(), "joint '" << uj->name << "': origin is not a finite pose");
      if (uj->type == urdf::Joint::FIXED) {
        X_fixed = X_fixed * X;
        continue;
      }
      GRASP_CHECK_ARG(
          uj->type == urdf::Joint::REVOLUTE || uj->type == urdf::Joint::PRISMATIC,
          "joint '" << uj->name << "' on " << where << ": expected a revolute or prismatic joint, got "
                    << JointTypeName(uj->type)
                    << (uj->type == urdf::Joint::CONTINUOUS ? " (no limits, so no dexterity)" : ""));
      GRASP_CHECK_ARG(uj->limits != nullptr,
                      "joint '" << uj->name << "': expected <limit lower upper>, got none");
      const auto found = joint_index.find(uj->name);
      if (found != joint_index.end()) {  // a joint shared with an earlier finger
        parent = found->second;
        X_fixed = Eigen::Isometry3d::Identity();
        continue;
      }
      Joint j;
      j.name = uj->name;
      j.type = uj->type == urdf::Joint::REVOLUTE ? JointType::kRevolute : JointType::kPrismatic;
      j.parent = parent;
      j.X_AJ = X_fixed * X;
      j.axis_J << uj->axis.x, uj->axis.y, uj->axis.z;
      j.lower = uj->limits->lower;
      j.upper = uj->limits->upper;
      parent = static_cast<int>(spec.joints.size());
      joint_index.emplace(j.name, parent);
      spec.joints.push_back(j);
      if (uj->mimic != nullptr) mimics.emplace_back(uj->name, uj->mimic);
      X_fixed = Eigen::Isometry3d::Identity();
    }
    GRASP_CHECK_ARG(parent >= 0, where << ": no revolute or prismatic joint between palm link '"
                                       << d.palm_link << "' and tip link '" << fd.tip_link << "'");
    GRASP_CHECK_ARG(fd.tip_offset.allFinite(), where << ".tip_offset: not finite");
    Finger f;
    f.name = fd.name;
    f.chain = {parent};
    f.p_ET = X_fixed * fd.tip_offset;
    spec.fingers.push_back(f);
  }

  for (size_t i = 0; i < d.joint_limits.size(); ++i) {
    const JointLimitOverride& o = d.joint_limits[i];
    const auto it = joint_index.find(o.joint);
    GRASP_CHECK_ARG(it != joint_index.end(), "joint_limits[" << i << "].joint: '" << o.joint
                                                             << "' is not a movable joint of any finger");
    GRASP_CHECK_ARG(std::isfinite(o.lower) && std::isfinite(o.upper) && o.lower < o.upper,
                    "joint_limits[" << i << "]: expected finite lower < upper, got [" << o.lower << ", "
                                    << o.upper << "]");
    spec.joints[it->second].lower = o.lower;
    spec.joints[it->second].upper = o.upper;
  }

  for (size_t i = 0; i < d.couplings.size(); ++i) {
    GRASP_CHECK_ARG(joint_index.count(d.couplings[i].joint) > 0,
                    "couplings[" << i << "].joint: '" << d.couplings[i].joint
                                 << "' is not a movable joint of any finger");
    GRASP_CHECK_ARG(joint_index.count(d.couplings[i].source_joint) > 0,
                    "couplings[" << i << "].source_joint: '" << d.couplings[i].source_joint
                                 << "' is not a movable joint of any finger");
    spec.couplings.push_back(d.couplings[i]);
  }
  for (const auto& [name, mimic] : mimics) {
    const bool overridden = std::any_of(d.couplings.begin(), d.couplings.end(),
                                        [&](const JointCoupling& c) { return c.joint == name; });
    if (overridden) continue;
    GRASP_CHECK_ARG(joint_index.count(mimic->joint_name) > 0,
                    "joint '" << name << "': <mimic joint='" << mimic->joint_name
                              << "'> names no movable joint of any finger");
    spec.couplings.push_back({name, mimic->joint_name, mimic->multiplier, mimic->offset});
  }
  return HandModel::Create(std::move(spec));
}

}  // namespace grasp
