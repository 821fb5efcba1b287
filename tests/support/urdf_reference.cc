#include "urdf_reference.h"

#include <kdl/chain.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/frames.hpp>
#include <kdl/jntarray.hpp>
#include <urdf_parser/urdf_parser.h>

#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>
#include <sstream>
#include <stdexcept>

#include "graspplan/v1/grasp_planner.pb.h"

namespace grasp::testing {

struct UrdfReference::Chains {
  urdf::ModelInterfaceSharedPtr model;
  std::string palm_link;
  std::vector<KDL::Chain> chains;
  std::vector<std::vector<std::string>> joints;  // the movable joints of each chain, in order
};

namespace {

KDL::Frame FrameOf(const urdf::Pose& pose) {
  double x = 0, y = 0, z = 0, w = 1;
  pose.rotation.getQuaternion(x, y, z, w);
  return KDL::Frame(KDL::Rotation::Quaternion(x, y, z, w),
                    KDL::Vector(pose.position.x, pose.position.y, pose.position.z));
}

// One URDF joint as a KDL segment: the joint moves about (or along) its axis through its origin,
// both in the parent link's frame, and the segment ends in the child link's frame.
KDL::Segment SegmentOf(const urdf::Joint& j) {
  const KDL::Frame origin = FrameOf(j.parent_to_joint_origin_transform);
  const KDL::Vector axis = origin.M * KDL::Vector(j.axis.x, j.axis.y, j.axis.z);
  switch (j.type) {
    case urdf::Joint::REVOLUTE:
    case urdf::Joint::CONTINUOUS:
      return KDL::Segment(j.child_link_name, KDL::Joint(j.name, origin.p, axis, KDL::Joint::RotAxis), origin);
    case urdf::Joint::PRISMATIC:
      return KDL::Segment(j.child_link_name, KDL::Joint(j.name, origin.p, axis, KDL::Joint::TransAxis), origin);
    case urdf::Joint::FIXED:
      return KDL::Segment(j.child_link_name, KDL::Joint(j.name, KDL::Joint::None), origin);
    default:
      throw std::runtime_error("urdf reference: joint '" + j.name + "' is neither revolute, prismatic nor fixed");
  }
}

}  // namespace

UrdfReference::UrdfReference(const std::string& urdf_xml, const std::string& palm_link, std::vector<Finger> fingers)
    : chains_(std::make_unique<Chains>()), fingers_(std::move(fingers)) {
  const urdf::ModelInterfaceSharedPtr model = urdf::parseURDF(urdf_xml);
  if (!model) throw std::runtime_error("urdf reference: the URDF does not parse");
  if (!model->getLink(palm_link)) throw std::runtime_error("urdf reference: no link '" + palm_link + "'");
  chains_->model = model;
  chains_->palm_link = palm_link;
  std::set<std::string> seen;
  for (const Finger& f : fingers_) {
    std::vector<urdf::JointConstSharedPtr> up;  // tip to palm
    urdf::LinkConstSharedPtr link = model->getLink(f.tip_link);
    if (!link) throw std::runtime_error("urdf reference: no link '" + f.tip_link + "'");
    while (link->name != palm_link) {
      if (!link->parent_joint) throw std::runtime_error("urdf reference: '" + f.tip_link + "' is not below '" + palm_link + "'");
      up.push_back(link->parent_joint);
      link = model->getLink(link->parent_joint->parent_link_name);
    }
    KDL::Chain chain;
    std::vector<std::string> movable;
    for (auto it = up.rbegin(); it != up.rend(); ++it) {
      const urdf::Joint& j = **it;
      chain.addSegment(SegmentOf(j));
      if (j.type == urdf::Joint::FIXED) continue;
      movable.push_back(j.name);
      if (seen.insert(j.name).second) {
        joints_.push_back(j.name);
        if (j.type != urdf::Joint::CONTINUOUS) {
          if (!j.limits || !(j.limits->lower < j.limits->upper))
            throw std::runtime_error("urdf reference: joint '" + j.name + "' has no range");
          limits_[j.name] = {j.limits->lower, j.limits->upper};
        }
      }
    }
    chains_->chains.push_back(chain);
    chains_->joints.push_back(movable);
  }
}

UrdfReference::~UrdfReference() = default;
UrdfReference::UrdfReference(UrdfReference&&) noexcept = default;
UrdfReference& UrdfReference::operator=(UrdfReference&&) noexcept = default;

int UrdfReference::FindFinger(const std::string& name) const {
  for (size_t i = 0; i < fingers_.size(); ++i)
    if (fingers_[i].name == name) return static_cast<int>(i);
  return -1;
}

const std::vector<std::string>& UrdfReference::FingerJoints(int finger) const {
  return chains_->joints.at(static_cast<size_t>(finger));
}

std::pair<double, double> UrdfReference::Limits(const std::string& joint) const { return limits_.at(joint); }

void UrdfReference::SetLimits(const std::string& joint, double lower, double upper) {
  if (std::find(joints_.begin(), joints_.end(), joint) == joints_.end())
    throw std::out_of_range("urdf reference: no movable joint '" + joint + "'");
  if (!(lower < upper)) throw std::invalid_argument("urdf reference: limits of '" + joint + "' empty");
  limits_[joint] = {lower, upper};
}

Eigen::Vector3d UrdfReference::Fingertip(const Eigen::Isometry3d& X_WP, int finger,
                                         const std::map<std::string, double>& q) const {
  const KDL::Chain& chain = chains_->chains.at(static_cast<size_t>(finger));
  const std::vector<std::string>& names = chains_->joints.at(static_cast<size_t>(finger));
  KDL::JntArray values(static_cast<unsigned>(names.size()));
  for (size_t i = 0; i < names.size(); ++i) values(static_cast<unsigned>(i)) = q.at(names[i]);
  KDL::Frame tip;
  KDL::ChainFkSolverPos_recursive fk(chain);
  if (fk.JntToCart(values, tip) < 0) throw std::runtime_error("urdf reference: KDL's forward kinematics failed");
  const Eigen::Vector3d& o = fingers_[static_cast<size_t>(finger)].tip_offset;
  const KDL::Vector p = tip * KDL::Vector(o.x(), o.y(), o.z());
  return X_WP * Eigen::Vector3d(p.x(), p.y(), p.z());
}

double UrdfReference::Dexterity(const std::map<std::string, double>& q) const {
  double dxt = INFINITY;
  for (const auto& [name, range] : limits_) {
    const double mid = 0.5 * (range.first + range.second), half = 0.5 * (range.second - range.first);
    dxt = std::min(dxt, 1.0 - std::abs(q.at(name) - mid) / half);
  }
  return dxt;
}

double UrdfReference::LimitViolation(const std::map<std::string, double>& q) const {
  double worst = 0.0;
  for (const auto& [name, range] : limits_)
    worst = std::max({worst, range.first - q.at(name), q.at(name) - range.second});
  return worst;
}

std::vector<UrdfReference::Collision> UrdfReference::Collisions(
    const Eigen::Isometry3d& X_WP, const std::map<std::string, double>& q) const {
  // Each link's frame in world, down the tree from the palm link.
  std::map<std::string, KDL::Frame> frames;
  std::set<std::string> on_palm;
  const KDL::Frame palm(KDL::Rotation(X_WP(0, 0), X_WP(0, 1), X_WP(0, 2), X_WP(1, 0), X_WP(1, 1), X_WP(1, 2),
                                      X_WP(2, 0), X_WP(2, 1), X_WP(2, 2)),
                        KDL::Vector(X_WP(0, 3), X_WP(1, 3), X_WP(2, 3)));
  struct Open {
    urdf::LinkConstSharedPtr link;
    KDL::Frame frame;
    bool rigid;  // on the palm
  };
  std::vector<Open> open{{chains_->model->getLink(chains_->palm_link), palm, true}};
  while (!open.empty()) {
    const auto [link, frame, rigid] = open.back();
    open.pop_back();
    frames[link->name] = frame;
    if (rigid) on_palm.insert(link->name);
    for (const urdf::JointSharedPtr& j : link->child_joints) {
      double value = 0.0;
      if (j->type != urdf::Joint::FIXED) {
        if (std::find(joints_.begin(), joints_.end(), j->name) == joints_.end()) continue;  // no finger's
        value = q.at(j->name);
      }
      open.push_back({chains_->model->getLink(j->child_link_name), frame * SegmentOf(*j).pose(value),
                      rigid && j->type == urdf::Joint::FIXED});
    }
  }
  std::vector<Collision> out;
  for (const auto& [name, frame] : frames) {
    for (const urdf::CollisionSharedPtr& c : chains_->model->getLink(name)->collision_array) {
      Collision r;
      r.link = name;
      r.on_palm = on_palm.count(name) > 0;
      const KDL::Frame X = frame * FrameOf(c->origin);
      for (int a = 0; a < 3; ++a) {
        r.X_WB.translation()[a] = X.p[a];
        for (int b = 0; b < 3; ++b) r.X_WB.linear()(a, b) = X.M(a, b);
      }
      if (const auto sphere = std::dynamic_pointer_cast<urdf::Sphere>(c->geometry)) {
        r.kind = "sphere";
        r.size.x() = sphere->radius;
      } else if (const auto box = std::dynamic_pointer_cast<urdf::Box>(c->geometry)) {
        r.kind = "box";
        r.size << box->dim.x, box->dim.y, box->dim.z;
      } else if (const auto cylinder = std::dynamic_pointer_cast<urdf::Cylinder>(c->geometry)) {
        r.kind = "cylinder";
        r.size << cylinder->radius, cylinder->length, 0.0;
      } else {
        r.kind = "mesh";
      }
      out.push_back(r);
    }
  }
  return out;
}

namespace {

std::string ReadAll(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("urdf reference: cannot read " + path.string());
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace

const UrdfReference& ManifestReference(const std::string& hands_dir, const std::string& id) {
  static std::mutex mutex;
  static std::map<std::string, std::unique_ptr<UrdfReference>> made;
  const std::lock_guard<std::mutex> lock(mutex);
  const std::string key = hands_dir + "\n" + id;
  if (const auto found = made.find(key); found != made.end()) return *found->second;
  for (const auto& entry : std::filesystem::directory_iterator(hands_dir)) {
    const std::string name = entry.path().filename().string();
    if (name.size() < 10 || name.substr(name.size() - 10) != ".hand.json") continue;
    graspplan::v1::HandDescription d;
    google::protobuf::util::JsonParseOptions options;
    options.ignore_unknown_fields = true;  // urdf_file is the manifest's, not the message's
    if (!google::protobuf::util::JsonStringToMessage(ReadAll(entry.path()), &d, options).ok())
      throw std::runtime_error("urdf reference: " + entry.path().string() + " does not parse");
    if (d.id() != id) continue;
    // urdf_file, relative to the manifest: read from the JSON text itself (not a message field).
    const std::string text = ReadAll(entry.path());
    const std::size_t at = text.find("\"urdf_file\"");
    const std::size_t open = text.find('"', text.find(':', at) + 1), close = text.find('"', open + 1);
    if (at == std::string::npos || open == std::string::npos || close == std::string::npos)
      throw std::runtime_error("urdf reference: " + entry.path().string() + " has no urdf_file");
    const std::filesystem::path urdf = entry.path().parent_path() / text.substr(open + 1, close - open - 1);
    std::vector<UrdfReference::Finger> fingers;
    for (const auto& f : d.fingers())
      fingers.push_back({f.name(), f.tip_link(), Eigen::Vector3d(f.tip_offset().x(), f.tip_offset().y(), f.tip_offset().z())});
    auto reference = std::make_unique<UrdfReference>(ReadAll(urdf), d.palm_link(), std::move(fingers));
    for (const auto& l : d.joint_limits()) reference->SetLimits(l.joint(), l.lower(), l.upper());
    return *made.emplace(key, std::move(reference)).first->second;
  }
  throw std::runtime_error("urdf reference: no manifest in " + hands_dir + " has id '" + id + "'");
}

std::string Bh3Urdf() {
  // Finger root frame K at azimuth a: x radial u = (cos a, 0, sin a), y = the palm's y (along the
  // straight finger), z = u × y = (−sin a, 0, cos a). Its rotation [u y z] is a turn about y by
  // −a: rpy (0, −a, 0).
  const double kDeg = M_PI / 180.0;
  std::ostringstream u;
  u.precision(17);
  u << "<robot name=\"bh3_reference\">\n  <link name=\"palm\"/>\n";
  const std::pair<const char*, double> fingers[] = {{"thumb", 90.0}, {"index", 240.0}, {"middle", 300.0}};
  for (const auto& [f, azimuth] : fingers) {
    const double a = azimuth * kDeg, lateral = 20.0 * kDeg, flexion = 80.0 * kDeg;
    const std::string name(f);
    for (const char* link : {"_root", "_proximal", "_distal"}) u << "  <link name=\"" << name << link << "\"/>\n";
    u << "  <joint name=\"" << name << "_lateral\" type=\"revolute\"><parent link=\"palm\"/><child link=\"" << name
      << "_root\"/><origin xyz=\"" << 0.030 * std::cos(a) << " 0 " << 0.030 * std::sin(a) << "\" rpy=\"0 " << -a
      << " 0\"/><axis xyz=\"1 0 0\"/><limit lower=\"" << -lateral << "\" upper=\"" << lateral
      << "\" effort=\"1\" velocity=\"1\"/></joint>\n";
    u << "  <joint name=\"" << name << "_flex1\" type=\"revolute\"><parent link=\"" << name << "_root\"/><child link=\""
      << name << "_proximal\"/><axis xyz=\"0 0 1\"/><limit lower=\"" << -flexion << "\" upper=\"" << flexion
      << "\" effort=\"1\" velocity=\"1\"/></joint>\n";
    u << "  <joint name=\"" << name << "_flex2\" type=\"revolute\"><parent link=\"" << name
      << "_proximal\"/><child link=\"" << name << "_distal\"/><origin xyz=\"0 0.056 0\"/><axis xyz=\"0 0 1\"/><limit lower=\""
      << -flexion << "\" upper=\"" << flexion << "\" effort=\"1\" velocity=\"1\"/></joint>\n";
  }
  u << "</robot>\n";
  return u.str();
}

const UrdfReference& Bh3Reference() {
  static const UrdfReference* reference = new UrdfReference(
      Bh3Urdf(), "palm",
      {{"thumb", "thumb_distal", {0.0, 0.045, 0.0}},
       {"index", "index_distal", {0.0, 0.045, 0.0}},
       {"middle", "middle_distal", {0.0, 0.045, 0.0}}});
  return *reference;
}

const UrdfReference& Bh3PaperReference() {
  static const UrdfReference* reference = [] {
    const double kDeg = M_PI / 180.0;
    struct F {
      const char* name;
      double x, z, proximal, distal, offset_deg;
    };
    const F fingers[] = {{"thumb", 0.0, 0.05762066, 0.0749006533, 0.0865531029, 0.0},
                         {"index", -0.0400005504, -0.02881033, 0.0749982845, 0.0861118177, 1.79698148},
                         {"middle", 0.0400005504, -0.02881033, 0.0749982845, 0.0861118177, -1.79698148}};
    std::ostringstream u;
    u.precision(17);
    u << "<robot name=\"bh3_paper_reference\">\n  <link name=\"palm\"/>\n";
    std::vector<UrdfReference::Finger> tips;
    for (const F& f : fingers) {
      const std::string n(f.name);
      const double lateral = 20.0 * kDeg, flexion = 120.0 * kDeg;
      for (const char* link : {"_root", "_proximal", "_distal"}) u << "  <link name=\"" << n << link << "\"/>\n";
      u << "  <joint name=\"" << n << "_lateral\" type=\"revolute\"><parent link=\"palm\"/><child link=\"" << n
        << "_root\"/><origin xyz=\"" << f.x << " 0 " << f.z << "\" rpy=\"0 0 " << f.offset_deg * kDeg
        << "\"/><axis xyz=\"0 0 1\"/><limit lower=\"" << -lateral << "\" upper=\"" << lateral
        << "\" effort=\"1\" velocity=\"1\"/></joint>\n";
      u << "  <joint name=\"" << n << "_flex1\" type=\"revolute\"><parent link=\"" << n << "_root\"/><child link=\"" << n
        << "_proximal\"/><axis xyz=\"1 0 0\"/><limit lower=\"" << -flexion << "\" upper=\"" << flexion
        << "\" effort=\"1\" velocity=\"1\"/></joint>\n";
      u << "  <joint name=\"" << n << "_flex2\" type=\"revolute\"><parent link=\"" << n << "_proximal\"/><child link=\""
        << n << "_distal\"/><origin xyz=\"0 " << f.proximal << " 0\"/><axis xyz=\"1 0 0\"/><limit lower=\"" << -flexion
        << "\" upper=\"" << flexion << "\" effort=\"1\" velocity=\"1\"/></joint>\n";
      tips.push_back({n, n + "_distal", {0.0, f.distal, 0.0}});
    }
    u << "</robot>\n";
    return new UrdfReference(u.str(), "palm", std::move(tips));
  }();
  return *reference;
}

}  // namespace grasp::testing
