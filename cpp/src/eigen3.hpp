#pragma once
// Internal: the eigen-decomposition of a symmetric 3×3 matrix, for the scatter matrices of the
// line fit and the registration's spread check; not installed.
//
// The SVD of a symmetric positive semi-definite matrix is its eigen-decomposition, so Eigen's
// SelfAdjointEigenSolver (Householder tridiagonalisation and implicit symmetric QL, accurate to
// the rounding of the largest eigenvalue like JacobiSVD) replaces the JacobiSVD the line fit
// used, in ~0.6× its time (bench/bench_core.py times both). Not computeDirect: its closed form
// loses ~1e-12 of the largest eigenvalue in the smallest, which is where the collinearity test
// of register_points (σ₂/σ₁ > 1e-6, i.e. λ₂/λ₁ > 1e-12) looks.

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <limits>

namespace gbec::detail {

struct SymmetricEigen3 {
  Eigen::Vector3d values;   ///< descending
  Eigen::Matrix3d vectors;  ///< unit columns, in the order of `values`
};

/// Eigen-decomposition of the symmetric matrix `a` (only its upper triangle is read).
inline SymmetricEigen3 symmetric_eigen3(const Eigen::Matrix3d& a) {
  const Eigen::Matrix3d full = a.selfadjointView<Eigen::Upper>();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(full);  // ascending
  SymmetricEigen3 out;
  out.values = eig.eigenvalues().reverse();
  out.vectors = eig.eigenvectors().rowwise().reverse();
  return out;
}

/// Eigenvalues of the symmetric matrix `a` (upper triangle read), descending; the same values as
/// symmetric_eigen3's without its eigenvectors.
inline Eigen::Vector3d symmetric_eigenvalues3(const Eigen::Matrix3d& a) {
  const Eigen::Matrix3d full = a.selfadjointView<Eigen::Upper>();
  return Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(full, Eigen::EigenvaluesOnly).eigenvalues().reverse();
}

struct DominantEigen3 {
  bool found = false;       ///< false: not well separated (or not positive); use symmetric_eigen3
  double value = 0.0;       ///< the largest eigenvalue (Rayleigh quotient of `vector`)
  Eigen::Vector3d vector;   ///< its unit eigenvector
};

/// The largest eigenvalue and its eigenvector of a symmetric positive semi-definite matrix whose
/// largest eigenvalue is well separated (a line fit's scatter: λ₂/λ₁ ~ 1e-3 and below), by power
/// iteration: three squarings (so a start from the dominant column of a⁸), then multiplications
/// until the residual |a v − λ v| is at most 1e-15 λ (at most four, so it converges whenever
/// λ₂/λ₁ ≲ 0.05), accepted only if λ₂ + λ₃ ≤ λ₁ / 2 (then the residual bounds the angle error
/// by 2e-15 rad). As accurate as the QL solver's eigenvector, in about a fifth of its time.
/// `found` is false otherwise (no positive diagonal, not finite, not separated, no convergence),
/// and the caller falls back to symmetric_eigen3. `a`: the full symmetric matrix.
inline DominantEigen3 dominant_eigen3(const Eigen::Matrix3d& a) {
  DominantEigen3 out;
  const double scale = a.diagonal().maxCoeff();
  if (!(scale > 0.0) || !(scale <= std::numeric_limits<double>::max())) return out;
  const Eigen::Matrix3d m = a / scale;  // entries within [-1, 1] (positive semi-definite)
  Eigen::Matrix3d p = m * m;
  p = (p * p).eval();
  p = (p * p).eval();  // m⁸: its dominant column is the start
  Eigen::Index k = 0;
  p.diagonal().maxCoeff(&k);
  const double start_norm = p.col(k).norm();
  if (!(start_norm > 0.0)) return out;
  Eigen::Vector3d v = p.col(k) / start_norm;
  for (int iteration = 0; iteration < 4; ++iteration) {
    const Eigen::Vector3d w = m * v;
    const double lambda = v.dot(w);
    const double residual = (w - lambda * v).norm();
    const double w_norm = w.norm();
    if (!(w_norm > 0.0)) return out;
    v = w / w_norm;
    if (residual <= 1e-15 * lambda) {
      // Separated: λ₂ + λ₃ = trace − λ₁ ≤ λ₁ / 2, so the residual bounds the angle (≤ 2e-15 rad).
      if (!(m.trace() - lambda <= 0.5 * lambda)) return out;
      out.found = true;
      out.value = lambda * scale;
      out.vector = v;
      return out;
    }
  }
  return out;
}

}  // namespace gbec::detail
