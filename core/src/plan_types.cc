#include "grasp/plan_types.h"

namespace grasp {

std::string_view ToString(Solver solver) {
  switch (solver) {
    case Solver::kAuto:
      return "auto";
    case Solver::kIpopt:
      return "ipopt";
    case Solver::kPenalty:
      return "penalty";
    case Solver::kSlsqp:
      return "slsqp";
    case Solver::kInteriorPoint:
      return "interior-point";
  }
  return "unknown";
}

}  // namespace grasp
