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

#include "digitization_view.hpp"

namespace gbec::detail {

/// A digitized landmark and its CAD position.
struct LandmarkFeature {
  std::string name;
  Eigen::Vector3d marker_mm;  ///< the touched point, marker frame
  Eigen::Vector3d cad_mm;     ///< the CAD landmark, end-effector frame
};

/// A digitized groove: its CAD segment, the trace and the line fitted to it (marker frame).
/// The pointers refer into the ToolModel and the digitization given to fit_features.
struct GrooveFeature {
  const Groove* cad = nullptr;
  const double* marker_data = nullptr;  ///< the trace's points (3×count, marker frame)
  Eigen::Index count = 0;
  LineFit line;

  Points points_marker() const { return Points(marker_data, 3, count); }
};

struct Features {
  std::vector<LandmarkFeature> landmarks;  ///< the tool's landmark order
  std::vector<GrooveFeature> grooves;      ///< the tool's groove order
};

/// Rejects names the tool lacks (the message lists the tool's names) and non-finite landmarks,
/// then fits each trace: fit_line_robust with `robust` when `robust_lines`, else fit_line.
/// `extent_only` (calibrate with ReportDetail::Transform, plain lines only): fit with
/// fit_line_extent, which gives the same centroid, direction and extent without the per-point
/// diagnostics. Messages start with `who`; a line-fit error names the groove. Of several names
/// the tool lacks, the first in sorted order is named (as a Digitization's map lists them).
/// @throws std::invalid_argument, DegenerateGeometryError (a trace's points coincide).
Features fit_features(const ToolModel& tool, const DigitizationView& digitization, bool robust_lines,
                      const RobustOptions& robust, const std::string& who, bool extent_only = false);

}  // namespace gbec::detail
