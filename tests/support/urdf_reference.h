#pragma once

// A reference for answers that shares nothing with the planner's own model: the hand is read from
// its URDF text (urdfdom's parse: links, joints, origins, axes, limits) and turned into KDL chains
// here, one per finger from the palm link to its tip link; fingertips come from KDL's forward
// kinematics, joint limits and dexterity (Li, Zhang and Guo's Def. 1 and 2) from the URDF's own
// <limit> elements. Nothing of grasp::core is used, so a fault in the core's URDF loader,
// kinematics or dexterity cannot hide in a check made with it.

#include <Eigen/Geometry>

#include <map>
#include <memory>
#include <string>
#include <vector>

namespace grasp::testing {

class UrdfReference {
 public:
  struct Finger {
    std::string name;
    std::string tip_link;
    Eigen::Vector3d tip_offset = Eigen::Vector3d::Zero();  // in tip_link's frame
  };
  /// Throws std::runtime_error when the URDF does not parse or a tip link is not below palm_link.
  UrdfReference(const std::string& urdf_xml, const std::string& palm_link, std::vector<Finger> fingers);
  ~UrdfReference();
  UrdfReference(UrdfReference&&) noexcept;
  UrdfReference& operator=(UrdfReference&&) noexcept;

  /// The movable joints on the fingers' chains, palm to tip, finger by finger, each once.
  [[nodiscard]] const std::vector<std::string>& joints() const { return joints_; }
  [[nodiscard]] int FindFinger(const std::string& name) const;
  /// The movable joints on finger `finger`'s chain, palm to tip (those Fingertip reads).
  [[nodiscard]] const std::vector<std::string>& FingerJoints(int finger) const;
  /// The URDF's <limit lower upper> of a movable joint (or what SetLimits made them).
  [[nodiscard]] std::pair<double, double> Limits(const std::string& joint) const;
  /// Replaces a joint's limits (a manifest's joint_limits). Throws std::out_of_range for a joint
  /// not in joints(), std::invalid_argument unless lower < upper.
  void SetLimits(const std::string& joint, double lower, double upper);

  /// Fingertip `finger` in world for the palm link at X_WP and joint values by name (every joint
  /// of that finger's chain must be given; throws std::out_of_range otherwise).
  [[nodiscard]] Eigen::Vector3d Fingertip(const Eigen::Isometry3d& X_WP, int finger,
                                          const std::map<std::string, double>& q) const;
  /// DXT = min over joints() of 1 − |θ − θ_mid| / Δθ_max, from the URDF's limits.
  [[nodiscard]] double Dexterity(const std::map<std::string, double>& q) const;
  /// The largest amount by which any joint of joints() lies outside its URDF limits (0 inside).
  [[nodiscard]] double LimitViolation(const std::map<std::string, double>& q) const;

  /// One <collision> element of a link on the hand, placed in world.
  struct Collision {
    std::string link;
    std::string kind;  ///< "sphere", "box", "cylinder" or "mesh"
    /// box: the edge lengths; sphere: (radius, 0, 0); cylinder: (radius, length, 0); mesh: 0.
    Eigen::Vector3d size = Eigen::Vector3d::Zero();
    Eigen::Isometry3d X_WB = Eigen::Isometry3d::Identity();  ///< its <origin> frame in world
    bool on_palm = false;  ///< its link hangs from the palm link through fixed joints only
  };
  /// Every <collision> of the links on the hand — the palm link and the links below it through
  /// fixed joints and the movable joints of joints() — link by link (by name), each link's in
  /// its URDF order, for the palm link at X_WP and joint values by name (KDL's segment poses).
  [[nodiscard]] std::vector<Collision> Collisions(const Eigen::Isometry3d& X_WP,
                                                  const std::map<std::string, double>& q) const;

 private:
  struct Chains;
  std::unique_ptr<Chains> chains_;
  std::vector<std::string> joints_;
  std::vector<Finger> fingers_;
  std::map<std::string, std::pair<double, double>> limits_;
};

}  // namespace grasp::testing

namespace grasp::testing {

/// The reference of a hand manifest (tests/data/hands/*.hand.json: its urdf_file, palm_link, the
/// fingers' tip_link and tip_offset and its joint_limits, read here from the JSON), found by the
/// manifest's "id".
/// Throws std::runtime_error when no manifest has that id.
[[nodiscard]] const UrdfReference& ManifestReference(const std::string& hands_dir, const std::string& id);

}  // namespace grasp::testing

namespace grasp::testing {

/// The built-in BH-3 ("bh3") written out as a URDF from its documented geometry (server/README,
/// Bh3Geometry's comment) by this file's own arithmetic: three fingers at azimuths 90°, 240° and
/// 300° on a 30 mm circle in the palm's x–z plane, each a lateral joint (±20°, about the finger's
/// radial x) then two flexion joints (±80°, about its z) with a 56 mm proximal and a 45 mm distal
/// link along its y; joints "<finger>_lateral", "<finger>_flex1", "<finger>_flex2".
[[nodiscard]] std::string Bh3Urdf();
/// Its reference (fingers thumb, index, middle; tips 45 mm along each distal link's y).
[[nodiscard]] const UrdfReference& Bh3Reference();
/// The same for "bh3-paper", the BH-3 the paper's printed numbers fix (the fitted roots, lengths
/// and lateral offsets that tests/core/paper_fit_test.cc derives): lateral joints about the
/// palm's z (±20°), flexion about the turned x (±120°).
[[nodiscard]] const UrdfReference& Bh3PaperReference();

}  // namespace grasp::testing
