#pragma once

// The paper's baseline (private): the palm position is the only unknown, the joint angles follow
// from finger inverse kinematics θ = f(x_R, y_R, z_R), and the joint limits and contacts enter as
// quadratic exterior penalties, minimised by NLopt's Nelder–Mead (LN_NELDERMEAD) for an increasing penalty weight.

#include <vector>

#include "grasp/inverse_kinematics.h"
#include "solver_common.h"

namespace grasp {

[[nodiscard]] SolveOutcome SolveWithPenalty(const HandModel& model, const Eigen::Matrix3d& R_WL,
                                            const std::vector<FingerTarget>& targets, const PalmPoint& start,
                                            const SolveLimits& limits);

}  // namespace grasp
