#pragma once
// Internal: the first stage of calibrate() and of refine_calibration(): the digitized features
// matched to the tool's CAD, in the tool's order, and each groove trace fitted with a line.
// Not installed.

#include <gbec/digitization.hpp>
#include <gbec/line_fit.hpp>
#include <gbec/robust.hpp>
#include <gbec/tool_model.hpp>

#include <Eigen/Core>
#include <string>
#include <vector>

namespace gbec::detail {

/// A digitized landmark and its CAD position.
struct LandmarkFeature {
  std::string name;
  Eigen::Vector3d marker_mm;  ///< the touched point, marker frame
  Eigen::Vector3d cad_mm;     ///< the CAD landmark, end-effector frame
};

/// A digitized groove: its CAD segment, the trace and the line fitted to it (marker frame).
/// The pointers refer into the ToolModel and the Digitization given to fit_features.
struct GrooveFeature {
  const Groove* cad = nullptr;
  const Eigen::Matrix3Xd* points_marker = nullptr;
  LineFit line;
};

struct Features {
  std::vector<LandmarkFeature> landmarks;  ///< the tool's landmark order
  std::vector<GrooveFeature> grooves;      ///< the tool's groove order
};

/// Rejects names the tool lacks (the message lists the tool's names) and non-finite landmarks,
/// then fits each trace: fit_line_robust with `robust` when `robust_lines`, else fit_line.
/// `extent_only` (calibrate with ReportDetail::Transform, plain lines only): fit with
/// fit_line_extent, which gives the same centroid, direction and extent without the per-point
/// diagnostics. Messages start with `who`; a line-fit error names the groove.
/// @throws std::invalid_argument, DegenerateGeometryError (a trace's points coincide).
Features fit_features(const ToolModel& tool, const Digitization& digitization, bool robust_lines,
                      const RobustOptions& robust, const std::string& who, bool extent_only = false);

}  // namespace gbec::detail
