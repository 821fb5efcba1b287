#pragma once

// The one place that converts between graspplan.v1 messages and core types. Inputs are validated
// before they get here (validation.h); these functions only translate.

#include <Eigen/Geometry>

#include "grasp/dexterity.h"
#include "grasp/evaluate.h"
#include "grasp/grasp_quality.h"
#include "grasp/hand_model.h"
#include "grasp/planner.h"
#include "grasp/status.h"
#include "grasp/urdf_loader.h"
#include "graspplan/v1/grasp_planner.pb.h"

namespace grasp::wire {

namespace v1 = ::graspplan::v1;

[[nodiscard]] Eigen::Vector3d FromProto(const v1::Vector3& v);
[[nodiscard]] v1::Vector3 ToProto(const Eigen::Vector3d& v);
/// An unset orientation is the identity; a set one is normalised (validated to |‖q‖ − 1| ≤ 1e-3).
[[nodiscard]] Eigen::Isometry3d FromProto(const v1::Pose& pose);
[[nodiscard]] v1::Pose ToProto(const Eigen::Isometry3d& X);

/// A HandDescription with its URDF text (inline, or read from urdf_file by the caller).
[[nodiscard]] HandDescription FromProto(const v1::HandDescription& d, std::string urdf_text);
/// Contacts, human hand and options (the warm start's joints are mapped to `model`'s variables);
/// deadline and stop token are the caller's.
[[nodiscard]] PlanRequest FromProto(const v1::PlanGraspRequest& request, const HandModel& model);

[[nodiscard]] v1::PlanStatus ToProto(PlanStatus status);
[[nodiscard]] v1::Termination ToProto(Termination termination);
void ToProto(const HandModel& model, const PlanResult& result, v1::PlanGraspResponse* response);
/// Joint states of every joint at θ.
void JointStatesToProto(const HandModel& model, const Eigen::VectorXd& theta,
                        google::protobuf::RepeatedPtrField<v1::JointState>* out);
/// An EvaluateDexterity request's grasp (validated, its joints or contacts against `model` too): the
/// joints, or the palm pose with the contacts; the object when it has a shape.
[[nodiscard]] GraspToEvaluate FromProto(const v1::EvaluateDexterityRequest& request, const HandModel& model);
/// Everything of an EvaluateDexterity answer but the grasp quality.
void ToProto(const HandModel& model, const GraspEvaluation& evaluation, v1::EvaluateDexterityResponse* response);
void HandInfoToProto(const HandModel& model, const std::string& source, v1::HandInfo* info);

/// The core's quality options from a request's (validated): μ unset = 0.5, 0 cone edges = 8.
[[nodiscard]] GraspQualityOptions FromProto(const v1::QualityOptions& options);

/// When every contact has a normal (with an object, a contact without one takes the object's
/// outward surface normal at the nearest surface point): the grasp quality of the contacts whose
/// `reached` entry is true (those a fingertip touches) into `out`, and true; false, `out`
/// untouched, otherwise.
bool QualityToProto(const google::protobuf::RepeatedPtrField<v1::Contact>& contacts,
                    const std::vector<bool>& reached, const v1::QualityOptions& options, v1::GraspQuality* out,
                    const GraspObject* object = nullptr);

[[nodiscard]] GraspObject FromProto(const v1::GraspObject& object);

}  // namespace grasp::wire
