#include <gbec/errors.hpp>
#include <gbec/line_fit.hpp>

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <cmath>
#include <limits>
#include <sstream>

#include "checks.hpp"
#include "perpendicular.hpp"

namespace gbec {

LineFit fit_line(const Eigen::Matrix3Xd& points, const Eigen::VectorXd& weights) {
  const Eigen::Index n = points.cols();
  if (n < 2) {
    std::ostringstream os;
    os << "fit_line: needs at least 2 points, got " << n;
    throw std::invalid_argument(os.str());
  }
  detail::require_finite(points, "fit_line: points");
  const Eigen::VectorXd w = detail::checked_weights(weights, n, "fit_line");

  LineFit fit;
  fit.centroid = points * w / w.sum();
  const Eigen::Matrix3Xd centred = points.colwise() - fit.centroid;
  const Eigen::Matrix3d scatter = centred * w.asDiagonal() * centred.transpose();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(scatter, Eigen::ComputeFullU);
  fit.singular_values_mm = svd.singularValues().cwiseMax(0.0).cwiseSqrt();
  // Relative to the largest weight, so that scaling all weights (e.g. tiny IRLS weights) does not
  // turn a line into "coincident points".
  const double scale = std::max(1.0, points.cwiseAbs().maxCoeff()) * std::sqrt(w.maxCoeff());
  if (!(fit.singular_values_mm[0] > 1e-12 * scale)) {
    throw DegenerateGeometryError(
        "fit_line: all " + std::to_string(n) +
        " points coincide, so they define no line; trace the groove over its length");
  }
  fit.direction = svd.matrixU().col(0).normalized();

  fit.projections_mm = (fit.direction.transpose() * centred).transpose();
  // Orient along the point order: the coordinate must grow with the index on average.
  const Eigen::VectorXd index = Eigen::VectorXd::LinSpaced(n, 0.0, static_cast<double>(n - 1));
  const double order_cov = (index.array() - index.mean()).matrix().dot(fit.projections_mm);
  if (order_cov < 0.0) {
    fit.direction = -fit.direction;
    fit.projections_mm = -fit.projections_mm;
  }

  const Eigen::Matrix3Xd perpendicular = centred - fit.direction * fit.projections_mm.transpose();
  fit.distances_mm = perpendicular.colwise().norm().transpose();
  fit.rms_mm = std::sqrt(fit.distances_mm.squaredNorm() / static_cast<double>(n));
  fit.mean_mm = fit.distances_mm.mean();
  fit.max_mm = fit.distances_mm.maxCoeff();
  fit.t_min_mm = fit.projections_mm.minCoeff();
  fit.t_max_mm = fit.projections_mm.maxCoeff();
  fit.weights = w;
  const Eigen::Matrix2Xd components = detail::perpendicular_basis(fit.direction) * perpendicular;
  fit.sigma_mm = robust_sigma_mm(components.reshaped());
  return fit;
}

LineFit fit_line_robust(const Eigen::Matrix3Xd& points, const RobustOptions& options) {
  validate(options, "fit_line_robust");
  LineFit fit = fit_line(points);
  const Eigen::Index n = points.cols();
  double sigma = options.sigma_mm > 0.0 ? options.sigma_mm : fit.sigma_mm;
  const double k = options.loss_scale;
  const double scale = std::max(1.0, points.cwiseAbs().maxCoeff());
  if (options.loss != RobustLoss::None) {
    // IRLS: each weighted TLS step does not increase Σ ρ(d²/σ²) (the usual majorisation
    // argument); stop when the line no longer moves.
    for (int iteration = 0; iteration < 100; ++iteration) {
      Eigen::VectorXd w(n);
      for (Eigen::Index i = 0; i < n; ++i) {
        const double d = fit.distances_mm[i] / sigma;
        w[i] = robust_weight(options.loss, k, d * d);
      }
      if (!(w.maxCoeff() > 0.0)) {
        std::ostringstream os;
        os << "fit_line_robust: every point lies beyond the reach of the " << to_string(options.loss) << " loss (sigma "
           << sigma << " mm, loss_scale " << k << "), so all weights vanish; give a larger sigma_mm or loss_scale";
        throw std::invalid_argument(os.str());
      }
      LineFit next = fit_line(points, w);
      const double moved = (next.centroid - fit.centroid).norm() +
                           scale * (1.0 - std::abs(next.direction.dot(fit.direction)));
      fit = std::move(next);
      // σ follows the line (MAD of its residuals), unless it was given.
      if (options.sigma_mm <= 0.0) sigma = fit.sigma_mm;
      if (moved <= 1e-13 * scale) break;
    }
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

double distance_to_line(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d d = b - a;
  const double len = d.norm();
  if (!(len > 0.0)) throw std::invalid_argument("distance_to_line: the two line points coincide");
  return (p - a).cross(d).norm() / len;
}

}  // namespace gbec
