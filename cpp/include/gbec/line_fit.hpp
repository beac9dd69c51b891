#pragma once
/// @file line_fit.hpp
/// Total-least-squares 3D line fit (the SVD line regression of GBEC, Liu et al. §III-B).

#include <gbec/robust.hpp>

#include <Eigen/Core>
#include <vector>

namespace gbec {

/// A fitted line `x(t) = centroid + t·direction` and how the points sit around it (all mm).
struct LineFit {
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();   ///< (weighted) centroid of the points
  /// Unit direction; its sign follows the point order: the along-line coordinate grows from the
  /// first points towards the last ones (non-negative covariance of index and coordinate).
  Eigen::Vector3d direction = Eigen::Vector3d::UnitX();
  Eigen::VectorXd distances_mm;    ///< perpendicular distance of each point to the line, (N)
  Eigen::VectorXd projections_mm;  ///< along-line coordinate t_i = direction·(p_i − centroid), (N)
  double rms_mm = 0.0;             ///< RMS of distances_mm
  double mean_mm = 0.0;            ///< mean of distances_mm
  double max_mm = 0.0;             ///< max of distances_mm
  /// Smallest / largest projection (the digitized extent). The robust fit takes them over the
  /// points it did not flag, so a slip beyond a groove end does not stretch the extent.
  double t_min_mm = 0.0;
  double t_max_mm = 0.0;
  /// Per-point weights of the final fit, (N): the given weights for fit_line (ones by default),
  /// the IRLS weights ρ'(d²/σ²) ∈ (0, 1] for fit_line_robust.
  Eigen::VectorXd weights;
  /// Robust per-axis σ of the perpendicular residual components (mm; MAD, see robust_sigma_mm).
  double sigma_mm = 0.0;
  /// Indices of the points farther than outlier_threshold·sigma_mm from the line (robust fit
  /// only; empty for fit_line).
  std::vector<int> outliers;
  /// Singular values (descending) of the centred point matrix; [1]/[0] tells how line-like.
  Eigen::Vector3d singular_values_mm = Eigen::Vector3d::Zero();

  /// Point on the line at coordinate t (mm).
  Eigen::Vector3d point_at(double t_mm) const { return centroid + t_mm * direction; }
  /// Orthogonal projection of p onto the line.
  Eigen::Vector3d project(const Eigen::Vector3d& p) const {
    return centroid + direction.dot(p - centroid) * direction;
  }
  /// Length of the digitized extent, t_max − t_min (mm).
  double extent_mm() const { return t_max_mm - t_min_mm; }
};

/// Fit a line to 3×N points (N ≥ 2) by total least squares: the direction is the first right
/// singular vector of the centred points, which minimises Σ w_i d⊥(p_i)².
/// @param weights N non-negative weights, or empty for equal weights.
/// @throws std::invalid_argument fewer than 2 points, non-finite values, bad weights.
/// @throws DegenerateGeometryError all points coincident (no direction).
LineFit fit_line(const Eigen::Matrix3Xd& points, const Eigen::VectorXd& weights = Eigen::VectorXd());

/// Robust line fit: iteratively reweighted total least squares with the loss of `options`
/// (weights ρ'(d_i²/σ²), σ = options.sigma_mm or the MAD estimate of the current line's residuals,
/// updated every iteration), then flags the points beyond options.outlier_threshold robust σ of the
/// final line (σ re-estimated by MAD). With RobustLoss::None it equals fit_line (and still flags).
/// @throws like fit_line, and std::invalid_argument for invalid options.
LineFit fit_line_robust(const Eigen::Matrix3Xd& points, const RobustOptions& options = {});

/// Perpendicular distance (mm) of p to the infinite line through a and b (a ≠ b).
double distance_to_line(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b);

}  // namespace gbec
