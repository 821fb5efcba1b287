#include "search/certified_search.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

#include "search/finger_cells.h"

namespace grasp::search {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// A cell answers for a palm box once its fingertip enclosure (world, the palm's turn included) is
// at most this fraction of the box's size: finer cells are wasted on a box that wide, coarser ones
// keep its bound loose.
constexpr double kResolution = 0.5;
// The reachable sets that give the search box: each finger's joint space cut in this many cells.
constexpr int kReachCells = 512;
// The palm origin region's tolerance (planner.h, kRegionTolerance), so an answer on the region's
// face is inside the searched space.
constexpr double kRegionSlack = 1e-6;

Eigen::Matrix3d Exp(const Eigen::Vector3d& r) {
  const double angle = r.norm();
  if (angle < 1e-300) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, r / angle).toRotationMatrix();
}

// The largest dexterity of the joints variable v drives, over v's bounds: each joint's dxt is a
// tent in q_v, their minimum is concave and piecewise linear, so its maximum is at an end of the
// bounds, a joint's mid-range or where two tents' sides cross; every one of those is tried.
double FreeVariableBound(const HandModel& model, int v, double lo, double hi) {
  struct Tent {
    double m, o, mid, half;
  };
  std::vector<Tent> tents;
  for (const Joint& j : model.joints())
    if (j.variable == v) tents.push_back({j.multiplier, j.offset, j.mid(), j.half_range()});
  auto f = [&](double q) {
    double d = kInf;
    for (const Tent& t : tents) d = std::min(d, 1.0 - std::abs(t.m * q + t.o - t.mid) / t.half);
    return d;
  };
  std::vector<double> candidates{lo, hi};
  for (const Tent& t : tents) candidates.push_back((t.mid - t.o) / t.m);
  for (size_t a = 0; a < tents.size(); ++a)
    for (size_t b = a + 1; b < tents.size(); ++b)
      for (double sa : {-1.0, 1.0})
        for (double sb : {-1.0, 1.0}) {
          // 1 − sa(m_a q + o_a − mid_a)/h_a = 1 − sb(m_b q + o_b − mid_b)/h_b, linear in q.
          const Tent& A = tents[a];
          const Tent& B = tents[b];
          const double ka = sa * A.m / A.half, kb = sb * B.m / B.half;
          const double ca = sa * (A.o - A.mid) / A.half, cb = sb * (B.o - B.mid) / B.half;
          if (std::abs(ka - kb) > 1e-300) candidates.push_back((cb - ca) / (ka - kb));
        }
  double best = -kInf;
  for (double q : candidates)
    if (std::isfinite(q)) best = std::max(best, f(std::clamp(q, lo, hi)));
  return best + 1e-12;
}

struct PalmBox {
  Eigen::Vector3d lo, hi;    // palm origin, world
  Eigen::Vector3d rlo, rhi;  // rotation vector about R_ref (zero width when fixed)
  double ub = kInf;
  std::vector<int> frontier;  // per finger, concatenated
  std::vector<int> offsets;   // finger k's cells: frontier[offsets[k] .. offsets[k + 1])
  std::vector<double> dropped;  // per finger: the largest bound of cells left out (below a cut)
  std::vector<int> best;      // per finger: the cell that gave its bound, or -1
};

class Search {
 public:
  Search(const CertifyProblem& problem, const SolveLimits& limits)
      : pb_(problem), model_(*problem.model), limits_(limits) {
    const int n = static_cast<int>(pb_.targets.size());
    for (int k = 0; k < n; ++k)
      cells_.push_back(std::make_unique<FingerCells>(model_, pb_.targets[k].finger, std::max(2 * kReachCells, pb_.max_cells / n)));
    // The joints no contacting finger moves.
    std::vector<bool> moved(model_.num_variables(), false);
    for (const auto& c : cells_)
      for (int v : c->variables()) moved[v] = true;
    Eigen::VectorXd lo, hi;
    model_.VariableBounds(lo, hi);
    free_bound_ = kInf;
    for (int v = 0; v < model_.num_variables(); ++v)
      if (!moved[v]) free_bound_ = std::min(free_bound_, FreeVariableBound(model_, v, lo[v], hi[v]));
    for (const auto& c : cells_) reach_ = std::max(reach_, c->Reach(0));
  }

  Certificate Run(double lower, const std::function<double(const Seed&)>& improve, int max_seeds) {
    Certificate out;
    out.lower = lower;
    lower_ = lower;
    PalmBox root;
    if (!RootBox(root, out.searched)) {
      out.bound = -kInf;
      out.complete = out.infeasible = true;
      return out;
    }
    const int n = static_cast<int>(cells_.size());
    root.offsets.assign(n + 1, 0);
    root.dropped.assign(n, -kInf);
    root.best.assign(n, -1);
    for (int k = 0; k < n; ++k) {
      root.frontier.push_back(0);
      root.offsets[k + 1] = k + 1;
    }
    root.ub = kInf;
    PalmBox evaluated;
    if (Evaluate(root, evaluated)) Push(std::move(evaluated));
    std::vector<Eigen::Vector3d> seeded;
    const double seed_width = 0.02 * model_.characteristic_length();
    while (!heap_.empty()) {
      const PalmBox& top = heap_.front();
      if (top.ub <= lower_ + pb_.tolerance) break;
      if ((out.stopped = limits_.Check()) || out.boxes >= pb_.max_boxes) break;
      PalmBox box = Pop();
      ++out.boxes;
      if (improve && out.seeds < max_seeds && Width(box) <= seed_width) {
        const Eigen::Vector3d centre = 0.5 * (box.lo + box.hi);
        const bool near = std::any_of(seeded.begin(), seeded.end(),
                                      [&](const Eigen::Vector3d& s) { return (s - centre).norm() < 2.0 * seed_width; });
        if (!near) {
          seeded.push_back(centre);
          ++out.seeds;
          lower_ = std::max(lower_, improve(MakeSeed(box)));
        }
      }
      Split(box);
    }
    out.lower = lower_;
    out.bound = pruned_;
    if (!heap_.empty()) out.bound = std::max(out.bound, heap_.front().ub);
    out.complete = !out.stopped &&
                   (heap_.empty() || heap_.front().ub <= lower_ + pb_.tolerance);
    out.infeasible = out.complete && out.bound == -kInf;
    return out;
  }

 private:
  // The palm origins from which every finger's reachable set can meet its contact.
  bool RootBox(PalmBox& root, Eigen::AlignedBox3d& searched) {
    const double delta = pb_.orientation_bound;
    Eigen::AlignedBox3d all;
    all.setEmpty();
    bool first = true;
    for (size_t k = 0; k < cells_.size(); ++k) {
      FingerCells& fc = *cells_[k];
      // Breadth-first to about kReachCells leaves.
      std::vector<int> leaves{0}, next;
      while (static_cast<int>(leaves.size()) * 2 <= kReachCells) {
        next.clear();
        for (int c : leaves) {
          if (!fc.CanSplit(c)) {
            next.push_back(c);
            continue;
          }
          const int ch = fc.Children(c);
          next.push_back(ch);
          next.push_back(ch + 1);
        }
        if (next.size() == leaves.size()) break;
        leaves.swap(next);
      }
      Eigen::AlignedBox3d origins;
      origins.setEmpty();
      const Eigen::Vector3d& c_W = pb_.targets[k].p_WC;
      for (int c : leaves) {
        if (delta >= 0.5) {  // wide turns: the ball of the cell's reach about the contact
          const double r = fc.Reach(c);
          origins.extend(Eigen::AlignedBox3d(c_W.array() - r, c_W.array() + r));
          continue;
        }
        const Eigen::Vector3d centre = c_W - pb_.R_ref * fc.cell(c).p_L;
        const Eigen::Vector3d rad = fc.WorldRadius(c, pb_.R_ref).array() + delta * fc.Reach(c);
        origins.extend(Eigen::AlignedBox3d(centre - rad, centre + rad));
      }
      all = first ? origins : all.intersection(origins);
      first = false;
    }
    if (pb_.region) {
      const Eigen::AlignedBox3d region(pb_.region->min().array() - kRegionSlack, pb_.region->max().array() + kRegionSlack);
      all = all.intersection(region);
    }
    searched = all;
    if (all.isEmpty()) return false;
    root.lo = all.min();
    root.hi = all.max();
    root.rlo = Eigen::Vector3d::Constant(-delta);
    root.rhi = Eigen::Vector3d::Constant(delta);
    return true;
  }

  [[nodiscard]] static double Delta(const PalmBox& b) { return 0.5 * (b.rhi - b.rlo).norm(); }
  [[nodiscard]] double Width(const PalmBox& b) const {
    return 0.5 * (b.hi - b.lo).maxCoeff() + Delta(b) * reach_;
  }

  // Splits along the widest dimension (rotations scaled by the reach) and keeps the children
  // that may hold a posture.
  void Split(const PalmBox& box) {
    int axis = 0;
    double widest = -1.0;
    for (int a = 0; a < 6; ++a) {
      const double w = a < 3 ? box.hi[a] - box.lo[a] : (box.rhi[a - 3] - box.rlo[a - 3]) * reach_;
      if (w > widest) {
        widest = w;
        axis = a;
      }
    }
    for (int side = 0; side < 2; ++side) {
      PalmBox child;
      child.lo = box.lo;
      child.hi = box.hi;
      child.rlo = box.rlo;
      child.rhi = box.rhi;
      Eigen::Vector3d& lo = axis < 3 ? child.lo : child.rlo;
      Eigen::Vector3d& hi = axis < 3 ? child.hi : child.rhi;
      const int a = axis % 3;
      const double mid = 0.5 * (lo[a] + hi[a]);
      (side == 0 ? hi : lo)[a] = mid;
      if (pb_.orientation_bound > 0.0) {
        // Outside the orientation ball: no pose of the space.
        const Eigen::Vector3d nearest = Eigen::Vector3d::Zero().cwiseMax(child.rlo).cwiseMin(child.rhi);
        if (nearest.norm() > pb_.orientation_bound) continue;
      }
      child.frontier = box.frontier;
      child.offsets = box.offsets;
      child.dropped = box.dropped;
      child.best = box.best;
      child.ub = box.ub;
      PalmBox evaluated;
      if (Evaluate(child, evaluated)) Push(std::move(evaluated));
    }
  }

  // The box's bound from its parent's frontier cells; false when no posture can be in it (or
  // its bound is at most the best posture's DXT: then recorded as pruned).
  bool Evaluate(const PalmBox& in, PalmBox& out) {
    const int n = static_cast<int>(cells_.size());
    out.lo = in.lo;
    out.hi = in.hi;
    out.rlo = in.rlo;
    out.rhi = in.rhi;
    out.offsets.assign(n + 1, 0);
    out.dropped.assign(n, -kInf);
    out.best.assign(n, -1);
    out.frontier.clear();
    const Eigen::Vector3d r0 = 0.5 * (in.rlo + in.rhi);
    const Eigen::Matrix3d R0 = pb_.R_ref * Exp(r0);
    const double delta = Delta(in);
    const double width = Width(in);
    const Eigen::Vector3d pc = 0.5 * (in.lo + in.hi), pw = 0.5 * (in.hi - in.lo);
    double ub = std::min(in.ub, free_bound_);
    // Fingers in turn until one shows the box holds nothing above the best known (then it is
    // pruned with the bound so far, which holds).
    for (int k = 0; k < n && ub > lower_; ++k) {
      const double bk = FingerBound(k, in, R0, delta, width, pc, pw, out);
      out.offsets[k + 1] = static_cast<int>(out.frontier.size());
      ub = std::min(ub, bk);
    }
    out.ub = ub;
    if (ub == -kInf) return false;
    if (ub <= lower_) {
      pruned_ = std::max(pruned_, ub);
      return false;
    }
    return true;
  }

  // Can a pose of the box put cell c's tip on the contact c_W? c_W − p − R·y = 0 for some p in the
  // box (centre pc, half-widths pw), R within delta of R0, y in the cell's enclosure. `image`: the
  // cell's fingertip enclosure radius (world, largest axis).
  static bool MayReach(const FingerCells& fc, int c, const Eigen::Vector3d& c_W, const Eigen::Vector3d& pc,
                       const Eigen::Vector3d& pw, const Eigen::Matrix3d& R0, double delta, double& image) {
    const Cell& cell = fc.cell(c);
    const Eigen::Vector3d d = c_W - pc - R0 * cell.p_L;
    const double turn = delta * fc.Reach(c);
    const Eigen::Vector3d rad = fc.WorldRadius(c, R0);
    image = rad.maxCoeff() + turn;
    const Eigen::Vector3d gap = (d.cwiseAbs() - pw).cwiseMax(0.0);
    if ((gap.array() > rad.array() + turn).any()) return false;
    return gap.norm() <= cell.r1 + kEnclosureMargin + turn;
  }

  // The variables [lo, hi] of cell c that may put its tip on the targets y_c ± y_r (false: none
  // can). Interval Newton can only trim a cell whose fingertip image is wider than the targets;
  // then it is re-centred on what the contraction left, a few times, so that a solution set on a
  // cell's face is enclosed without splitting the cell (the re-centred boxes are not kept).
  // `unique`: the solutions are enclosed tightly.
  static bool Narrow(const FingerCells& fc, int c, double image, const Eigen::Vector3d& y_c, const Eigen::Vector3d& y_r,
                     CellVector& lo, CellVector& hi, bool& unique) {
    if (image <= y_r.maxCoeff()) {
      lo = fc.cell(c).lo;
      hi = fc.cell(c).hi;
    } else if (!fc.Contract(fc.cell(c), y_c, y_r, lo, hi, unique)) {
      return false;
    }
    for (int again = 0; again < 3 && !unique; ++again) {
      const Cell& cell = fc.cell(c);
      double shrink = 0.0;
      for (int u = 0; u < fc.num_variables(); ++u)
        shrink = std::max(shrink, (hi[u] - lo[u]) / std::max(1e-300, cell.hi[u] - cell.lo[u]));
      if (shrink > 0.5) break;
      // The re-centred box a little wider than what is left and not cut to the cell, so that a
      // solution set on the cell's face can lie strictly inside it (every solution of the cell
      // is in it; the neighbour cell may enclose the same solutions again, which a maximum
      // does not mind).
      const Cell& root = fc.cell(0);
      const CellVector mid = 0.5 * (lo + hi), half = 0.75 * (hi - lo);
      const Cell t = fc.MakeCell((mid - half).cwiseMax(root.lo), (mid + half).cwiseMin(root.hi));
      CellVector lo2, hi2;
      if (!fc.Contract(t, y_c, y_r, lo2, hi2, unique)) return false;
      lo = lo2;
      hi = hi2;
    }
    return true;
  }

  double FingerBound(int k, const PalmBox& in, const Eigen::Matrix3d& R0, double delta, double width,
                     const Eigen::Vector3d& pc, const Eigen::Vector3d& pw, PalmBox& out) {
    FingerCells& fc = *cells_[k];
    const Eigen::Vector3d& c_W = pb_.targets[k].p_WC;
    // The fingertip targets of the box in L: y = R⁻¹(c − p), p in the box, R within delta of R0.
    const Eigen::Vector3d y_c = R0.transpose() * (c_W - pc);
    const Eigen::Vector3d y_r = (R0.transpose().cwiseAbs() * pw).array() +
                                delta * ((c_W - pc).norm() + pw.norm()) + kEnclosureMargin + 1e-12 * y_c.norm();
    auto before = [](const Entry& a, const Entry& b) { return a.key < b.key; };
    work_.clear();
    for (int i = in.offsets[k]; i < in.offsets[k + 1]; ++i) work_.push_back({fc.cell(in.frontier[i]).dxt_ub, in.frontier[i], false});
    std::make_heap(work_.begin(), work_.end(), before);
    double dropped = in.dropped[k];
    double result = -kInf;
    int best = -1;
    CellVector lo, hi;
    while (!work_.empty()) {
      std::pop_heap(work_.begin(), work_.end(), before);
      const Entry e = work_.back();
      work_.pop_back();
      if (e.key <= std::max(dropped, lower_)) {
        // Every cell left is at most this: below what is known, kept only as a number.
        dropped = std::max(dropped, e.key);
        work_.clear();
        break;
      }
      if (e.final) {  // contracted for this box: its bound is the largest left
        result = e.key;
        best = e.cell;
        break;
      }
      const int c = e.cell;
      double image = 0.0;  // the cell's fingertip enclosure radius (world, largest axis)
      if (!MayReach(fc, c, c_W, pc, pw, R0, delta, image)) continue;
      bool unique = false;
      if (!Narrow(fc, c, image, y_c, y_r, lo, hi, unique)) continue;  // no posture of the cell reaches
      const double key = std::min(e.key, fc.DexterityUpper(lo, hi));
      // Fine enough for this box: the solutions enclosed tightly (unique), or the cell as small
      // as the box.
      if (unique || image <= kResolution * width || !fc.CanSplit(c)) {
        work_.push_back({key, c, true});
        std::push_heap(work_.begin(), work_.end(), before);
        continue;
      }
      const int ch = fc.Children(c);
      for (int i : {ch, ch + 1}) {
        work_.push_back({fc.cell(i).dxt_ub, i, false});
        std::push_heap(work_.begin(), work_.end(), before);
      }
    }
    if (best >= 0) out.frontier.push_back(best);
    for (const Entry& e : work_) {
      if (e.key <= lower_) {
        dropped = std::max(dropped, e.key);
      } else {
        out.frontier.push_back(e.cell);
      }
    }
    out.dropped[k] = dropped;
    out.best[k] = best;
    return std::max(result, dropped);
  }

  Seed MakeSeed(const PalmBox& box) const {
    Seed s;
    s.p_WL = 0.5 * (box.lo + box.hi);
    s.rotation = 0.5 * (box.rlo + box.rhi);
    s.q = model_.MidRangeVariables();
    for (size_t k = 0; k < cells_.size(); ++k)
      if (box.best[k] >= 0) cells_[k]->CentreInto(box.best[k], s.q);
    s.bound = box.ub;
    return s;
  }

  void Push(PalmBox&& b) {
    heap_.push_back(std::move(b));
    std::push_heap(heap_.begin(), heap_.end(), [](const PalmBox& a, const PalmBox& c) { return a.ub < c.ub; });
  }
  PalmBox Pop() {
    std::pop_heap(heap_.begin(), heap_.end(), [](const PalmBox& a, const PalmBox& c) { return a.ub < c.ub; });
    PalmBox b = std::move(heap_.back());
    heap_.pop_back();
    return b;
  }

  const CertifyProblem& pb_;
  const HandModel& model_;
  const SolveLimits& limits_;
  std::vector<std::unique_ptr<FingerCells>> cells_;
  double free_bound_ = kInf;
  double reach_ = 0.0;
  double lower_ = -kInf;
  double pruned_ = -kInf;  // the largest bound of a box left out because it was at most lower_
  std::vector<PalmBox> heap_;
  struct Entry {
    double key;  // the cell's bound, or its contracted bound for this box when `final`
    int cell;
    bool final;
  };
  std::vector<Entry> work_;
};

}  // namespace

Certificate Certify(const CertifyProblem& problem, const SolveLimits& limits, double lower,
                    const std::function<double(const Seed&)>& improve, int max_seeds) {
  Search search(problem, limits);
  return search.Run(lower, improve, max_seeds);
}

Blame ExplainInfeasible(const CertifyProblem& problem, const SolveLimits& limits) {
  const auto& fingers = problem.model->fingers();
  auto infeasible = [&](std::vector<FingerTarget> subset) {
    CertifyProblem p = problem;
    p.targets = std::move(subset);
    p.max_boxes = std::min(problem.max_boxes, 4000);
    return Certify(p, limits, -kInf).infeasible;
  };
  Blame blame;
  for (const FingerTarget& t : problem.targets)
    if (infeasible({t})) blame.fingers.push_back(fingers[t.finger].name);
  if (!blame.fingers.empty() || problem.targets.size() < 3) return blame;
  for (size_t a = 0; a < problem.targets.size(); ++a)
    for (size_t b = a + 1; b < problem.targets.size(); ++b)
      if (infeasible({problem.targets[a], problem.targets[b]})) {
        blame.fingers = {fingers[problem.targets[a].finger].name, fingers[problem.targets[b].finger].name};
        blame.together = true;
        return blame;
      }
  return blame;
}

}  // namespace grasp::search
