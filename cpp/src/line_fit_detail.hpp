#pragma once
// Internal: the lean line fit of calibrate(report = Transform). Not installed.

#include <gbec/line_fit.hpp>

#include <Eigen/Core>

namespace gbec::detail {

/// fit_line with unit weights, computing only what pairing a groove needs: centroid, direction
/// (oriented along the point order), t_min_mm and t_max_mm, bit-identical to fit_line's, and
/// singular_values_mm[0] (fit_line's up to rounding; [1] and [2] stay 0). distances_mm,
/// projections_mm, weights stay empty; rms/mean/max/sigma stay 0. Passes over the points: the
/// argument check, the centroid, the scatter and the extent; no per-point arrays.
/// @throws like fit_line.
LineFit fit_line_extent(const Eigen::Matrix3Xd& points);

}  // namespace gbec::detail
