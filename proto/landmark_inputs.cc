#include "landmark_inputs.h"

#include <map>

#include "conversions.h"
#include "grasp/landmarks.h"

namespace grasp::wire {
std::optional<HumanFinger> HumanFingerFromProto(int finger) {
  switch (finger) {
    case v1::HUMAN_FINGER_THUMB: return HumanFinger::kThumb;
    case v1::HUMAN_FINGER_INDEX: return HumanFinger::kIndex;
    case v1::HUMAN_FINGER_MIDDLE: return HumanFinger::kMiddle;
    case v1::HUMAN_FINGER_RING: return HumanFinger::kRing;
    case v1::HUMAN_FINGER_PINKY: return HumanFinger::kPinky;
    default: return std::nullopt;  // HUMAN_FINGER_UNSPECIFIED or a value this build does not know
  }
}

void ApplyLandmarks(const HandModel& model, v1::PlanGraspRequest& request) {
  v1::HumanHand& human = *request.mutable_human();
  if (human.landmarks().empty()) return;

  // Robot finger → human finger, in the hand's finger order.
  std::map<int, HumanFinger> mapping;
  if (human.finger_map().empty()) {
    for (size_t f = 0; f < model.fingers().size(); ++f) {
      std::string name = model.fingers()[f].name;
      if (name == "first") name = "index";  // the Shadow hand's name for it
      if (const auto h = HumanFingerFromName(name)) mapping[static_cast<int>(f)] = *h;
    }
    if (mapping.empty())
      throw FieldError("human.finger_map", "hand '" + model.id() +
                                               "' has no finger named like a human finger (thumb, index, middle, "
                                               "ring, pinky): give the map");
  } else {
    for (const auto& [robot, person] : human.finger_map()) {
      const int f = model.FindFinger(robot);
      if (f < 0) throw FieldError("human.finger_map", "hand '" + model.id() + "' has no finger '" + robot + "'");
      mapping[f] = *HumanFingerFromProto(person);  // the value was validated
    }
  }

  std::vector<Eigen::Vector3d> points;
  for (const v1::Vector3& v : human.landmarks()) points.push_back(FromProto(v));
  const Eigen::Isometry3d X_WM =
      human.has_landmarks_pose() ? FromProto(human.landmarks_pose()) : Eigen::Isometry3d::Identity();
  const Handedness declared = human.handedness() == v1::HANDEDNESS_RIGHT  ? Handedness::kRight
                              : human.handedness() == v1::HANDEDNESS_LEFT ? Handedness::kLeft
                                                                          : Handedness::kUnknown;
  const LandmarkHand hand = HumanHandFromLandmarks(points, X_WM, declared);  // throws naming the field

  if (request.contacts().empty()) {
    for (const auto& [f, h] : mapping) {
      v1::Contact* c = request.add_contacts();
      c->set_finger(model.fingers()[f].name);
      *c->mutable_position() = ToProto(hand.tip_W[static_cast<size_t>(h)]);
    }
  }
  if (!human.has_palm_pose()) *human.mutable_palm_pose() = ToProto(hand.X_WH);
  double straight = 0.0, reach = 0.0;
  for (const auto& [f, h] : mapping) {
    straight += hand.straight_length[static_cast<size_t>(h)];
    reach += hand.reach[static_cast<size_t>(h)];
  }
  if (!human.has_finger_length()) human.set_finger_length(straight / static_cast<double>(mapping.size()));
  if (!human.has_reach()) human.set_reach(reach / static_cast<double>(mapping.size()));
  human.set_handedness(hand.handedness == Handedness::kLeft ? v1::HANDEDNESS_LEFT : v1::HANDEDNESS_RIGHT);
}

}  // namespace grasp::wire
