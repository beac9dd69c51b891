#pragma once
// Internal helpers for argument checks and messages; not installed.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>

namespace gbec::detail {

/// Largest coordinate magnitude accepted, mm (10^6 km). Beyond it squared distances and scatter
/// matrices leave double range and the geometry checks would misreport such input as coincident.
inline constexpr double kMaxCoordinateMm = 1e12;

/// Throws std::invalid_argument naming `what` and the point unless every coordinate of `m`
/// (a 3×N matrix of points, mm) is finite and within ±kMaxCoordinateMm. `what` is anything a
/// stream prints (a literal costs no std::string on the usual, passing, path).
template <typename Derived, typename What>
void require_finite(const Eigen::DenseBase<Derived>& m, const What& what) {
  // One vectorised pass for the usual case (a NaN fails the comparison); the loop below finds
  // and names the offending point. Plain (contiguous) matrices are read as one flat array, so
  // the pass does not go three coordinates at a time.
  if constexpr (std::is_base_of_v<Eigen::PlainObjectBase<Derived>, Derived>) {
    // Two vectorised reductions: a NaN or infinity makes the sum non-finite; the bound is on the
    // largest magnitude (the loop below also catches what a sum could hide).
    const Eigen::Map<const Eigen::ArrayXd> flat(m.derived().data(), m.size());
    if (m.size() == 0 || (std::isfinite(flat.sum()) && flat.abs().maxCoeff() <= kMaxCoordinateMm)) return;
  } else {
    if ((m.derived().array().abs() <= kMaxCoordinateMm).all()) return;
  }
  for (Eigen::Index j = 0; j < m.cols(); ++j) {
    for (Eigen::Index i = 0; i < m.rows(); ++i) {
      const double v = m(i, j);
      if (!std::isfinite(v)) {
        std::ostringstream os;
        os << what << " contains a non-finite value (" << v << ") at point " << j;
        throw std::invalid_argument(os.str());
      }
      if (std::abs(v) > kMaxCoordinateMm) {
        std::ostringstream os;
        os << what << " has a coordinate of " << v << " mm at point " << j << ", beyond the " << kMaxCoordinateMm
           << " mm that gbec accepts; coordinates are millimetres (check the units)";
        throw std::invalid_argument(os.str());
      }
    }
  }
}

/// The same bound for the translation of a pose, naming `what` (e.g. "T_base_eff[3]").
inline void require_translation(const Eigen::Vector3d& t, const std::string& what) {
  if (t.cwiseAbs().maxCoeff() > kMaxCoordinateMm) {
    std::ostringstream os;
    os << what << " has a translation of " << t.cwiseAbs().maxCoeff() << " mm, beyond the " << kMaxCoordinateMm
       << " mm that gbec accepts; translations are millimetres (check the units)";
    throw std::invalid_argument(os.str());
  }
}

/// Throws std::invalid_argument naming `what` unless T is finite, within the translation bound and
/// rigid (orthonormal rotation with det +1, to 1e-6).
inline void require_rigid(const Eigen::Isometry3d& T, const std::string& what) {
  if (!T.matrix().allFinite()) throw std::invalid_argument(what + " contains a non-finite value");
  require_translation(T.translation(), what);
  const Eigen::Matrix3d R = T.linear();
  if (!((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-6 && R.determinant() > 0.0)) {
    throw std::invalid_argument(what + " must be rigid (orthonormal rotation with det +1)");
  }
}

/// Validates optional weights for n points; returns them (ones when empty).
inline Eigen::VectorXd checked_weights(const Eigen::VectorXd& weights, Eigen::Index n,
                                       const std::string& who) {
  if (weights.size() == 0) return Eigen::VectorXd::Ones(n);
  if (weights.size() != n) {
    std::ostringstream os;
    os << who << ": got " << weights.size() << " weights for " << n << " points";
    throw std::invalid_argument(os.str());
  }
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!std::isfinite(weights[i]) || weights[i] < 0.0) {
      std::ostringstream os;
      os << who << ": weight " << i << " is " << weights[i] << "; weights must be finite and >= 0";
      throw std::invalid_argument(os.str());
    }
  }
  if (!(weights.sum() > 0.0)) throw std::invalid_argument(who + ": all weights are zero");
  return weights;
}

inline std::string format_vector(const Eigen::Vector3d& v) {
  std::ostringstream os;
  os.precision(6);
  os << "[" << v[0] << ", " << v[1] << ", " << v[2] << "]";
  return os.str();
}

}  // namespace gbec::detail
