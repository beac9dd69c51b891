#pragma once
/// @file uncertainty.hpp
/// How well a calibration is determined: observability of T_eff_marker from the information
/// matrix of the point-to-line / point-to-point problem, and first-order error propagation.
///
/// Pose perturbation used throughout (the order of every 6-vector and 6×6 matrix here):
///   ξ = [δθx, δθy, δθz (rad), δtx, δty, δtz (mm)],
///   R = Exp([δθ]×) · R̂   (a LEFT perturbation: δθ is a small rotation about the axes of the
///                          end-effector frame),
///   t = t̂ + δt           (the translation of T_eff_marker, end-effector frame, mm).
/// A point p_marker then moves in the end-effector frame by δθ × (x̂ − t̂) + δt, x̂ = T̂·p_marker.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>
#include <vector>

namespace gbec {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

/// Which pose directions the digitized features constrain.
///
/// Computed from the information matrix JᵀJ of the point-to-line (grooves) and point-to-point
/// (landmarks) residuals in mm, with unit weights, re-parametrised so that its eigenvalues are
/// comparable across rotation and translation: ξ_obs = [L·δθ (mm), δc (mm)], δθ the rotation about
/// `centre_mm` (the centroid of the features) and L = `length_scale_mm` (their RMS distance from
/// it). An eigenvalue is then the effective number of point measurements that pin that direction
/// (1-σ ≈ σ_point/√λ mm at distance L).
struct Observability {
  Vector6d eigenvalues = Vector6d::Zero();    ///< ascending
  Matrix6d eigenvectors = Matrix6d::Identity();  ///< columns, in ξ_obs, same order
  Eigen::Vector3d centre_mm = Eigen::Vector3d::Zero();  ///< end-effector frame
  double length_scale_mm = 1.0;
  /// Directions with eigenvalue ≤ tolerance · largest count as unconstrained.
  double tolerance = 1e-8;
  int rank = 0;  ///< number of constrained directions (6 = fully observable)
  /// The unconstrained directions in words, end-effector frame, e.g.
  /// "translation along [0.000, 0.000, 1.000]" or
  /// "rotation about the axis through [0.0, 0.0, 0.0] mm along [0.000, 0.000, 1.000]".
  std::vector<std::string> free_directions;
  /// The same directions as twists in the order documented above (velocity of a point x of the
  /// end-effector frame: ω × x + v for [ω; v]), unit norm of [L·ω; v].
  std::vector<Vector6d> free_twists;

  bool observable() const { return rank == 6; }
  /// One line: rank, smallest eigenvalues and the free directions.
  std::string summary() const;
};

/// 3×3 covariance (mm²) of where the estimate puts a point of interest `point_eff` (e.g. the coil
/// centre, a drill tip; end-effector frame, mm): J Σ Jᵀ with J = [−[point_eff − t̂]×, I].
/// @param covariance 6×6 in the order above.
Eigen::Matrix3d target_covariance(const Matrix6d& covariance, const Eigen::Isometry3d& T_eff_marker,
                                  const Eigen::Vector3d& point_eff);

/// Fitzpatrick, West & Maurer (1998, IEEE TMI 17(5)) for paired-point registration with isotropic FLE:
///   TRE²(r) ≈ FLE²/N · (1 + ⅓ Σ_k d_k²/f_k²),
/// d_k = distance of r from the k-th principal axis of the fiducials, f_k = RMS distance of the
/// fiducials from that axis. Returns the RMS TRE (mm).
/// @param fiducials_mm 3×N (N ≥ 3, not collinear) fiducials in the frame of `target_mm`.
/// @param fle_rms_mm   RMS fiducial localisation error (3-D, mm): √(3)·σ for per-axis σ.
/// @throws std::invalid_argument fewer than 3 fiducials, negative FLE, non-finite input.
/// @throws DegenerateGeometryError collinear fiducials.
double fitzpatrick1998_tre_mm(const Eigen::Matrix3Xd& fiducials_mm, double fle_rms_mm,
                              const Eigen::Vector3d& target_mm);

}  // namespace gbec
