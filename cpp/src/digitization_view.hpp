#pragma once
// Internal: a digitization read where it lies, without copying its points. calibrate() and
// refine_calibration() take a Digitization (owned matrices) and look at it through this view;
// the Python extension builds the view straight over C-contiguous float64 (N, 3) arrays. Not
// installed.

#include <gbec/digitization.hpp>

#include <Eigen/Core>
#include <string_view>
#include <vector>

namespace gbec::detail {

/// 3×N points whose columns lie one after the other (x, y, z of a point, then the next point's):
/// the storage of an Eigen::Matrix3Xd, or of a C-contiguous float64 (N, 3) array. Not owned. The
/// line-fit passes step through it two points (6 doubles) at a time.
using Points = Eigen::Map<const Eigen::Matrix3Xd>;

inline Points points_of(const Eigen::Matrix3Xd& m) { return Points(m.data(), 3, m.cols()); }

/// A groove trace: its name and points (marker frame, mm), both owned by someone else.
struct GrooveTrace {
  std::string_view name;
  Points points;
};

/// A touched landmark: its name (not owned) and the point (marker frame, mm).
struct LandmarkTouch {
  std::string_view name;
  Eigen::Vector3d point;
};

/// What a Digitization holds, by reference. Names are distinct (the maps' or a dict's keys).
/// Whoever builds one keeps the names and points alive and unchanged while it is in use.
struct DigitizationView {
  std::vector<GrooveTrace> grooves;
  std::vector<LandmarkTouch> landmarks;
};

inline DigitizationView view_of(const Digitization& d) {
  DigitizationView v;
  v.grooves.reserve(d.grooves.size());
  for (const auto& [name, points] : d.grooves) v.grooves.push_back({name, points_of(points)});
  v.landmarks.reserve(d.landmarks.size());
  for (const auto& [name, point] : d.landmarks) v.landmarks.push_back({name, point});
  return v;
}

}  // namespace gbec::detail
