#pragma once

// The test-support library's core layer (no gRPC or protobuf): files, recorded data, scenarios,
// seeded random cases and generated hands, shared by every suite and the benchmarks. Its process
// layer (process.h) and the manifest hands (manifest_hands.h) build on it.

#include <Eigen/Geometry>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "grasp/hand_model.h"
#include "grasp/planner.h"
#include "grasp/urdf_loader.h"

namespace grasp::testing {

/// Path of a file under the shared folder (URDFs, data).
std::string SharedPath(const std::string& relative);
/// The whole file; throws std::runtime_error naming it when it cannot be read.
std::string ReadFile(const std::string& path);
/// The whole file, or "" when it does not exist (yet) or cannot be read.
std::string ReadFileIfPresent(const std::string& path);
/// Writes (replaces) the file; throws std::runtime_error naming it on failure.
void WriteFile(const std::string& path, const std::string& text);
/// A new empty directory under $TMPDIR (or /tmp).
std::string MakeTempDir();

/// The 325 recorded MediaPipe frames of the shared folder (data/mediapipe/asl_hand_3d.full.json),
/// each the 21 hand landmarks (m) in MediaPipe order.
std::vector<std::vector<Eigen::Vector3d>> MediaPipeFrames();

/// The paper's experiment: sphere r = 40 mm centred at (0, 0, 40 mm), three contacts evenly spaced
/// on its great circle z = 40 mm (thumb at −90°, middle at 30°, index at 150° about +z), palm
/// rotation R = [[1,0,0],[0,0,−1],[0,1,0]], k = 1.2, and the human palm placed so that eq. (6)
/// gives the paper's start O_R⁰ = (47.5, −28, −16.04) mm.
PlanRequest PaperScenario();

/// A random reachable case (the planner's standing check): a random admissible configuration q, a random
/// palm pose X_WL, contacts at the fingertips, k = 1 and the human palm placed so that the
/// mapping's start is X_WL moved by `perturbation` (m, standard deviation per axis).
struct RandomCase {
  PlanRequest request;
  Eigen::VectorXd q;       ///< the configuration that made the contacts
  Eigen::Isometry3d X_WL;  ///< the palm pose that made them
  double dexterity = 0.0;  ///< DXT(q)
};
RandomCase MakeRandomCase(const HandModel& model, std::mt19937_64& rng, double perturbation = 0.02);

/// The first of up to 40 seeded bh3-style random cases of `model` (rng seeded `seed`; the orientation
/// free within 0.3 rad, max_grasps 5) whose answer lists alternatives, with that answer; the last
/// case tried, and its answer, when none does.
struct CaseWithAlternatives {
  PlanRequest request;
  PlanResult result;
};
CaseWithAlternatives FirstCaseWithAlternatives(const HandModel& model, std::uint64_t seed);

/// The std::invalid_argument message PlanGrasp throws for the request, or "accepted".
std::string PlanError(const HandModel& model, const PlanRequest& request);

/// A uniformly random rotation.
Eigen::Matrix3d RandomRotation(std::mt19937_64& rng);

/// Uniform admissible variables q (every coupled joint within its limits).
Eigen::VectorXd RandomVariables(const HandModel& model, std::mt19937_64& rng);

/// A hand of our own, generated from a seed (not one of the shared hands, nor tuned on): an inline
/// URDF with 3 to 5 fingers of 3 or 4 joints (an abduction joint and two or three flexion joints,
/// the last coupled to the one before by a <mimic> with multiplier and offset when `coupled`),
/// unequal link lengths of 20–60 mm, finger roots spread over the palm with a thumb turned
/// across it, small joint-origin offsets and twists, and asymmetric limits.
struct GeneratedHandSpec {
  std::uint64_t seed = 1;
  int fingers = 4;
  int joints_per_finger = 4;  ///< 3 or 4
  bool coupled = true;        ///< the last flexion joint mimics the one before (4-joint fingers)
};
HandDescription GeneratedHand(const GeneratedHandSpec& spec);

/// The "Cartesian" hand, whose optimum can be derived by hand: two fingers "left" and "right", each
/// three prismatic joints along palm x, y, z with limits ±5 cm, rooted at (∓a, 0, 0); the palm
/// link is the palm frame.
HandModelPtr CartesianHand(double a);

}  // namespace grasp::testing
