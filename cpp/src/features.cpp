// Stage 1 of the calibration: match the digitization to the tool and fit the groove lines.
#include "features.hpp"

#include <gbec/errors.hpp>

#include <stdexcept>

#include "checks.hpp"
#include "line_fit_detail.hpp"

namespace gbec::detail {

Features fit_features(const ToolModel& tool, const Digitization& digitization, bool robust_lines,
                      const RobustOptions& robust, const std::string& who, bool extent_only) {
  // Reject names the tool lacks, then walk the tool's own order so reports follow the tool file.
  for (const auto& entry : digitization.landmarks) {
    if (tool.find_landmark(entry.first) == nullptr) {
      throw std::invalid_argument(who + ": the tool has no landmark '" + entry.first +
                                  "'; its landmarks are: " + tool.landmark_names());
    }
  }
  for (const auto& entry : digitization.grooves) {
    if (tool.find_groove(entry.first) == nullptr) {
      throw std::invalid_argument(who + ": the tool has no groove '" + entry.first +
                                  "'; its grooves are: " + tool.groove_names());
    }
  }

  Features f;
  f.landmarks.reserve(digitization.landmarks.size());
  f.grooves.reserve(digitization.grooves.size());
  for (const Landmark& cad : tool.landmarks()) {
    const auto it = digitization.landmarks.find(cad.name);
    if (it == digitization.landmarks.end()) continue;
    require_finite(it->second, who + ": digitized landmark '" + cad.name + "'");
    f.landmarks.push_back({cad.name, it->second, cad.position_mm});
  }
  for (const Groove& cad : tool.grooves()) {
    const auto it = digitization.grooves.find(cad.name);
    if (it == digitization.grooves.end()) continue;
    GrooveFeature g;
    g.cad = &cad;
    g.points_marker = &it->second;
    try {
      g.line = robust_lines ? fit_line_robust(it->second, robust)
                            : (extent_only ? fit_line_extent(it->second) : fit_line(it->second));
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
