#pragma once
/// @file calibration.hpp
/// Geometry-based hand-eye calibration (GBEC, Liu et al.): from a probe digitization of the
/// attachment's landmarks and grooves, expressed in the tool marker's frame, to T_eff_marker.

#include <gbec/line_fit.hpp>
#include <gbec/tool_model.hpp>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace gbec {

/// What the probe measured, in the tool marker's frame (mm).
struct Digitization {
  /// Groove name → 3×N probe-tip points in tracing order (N ≥ 2). Reports follow the tool's order.
  std::map<std::string, Eigen::Matrix3Xd> grooves;
  /// Landmark name → the touched point.
  std::map<std::string, Eigen::Vector3d> landmarks;
};

enum class CalibrationMethod {
  Landmarks,  ///< paired-point registration of the digitized landmarks to the CAD landmarks
  Grooves,    ///< the paper's method (§III-B): line fit, sample, pair with the CAD groove, register
  Combined,   ///< landmarks and groove samples in one registration
};

/// How the grooves method decides which end of a fitted line is the CAD start.
enum class GrooveOrientation {
  DigitizationOrder,  ///< the first digitized points lie near the CAD start (the default)
  BestFit,            ///< choose the per-groove directions that minimise the FRE
};

struct CalibrationOptions {
  CalibrationMethod method = CalibrationMethod::Grooves;
  /// Points sampled on each fitted line and on each CAD groove (n ≥ 2; paper: 10).
  int samples_per_groove = 10;
  GrooveOrientation orientation = GrooveOrientation::DigitizationOrder;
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
};

struct LandmarkReport {
  std::string name;
  double residual_mm = 0.0;  ///< ‖T_eff_marker·digitized − cad‖
};

struct CalibrationResult {
  /// Maps marker-frame coordinates into the end-effector frame: p_eff = T_eff_marker · p_marker.
  /// Rotation orthonormal with det +1.
  Eigen::Isometry3d T_eff_marker = Eigen::Isometry3d::Identity();
  CalibrationMethod method = CalibrationMethod::Grooves;
  double fre_mm = 0.0;       ///< RMS over every registered pair
  int num_pairs = 0;         ///< pairs in the registration
  std::vector<GrooveReport> grooves;      ///< one per digitized groove (whatever the method)
  std::vector<LandmarkReport> landmarks;  ///< one per digitized landmark (whatever the method)
  /// RMS over all groove points of fle_before_mm / fle_after_mm; empty without grooves.
  std::optional<double> fle_before_mm;
  std::optional<double> fle_after_mm;
};

/// Calibrate T_eff_marker from a digitization of `tool`.
/// @throws std::invalid_argument a feature the tool lacks (the message lists the tool's names),
///         non-finite points, a groove with fewer than 2 points, samples_per_groove < 2, or a
///         method without the data it needs (landmarks: ≥ 3 landmarks; grooves: ≥ 1 groove).
/// @throws DegenerateGeometryError the features used are collinear (e.g. one groove alone, or
///         parallel grooves on one line) or a groove's points coincide.
CalibrationResult calibrate(const ToolModel& tool, const Digitization& digitization,
                            const CalibrationOptions& options = {});

/// Name used in reports and the Python API ("landmarks", "grooves", "combined").
std::string to_string(CalibrationMethod method);
/// Inverse of to_string; @throws std::invalid_argument listing the valid names.
CalibrationMethod calibration_method_from_string(const std::string& name);

}  // namespace gbec
