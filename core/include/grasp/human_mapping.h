#pragma once

// The master–slave mapping of Li, Zhang and Guo (2003), eqs. (1)–(6): the robot palm's start pose
// from the human hand that chose the contacts.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

#include "grasp/hand_model.h"

namespace grasp {

/// What the human hand tells the planner.
struct HumanHand {
  /// X_WH: the human palm frame in world (origin O_H at the centre of the finger roots).
  Eigen::Isometry3d X_WH = Eigen::Isometry3d::Identity();
  double finger_length = 0.0;  ///< L_H: the human straight finger length (m)
  double reach = 0.0;          ///< L_θ: human fingertip-to-finger-root distance in this grasp (m)
};

struct MappingResult {
  Eigen::Vector3d p_WC = Eigen::Vector3d::Zero();          ///< C: centroid of the contacts, world (m)
  double scale = 0.0;                                      ///< k (eq. 4)
  double k_L = 0.0;                                        ///< L_R / L_H, 0 when k was given
  double k_theta = 0.0;                                    ///< L_θ / L_H, 0 when k was given
  Eigen::Isometry3d X_WF = Eigen::Isometry3d::Identity();  ///< robot palm frame F in world
  Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();  ///< robot palm link L in world
};

/// C = mean of p_WC (eq. 1); k = `scale` when > 0, else k = k_θ·k_L with k_L = L_R/L_H
/// (L_R = model.straight_finger_length()) and k_θ = L_θ/L_H; the robot palm frame origin is
/// r_R⁰ = k (r_H − C) + C (eq. 6) and its orientation is the human palm's: R_WF = R_WH.
/// X_WL = X_WF · X_LF⁻¹. Throws std::invalid_argument for no contacts, non-finite input,
/// scale < 0, or scale = 0 without positive L_H and L_θ.
[[nodiscard]] MappingResult MapHumanToRobot(const HandModel& model, const std::vector<Eigen::Vector3d>& p_WC,
                                            const HumanHand& human, double scale);

}  // namespace grasp
