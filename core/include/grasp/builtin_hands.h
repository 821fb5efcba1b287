#pragma once

// Hand models that ship with the library (no file needed).

#include "grasp/hand_model.h"

namespace grasp {

/// Geometry of the built-in BH-3 model. Li, Zhang and Guo (2003) give the BH-3's structure (three
/// identical fingers — thumb, index, middle — each a lateral root joint and two flexion joints,
/// flexion ±80° about straight) and say its fingers are 1.4× a woman's finger, but publish no link
/// lengths, so every number below is an assumption, stated with its reason:
///
/// - proximal link 56 mm and distal link 45 mm (finger 101 mm): 1.4 × an adult woman's index
///   finger taken as 40 mm proximal phalanx + 32 mm middle and distal phalanges with the pad
///   (72 mm), so that k_L = L_R / L_H = 1.4 with the paper's L_H = 72 mm;
/// - the lateral and first flexion axes meet at the finger root (a two-axis knuckle), the second
///   flexion axis is parallel to the first;
/// - finger roots on a circle of radius 30 mm around the palm frame origin (the centre of the
///   finger roots, as the paper defines the palm frame), in the palm plane y = 0: thumb at azimuth
///   90° (palm +z), index at 240° and middle at 300° (measured from +x towards +z), so index and
///   middle sit side by side 30 mm apart (1.4 × a woman's ~21 mm knuckle spacing) opposite the thumb;
/// - each straight finger points along palm +y; positive flexion curls it towards the palm axis,
///   the lateral joint turns it about the radial direction, which moves the fingertip sideways;
/// - lateral range ±20° (the paper gives none; a human MCP abduction range is about ±20°);
///   flexion ±80° (the paper).
///
/// The palm link is `palm` and its frame is the paper's palm frame (X_LF = identity).
struct Bh3Geometry {
  double proximal_length = 0.056;  ///< m
  double distal_length = 0.045;    ///< m
  double root_radius = 0.030;      ///< m
  double thumb_azimuth_deg = 90.0;
  double index_azimuth_deg = 240.0;
  double middle_azimuth_deg = 300.0;
  double lateral_limit_deg = 20.0;  ///< lateral joint range ±
  double flexion_limit_deg = 80.0;  ///< flexion joint range ±
};

/// The BH-3 hand of the paper, id "bh3", fingers "thumb", "index", "middle" with joints
/// "<finger>_lateral", "<finger>_flex1", "<finger>_flex2".
[[nodiscard]] HandModelPtr MakeBh3Hand(const Bh3Geometry& geometry = {});

/// The BH-3 of the paper's experiment as its printed numbers fix it, id "bh3-paper" (same finger and
/// joint names as "bh3"). The geometry is the one least-squares fit of the printed start and optimum
/// angles to the printed start palm and the three contacts (tests/core/paper_fit_test.cc repeats the
/// fit and checks these numbers against it), under the assumptions stated there: each finger a
/// lateral joint about the palm's z at its root, then two flexion joints about the laterally turned
/// palm x (positive flexion turns the finger from the palm's +y towards its +z), straight along the
/// palm's y at zero flexion up to a fitted zero offset of the lateral joint; the roots in the palm
/// plane y = 0 with the palm frame at their centroid; index and middle mirror images across x = 0.
///
/// - roots (mm, palm frame): index (−40.0, 0, −28.81), middle (+40.0, 0, −28.81), thumb (0, 0, 57.62);
/// - links: index and middle 75.0 + 86.11 mm, thumb 74.90 + 86.55 mm;
/// - lateral zero offsets: index +1.797°, middle −1.797°, thumb 0.
///
/// Limits: flexion ±120° about straight, the range both printed DXTs are computed over (1 − 112.62/120
/// = 0.0615, 1 − 29.93/120 = 0.7506); the BH-3's physical ±80° is not a separate limit here, because
/// every posture with DXT > 1/3 has every flexion within ±80° (|θ| ≤ 120°·(1 − DXT)), so a grasp of
/// that quality is physically valid as it stands; lower answers are outside the physical range and
/// say so by their DXT. Lateral ±20° (the paper gives no lateral range; DXT* = 0.75062 needs at
/// least 15.2°, and ±20° is a human MCP's abduction range, as for "bh3").
///
/// Rest posture (where the start IK begins): each distal flexion bent 30° towards the palm's x axis,
/// the line between the thumb and the fingers (thumb −30°, index and middle +30°), the rest
/// straight. The printed start angles are one of each finger's two elbow branches; from this rest
/// the IK lands on them (from straight, the index would take its other branch, (1.48°, −104.01°)).
[[nodiscard]] HandModelPtr MakeBh3PaperHand();

}  // namespace grasp
