// Stage 1 of the calibration: match the digitization to the tool and fit the groove lines.
#include "features.hpp"

#include <gbec/errors.hpp>

#include <stdexcept>
#include <string_view>

#include "checks.hpp"
#include "line_fit_detail.hpp"

namespace gbec::detail {

namespace {

// The first name (in sorted order) for which `known` is false, if any.
template <typename Entries, typename Known>
const std::string_view* first_unknown(const Entries& entries, const Known& known) {
  const std::string_view* first = nullptr;
  for (const auto& e : entries) {
    if (!known(e.name) && (first == nullptr || e.name < *first)) first = &e.name;
  }
  return first;
}

template <typename Entries>
const auto* find_named(const Entries& entries, const std::string& name) {
  for (const auto& e : entries) {
    if (e.name == name) return &e;
  }
  return static_cast<const typename Entries::value_type*>(nullptr);
}

}  // namespace

Features fit_features(const ToolModel& tool, const DigitizationView& digitization, bool robust_lines,
                      const RobustOptions& robust, const std::string& who, bool extent_only) {
  // Reject names the tool lacks, then walk the tool's own order so reports follow the tool file.
  const auto has_landmark = [&tool](std::string_view n) { return tool.find_landmark(n) != nullptr; };
  const auto has_groove = [&tool](std::string_view n) { return tool.find_groove(n) != nullptr; };
  if (const std::string_view* n = first_unknown(digitization.landmarks, has_landmark)) {
    throw std::invalid_argument(who + ": the tool has no landmark '" + std::string(*n) +
                                "'; its landmarks are: " + tool.landmark_names());
  }
  if (const std::string_view* n = first_unknown(digitization.grooves, has_groove)) {
    throw std::invalid_argument(who + ": the tool has no groove '" + std::string(*n) +
                                "'; its grooves are: " + tool.groove_names());
  }

  Features f;
  f.landmarks.reserve(digitization.landmarks.size());
  f.grooves.reserve(digitization.grooves.size());
  for (const Landmark& cad : tool.landmarks()) {
    const LandmarkTouch* touch = find_named(digitization.landmarks, cad.name);
    if (touch == nullptr) continue;
    require_finite(touch->point, who + ": digitized landmark '" + cad.name + "'");
    f.landmarks.push_back({cad.name, touch->point, cad.position_mm});
  }
  for (const Groove& cad : tool.grooves()) {
    const GrooveTrace* trace = find_named(digitization.grooves, cad.name);
    if (trace == nullptr) continue;
    GrooveFeature g;
    g.cad = &cad;
    g.marker_data = trace->points.data();
    g.count = trace->points.cols();
    try {
      g.line = robust_lines ? fit_line_robust(trace->points, robust)
                            : (extent_only ? fit_line_extent(trace->points) : fit_line(trace->points));
    } catch (const DegenerateGeometryError& e) {
      throw DegenerateGeometryError(who + ": groove '" + cad.name + "': " + e.what());
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(who + ": groove '" + cad.name + "': " + e.what());
    }
    f.grooves.push_back(std::move(g));
  }
  return f;
}

}  // namespace gbec::detail
