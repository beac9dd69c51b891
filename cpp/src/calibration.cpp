#include <gbec/calibration.hpp>
#include <gbec/errors.hpp>
#include <gbec/registration.hpp>

#include <cmath>
#include <sstream>

#include "checks.hpp"

namespace gbec {
namespace {

struct GrooveSamples {
  const Groove* cad = nullptr;
  Eigen::Matrix3Xd measured;  // samples on the fitted line, marker frame, in digitization order
  Eigen::Matrix3Xd model;     // samples on the CAD groove start → end, eff frame
};

// Evenly spaced samples between the extreme projections on the fitted line, and over the CAD
// segment (§III-B). `reversed` pairs the line's last sample with the CAD start.
GrooveSamples sample_groove(const Groove& cad, const LineFit& line, int n, bool reversed) {
  GrooveSamples s;
  s.cad = &cad;
  s.measured.resize(3, n);
  s.model.resize(3, n);
  for (int k = 0; k < n; ++k) {
    const double f = static_cast<double>(k) / static_cast<double>(n - 1);
    const double t = reversed ? line.t_max_mm - f * line.extent_mm() : line.t_min_mm + f * line.extent_mm();
    s.measured.col(k) = line.point_at(t);
    s.model.col(k) = cad.point_at(f);
  }
  return s;
}

struct PairSet {
  Eigen::Matrix3Xd marker;
  Eigen::Matrix3Xd eff;
};

PairSet assemble(const std::vector<Eigen::Vector3d>& lm_marker, const std::vector<Eigen::Vector3d>& lm_eff,
                 const std::vector<GrooveSamples>& grooves, bool use_landmarks, bool use_grooves) {
  Eigen::Index n = 0;
  if (use_landmarks) n += static_cast<Eigen::Index>(lm_marker.size());
  if (use_grooves)
    for (const auto& g : grooves) n += g.measured.cols();
  PairSet p{Eigen::Matrix3Xd(3, n), Eigen::Matrix3Xd(3, n)};
  Eigen::Index c = 0;
  if (use_landmarks) {
    for (std::size_t i = 0; i < lm_marker.size(); ++i, ++c) {
      p.marker.col(c) = lm_marker[i];
      p.eff.col(c) = lm_eff[i];
    }
  }
  if (use_grooves) {
    for (const auto& g : grooves) {
      p.marker.middleCols(c, g.measured.cols()) = g.measured;
      p.eff.middleCols(c, g.model.cols()) = g.model;
      c += g.measured.cols();
    }
  }
  return p;
}

double rms(const std::vector<double>& squares) {
  double s = 0.0;
  for (double v : squares) s += v;
  return std::sqrt(s / static_cast<double>(squares.size()));
}

}  // namespace

std::string to_string(CalibrationMethod method) {
  switch (method) {
    case CalibrationMethod::Landmarks: return "landmarks";
    case CalibrationMethod::Grooves: return "grooves";
    case CalibrationMethod::Combined: return "combined";
  }
  return "unknown";
}

CalibrationMethod calibration_method_from_string(const std::string& name) {
  if (name == "landmarks") return CalibrationMethod::Landmarks;
  if (name == "grooves") return CalibrationMethod::Grooves;
  if (name == "combined") return CalibrationMethod::Combined;
  throw std::invalid_argument("unknown calibration method '" + name +
                              "'; choose one of: landmarks, grooves, combined");
}

CalibrationResult calibrate(const ToolModel& tool, const Digitization& digitization,
                            const CalibrationOptions& options) {
  const std::string who = "calibrate(method=" + to_string(options.method) + ")";
  if (options.samples_per_groove < 2) {
    throw std::invalid_argument(who + ": samples_per_groove must be >= 2, got " +
                                std::to_string(options.samples_per_groove));
  }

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

  std::vector<Eigen::Vector3d> lm_marker, lm_eff;
  std::vector<std::string> lm_names;
  for (const Landmark& cad : tool.landmarks()) {
    const auto it = digitization.landmarks.find(cad.name);
    if (it == digitization.landmarks.end()) continue;
    detail::require_finite(it->second, who + ": digitized landmark '" + cad.name + "'");
    lm_marker.push_back(it->second);
    lm_eff.push_back(cad.position_mm);
    lm_names.push_back(cad.name);
  }

  // Grooves: fit a line to each trace.
  std::vector<const Groove*> cads;
  std::vector<LineFit> lines;
  std::vector<const Eigen::Matrix3Xd*> raw;
  for (const Groove& cad : tool.grooves()) {
    const auto it = digitization.grooves.find(cad.name);
    if (it == digitization.grooves.end()) continue;
    try {
      lines.push_back(fit_line(it->second));
    } catch (const DegenerateGeometryError& e) {
      throw DegenerateGeometryError(who + ": groove '" + cad.name + "': " + e.what());
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(who + ": groove '" + cad.name + "': " + e.what());
    }
    cads.push_back(&cad);
    raw.push_back(&it->second);
  }

  const bool use_landmarks = options.method != CalibrationMethod::Grooves;
  const bool use_grooves = options.method != CalibrationMethod::Landmarks;
  if (options.method == CalibrationMethod::Landmarks && lm_marker.size() < 3) {
    throw std::invalid_argument(who + ": needs at least 3 digitized landmarks, got " +
                                std::to_string(lm_marker.size()));
  }
  if (options.method == CalibrationMethod::Grooves && lines.empty()) {
    throw std::invalid_argument(who + ": no groove was digitized; trace at least two non-parallel "
                                "grooves, or use method 'landmarks'");
  }
  if (options.method == CalibrationMethod::Combined && lines.empty() && lm_marker.size() < 3) {
    throw std::invalid_argument(who + ": nothing to register; digitize grooves and/or landmarks");
  }

  const int n = options.samples_per_groove;
  std::vector<bool> reversed(lines.size(), false);
  auto build_samples = [&](const std::vector<bool>& flips) {
    std::vector<GrooveSamples> samples;
    for (std::size_t g = 0; g < lines.size(); ++g) samples.push_back(sample_groove(*cads[g], lines[g], n, flips[g]));
    return samples;
  };
  auto solve = [&](const std::vector<bool>& flips) {
    const PairSet pairs = assemble(lm_marker, lm_eff, build_samples(flips), use_landmarks, use_grooves);
    if (pairs.marker.cols() < 3) {
      throw std::invalid_argument(who + ": only " + std::to_string(pairs.marker.cols()) +
                                  " point pairs; digitize more features");
    }
    try {
      return register_points(pairs.marker, pairs.eff);
    } catch (const DegenerateGeometryError& e) {
      throw DegenerateGeometryError(
          who + ": the digitized features do not fix the transform (" + e.what() +
          "); add a groove that is not on the same line, or landmarks off that line");
    }
  };

  RegistrationResult reg;
  if (options.orientation == GrooveOrientation::BestFit && use_grooves && !lines.empty()) {
    // Exhaustive over the 2^G direction choices for up to 12 grooves; beyond that, greedy
    // single flips from the digitization order until none improves the FRE.
    const std::size_t g = lines.size();
    if (g <= 12) {
      double best = std::numeric_limits<double>::infinity();
      for (unsigned long mask = 0; mask < (1ul << g); ++mask) {
        std::vector<bool> flips(g);
        for (std::size_t i = 0; i < g; ++i) flips[i] = (mask >> i) & 1ul;
        const RegistrationResult r = solve(flips);
        if (r.fre_mm < best) {
          best = r.fre_mm;
          reg = r;
          reversed = flips;
        }
      }
    } else {
      reg = solve(reversed);
      for (bool improved = true; improved;) {
        improved = false;
        for (std::size_t i = 0; i < g; ++i) {
          std::vector<bool> flips = reversed;
          flips[i] = !flips[i];
          const RegistrationResult r = solve(flips);
          if (r.fre_mm < reg.fre_mm - 1e-12) {
            reg = r;
            reversed = flips;
            improved = true;
          }
        }
      }
    }
  } else {
    reg = solve(reversed);
  }

  CalibrationResult result;
  result.T_eff_marker = reg.T_target_source;
  result.method = options.method;
  result.fre_mm = reg.fre_mm;
  result.num_pairs = static_cast<int>(reg.residuals_mm.size());
  const Eigen::Isometry3d& T = result.T_eff_marker;
  const Eigen::Isometry3d T_marker_eff = T.inverse();

  for (std::size_t i = 0; i < lm_marker.size(); ++i) {
    result.landmarks.push_back({lm_names[i], (T * lm_marker[i] - lm_eff[i]).norm()});
  }

  const std::vector<GrooveSamples> samples = build_samples(reversed);
  std::vector<double> before_sq, after_sq;
  for (std::size_t g = 0; g < lines.size(); ++g) {
    const Eigen::Matrix3Xd& points = *raw[g];
    GrooveReport rep;
    rep.name = cads[g]->name;
    rep.num_points = static_cast<int>(points.cols());
    rep.line = lines[g];
    rep.reversed = reversed[g];
    rep.residual_mm = ((T * samples[g].measured) - samples[g].model).colwise().norm().mean();
    const Eigen::Vector3d a = T_marker_eff * cads[g]->start_mm;
    const Eigen::Vector3d b = T_marker_eff * cads[g]->end_mm;
    double b_sq = 0.0, a_sq = 0.0;
    for (Eigen::Index k = 0; k < points.cols(); ++k) {
      const double before = distance_to_line(points.col(k), a, b);
      const double after = distance_to_line(rep.line.project(points.col(k)), a, b);
      b_sq += before * before;
      a_sq += after * after;
      before_sq.push_back(before * before);
      after_sq.push_back(after * after);
    }
    rep.fle_before_mm = std::sqrt(b_sq / static_cast<double>(points.cols()));
    rep.fle_after_mm = std::sqrt(a_sq / static_cast<double>(points.cols()));
    result.grooves.push_back(rep);
  }
  if (!before_sq.empty()) {
    result.fle_before_mm = rms(before_sq);
    result.fle_after_mm = rms(after_sq);
  }
  return result;
}

}  // namespace gbec
