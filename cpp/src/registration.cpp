#include <gbec/errors.hpp>
#include <gbec/registration.hpp>

#include <Eigen/SVD>
#include <sstream>

#include "checks.hpp"
#include "eigen3.hpp"

namespace gbec {
namespace {

// Singular values (descending) of the weighted, centred points, from the eigenvalues of their
// scatter matrix (upper triangle given); throws if rank < 2.
Eigen::Vector3d check_spread(const Eigen::Matrix3d& scatter, double sqrt_w_max, const char* side,
                             const RegistrationOptions& options) {
  const Eigen::Vector3d sv = detail::symmetric_eigenvalues3(scatter).cwiseMax(0.0).cwiseSqrt();
  // Relative to the largest weight: scaling every weight must not make the points "coincident".
  const bool coincident = !(sv[0] > options.coincident_tolerance_mm * sqrt_w_max);
  if (coincident || !(sv[1] > options.collinearity_tolerance * sv[0])) {
    std::ostringstream os;
    os << "register_points: the " << side << " points are "
       << (coincident ? "coincident" : "collinear") << " (singular values of the centred points "
       << detail::format_vector(sv)
       << " mm), so a rotation about their line is undetermined; use at least 3 non-collinear points";
    throw DegenerateGeometryError(os.str());
  }
  return sv;
}

void add_upper(Eigen::Matrix3d& m, double w, const Eigen::Vector3d& a) {
  const Eigen::Vector3d wa = w * a;
  m(0, 0) += wa[0] * a[0];
  m(0, 1) += wa[0] * a[1];
  m(0, 2) += wa[0] * a[2];
  m(1, 1) += wa[1] * a[1];
  m(1, 2) += wa[1] * a[2];
  m(2, 2) += wa[2] * a[2];
}

}  // namespace

RegistrationResult register_points(const Eigen::Matrix3Xd& source, const Eigen::Matrix3Xd& target,
                                   const Eigen::VectorXd& weights,
                                   const RegistrationOptions& options) {
  const Eigen::Index n = source.cols();
  if (target.cols() != n) {
    std::ostringstream os;
    os << "register_points: source has " << n << " points but target has " << target.cols();
    throw std::invalid_argument(os.str());
  }
  if (n < 3) {
    std::ostringstream os;
    os << "register_points: needs at least 3 point pairs, got " << n;
    throw std::invalid_argument(os.str());
  }
  detail::require_finite(source, "register_points: source");
  detail::require_finite(target, "register_points: target");
  // Unweighted (the calibration's case): no weight vector at all.
  const bool unit = weights.size() == 0;
  const Eigen::VectorXd w = unit ? Eigen::VectorXd() : detail::checked_weights(weights, n, "register_points");
  auto weight = [&](Eigen::Index i) { return unit ? 1.0 : w[i]; };
  const double w_sum = unit ? static_cast<double>(n) : w.sum();

  const Eigen::Vector3d source_mean = (unit ? Eigen::Vector3d(source.rowwise().sum()) : Eigen::Vector3d(source * w)) / w_sum;
  const Eigen::Vector3d target_mean = (unit ? Eigen::Vector3d(target.rowwise().sum()) : Eigen::Vector3d(target * w)) / w_sum;
  // One pass: the two scatter matrices (spread checks) and the cross-covariance
  // H = Σ w_i s_i q_iᵀ of the centred points.
  Eigen::Matrix3d scatter_s = Eigen::Matrix3d::Zero(), scatter_q = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (Eigen::Index i = 0; i < n; ++i) {
    const double wi = weight(i);
    const Eigen::Vector3d s = source.col(i) - source_mean;
    const Eigen::Vector3d q = target.col(i) - target_mean;
    add_upper(scatter_s, wi, s);
    add_upper(scatter_q, wi, q);
    H.noalias() += (wi * s) * q.transpose();
  }
  const double sqrt_w_max = unit ? 1.0 : std::sqrt(w.maxCoeff());

  RegistrationResult result;
  result.source_singular_values_mm = check_spread(scatter_s, sqrt_w_max, "source", options);
  check_spread(scatter_q, sqrt_w_max, "target", options);

  // H = U Σ Vᵀ; R = V diag(1, 1, det(V Uᵀ)) Uᵀ. That is nearest_rotation(Hᵀ), but from the SVD of
  // H itself: the SVD of the transpose rounds differently, and the refinement started from this
  // result would notice in its last digits.
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0.0) D(2, 2) = -1.0;
  const Eigen::Matrix3d R = svd.matrixV() * D * svd.matrixU().transpose();

  result.T_target_source.linear() = R;
  result.T_target_source.translation() = target_mean - R * source_mean;
  result.residuals_mm.resize(n);
  double ss = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double r = (result.T_target_source * Eigen::Vector3d(source.col(i)) - target.col(i)).norm();
    result.residuals_mm[i] = r;
    ss += weight(i) * r * r;
  }
  result.fre_mm = std::sqrt(ss / w_sum);
  return result;
}

Eigen::Matrix3d nearest_rotation(const Eigen::Matrix3d& M) {
  if (!M.allFinite()) throw std::invalid_argument("nearest_rotation: the matrix contains a non-finite value");
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0) D(2, 2) = -1.0;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

}  // namespace gbec
