#include "grasp/human_mapping.h"

#include <cmath>

#include "check.h"

namespace grasp {

MappingResult MapHumanToRobot(const HandModel& model, const std::vector<Eigen::Vector3d>& p_WC,
                              const HumanHand& human, double scale) {
  GRASP_CHECK_ARG(!p_WC.empty(), "contacts: expected at least one contact, got none");
  GRASP_CHECK_ARG(human.X_WH.matrix().allFinite(), "human.palm_pose: not finite");
  GRASP_CHECK_ARG(std::isfinite(scale) && scale >= 0.0,
                  "options.scale: expected a finite k >= 0 (0 = derive), got " << scale);
  MappingResult m;
  for (const Eigen::Vector3d& p : p_WC) {
    GRASP_CHECK_ARG(p.allFinite(), "contacts: position not finite");
    m.p_WC += p;
  }
  m.p_WC /= static_cast<double>(p_WC.size());
  if (scale > 0.0) {
    m.scale = scale;
  } else {
    GRASP_CHECK_ARG(std::isfinite(human.finger_length) && human.finger_length > 0.0,
                    "human.finger_length: expected L_H > 0 to derive the scale (or give options.scale), got "
                        << human.finger_length);
    GRASP_CHECK_ARG(
        std::isfinite(human.reach) && human.reach > 0.0,
        "human.reach: expected L_theta > 0 to derive the scale (or give options.scale), got " << human.reach);
    GRASP_CHECK_ARG(model.straight_finger_length() > 0.0,
                    "options.scale: hand '"
                        << model.id()
                        << "' has no straight finger length to derive k_L from; give the scale");
    m.k_L = model.straight_finger_length() / human.finger_length;
    m.k_theta = human.reach / human.finger_length;
    m.scale = m.k_L * m.k_theta;
  }
  // A scale this large (a tiny L_H, say) puts the palm start beyond any solver's reach and overflows.
  GRASP_CHECK_ARG(m.scale <= 1e6, "options.scale: k = " << m.scale << " (given or derived from human.finger_length "
                                                         "and human.reach) is beyond 1e6");
  m.X_WF.linear() = human.X_WH.linear();
  m.X_WF.translation() = m.scale * (human.X_WH.translation() - m.p_WC) + m.p_WC;
  m.X_WL = m.X_WF * model.X_LF().inverse();
  return m;
}

}  // namespace grasp
