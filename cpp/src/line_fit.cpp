#include <gbec/errors.hpp>
#include <gbec/line_fit.hpp>

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <sstream>
#include <vector>

#include "checks.hpp"
#include "line_fit_detail.hpp"
#include "eigen3.hpp"
#include "lanes.hpp"
#include "perpendicular.hpp"
#include "robust_detail.hpp"

namespace gbec {
namespace {

// The passes over the points take two at a time (lanes.hpp).
using detail::coordinate_pair;
using detail::Lanes;

// The second pass: the weighted scatter of the points about `c`, upper triangle.
template <typename Weights>
Eigen::Matrix3d weighted_scatter(const double* p, const Weights& w, Eigen::Index n, const Eigen::Vector3d& c) {
  const Lanes cx = Lanes::Constant(c[0]), cy = Lanes::Constant(c[1]), cz = Lanes::Constant(c[2]);
  detail::UpperLanes s;
  Eigen::Index i = 0;
  for (; i + 1 < n; i += 2, p += 6) {
    s.add(Lanes(w[i], w[i + 1]), coordinate_pair(p, 0) - cx, coordinate_pair(p, 1) - cy, coordinate_pair(p, 2) - cz);
  }
  if (i < n) {
    // The last point of an odd count, in lane 0 (lane 1 adds 0 · 0).
    s.add(Lanes(w[i], 0.0), Lanes(p[0] - c[0], 0.0), Lanes(p[1] - c[1], 0.0), Lanes(p[2] - c[2], 0.0));
  }
  return s.sum();
}

// The coordinate of a point along the line, d · (p − c), in the one order every pass uses.
inline double along(const Eigen::Vector3d& d, const double* p, const Eigen::Vector3d& c) {
  return (d[0] * (p[0] - c[0]) + d[1] * (p[1] - c[1])) + d[2] * (p[2] - c[2]);
}

// What fit_line and fit_line_extent share, the same arithmetic for both (so that their
// centroid, direction and extent agree bit for bit): the weighted centroid, the scatter of the
// centred points in one pass, the dominant eigenvector of the scatter (power iteration, or the
// full eigen-decomposition when the points are not line-like), the coincidence check and the
// unoriented direction. Sets fit.centroid, fit.direction and fit.singular_values_mm: all three
// when `all_values` (fit_line), else only the first (the others 0; fit_line_extent).
// The first pass also checks the points (finite, within ±kMaxCoordinateMm: require_finite's
// message when not) and finds max(1, their largest |coordinate|), the coincidence test's scale.
// A template over the weights' type: fit_line's VectorXd, or fit_line_extent's UnitWeights (1 · x
// is x and Σ 1 is n, exactly, so the two agree bit for bit without a vector of ones to read).
template <typename Weights>
void fit_line_core(const detail::Points& points, const Weights& w, bool all_values, LineFit& fit) {
  const Eigen::Index n = points.cols();
  // A NaN or infinity makes a sum non-finite (0 · ∞ is NaN too), so only then, or past the
  // bound, does require_finite look for the point to name.
  const detail::WeightedSums sums = detail::weighted_sums(points.data(), w, n);
  const double max_abs = sums.max_abs;
  if (!(std::isfinite(sums.sx + sums.sy + sums.sz) && max_abs <= detail::kMaxCoordinateMm)) {
    detail::require_finite(points, "fit_line: points");
  }
  fit.centroid = Eigen::Vector3d(sums.sx, sums.sy, sums.sz) / sums.sw;
  const Eigen::Matrix3d scatter = weighted_scatter(points.data(), w, n, fit.centroid);
  const Eigen::Matrix3d full = scatter.selfadjointView<Eigen::Upper>();
  const detail::DominantEigen3 dominant = detail::dominant_eigen3(full);
  double largest = 0.0;
  if (dominant.found) {
    largest = dominant.value;
    fit.direction = dominant.vector;
    if (all_values) fit.singular_values_mm = detail::symmetric_eigenvalues3(scatter).cwiseMax(0.0).cwiseSqrt();
  } else {
    const detail::SymmetricEigen3 eig = detail::symmetric_eigen3(scatter);
    largest = eig.values[0];
    fit.direction = eig.vectors.col(0);
    if (all_values) fit.singular_values_mm = eig.values.cwiseMax(0.0).cwiseSqrt();
  }
  if (!all_values) fit.singular_values_mm = Eigen::Vector3d(std::sqrt(std::max(largest, 0.0)), 0.0, 0.0);
  // Relative to the largest weight, so that scaling all weights (e.g. tiny IRLS weights) does not
  // turn a line into "coincident points". The same λ₁ for both callers, so they agree on it.
  const double scale = max_abs * std::sqrt(sums.max_weight);
  if (!(std::sqrt(std::max(largest, 0.0)) > 1e-12 * scale)) {
    throw DegenerateGeometryError(
        "fit_line: all " + std::to_string(n) +
        " points coincide, so they define no line; trace the groove over its length");
  }
  fit.direction.normalize();
}

// At least 2 points (fit_line's and fit_line_extent's argument check; fit_line_core checks their
// values); their count.
Eigen::Index checked_count(const detail::Points& points) {
  const Eigen::Index n = points.cols();
  if (n < 2) {
    std::ostringstream os;
    os << "fit_line: needs at least 2 points, got " << n;
    throw std::invalid_argument(os.str());
  }
  return n;
}

// fit_line's pass over the points after the core: the perpendicular offsets' lengths
// (distances_mm) and their components in a basis ⊥ the line, whose MAD is sigma_mm; with `Full`
// also the along-line coordinates (projections_mm), rms/mean/max, and the covariance of index and
// coordinate (returned, for the orientation). Without `Full` it is the lean IRLS step of
// fit_line_robust, the same arithmetic for what it computes; `components` is the caller's buffer.
template <bool Full>
double residual_pass(const detail::Points& points, LineFit& fit, std::vector<double>& components) {
  const Eigen::Index n = points.cols();
  if constexpr (Full) fit.projections_mm.resize(n);
  fit.distances_mm.resize(n);
  components.resize(2 * static_cast<std::size_t>(n));
  const Eigen::Matrix<double, 2, 3> basis = detail::perpendicular_basis(fit.direction);
  const double mean_index = 0.5 * static_cast<double>(n - 1);
  // The order covariance by lanes (even / odd index), as fit_line_extent sums it.
  double order_cov[2] = {0.0, 0.0};
  double sum = 0.0, sum_sq = 0.0, max = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d centred = points.col(i) - fit.centroid;
    const double t = along(fit.direction, points.col(i).data(), fit.centroid);
    const Eigen::Vector3d perpendicular = centred - fit.direction * t;
    const double d2 = perpendicular.squaredNorm();
    const double d = std::sqrt(d2);
    fit.distances_mm[i] = d;
    if constexpr (Full) {
      fit.projections_mm[i] = t;
      order_cov[i & 1] += (static_cast<double>(i) - mean_index) * t;
      sum += d;
      sum_sq += d2;
      max = std::max(max, d);
    }
    const Eigen::Vector2d c = basis * perpendicular;
    components[2 * static_cast<std::size_t>(i)] = std::abs(c[0]);
    components[2 * static_cast<std::size_t>(i) + 1] = std::abs(c[1]);
  }
  if constexpr (Full) {
    fit.rms_mm = std::sqrt(sum_sq / static_cast<double>(n));
    fit.mean_mm = sum / static_cast<double>(n);
    fit.max_mm = max;
  }
  fit.sigma_mm = detail::robust_sigma_of_magnitudes(components);
  return order_cov[0] + order_cov[1];
}

// One IRLS step of fit_line_robust: what fit_line(points, w) gives of the centroid, the
// (unoriented) direction, distances_mm and sigma_mm, bit for bit (the same core and pass),
// without its projections, summary statistics and weight check (`w` is the loop's own), in
// buffers the loop reuses. The loop ends with a full fit_line on the last weights.
void irls_step(const detail::Points& points, const Eigen::VectorXd& w, LineFit& step,
               std::vector<double>& components) {
  fit_line_core(points, w, /*all_values=*/false, step);
  residual_pass<false>(points, step, components);
}

}  // namespace

LineFit fit_line(const Eigen::Matrix3Xd& points, const Eigen::VectorXd& weights) {
  return detail::fit_line(detail::points_of(points), weights);
}

LineFit fit_line_robust(const Eigen::Matrix3Xd& points, const RobustOptions& options) {
  return detail::fit_line_robust(detail::points_of(points), options);
}

LineFit detail::fit_line(const Points& points, const Eigen::VectorXd& weights) {
  const Eigen::Index n = checked_count(points);

  LineFit fit;
  fit.weights = detail::checked_weights(weights, n, "fit_line");
  fit_line_core(points, fit.weights, /*all_values=*/true, fit);

  // Flipping the direction below negates the coordinates and leaves the offsets and the
  // components' magnitudes as they are (the basis of −u is that of u up to sign).
  std::vector<double> components;
  const double order_cov = residual_pass<true>(points, fit, components);
  // Orient along the point order: the coordinate must grow with the index on average (the
  // covariance of index and coordinate is not negative).
  if (order_cov < 0.0) {
    fit.direction = -fit.direction;
    fit.projections_mm = -fit.projections_mm;
  }
  fit.t_min_mm = fit.projections_mm.minCoeff();
  fit.t_max_mm = fit.projections_mm.maxCoeff();
  return fit;
}

LineFit detail::fit_line_robust(const Points& points, const RobustOptions& options) {
  validate(options, "fit_line_robust");
  LineFit fit = detail::fit_line(points);
  const Eigen::Index n = points.cols();
  double sigma = options.sigma_mm > 0.0 ? options.sigma_mm : fit.sigma_mm;
  const double k = options.loss_scale;
  const double scale = std::max(1.0, points.cwiseAbs().maxCoeff());
  if (options.loss != RobustLoss::None) {
    // IRLS: each weighted TLS step does not increase Σ ρ(d²/σ²) (the usual majorisation
    // argument); stop when the line no longer moves. The steps are lean (irls_step); the line
    // returned is fit_line's on the last weights.
    Eigen::VectorXd w(n);
    LineFit current, next;
    current.centroid = fit.centroid;
    current.direction = fit.direction;
    current.distances_mm = fit.distances_mm;
    std::vector<double> components;
    for (int iteration = 0; iteration < 100; ++iteration) {
      for (Eigen::Index i = 0; i < n; ++i) {
        const double d = current.distances_mm[i] / sigma;
        w[i] = robust_weight(options.loss, k, d * d);
      }
      if (!(w.maxCoeff() > 0.0)) {
        std::ostringstream os;
        os << "fit_line_robust: every point lies beyond the reach of the " << to_string(options.loss) << " loss (sigma "
           << sigma << " mm, loss_scale " << k << "), so all weights vanish; give a larger sigma_mm or loss_scale";
        throw std::invalid_argument(os.str());
      }
      irls_step(points, w, next, components);
      const double moved = (next.centroid - current.centroid).norm() +
                           scale * (1.0 - std::abs(next.direction.dot(current.direction)));
      std::swap(current, next);
      // σ follows the line (MAD of its residuals), unless it was given.
      if (options.sigma_mm <= 0.0) sigma = current.sigma_mm;
      if (moved <= 1e-13 * scale) break;
    }
    fit = detail::fit_line(points, w);
  }
  // Weights, flags and extent from the final line; σ re-estimated on its residuals.
  if (options.loss != RobustLoss::None) {
    for (Eigen::Index i = 0; i < n; ++i) {
      const double d = fit.distances_mm[i] / sigma;
      fit.weights[i] = robust_weight(options.loss, k, d * d);
    }
  }
  for (Eigen::Index i = 0; i < n; ++i) {
    if (fit.distances_mm[i] > options.outlier_threshold * fit.sigma_mm) fit.outliers.push_back(static_cast<int>(i));
  }
  if (static_cast<Eigen::Index>(fit.outliers.size()) <= n - 2) {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    std::size_t next_flag = 0;
    for (Eigen::Index i = 0; i < n; ++i) {
      if (next_flag < fit.outliers.size() && fit.outliers[next_flag] == i) {
        ++next_flag;
        continue;
      }
      lo = std::min(lo, fit.projections_mm[i]);
      hi = std::max(hi, fit.projections_mm[i]);
    }
    fit.t_min_mm = lo;
    fit.t_max_mm = hi;
  }
  return fit;
}

LineFit detail::fit_line_extent(const Points& points) {
  const Eigen::Index n = checked_count(points);
  LineFit fit;
  fit_line_core(points, detail::UnitWeights{}, /*all_values=*/false, fit);
  // One pass, two points at a time (lanes as in fit_line_core): the along-line coordinates'
  // extremes and their covariance with the point index (the orientation, as in fit_line).
  const double mean_index = 0.5 * static_cast<double>(n - 1);
  const Eigen::Vector3d& c = fit.centroid;
  const Eigen::Vector3d& d = fit.direction;
  const Lanes cx = Lanes::Constant(c[0]), cy = Lanes::Constant(c[1]), cz = Lanes::Constant(c[2]);
  const Lanes dx = Lanes::Constant(d[0]), dy = Lanes::Constant(d[1]), dz = Lanes::Constant(d[2]);
  Lanes cov = Lanes::Zero(), low = Lanes::Constant(std::numeric_limits<double>::infinity()), high = -low;
  Lanes offset(-mean_index, 1.0 - mean_index);  // i − mean_index, exact (half-integers)
  const double* p = points.data();
  Eigen::Index i = 0;
  for (; i + 1 < n; i += 2, p += 6, offset += 2.0) {
    // along(): the same operations in the same order, per lane.
    const Lanes t = (dx * (coordinate_pair(p, 0) - cx) + dy * (coordinate_pair(p, 1) - cy)) +
                    dz * (coordinate_pair(p, 2) - cz);
    cov += offset * t;
    low = low.min(t);
    high = high.max(t);
  }
  double order_cov0 = cov[0];
  double lo = low.minCoeff(), hi = high.maxCoeff();
  if (i < n) {
    const double t = along(d, p, c);
    order_cov0 += (static_cast<double>(i) - mean_index) * t;
    lo = std::min(lo, t);
    hi = std::max(hi, t);
  }
  const double order_cov = order_cov0 + cov[1];
  // Negation is exact: the flipped extremes are fit_line's min/max of the negated coordinates.
  if (order_cov < 0.0) {
    fit.direction = -fit.direction;
    fit.t_min_mm = -hi;
    fit.t_max_mm = -lo;
  } else {
    fit.t_min_mm = lo;
    fit.t_max_mm = hi;
  }
  return fit;
}

double distance_to_line(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d d = b - a;
  const double len = d.norm();
  if (!(len > 0.0)) throw std::invalid_argument("distance_to_line: the two line points coincide");
  return (p - a).cross(d).norm() / len;
}

}  // namespace gbec
