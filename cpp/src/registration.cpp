#include <gbec/errors.hpp>
#include <gbec/registration.hpp>

#include <Eigen/SVD>
#include <sstream>

#include "checks.hpp"
#include "eigen3.hpp"
#include "lanes.hpp"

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

using detail::coordinate_pair;
using detail::Lanes;

// One pass over the centred pairs (lanes): the scatter of each side (the spread checks) and the
// cross-covariance H = Σ wᵢ sᵢ qᵢᵀ. `w` null: unit weights.
struct Moments {
  Eigen::Matrix3d scatter_source, scatter_target, H;
};

Moments centred_moments(const Eigen::Matrix3Xd& source, const Eigen::Matrix3Xd& target, const double* w,
                        const Eigen::Vector3d& source_mean, const Eigen::Vector3d& target_mean) {
  const Eigen::Index n = source.cols();
  detail::UpperLanes ss, qq;
  Lanes h[3][3];
  for (auto& row : h) {
    for (Lanes& e : row) e = Lanes::Zero();
  }
  auto add = [&](const Lanes& wi, const Lanes (&s)[3], const Lanes (&q)[3]) {
    ss.add(wi, s[0], s[1], s[2]);
    qq.add(wi, q[0], q[1], q[2]);
    for (int r = 0; r < 3; ++r) {
      const Lanes ws = wi * s[r];
      for (int c = 0; c < 3; ++c) h[r][c] += ws * q[c];
    }
  };
  const double* ps = source.data();
  const double* pq = target.data();
  Eigen::Index i = 0;
  for (; i + 1 < n; i += 2, ps += 6, pq += 6) {
    const Lanes s[3] = {coordinate_pair(ps, 0) - source_mean[0], coordinate_pair(ps, 1) - source_mean[1],
                        coordinate_pair(ps, 2) - source_mean[2]};
    const Lanes q[3] = {coordinate_pair(pq, 0) - target_mean[0], coordinate_pair(pq, 1) - target_mean[1],
                        coordinate_pair(pq, 2) - target_mean[2]};
    add(w ? Lanes(w[i], w[i + 1]) : Lanes::Ones(), s, q);
  }
  if (i < n) {
    // The last pair of an odd count, in lane 0 (lane 1 adds 0 · 0).
    const Lanes s[3] = {Lanes(ps[0] - source_mean[0], 0.0), Lanes(ps[1] - source_mean[1], 0.0),
                        Lanes(ps[2] - source_mean[2], 0.0)};
    const Lanes q[3] = {Lanes(pq[0] - target_mean[0], 0.0), Lanes(pq[1] - target_mean[1], 0.0),
                        Lanes(pq[2] - target_mean[2], 0.0)};
    add(Lanes(w ? w[i] : 1.0, 0.0), s, q);
  }
  Moments m{ss.sum(), qq.sum(), Eigen::Matrix3d()};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) m.H(r, c) = h[r][c][0] + h[r][c][1];
  }
  return m;
}

// The residuals |T sᵢ − qᵢ| into `residuals` and Σ wᵢ rᵢ², by lanes.
double residual_pass(const Eigen::Matrix3Xd& source, const Eigen::Matrix3Xd& target, const double* w,
                     const Eigen::Isometry3d& T, Eigen::VectorXd& residuals) {
  const Eigen::Index n = source.cols();
  residuals.resize(n);
  const Eigen::Matrix3d R = T.linear();
  const Eigen::Vector3d t = T.translation();
  auto residual = [&](const Lanes& x, const Lanes& y, const Lanes& z, const Lanes& qx, const Lanes& qy,
                      const Lanes& qz) {
    const Lanes ex = ((R(0, 0) * x + R(0, 1) * y) + R(0, 2) * z + t[0]) - qx;
    const Lanes ey = ((R(1, 0) * x + R(1, 1) * y) + R(1, 2) * z + t[1]) - qy;
    const Lanes ez = ((R(2, 0) * x + R(2, 1) * y) + R(2, 2) * z + t[2]) - qz;
    return Lanes(((ex * ex + ey * ey) + ez * ez).sqrt());
  };
  const double* ps = source.data();
  const double* pq = target.data();
  Lanes ss = Lanes::Zero();
  Eigen::Index i = 0;
  for (; i + 1 < n; i += 2, ps += 6, pq += 6) {
    const Lanes r = residual(coordinate_pair(ps, 0), coordinate_pair(ps, 1), coordinate_pair(ps, 2),
                             coordinate_pair(pq, 0), coordinate_pair(pq, 1), coordinate_pair(pq, 2));
    residuals[i] = r[0];
    residuals[i + 1] = r[1];
    ss += (w ? Lanes(w[i], w[i + 1]) : Lanes::Ones()) * r * r;
  }
  double ss0 = ss[0];
  if (i < n) {
    const Lanes r = residual(Lanes::Constant(ps[0]), Lanes::Constant(ps[1]), Lanes::Constant(ps[2]),
                             Lanes::Constant(pq[0]), Lanes::Constant(pq[1]), Lanes::Constant(pq[2]));
    residuals[i] = r[0];
    ss0 += (w ? w[i] : 1.0) * r[0] * r[0];
  }
  return ss0 + ss[1];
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
  // Unweighted (the calibration's case): no weight vector at all, and the finiteness check and
  // the sums of the means in one pass per side (require_finite names a bad point).
  const bool unit = weights.size() == 0;
  Eigen::Vector3d source_mean, target_mean;
  Eigen::VectorXd w;
  double w_sum = static_cast<double>(n);
  if (unit) {
    const detail::WeightedSums s = detail::weighted_sums(source.data(), detail::UnitWeights{}, n);
    const detail::WeightedSums q = detail::weighted_sums(target.data(), detail::UnitWeights{}, n);
    if (!(std::isfinite(s.sx + s.sy + s.sz) && s.max_abs <= detail::kMaxCoordinateMm)) {
      detail::require_finite(source, "register_points: source");
    }
    if (!(std::isfinite(q.sx + q.sy + q.sz) && q.max_abs <= detail::kMaxCoordinateMm)) {
      detail::require_finite(target, "register_points: target");
    }
    source_mean = Eigen::Vector3d(s.sx, s.sy, s.sz) / w_sum;
    target_mean = Eigen::Vector3d(q.sx, q.sy, q.sz) / w_sum;
  } else {
    detail::require_finite(source, "register_points: source");
    detail::require_finite(target, "register_points: target");
    w = detail::checked_weights(weights, n, "register_points");
    w_sum = w.sum();
    source_mean = source * w / w_sum;
    target_mean = target * w / w_sum;
  }
  const double* wp = unit ? nullptr : w.data();
  const Moments moments = centred_moments(source, target, wp, source_mean, target_mean);
  const double sqrt_w_max = unit ? 1.0 : std::sqrt(w.maxCoeff());

  RegistrationResult result;
  result.source_singular_values_mm = check_spread(moments.scatter_source, sqrt_w_max, "source", options);
  check_spread(moments.scatter_target, sqrt_w_max, "target", options);
  const Eigen::Matrix3d& H = moments.H;

  // H = U Σ Vᵀ; R = V diag(1, 1, det(V Uᵀ)) Uᵀ. That is nearest_rotation(Hᵀ), but from the SVD of
  // H itself: the SVD of the transpose rounds differently, and the refinement started from this
  // result would notice in its last digits.
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0.0) D(2, 2) = -1.0;
  const Eigen::Matrix3d R = svd.matrixV() * D * svd.matrixU().transpose();

  result.T_target_source.linear() = R;
  result.T_target_source.translation() = target_mean - R * source_mean;
  const double ss = residual_pass(source, target, wp, result.T_target_source, result.residuals_mm);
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
