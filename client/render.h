#pragma once

// Pictures of a planned grasp (graspctl render): the hand at a PlanGraspResponse's answer and at
// its start, the request's contacts and object (with the optimum's link capsules), in three
// orthographic views (front x–z, side y–z, top x–y) and one oblique view, as a self-contained SVG
// 1.1 document.
//
// Every drawn element carries a class (and the per-finger ones a data-finger attribute), so a
// picture can be checked by counting: inside each <g class="view" id="view-…"> group, per
// configuration c ("optimum" or "initial"): one "link c" polyline per finger (finger root, joint
// origins, fingertip), one "joint c" circle per chain joint, one "fingertip c" circle per finger,
// one "palm c" polygon and three "axis axis-x|y|z c" lines (the palm frame); once per view: a
// "contact" group per request contact and the object (per shape an "object sphere" circle, twelve
// "object box-edge" lines or an "object capsule" line). With an object, the optimum's links are
// also drawn as the capsules the planner keeps outside it: one "link-capsule" line per capsule
// (stroke width = its diameter at the drawing scale) and a "penetration" circle at the deepest
// point of each capsule that enters the object. data-px-per-m on a view is the drawing scale,
// common to the four views.

#include <Eigen/Geometry>
#include <optional>
#include <string>
#include <vector>

#include "grasp/hand_model.h"
#include "graspplan/v1/grasp_planner.pb.h"

namespace grasp::client {

namespace v1 = ::graspplan::v1;

/// One posture of the hand in world (m).
struct HandPosture {
  struct FingerPose {
    std::string name;
    std::vector<std::string> joint_names;  ///< chain order, palm first
    std::vector<Eigen::Vector3d> joints;   ///< joint origins, chain order
    Eigen::Vector3d tip = Eigen::Vector3d::Zero();
  };
  Eigen::Isometry3d X_WF = Eigen::Isometry3d::Identity();  ///< the palm frame F in world
  std::vector<FingerPose> fingers;                         ///< model order
};

/// Everything a picture shows.
struct RenderScene {
  std::string hand_id;
  std::string status;  ///< PlanStatus name
  double dexterity = 0.0;
  double initial_dexterity = 0.0;
  double orientation_change = 0.0;  ///< rad the palm turned from the human's (ORIENTATION_MODE_FREE)
  HandPosture optimum, initial;
  std::vector<std::pair<std::string, Eigen::Vector3d>> contacts;  ///< finger, position in world
  struct Sphere {
    Eigen::Vector3d center;
    double radius;
  };
  struct Box {
    Eigen::Isometry3d pose;
    Eigen::Vector3d size;
  };
  struct Capsule {
    Eigen::Vector3d a, b;
    double radius;
  };
  std::vector<Sphere> spheres;
  std::vector<Box> boxes;
  std::vector<Capsule> capsules;
  /// With an object: the optimum's link capsules (collision.h), and where each penetrates.
  struct LinkCapsule {
    std::string finger;
    int finger_index = 0;
    Eigen::Vector3d a, b;
    double radius = 0.0;
    double clearance = 0.0;  ///< of its checked part (m; +∞ when all of it is exempt)
    Eigen::Vector3d deepest = Eigen::Vector3d::Zero();  ///< its centre-line point nearest the object
  };
  std::vector<LinkCapsule> link_capsules;
  [[nodiscard]] bool has_object() const { return !spheres.empty() || !boxes.empty() || !capsules.empty(); }
  double axis_length = 0.02;  ///< drawn length of the palm frame axes (m)
};

/// The request's hand: a built-in id, an id of a manifest in `hands_dir` (when not empty) or the
/// inline description, resolved as graspd does, after graspd's checks of the request (the contacts'
/// fingers against the hand too). False with a message naming the field otherwise.
bool ResolveHand(const v1::PlanGraspRequest& request, const std::string& hands_dir, HandModelPtr* model,
                 std::string* error);

/// Without the request: the one hand (built-in or in `hands_dir`) whose joints are exactly the
/// response's. False with a message when none or several are.
bool FindHandOfResponse(const v1::PlanGraspResponse& response, const std::string& hands_dir, HandModelPtr* model,
                        std::string* error);

/// The scene of `response` for `request` on `model` (an empty request: no contacts, no object): forward kinematics of both postures, checked
/// against the response (every joint of the hand once, finite poses, fingertips where the response
/// says). False with a message naming the offending field otherwise.
bool BuildScene(const v1::PlanGraspRequest& request, const v1::PlanGraspResponse& response,
                const HandModel& model, RenderScene* scene, std::string* error);

/// Size of the SVG document in pixels.
struct SvgSize {
  int width = 0, height = 0;
};
[[nodiscard]] SvgSize PictureSize();

/// The picture as an SVG 1.1 document.
[[nodiscard]] std::string RenderSvg(const RenderScene& scene);

/// Converts an SVG file to PNG with the first of rsvg-convert (librsvg2-bin) or chromium (headless
/// screenshot) found on PATH. False with a message when neither is there or the conversion fails.
bool ConvertSvgToPng(const std::string& svg_file, const std::string& png_file, SvgSize size,
                     std::string* error);

}  // namespace grasp::client
