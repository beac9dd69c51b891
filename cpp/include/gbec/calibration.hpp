#pragma once
/// @file calibration.hpp
/// Geometry-based hand-eye calibration (GBEC, Liu et al.): from a probe digitization of the
/// attachment's landmarks and grooves, expressed in the tool marker's frame, to T_eff_marker.

#include <gbec/digitization.hpp>
#include <gbec/line_fit.hpp>
#include <gbec/observability.hpp>
#include <gbec/refinement.hpp>
#include <gbec/robust.hpp>
#include <gbec/tool_model.hpp>
#include <gbec/uncertainty.hpp>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <optional>
#include <string>
#include <vector>

namespace gbec {

enum class CalibrationMethod {
  Landmarks,  ///< paired-point registration of the digitized landmarks to the CAD landmarks
  Grooves,    ///< the paper's method (§III-B): line fit, sample, pair with the CAD groove, register
  Combined,   ///< landmarks and groove samples in one registration
  /// Robust point-to-line / point-to-point least squares over every digitized point, started
  /// from the closed-form result (combined, grooves or landmarks: whatever was digitized); see
  /// refinement.hpp.
  Refine,
};

/// How the grooves method decides which end of a fitted line is the CAD start.
enum class GrooveOrientation {
  DigitizationOrder,  ///< the first digitized points lie near the CAD start (the default)
  BestFit,            ///< choose the per-groove directions that minimise the FRE
};

/// How much of the CalibrationResult calibrate() computes.
enum class ReportDetail {
  /// Everything: per-groove and per-landmark reports, FLE, σ, outlier flags, observability,
  /// covariance (the default).
  Full,
  /// Only T_eff_marker, method, fre_mm and num_pairs, bit-identical to Full's; every other field
  /// stays empty (result.report says so). The grooves' lines are fitted by a lean pass (centroid,
  /// scatter, direction, extent; no per-point arrays or σ medians) unless `robust`. For a loop
  /// that recalibrates and only needs the transform. Closed-form methods only (not Refine).
  Transform,
};

/// Largest samples_per_groove accepted: more samples add no information (they lie on one fitted
/// line), and an absurd count must fail cleanly instead of allocating gigabytes.
inline constexpr int kMaxSamplesPerGroove = 10000;

struct CalibrationOptions {
  CalibrationMethod method = CalibrationMethod::Grooves;
  /// Points sampled on each fitted line and on each CAD groove (2 ≤ n ≤ kMaxSamplesPerGroove;
  /// paper: 10).
  int samples_per_groove = 10;
  GrooveOrientation orientation = GrooveOrientation::DigitizationOrder;
  /// Closed-form methods: fit the grooves with fit_line_robust (IRLS with robust_options) instead
  /// of plain TLS. The refine method always starts from robust line fits.
  bool robust = false;
  /// Loss, noise σ and outlier threshold of the robust line fits, of the refinement, and of the
  /// outlier flags every method reports.
  RobustOptions robust_options;
  /// Settings of CalibrationMethod::Refine only.
  RefinementOptions refinement;
  /// Full (default) or Transform (T_eff_marker, fre_mm, num_pairs only; closed-form methods).
  ReportDetail report = ReportDetail::Full;
};

/// Per-groove report (all mm).
struct GrooveReport {
  std::string name;
  int num_points = 0;        ///< digitized points
  LineFit line;              ///< TLS fit in the marker frame; line.rms_mm is the line error (Fig. 6)
  bool reversed = false;     ///< the fitted direction was flipped to pair with the CAD start→end
  /// Mean of ‖T_eff_marker·sample_k − cad_k‖ over the sampled pairs (Fig. 8).
  double residual_mm = 0.0;
  /// RMS distance of the raw points to the CAD groove line mapped into the marker frame (FLE
  /// before line correction, §IV-A).
  double fle_before_mm = 0.0;
  /// RMS distance of the raw points' projections on the fitted line to the same CAD line (FLE
  /// after line correction).
  double fle_after_mm = 0.0;
  /// Distance of each raw point to the CAD groove line, under the result's T_eff_marker, (N) mm.
  Eigen::VectorXd distances_mm;
  /// Per-point robust weights, (N) in (0, 1]: refine: ρ'(d²/σ²) at the solution; closed-form
  /// methods: the IRLS weights of the line fit (ones unless robust).
  Eigen::VectorXd weights;
  /// Indices of points with distances_mm > outlier_threshold · CalibrationResult::sigma_mm.
  std::vector<int> outliers;
};

struct LandmarkReport {
  std::string name;
  double residual_mm = 0.0;  ///< ‖T_eff_marker·digitized − cad‖
  Eigen::Vector3d cad_mm = Eigen::Vector3d::Zero();  ///< the CAD landmark, end-effector frame
  double weight = 1.0;   ///< robust weight (refine: ρ'(r²/σ²); closed-form methods: 1)
  bool outlier = false;  ///< residual_mm > outlier_threshold · CalibrationResult::landmark_sigma_mm
};

struct CalibrationResult {
  /// Maps marker-frame coordinates into the end-effector frame: p_eff = T_eff_marker · p_marker.
  /// Rotation orthonormal with det +1.
  Eigen::Isometry3d T_eff_marker = Eigen::Isometry3d::Identity();
  CalibrationMethod method = CalibrationMethod::Grooves;
  /// RMS over every registered pair; refine: RMS of the groove points' distances to their CAD
  /// lines and of the landmark residuals together.
  double fre_mm = 0.0;
  int num_pairs = 0;         ///< pairs in the registration; refine: groove points + landmarks
  /// What was computed: with ReportDetail::Transform only the four fields above are; the rest
  /// keep their empty defaults (no grooves / landmarks reports, no FLE, σ 0, no covariance).
  ReportDetail report = ReportDetail::Full;
  std::vector<GrooveReport> grooves;      ///< one per digitized groove (whatever the method)
  std::vector<LandmarkReport> landmarks;  ///< one per digitized landmark (whatever the method)
  /// RMS over all groove points of fle_before_mm / fle_after_mm; empty without grooves.
  std::optional<double> fle_before_mm;
  std::optional<double> fle_after_mm;

  /// 6×6 covariance of T_eff_marker in the order of uncertainty.hpp: [δθx, δθy, δθz (rad),
  /// δtx, δty, δtz (mm)], R = Exp(δθ)·R̂ (left perturbation about the end-effector axes),
  /// t = t̂ + δt. Refine: robust sandwich (b/a²)·H⁻¹ at the solution (H = JᵀJ of the normalised
  /// residuals, a, b the mean curvature and squared score of the loss; plain (JᵀJ)⁻¹·s² for
  /// RobustLoss::None), endpoint constraints added as priors. Landmarks: s²(JᵀJ)⁻¹ of the paired
  /// points at the solution, s² = Σ‖r‖²/(3N − 6) (exact to first order for Arun's least squares).
  /// Grooves / combined: none (the sampled pairs are not independent measurements; use Refine).
  std::optional<Matrix6d> covariance;
  /// Directions the features used constrain (always computed, at the result).
  Observability observability;
  /// Robust per-axis σ (MAD) of the final groove-point residual components (mm); 0 without grooves.
  double sigma_mm = 0.0;
  /// The same for the landmarks (mm; 0 with fewer than 3 landmarks: then sigma_mm is used).
  double landmark_sigma_mm = 0.0;
  /// Refine only.
  std::optional<RefinementSummary> refinement;

  /// 1-σ rotation about the end-effector x/y/z axes, degrees. @throws GbecError without covariance.
  Eigen::Vector3d std_rotation_deg() const;
  /// 1-σ translation along x/y/z of the end-effector frame, mm. @throws GbecError without covariance.
  Eigen::Vector3d std_translation_mm() const;
  /// Predicted RMS target registration error (mm) at `point_eff` (end-effector frame, mm), by
  /// first-order propagation of `covariance`: √tr(target_covariance). @throws GbecError without
  /// covariance (grooves / combined: use the refine method).
  double predicted_tre_mm(const Eigen::Vector3d& point_eff) const;
  /// Fitzpatrick–West–Maurer 1998 TRE (mm) at `point_eff` for the landmarks method, with FLE²
  /// estimated from the FRE as FRE²·N/(N − 2). @throws GbecError for other methods.
  double fitzpatrick1998_tre_mm(const Eigen::Vector3d& point_eff) const;
};

/// Calibrate T_eff_marker from a digitization of `tool`, in stages: fit a line to each groove
/// trace (robustly with `robust`, and always for Refine); sample the lines and the CAD grooves and
/// pair the samples (and landmarks); register the pairs in closed form (for BestFit over the
/// groove directions); for Refine, minimise the cost of refinement.hpp from that result; report.
/// @throws std::invalid_argument a feature the tool lacks (the message lists the tool's names),
///         non-finite points, a groove with fewer than 2 points, samples_per_groove outside
///         [2, kMaxSamplesPerGroove], coordinates beyond ±1e12 mm, or a
///         method without the data it needs (landmarks: ≥ 3 landmarks; grooves: ≥ 1 groove),
///         invalid robust or refinement options, an invalid `report`, or
///         ReportDetail::Transform with CalibrationMethod::Refine.
/// @throws DegenerateGeometryError the features used are collinear (e.g. one groove alone, or
///         parallel grooves on one line) or a groove's points coincide; for Refine also when the
///         features leave a pose direction free (e.g. all grooves parallel) and the endpoint
///         constraints are off: the message names the free direction and what to add.
/// @throws GbecError the refinement's solver failed.
CalibrationResult calibrate(const ToolModel& tool, const Digitization& digitization,
                            const CalibrationOptions& options = {});

/// Every method, in the order the names are listed (the default first); the Python API's
/// gbec.calibration.METHODS is this table.
inline constexpr std::array<CalibrationMethod, 4> kCalibrationMethods = {
    CalibrationMethod::Grooves, CalibrationMethod::Landmarks, CalibrationMethod::Combined, CalibrationMethod::Refine};
/// Every orientation rule, the default first (gbec.calibration.ORIENTATIONS).
inline constexpr std::array<GrooveOrientation, 2> kGrooveOrientations = {GrooveOrientation::DigitizationOrder,
                                                                         GrooveOrientation::BestFit};

/// Every report detail, the default first (gbec.calibration.REPORTS).
inline constexpr std::array<ReportDetail, 2> kReportDetails = {ReportDetail::Full, ReportDetail::Transform};

/// Name used in reports and the Python API ("grooves", "landmarks", "combined", "refine").
std::string to_string(CalibrationMethod method);
/// Inverse of to_string; @throws std::invalid_argument listing the valid names.
CalibrationMethod calibration_method_from_string(const std::string& name);
/// "digitization-order", "best-fit".
std::string to_string(GrooveOrientation orientation);
/// Inverse of to_string; @throws std::invalid_argument listing the valid names.
GrooveOrientation groove_orientation_from_string(const std::string& name);
/// "full", "transform".
std::string to_string(ReportDetail report);
/// Inverse of to_string; @throws std::invalid_argument listing the valid names.
ReportDetail report_detail_from_string(const std::string& name);

}  // namespace gbec
