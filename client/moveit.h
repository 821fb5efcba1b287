#pragma once

// graspctl plan --format moveit: a PlanGraspResponse as a ROS 2 YAML list of moveit_msgs/msg/Grasp,
// the message MoveIt's grasp planning (moveit_msgs/srv/GraspPlanning, the pick pipeline) takes, so
// a ROS 2 node can load graspd's grasps without a bridge. One Grasp per usable answer: the response
// itself when OPTIMAL or FEASIBLE, then every alternative (OPTIMAL), in the response's order (best
// DXT first). Field by field:
//
//   id                      "<hand id>/<k>": k = 0 the response, 1.. its alternatives
//   grasp_posture           trajectory_msgs/JointTrajectory, one point: the grasp's independent
//                           joints (coupled ones — ListHands' source_joint — follow their source in
//                           the hand's own controller and are left out), URDF names, in the hand's
//                           joint order; time_from_start = posture_time
//   pre_grasp_posture       the same joints at the grasp's pre-grasp (the fingers opened
//                           pre_grasp_distance back from their contacts); no point when the answer
//                           has no pre-grasp (options.pre_grasp_distance 0)
//   grasp_pose              geometry_msgs/PoseStamped: the palm link's pose, header.frame_id = frame_id
//                           (the frame the request's coordinates are in)
//   grasp_quality           DXT
//   pre_grasp_approach      moveit_msgs/GripperTranslation: direction = −approach_direction (the
//                           palm moves towards the object) in frame_id, desired_distance = the
//                           pre-grasp distance, min_distance = half of it
//   post_grasp_retreat      direction = +approach_direction in frame_id, the same distances
//   post_place_retreat      the same withdrawal in the palm link's own frame (where the object is
//                           placed is not known here), the same distances
//   max_contact_force       0 (none: graspd plans positions, not forces)
//   allowed_touch_objects   as given
//
// Numbers are written so that they read back as the same doubles (17 significant digits) and as
// floats in YAML 1.1 too (always with a decimal point: PyYAML reads 1e-05 as a string).

#include <string>
#include <vector>

#include "graspplan/v1/grasp_planner.pb.h"

namespace grasp::client {

struct MoveItOptions {
  std::string frame_id = "world";
  double posture_time = 1.0;  ///< s, each posture's time_from_start
  std::vector<std::string> allowed_touch_objects;
};

/// The grasps of `response` (planned for `request` on `hand`, as ListHands describes it) as a ROS 2
/// YAML document; "[]" when there is none. False with a message when the response does not fit the
/// hand (a joint it lacks, or one missing).
bool MoveItGraspsYaml(const ::graspplan::v1::PlanGraspRequest& request,
                      const ::graspplan::v1::PlanGraspResponse& response, const ::graspplan::v1::HandInfo& hand,
                      const MoveItOptions& options, std::string* yaml, std::string* error);

}  // namespace grasp::client
