// The exact closest-point search of the trial metrics (docs/analysis.md),
// compiled: a bounding-volume hierarchy over the pieces of a polyline, loaded
// by host_tools/analysis/cutbox_analysis/metrics.py through ctypes.
//
// Python cuts the polyline into pieces and passes them as arrays (piece j
// starts at (ax, ay), has direction (ux, uy) and inv_len2 = 1 / |u|^2, 0 for
// a zero-length piece). For each query point this library returns the
// smallest squared distance over all pieces, computed with exactly the
// expressions, in the same order, as the numpy search, so both give the same
// bits (the project compiles without FMA contraction: see CMakeLists.txt).
//
// Search: a binary tree over the pieces (median split of their midpoints on
// the wider axis, leaves of at most kLeaf pieces), each node with the
// bounding box of its pieces' end points. A query starts from the piece the
// previous query ended on (a cut path moves little between samples, so this
// bound is nearly tight), then visits the nodes nearest first and skips a
// node whose box is farther than the best distance found so far. The skip is
// exact for the computed values: a piece's computed closest point
// fl(ax + fl(t ux)) lies between ax and fl(ax + ux), the corners its box is
// built from, and rounding is monotone, so a box's computed distance is never
// above the computed distance of a piece inside it. The result is therefore
// the minimum of the computed distances over every piece (ties: the lowest
// index). The relative margin of 1e-9 on the skip only adds work; it is kept
// as a guard should the box ever be built otherwise.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <new>
#include <vector>

namespace {

constexpr std::size_t kLeaf = 4;
constexpr double kMargin = 1e-9;

struct Box {
  double x0, y0, x1, y1;
};

struct Node {
  Box box;
  std::uint32_t first;  // leaf: first index into order; inner: right child
  std::uint32_t count;  // leaf: number of pieces; inner: 0
};

struct Pieces {
  const double* ax;
  const double* ay;
  const double* ux;
  const double* uy;
  const double* inv2;
};

class Tree {
 public:
  Tree(const Pieces& p, std::size_t n) : p_(p), order_(n) {
    for (std::size_t i = 0; i < n; ++i) order_[i] = static_cast<std::uint32_t>(i);
    nodes_.reserve(n);  // a leaf holds >= 2 pieces unless it is the only node: at most n nodes
    build(0, n);
  }

  /// Squared distance of q to piece j and its parameter t (numpy's order).
  [[nodiscard]] double piece_d2(std::uint32_t j, double qx, double qy, double* t_out) const {
    double t = ((qx - p_.ax[j]) * p_.ux[j] + (qy - p_.ay[j]) * p_.uy[j]) * p_.inv2[j];
    t = std::min(std::max(t, 0.0), 1.0);
    const double ex = p_.ax[j] + t * p_.ux[j] - qx;
    const double ey = p_.ay[j] + t * p_.uy[j] - qy;
    *t_out = t;
    return ex * ex + ey * ey;
  }

  /// The closest piece to q; best/best_t in: the bound from a known piece.
  void query(double qx, double qy, double* best_d2, std::uint32_t* best, double* best_t) const {
    std::uint32_t stack[128];
    std::size_t top = 0;
    stack[top++] = 0;
    while (top > 0) {
      const Node& node = nodes_[stack[--top]];
      if (box_d2(node.box, qx, qy) > *best_d2 * (1.0 + kMargin)) continue;
      if (node.count > 0) {
        for (std::uint32_t k = node.first; k < node.first + node.count; ++k) {
          const std::uint32_t j = order_[k];
          double t = 0.0;
          const double d2 = piece_d2(j, qx, qy, &t);
          if (d2 < *best_d2 || (d2 == *best_d2 && j < *best)) {
            *best_d2 = d2;
            *best = j;
            *best_t = t;
          }
        }
        continue;
      }
      const std::uint32_t left = static_cast<std::uint32_t>(&node - nodes_.data()) + 1;
      const std::uint32_t right = node.first;
      const double dl = box_d2(nodes_[left].box, qx, qy);
      const double dr = box_d2(nodes_[right].box, qx, qy);
      // Nearer child on top of the stack. Depth <= log2(n / kLeaf) + 1 and
      // each level leaves at most one entry behind: 128 is ample for 2^32.
      if (dl <= dr) {
        stack[top++] = right;
        stack[top++] = left;
      } else {
        stack[top++] = left;
        stack[top++] = right;
      }
    }
  }

 private:
  static double box_d2(const Box& b, double qx, double qy) {
    const double dx = std::max({b.x0 - qx, 0.0, qx - b.x1});
    const double dy = std::max({b.y0 - qy, 0.0, qy - b.y1});
    return dx * dx + dy * dy;
  }

  [[nodiscard]] Box piece_box(std::uint32_t j) const {
    const double bx = p_.ax[j] + p_.ux[j];
    const double by = p_.ay[j] + p_.uy[j];
    return {std::min(p_.ax[j], bx), std::min(p_.ay[j], by), std::max(p_.ax[j], bx), std::max(p_.ay[j], by)};
  }

  std::uint32_t build(std::size_t lo, std::size_t hi) {
    const auto self = static_cast<std::uint32_t>(nodes_.size());
    nodes_.push_back({});
    Box box = piece_box(order_[lo]);
    for (std::size_t k = lo + 1; k < hi; ++k) {
      const Box b = piece_box(order_[k]);
      box = {std::min(box.x0, b.x0), std::min(box.y0, b.y0), std::max(box.x1, b.x1), std::max(box.y1, b.y1)};
    }
    nodes_[self].box = box;
    if (hi - lo <= kLeaf) {
      nodes_[self].first = static_cast<std::uint32_t>(lo);
      nodes_[self].count = static_cast<std::uint32_t>(hi - lo);
      return self;
    }
    const bool split_x = (box.x1 - box.x0) >= (box.y1 - box.y0);
    auto mid_of = [this, split_x](std::uint32_t j) {
      return split_x ? 2.0 * p_.ax[j] + p_.ux[j] : 2.0 * p_.ay[j] + p_.uy[j];
    };
    const std::size_t mid = lo + (hi - lo) / 2;
    std::nth_element(order_.begin() + static_cast<std::ptrdiff_t>(lo),
                     order_.begin() + static_cast<std::ptrdiff_t>(mid),
                     order_.begin() + static_cast<std::ptrdiff_t>(hi),
                     [&mid_of](std::uint32_t a, std::uint32_t b) { return mid_of(a) < mid_of(b); });
    build(lo, mid);  // the left child is self + 1
    const std::uint32_t right = build(mid, hi);
    nodes_[self].first = right;
    nodes_[self].count = 0;
    return self;
  }

  Pieces p_;
  std::vector<std::uint32_t> order_;
  std::vector<Node> nodes_;
};

}  // namespace

#define CUTBOX_EXPORT __attribute__((visibility("default")))

extern "C" {

/// Version of this interface (metrics.py refuses a library of another one).
CUTBOX_EXPORT int cutbox_closest_abi() { return 1; }

/// SHA-256 (hex) of the source this library was built from (CMakeLists.txt):
/// metrics.py compares it with the file beside it.
CUTBOX_EXPORT const char* cutbox_closest_source_sha256() { return CUTBOX_CLOSEST_SOURCE_SHA256; }

/// For each of the n_q points (qx[i], qy[i]), all finite: the smallest
/// squared distance over the n_pieces pieces (d2[i]), the piece (piece[i])
/// and the parameter along it (t[i], in [0, 1]). Ties go to the lowest piece
/// index. Returns 0, or -1 when there is no piece, too many pieces (>= 2^31)
/// or memory runs out.
CUTBOX_EXPORT int cutbox_closest_query(std::int64_t n_pieces, const double* ax, const double* ay, const double* ux,
                                       const double* uy, const double* inv_len2, std::int64_t n_q, const double* qx,
                                       const double* qy, double* d2, std::int64_t* piece, double* t) {
  if (n_pieces <= 0 || n_pieces >= (std::int64_t{1} << 31) || n_q < 0) return -1;
  try {
    const Tree tree({ax, ay, ux, uy, inv_len2}, static_cast<std::size_t>(n_pieces));
    std::uint32_t prev = 0;
    for (std::int64_t i = 0; i < n_q; ++i) {
      double best_t = 0.0;
      double best_d2 = tree.piece_d2(prev, qx[i], qy[i], &best_t);
      std::uint32_t best = prev;
      tree.query(qx[i], qy[i], &best_d2, &best, &best_t);
      d2[i] = best_d2;
      piece[i] = best;
      t[i] = best_t;
      prev = best;
    }
  } catch (const std::bad_alloc&) {
    return -1;
  }
  return 0;
}

}  // extern "C"
