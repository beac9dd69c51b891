#pragma once
// Internal helpers for argument checks and messages; not installed.

#include <Eigen/Core>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace gbec::detail {

template <typename Derived>
void require_finite(const Eigen::DenseBase<Derived>& m, const std::string& what) {
  if (!m.allFinite()) {
    for (Eigen::Index j = 0; j < m.cols(); ++j) {
      for (Eigen::Index i = 0; i < m.rows(); ++i) {
        if (!std::isfinite(m(i, j))) {
          std::ostringstream os;
          os << what << " contains a non-finite value (" << m(i, j) << ") at point " << j;
          throw std::invalid_argument(os.str());
        }
      }
    }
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
