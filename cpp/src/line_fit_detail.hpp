#pragma once
// Internal: the line fits on points read where they lie (digitization_view.hpp), and the lean
// fit of calibrate(report = Transform). Not installed.

#include <gbec/line_fit.hpp>
#include <gbec/robust.hpp>

#include <Eigen/Core>

#include "digitization_view.hpp"

namespace gbec::detail {

/// gbec::fit_line and gbec::fit_line_robust (which copy nothing either: they call these) on a
/// view of the points; the same results, bit for bit.
LineFit fit_line(const Points& points, const Eigen::VectorXd& weights = Eigen::VectorXd());
LineFit fit_line_robust(const Points& points, const RobustOptions& options = {});

/// fit_line with unit weights, computing only what pairing a groove needs: centroid, direction
/// (oriented along the point order), t_min_mm and t_max_mm, bit-identical to fit_line's, and
/// singular_values_mm[0] (fit_line's up to rounding; [1] and [2] stay 0). distances_mm,
/// projections_mm, weights stay empty; rms/mean/max/sigma stay 0. Passes over the points: the
/// argument check, the centroid, the scatter and the extent; no per-point arrays.
/// @throws like fit_line.
LineFit fit_line_extent(const Points& points);
inline LineFit fit_line_extent(const Eigen::Matrix3Xd& points) { return fit_line_extent(points_of(points)); }

}  // namespace gbec::detail
