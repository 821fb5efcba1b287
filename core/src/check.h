#pragma once

// Precondition checks with useful messages (private to the core).
//
// GRASP_CHECK_ARG(cond, message-stream) throws std::invalid_argument("<message>") when `cond` is
// false: for malformed input. GRASP_CHECK_LOGIC does the same with std::logic_error: for bugs.

#include <Eigen/Core>
#include <sstream>
#include <stdexcept>

#define GRASP_CHECK_ARG(cond, msg)                        \
  do {                                                    \
    if (!(cond)) {                                        \
      std::ostringstream grasp_check_os_;                 \
      grasp_check_os_ << msg;                             \
      throw std::invalid_argument(grasp_check_os_.str()); \
    }                                                     \
  } while (false)

#define GRASP_CHECK_LOGIC(cond, msg)                 \
  do {                                               \
    if (!(cond)) {                                   \
      std::ostringstream grasp_check_os_;            \
      grasp_check_os_ << msg;                        \
      throw std::logic_error(grasp_check_os_.str()); \
    }                                                \
  } while (false)

namespace grasp {

/// A proper rotation matrix (orthonormal within 1e-6, determinant +1).
inline bool IsRotation(const Eigen::Matrix3d& R) {
  return (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-6 &&
         R.determinant() > 0.0;
}

}  // namespace grasp
