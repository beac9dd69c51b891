#pragma once
// Internal: an orthonormal basis of the plane perpendicular to a direction; not installed.

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace gbec::detail {

/// Rows v1, v2: unit vectors with v1 ⊥ v2 ⊥ u (u unit). Deterministic in u.
inline Eigen::Matrix<double, 2, 3> perpendicular_basis(const Eigen::Vector3d& u) {
  Eigen::Index i = 0;
  u.cwiseAbs().minCoeff(&i);
  const Eigen::Vector3d v1 = u.cross(Eigen::Vector3d::Unit(i)).normalized();
  const Eigen::Vector3d v2 = u.cross(v1);
  Eigen::Matrix<double, 2, 3> B;
  B.row(0) = v1.transpose();
  B.row(1) = v2.transpose();
  return B;
}

}  // namespace gbec::detail
