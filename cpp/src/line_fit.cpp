#include <gbec/errors.hpp>
#include <gbec/line_fit.hpp>

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <cmath>
#include <sstream>

#include "checks.hpp"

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
  const double scale = std::max(1.0, points.cwiseAbs().maxCoeff());
  if (fit.singular_values_mm[0] <= 1e-12 * scale) {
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
  return fit;
}

double distance_to_line(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d d = b - a;
  const double len = d.norm();
  if (!(len > 0.0)) throw std::invalid_argument("distance_to_line: the two line points coincide");
  return (p - a).cross(d).norm() / len;
}

}  // namespace gbec
