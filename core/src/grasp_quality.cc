#include "grasp/grasp_quality.h"

#include <Eigen/Geometry>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <stdexcept>

extern "C" {
#include <libqhull_r/qhull_ra.h>
}

namespace grasp {
namespace {

constexpr int kWrenchDim = 6;
// The origin counts as inside when every facet is farther than this (ε of a grasp that only just
// fails is a rounding error away from 0).
constexpr double kInsideTolerance = 1e-12;

// Two unit vectors completing the unit `n` at contact `i` to a right-handed orthonormal frame,
// the first towards the first other contact off the normal's line (projected on the tangent
// plane): a choice that moves with the grasp, so that the linearised cones and hence ε do not
// change under a rigid motion of the whole grasp. Only for a lone contact (or all on the normal's
// line) is it the world's.
void Tangents(const std::vector<QualityContact>& contacts, size_t i, const Eigen::Vector3d& n, double length,
              Eigen::Vector3d* t1, Eigen::Vector3d* t2) {
  for (size_t k = 0; k < contacts.size(); ++k) {
    if (k == i) continue;
    const Eigen::Vector3d d = contacts[k].position - contacts[i].position;
    const Eigen::Vector3d tangential = d - d.dot(n) * n;
    if (tangential.norm() > 1e-9 * length) {
      *t1 = tangential.normalized();
      *t2 = n.cross(*t1);
      return;
    }
  }
  const Eigen::Vector3d helper = std::abs(n.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  *t1 = n.cross(helper).normalized();
  *t2 = n.cross(*t1);
}

void CheckOptions(const GraspQualityOptions& o) {
  if (!std::isfinite(o.friction) || o.friction < 0.0)
    throw std::invalid_argument("friction coefficient must be finite and >= 0");
  if (o.cone_edges < 3 || o.cone_edges > 64) throw std::invalid_argument("friction cone edges must be 3 to 64");
  if (!std::isfinite(o.torsional_friction) || o.torsional_friction < 0.0)
    throw std::invalid_argument("torsional friction must be finite and >= 0");
  if (!std::isfinite(o.characteristic_length) || o.characteristic_length < 0.0)
    throw std::invalid_argument("characteristic length must be finite and >= 0");
  if (o.center && !o.center->allFinite()) throw std::invalid_argument("object centre must be finite");
}

// The convex hull of `points` (row-major, kWrenchDim each) by qhull: the smallest distance from
// the origin to a facet's hyperplane, negative when the origin is outside some facet; nullopt with
// qhull's message when there is no full-dimensional hull.
std::optional<double> OriginDepth(std::vector<double>& points, std::string* message) {
  char* text = nullptr;
  size_t text_size = 0;
  FILE* errors = open_memstream(&text, &text_size);
  qhT state;
  qhT* qh = &state;
  qh_zero(qh, errors);
  char flags[] = "qhull";  // no triangulation: merged facets are fewer, their hyperplanes the same
  const int count = static_cast<int>(points.size() / kWrenchDim);
  const int exit_code = qh_new_qhull(qh, kWrenchDim, count, points.data(), False, flags, nullptr, errors);
  std::optional<double> depth;
  if (exit_code == 0) {
    double nearest = std::numeric_limits<double>::infinity();
    facetT* facet;
    // Facet hyperplanes: normal·x + offset = 0 with outward normals, so the origin's distance
    // inside a facet is -offset.
    FORALLfacets { nearest = std::min(nearest, -facet->offset); }
    depth = nearest;
  }
  qh_freeqhull(qh, !qh_ALL);
  int still_long = 0, total_long = 0;
  qh_memfreeshort(qh, &still_long, &total_long);
  std::fclose(errors);
  if (!depth && message != nullptr) {
    std::string all(text != nullptr ? text : "");
    // The first line names the reason (e.g. "QH6154 qhull precision error: initial simplex is flat").
    *message = all.substr(0, all.find('\n'));
  }
  std::free(text);
  return depth;
}

}  // namespace

GraspQuality EvaluateGraspQuality(const std::vector<QualityContact>& contacts, const GraspQualityOptions& options) {
  CheckOptions(options);
  GraspQuality quality;
  if (contacts.empty()) {
    quality.message = "no contacts";
    return quality;
  }
  if (contacts.size() > static_cast<size_t>(kMaxPrimitiveWrenches))
    throw std::invalid_argument(std::to_string(contacts.size()) + " contacts, over the limit of " +
                                std::to_string(kMaxPrimitiveWrenches) + " primitive wrenches");
  const int wrenches = PrimitiveWrenches(static_cast<int>(contacts.size()), options);
  if (wrenches > kMaxPrimitiveWrenches)
    throw std::invalid_argument(std::to_string(wrenches) + " primitive wrenches, over the limit of " +
                                std::to_string(kMaxPrimitiveWrenches) + " (fewer contacts or cone edges)");
  for (const QualityContact& c : contacts) {
    if (!c.position.allFinite() || !c.normal.allFinite()) throw std::invalid_argument("contact not finite");
    if (c.normal.norm() < 1e-12) throw std::invalid_argument("contact normal of zero length");
  }

  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  if (options.center) {
    center = *options.center;
  } else {
    for (const QualityContact& c : contacts) center += c.position;
    center /= static_cast<double>(contacts.size());
  }
  double length = options.characteristic_length;
  if (length == 0.0) {
    for (const QualityContact& c : contacts) length = std::max(length, (c.position - center).norm());
    if (length < 1e-12) length = 1.0;  // one contact at the centre: torques are zero anyway
  }
  quality.characteristic_length = length;

  // Primitive wrenches: each cone edge with unit normal component (so ε is per unit of total
  // normal force), its torque about the centre over the length; soft fingers add ± the
  // torsional moment about the normal to each edge.
  std::vector<double> points;
  for (size_t i = 0; i < contacts.size(); ++i) {
    const QualityContact& c = contacts[i];
    const Eigen::Vector3d inward = -c.normal.normalized();
    Eigen::Vector3d t1, t2;
    Tangents(contacts, i, inward, length, &t1, &t2);
    const Eigen::Vector3d arm = c.position - center;
    for (int j = 0; j < options.cone_edges; ++j) {
      const double phi = 2.0 * M_PI * j / options.cone_edges;
      const Eigen::Vector3d force = inward + options.friction * (std::cos(phi) * t1 + std::sin(phi) * t2);
      const Eigen::Vector3d torque = arm.cross(force) / length;
      // Soft fingers: the edge with either sign of the torsional moment; point contacts: none.
      const double twists[2] = {1.0, -1.0};
      const int n_twists = options.model == ContactModel::kSoftFinger ? 2 : 1;
      for (int k = 0; k < n_twists; ++k) {
        const double twist = n_twists == 2 ? twists[k] : 0.0;
        const Eigen::Vector3d t = torque + twist * options.torsional_friction * inward / length;
        points.insert(points.end(), {force.x(), force.y(), force.z(), t.x(), t.y(), t.z()});
      }
    }
  }
  quality.primitive_wrenches = static_cast<int>(points.size() / kWrenchDim);

  std::string why;
  const std::optional<double> depth = OriginDepth(points, &why);
  if (!depth) {
    quality.message = "the contact wrenches span less than the 6-D wrench space (" + why + ")";
    return quality;
  }
  if (*depth <= kInsideTolerance) {
    quality.message = "the origin is not inside the grasp wrench space (a wrench the contacts cannot resist)";
    return quality;
  }
  quality.force_closure = true;
  quality.epsilon = *depth;
  return quality;
}

}  // namespace grasp
