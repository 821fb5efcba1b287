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

}  // namespace grasp
