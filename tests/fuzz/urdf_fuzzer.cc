// Fuzz target: arbitrary bytes as URDF text plus a small manifest, into grasp::LoadHand.
//
// Input format (one text file):
//   line 1: the manifest, whitespace-separated tokens:
//           <palm_link> then one token per finger or option:
//             <tip_link>                 a finger (named f0, f1, ... in order), tip offset zero
//             <tip_link>@<x>,<y>,<z>     a finger with a tip offset (m)
//             =<joint>,<source>,<m>,<o>  a coupling θ_joint = m·θ_source + o
//             !<joint>,<lower>,<upper>   a joint limit override
//   the rest:  the URDF XML text.
// An input without a newline is all manifest and an empty URDF.
//
// Contract under test (urdf_loader.h): bad input throws std::invalid_argument, nothing else
// escapes (anything else propagates out of this function and aborts the fuzzer). When a model
// loads, forward kinematics, Jacobians and dexterity at mid-range are finite and its documented
// lengths are finite (the characteristic length positive).

#include <cctype>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "fuzz_check.h"
#include "grasp/dexterity.h"
#include "grasp/kinematics.h"
#include "grasp/urdf_loader.h"

namespace {

constexpr size_t kMaxFingers = 16;
constexpr size_t kMaxOptions = 32;

// Comma-separated fields of a token (after its first character for options).
std::vector<std::string> Split(const std::string& s) {
  std::vector<std::string> out(1);
  for (char c : s) {
    if (c == ',') {
      out.emplace_back();
    } else {
      out.back() += c;
    }
  }
  return out;
}

double Number(const std::string& s) { return std::strtod(s.c_str(), nullptr); }

grasp::HandDescription Describe(const std::string& input) {
  grasp::HandDescription d;
  d.id = "fuzz";
  const size_t newline = input.find('\n');
  const std::string manifest = input.substr(0, newline);
  if (newline != std::string::npos) d.urdf = input.substr(newline + 1);
  std::istringstream tokens(manifest);
  tokens >> d.palm_link;
  std::string t;
  size_t options = 0;
  while (tokens >> t) {
    if (t[0] == '=' || t[0] == '!') {
      if (++options > kMaxOptions) continue;
      const std::vector<std::string> f = Split(t.substr(1));
      if (t[0] == '=') {
        d.couplings.push_back({f[0], f.size() > 1 ? f[1] : "", f.size() > 2 ? Number(f[2]) : 1.0,
                               f.size() > 3 ? Number(f[3]) : 0.0});
      } else {
        d.joint_limits.push_back({f[0], f.size() > 1 ? Number(f[1]) : 0.0, f.size() > 2 ? Number(f[2]) : 0.0});
      }
      continue;
    }
    if (d.fingers.size() >= kMaxFingers) continue;
    grasp::FingerDescription finger;
    finger.name = "f" + std::to_string(d.fingers.size());
    const size_t at = t.find('@');
    finger.tip_link = t.substr(0, at);
    if (at != std::string::npos) {
      const std::vector<std::string> xyz = Split(t.substr(at + 1));
      for (size_t k = 0; k < 3 && k < xyz.size(); ++k) finger.tip_offset[static_cast<Eigen::Index>(k)] = Number(xyz[k]);
    }
    d.fingers.push_back(finger);
  }
  return d;
}

void CheckModel(const grasp::HandModel& model, const grasp::HandDescription& d) {
  FUZZ_CHECK(model.fingers().size() == d.fingers.size(), "a finger lost or added");
  FUZZ_CHECK(model.num_joints() > 0 && model.num_variables() > 0, "a model without joints");
  for (const grasp::Joint& j : model.joints()) {
    FUZZ_CHECK(std::isfinite(j.lower) && std::isfinite(j.upper) && j.lower < j.upper,
               "joint '" + j.name + "': bad limits accepted");
    FUZZ_CHECK(j.X_AJ.matrix().allFinite() && j.axis_J.allFinite(), "joint '" + j.name + "': non-finite frame");
    FUZZ_CHECK(std::isfinite(j.multiplier) && std::isfinite(j.offset), "joint '" + j.name + "': non-finite coupling");
  }
  FUZZ_CHECK(std::isfinite(model.straight_finger_length()) && model.straight_finger_length() >= 0.0,
             "straight_finger_length not finite and >= 0");
  FUZZ_CHECK(std::isfinite(model.characteristic_length()) && model.characteristic_length() > 0.0,
             "characteristic_length not finite and > 0");

  const Eigen::VectorXd q = model.MidRangeVariables();
  FUZZ_CHECK(q.allFinite(), "mid-range variables not finite");
  const Eigen::VectorXd theta = model.JointPositions(q);
  FUZZ_CHECK(theta.size() == model.num_joints() && theta.allFinite(), "mid-range joint positions not finite");
  grasp::FingerKinematics fk(model);
  for (int f = 0; f < static_cast<int>(model.fingers().size()); ++f) {
    const std::string where = "finger '" + model.fingers()[f].name + "'";
    FUZZ_CHECK(!model.fingers()[f].chain.empty(), where + ": empty chain");
    FUZZ_CHECK(grasp::FingertipPosition(model, f, theta).allFinite(), where + ": fingertip not finite at mid-range");
    grasp::ComputeFingerKinematics(model, f, theta, fk);
    FUZZ_CHECK(fk.p_LT.allFinite() && fk.J_LT.leftCols(fk.size).allFinite(),
               where + ": kinematics not finite at mid-range");
  }
  const grasp::DexterityReport report = grasp::EvaluateDexterity(model, theta);
  FUZZ_CHECK(std::isfinite(report.dexterity), "DXT not finite at mid-range");
  for (const grasp::FingerMeasures& m : report.fingers)
    FUZZ_CHECK(std::isfinite(m.manipulability) && std::isfinite(m.inverse_condition_number),
               "finger measures not finite at mid-range");
}

// "0x" and at least 8 hex digits, as printf's %p prints a pointer.
bool ShowsPointer(const std::string& text) {
  for (size_t at = text.find("0x"); at != std::string::npos; at = text.find("0x", at + 2)) {
    size_t k = at + 2;
    while (k < text.size() && std::isxdigit(static_cast<unsigned char>(text[k]))) ++k;
    if (k - at - 2 >= 8) return true;
  }
  return false;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const grasp::HandDescription d = Describe(std::string(reinterpret_cast<const char*>(data), size));
  grasp::HandModelPtr model;
  try {
    model = grasp::LoadHand(d);
  } catch (const std::invalid_argument& e) {
    // The documented answer to bad input. Its message reaches clients: it must never show memory
    // (urdfdom once passed attribute text to printf as the format: "&#37;p" printed pointers).
    const std::string message = e.what();
    const std::string input(reinterpret_cast<const char*>(data), size);
    FUZZ_CHECK(message.find("(nil)") == std::string::npos || input.find("(nil)") != std::string::npos,
               "an error message shows a null pointer: " + message);
    FUZZ_CHECK(!ShowsPointer(message) || input.find("0x") != std::string::npos,
               "an error message shows a pointer: " + message);
    return 0;
  }
  FUZZ_CHECK(model != nullptr, "LoadHand returned null");
  CheckModel(*model, d);
  return 0;
}
