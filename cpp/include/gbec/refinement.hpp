#pragma once
/// @file refinement.hpp
/// Robust point-to-line refinement of T_eff_marker (CalibrationMethod::Refine) and the
/// observability check it runs first.
///
/// The paper's grooves method registers points sampled between the extreme projections of each
/// fitted line, so a trace that stops short of a groove end shifts the result along the groove,
/// and one probe slip pulls the line fit. Refine instead uses every digitized point for what it
/// measures, its distance to the CAD groove line, and minimises over T = T_eff_marker
///
///   ½ Σ_grooves Σ_points ρ(‖B_g (T p − a_g)‖² / σ²) + ½ Σ_landmarks ρ(‖T q − l‖² / σ_l²)
///   [+ ½ Σ_grooves ((u_g·(T p_first − a_g))² + (u_g·(T p_last − a_g) − L_g)²) / σ_e²]
///
/// (B_g: 2×3 orthonormal rows ⊥ the CAD direction u_g, a_g the CAD start, L_g the length; ρ the
/// robust loss of RobustOptions; the bracket is the optional weak endpoint constraint on the two
/// extreme digitized points of each groove). The rotation lives on SO(3) as a unit quaternion with
/// Ceres' EigenQuaternionManifold, the translation in R³; Levenberg–Marquardt, dense QR.
/// σ defaults to the MAD estimate of the starting fit's residual components.

#include <gbec/calibration.hpp>
#include <gbec/uncertainty.hpp>

namespace gbec {

/// Observability of T_eff_marker from every digitized groove point (point-to-CAD-line) and
/// landmark (point-to-point) at the pose `T_eff_marker`, as the refine method checks it.
/// @throws std::invalid_argument like calibrate (unknown names, non-finite points), tolerance ≤ 0.
Observability analyse_observability(const ToolModel& tool, const Digitization& digitization,
                                    const Eigen::Isometry3d& T_eff_marker, double tolerance = 1e-8);

}  // namespace gbec
