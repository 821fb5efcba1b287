#pragma once

// PlanGraspRequest with human.landmarks: fills in what the request leaves unset (contacts, the
// human palm pose, L_H, L_θ) from the landmarks (core grasp/landmarks.h) and the finger map.

#include <optional>

#include "grasp/hand_model.h"
#include "grasp/landmarks.h"
#include "grasp/validate.h"
#include "graspplan/v1/grasp_planner.pb.h"

namespace grasp::wire {

namespace v1 = ::graspplan::v1;

/// A finger_map value as the core's human finger; none for HUMAN_FINGER_UNSPECIFIED or an unknown value.
[[nodiscard]] std::optional<HumanFinger> HumanFingerFromProto(int finger);

/// The robot finger → human finger map of `request` (or the default by finger names) must name
/// fingers of `model`; a FieldError naming human.finger_map otherwise (and the landmarks' own
/// std::invalid_argument, grasp/landmarks.h). Call after ValidatePlanRequest; does nothing without
/// landmarks.
void ApplyLandmarks(const HandModel& model, v1::PlanGraspRequest& request);

}  // namespace grasp::wire
