// calibrate(): fit features → sample and pair → register → refine → report.
#include <gbec/calibration.hpp>
#include <gbec/errors.hpp>
#include <gbec/refinement.hpp>
#include <gbec/registration.hpp>

#include <Eigen/Cholesky>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "calibration_detail.hpp"
#include "checks.hpp"
#include "features.hpp"
#include "geometry.hpp"
#include "names.hpp"
#include "observability_detail.hpp"
#include "perpendicular.hpp"
#include "pose_terms.hpp"
#include "refinement_detail.hpp"
#include "robust_detail.hpp"

namespace gbec {
namespace {

using detail::Features;
using detail::GrooveFeature;
using detail::LandmarkFeature;
using detail::Points;

void validate_options(const CalibrationOptions& options, const std::string& who) {
  if (options.samples_per_groove < 2 || options.samples_per_groove > kMaxSamplesPerGroove) {
    throw std::invalid_argument(who + ": samples_per_groove must be in [2, " + std::to_string(kMaxSamplesPerGroove) +
                                "] (the paper uses 10), got " + std::to_string(options.samples_per_groove));
  }
  validate(options.robust_options, who);
  detail::validate(options.refinement, who);
  if (options.report != ReportDetail::Full && options.report != ReportDetail::Transform) {
    throw std::invalid_argument(who + ": invalid report detail (" + std::to_string(static_cast<int>(options.report)) +
                                "); choose one of: " + detail::join_names(kReportDetails));
  }
  if (options.report == ReportDetail::Transform && options.method == CalibrationMethod::Refine) {
    throw std::invalid_argument(who + ": report 'transform' is for the closed-form methods (grooves, landmarks, "
                                "combined); the refinement computes its diagnostics as part of the solve, so "
                                "use report 'full' with method 'refine'");
  }
}

// The closed-form method that computes the result, or refine's start (combined, grooves or
// landmarks: whatever was digitized); refuses data the method cannot use.
CalibrationMethod closed_form_method(CalibrationMethod method, const Features& f, const std::string& who) {
  const std::size_t grooves = f.grooves.size(), landmarks = f.landmarks.size();
  CalibrationMethod closed = method;
  if (method == CalibrationMethod::Refine) {
    if (grooves == 0 && landmarks < 3) {
      throw std::invalid_argument(who + ": needs grooves or at least 3 landmarks, got " + std::to_string(grooves) +
                                  " grooves and " + std::to_string(landmarks) + " landmarks");
    }
    closed = grooves == 0 ? CalibrationMethod::Landmarks
                          : (landmarks == 0 ? CalibrationMethod::Grooves : CalibrationMethod::Combined);
  }
  if (closed == CalibrationMethod::Landmarks && landmarks < 3) {
    throw std::invalid_argument(who + ": needs at least 3 digitized landmarks, got " + std::to_string(landmarks));
  }
  if (closed == CalibrationMethod::Grooves && grooves == 0) {
    throw std::invalid_argument(who + ": no groove was digitized; trace at least two non-parallel "
                                "grooves, or use method 'landmarks'");
  }
  if (closed == CalibrationMethod::Combined && grooves == 0 && landmarks < 3) {
    throw std::invalid_argument(who + ": nothing to register; digitize grooves and/or landmarks");
  }
  return closed;
}

bool uses_landmarks(CalibrationMethod closed) { return closed != CalibrationMethod::Grooves; }
bool uses_grooves(CalibrationMethod closed) { return closed != CalibrationMethod::Landmarks; }

// ---- Sample and pair ---------------------------------------------------------------------------

struct GrooveSamples {
  Eigen::Matrix3Xd measured;  // samples on the fitted line, marker frame, in digitization order
  Eigen::Matrix3Xd model;     // samples on the CAD groove start → end, eff frame
};

// Evenly spaced samples between the extreme projections on the fitted line, and over the CAD
// segment (§III-B). `reversed` pairs the line's last sample with the CAD start.
GrooveSamples sample_groove(const Groove& cad, const LineFit& line, int n, bool reversed) {
  GrooveSamples s;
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

// The landmarks and/or the groove samples of the closed-form method, as point pairs: the
// samples of sample_groove, written straight into the pair matrices (no per-groove matrices).
PairSet pair_features(const Features& f, int n, const std::vector<bool>& reversed, CalibrationMethod closed) {
  const bool use_landmarks = uses_landmarks(closed), use_grooves = uses_grooves(closed);
  Eigen::Index total = 0;
  if (use_landmarks) total += static_cast<Eigen::Index>(f.landmarks.size());
  if (use_grooves) total += static_cast<Eigen::Index>(f.grooves.size()) * n;
  PairSet p{Eigen::Matrix3Xd(3, total), Eigen::Matrix3Xd(3, total)};
  Eigen::Index c = 0;
  if (use_landmarks) {
    for (const LandmarkFeature& l : f.landmarks) {
      p.marker.col(c) = l.marker_mm;
      p.eff.col(c) = l.cad_mm;
      ++c;
    }
  }
  if (use_grooves) {
    for (std::size_t g = 0; g < f.grooves.size(); ++g) {
      const LineFit& line = f.grooves[g].line;
      const Groove& cad = *f.grooves[g].cad;
      for (int k = 0; k < n; ++k, ++c) {
        const double s = static_cast<double>(k) / static_cast<double>(n - 1);
        const double t = reversed[g] ? line.t_max_mm - s * line.extent_mm() : line.t_min_mm + s * line.extent_mm();
        p.marker.col(c) = line.point_at(t);
        p.eff.col(c) = cad.point_at(s);
      }
    }
  }
  return p;
}

// ---- Register ----------------------------------------------------------------------------------

struct Registration {
  RegistrationResult pairs;     // T_target_source = T_eff_marker
  std::vector<bool> reversed;   // per groove: paired end-to-start
};

// Adds the time since construction to *total (when not null) on stop().
class Stopwatch {
 public:
  explicit Stopwatch(double* total) : total_(total) {
    if (total_) start_ = std::chrono::steady_clock::now();
  }
  void stop() {
    if (!total_) return;
    const auto end = std::chrono::steady_clock::now();
    *total_ += std::chrono::duration<double, std::micro>(end - start_).count();
    start_ = end;
  }

 private:
  double* total_;
  std::chrono::steady_clock::time_point start_;
};

Registration register_features(const Features& f, const CalibrationOptions& options, CalibrationMethod closed,
                               const std::string& who, detail::CalibrationStageTimes* times) {
  const int n = options.samples_per_groove;
  auto solve = [&](const std::vector<bool>& flips) {
    Stopwatch pairing(times ? &times->pair_us : nullptr);
    const PairSet pairs = pair_features(f, n, flips, closed);
    pairing.stop();
    if (pairs.marker.cols() < 3) {
      throw std::invalid_argument(who + ": only " + std::to_string(pairs.marker.cols()) +
                                  " point pairs; digitize more features");
    }
    try {
      Stopwatch registering(times ? &times->register_us : nullptr);
      RegistrationResult r = register_points(pairs.marker, pairs.eff);
      registering.stop();
      return r;
    } catch (const DegenerateGeometryError& e) {
      throw DegenerateGeometryError(
          who + ": the digitized features do not fix the transform (" + e.what() +
          "); add a groove that is not on the same line, or landmarks off that line");
    }
  };

  const std::size_t g = f.grooves.size();
  Registration reg;
  reg.reversed.assign(g, false);
  if (options.orientation != GrooveOrientation::BestFit || !uses_grooves(closed) || g == 0) {
    reg.pairs = solve(reg.reversed);
  } else if (g <= 12) {
    // Exhaustive over the 2^G direction choices for up to 12 grooves.
    double best = std::numeric_limits<double>::infinity();
    for (unsigned long mask = 0; mask < (1ul << g); ++mask) {
      std::vector<bool> flips(g);
      for (std::size_t i = 0; i < g; ++i) flips[i] = (mask >> i) & 1ul;
      const RegistrationResult r = solve(flips);
      if (r.fre_mm < best) {
        best = r.fre_mm;
        reg.pairs = r;
        reg.reversed = flips;
      }
    }
  } else {
    // Beyond that, greedy single flips from the digitization order until none improves the FRE.
    reg.pairs = solve(reg.reversed);
    for (bool improved = true; improved;) {
      improved = false;
      for (std::size_t i = 0; i < g; ++i) {
        std::vector<bool> flips = reg.reversed;
        flips[i] = !flips[i];
        const RegistrationResult r = solve(flips);
        if (r.fre_mm < reg.pairs.fre_mm - 1e-12) {
          reg.pairs = r;
          reg.reversed = flips;
          improved = true;
        }
      }
    }
  }
  return reg;
}

// ---- Report ------------------------------------------------------------------------------------

// Arun's least squares is the maximum-likelihood estimate for isotropic FLE: its first-order
// covariance is s²(JᵀJ)⁻¹ with the a-posteriori variance s² = Σ‖r‖²/(3N − 6).
std::optional<Matrix6d> landmark_covariance(const detail::PoseTerms& terms, const Eigen::Isometry3d& T) {
  const double dof = 3.0 * static_cast<double>(terms.points.size()) - 6.0;
  const double s2 = detail::point_residuals(terms, T).squaredNorm() / dof;
  const Matrix6d H = detail::information(terms, T, 0.0, 1.0, 0.0);
  Eigen::LDLT<Matrix6d> ldlt(H);
  if (!(ldlt.info() == Eigen::Success && ldlt.isPositive())) return std::nullopt;
  const Matrix6d C = s2 * ldlt.solve(Matrix6d::Identity());
  return Matrix6d(0.5 * (C + C.transpose()));
}

// Per-groove sums the observability analysis needs, in the marker frame: the mean of the points
// and their scatter about it.
struct GrooveMoments {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  double count = 0.0;
};

// Observability of the features the method used (all of them for refine), at T: their information
// matrix from the per-groove moments (line_information) and the landmarks' terms, their centroid
// and spread in the eff frame. Equal to detail::analyse on their pose terms, in O(grooves).
Observability used_observability(const Features& f, const std::vector<GrooveMoments>& moments, bool grooves,
                                 bool landmarks, const Eigen::Isometry3d& T, double tolerance) {
  const Eigen::Matrix3d R = T.linear();
  Matrix6d H = Matrix6d::Zero();
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double count = 0.0;
  if (grooves) {
    for (std::size_t g = 0; g < f.grooves.size(); ++g) {
      const GrooveMoments& m = moments[g];
      const Eigen::Vector3d x_mean = R * m.mean;
      const Eigen::Matrix3d sum_xx = R * m.scatter * R.transpose() + m.count * x_mean * x_mean.transpose();
      H += detail::line_information(sum_xx, m.count * x_mean, m.count, f.grooves[g].cad->direction());
      sum += m.count * (T * m.mean);
      count += m.count;
    }
  }
  if (landmarks) {
    for (const LandmarkFeature& l : f.landmarks) {
      const Eigen::Matrix<double, 3, 6> J = detail::point_jacobian(T, l.marker_mm);
      H.noalias() += J.transpose() * J;
      sum += T * l.marker_mm;
      count += 1.0;
    }
  }
  if (count == 0.0) throw std::invalid_argument("observability: no groove points or landmarks");
  const Eigen::Vector3d c = sum / count;
  // Σ‖x − c‖² by groove: its scatter about its mean plus its count times the mean's offset.
  double ss = 0.0;
  if (grooves) {
    for (const GrooveMoments& m : moments) ss += m.scatter.trace() + m.count * (T * m.mean - c).squaredNorm();
  }
  if (landmarks) {
    for (const LandmarkFeature& l : f.landmarks) ss += (T * l.marker_mm - c).squaredNorm();
  }
  return detail::analyse_information(H, c, std::sqrt(ss / count), T, tolerance);
}

// ReportDetail::Transform: what the registration gives, exactly as report() sets it; the rest
// of the result keeps its empty defaults.
CalibrationResult transform_only(const CalibrationOptions& options, const Registration& reg) {
  CalibrationResult result;
  result.report = ReportDetail::Transform;
  result.method = options.method;
  result.T_eff_marker = reg.pairs.T_target_source;
  result.fre_mm = reg.pairs.fre_mm;
  result.num_pairs = static_cast<int>(reg.pairs.residuals_mm.size());
  return result;
}

// Everything the result reports at its T_eff_marker: the robust σ and outlier flags of every
// digitized feature (whether the method used it or not), the landmark and groove reports, the
// FRE, the covariance and the observability of the features the method used. One pass over the
// groove points gives their residual components (σ), distances before and after line correction
// and moments (observability).
// The fitted lines move from `f` into the groove reports.
CalibrationResult report(Features& f, const CalibrationOptions& options, CalibrationMethod closed,
                         const Registration& reg, const RefinementResult* refined) {
  const bool refine = refined != nullptr;
  CalibrationResult result;
  result.method = options.method;
  result.T_eff_marker = refine ? refined->T_eff_marker : reg.pairs.T_target_source;
  result.fre_mm = reg.pairs.fre_mm;
  result.num_pairs = static_cast<int>(reg.pairs.residuals_mm.size());
  const Eigen::Isometry3d& T = result.T_eff_marker;
  const Eigen::Matrix3d R = T.linear();

  std::vector<bool> reversed = reg.reversed;
  if (refine) {
    result.covariance = refined->covariance;
    result.refinement = refined->summary;
    // Sampled-pair reports follow the fitted direction that matches the CAD under the result.
    for (std::size_t g = 0; g < f.grooves.size(); ++g) {
      reversed[g] = (R * f.grooves[g].line.direction).dot(f.grooves[g].cad->direction()) < 0.0;
    }
  }

  // Groove points: residual components B(T p − a) (robust σ of every groove point), the distance
  // of each point (before) and of its projection on the fitted line (after) to the CAD line.
  std::size_t total = 0;
  for (const GrooveFeature& g : f.grooves) total += static_cast<std::size_t>(g.count);
  std::vector<double> magnitudes;
  magnitudes.reserve(2 * total);
  std::vector<GrooveMoments> moments(f.grooves.size());
  result.grooves.resize(f.grooves.size());
  double before_ss = 0.0, after_ss = 0.0;
  for (std::size_t g = 0; g < f.grooves.size(); ++g) {
    GrooveFeature& groove = f.grooves[g];
    const Points points = groove.points_marker();
    const Eigen::Index n = points.cols();
    GrooveReport& rep = result.grooves[g];
    rep.name = groove.cad->name;
    rep.num_points = static_cast<int>(n);
    rep.weights = refine ? refined->groove_weights.at(rep.name) : groove.line.weights;
    rep.line = std::move(groove.line);
    rep.reversed = reversed[g];
    rep.distances_mm.resize(n);
    const Eigen::Vector3d& a = groove.cad->start_mm;
    const Eigen::Matrix<double, 2, 3> B = detail::perpendicular_basis(groove.cad->direction());
    // The projection of point k on the fitted line is centroid + t_k·direction: its components
    // are c0 + t_k·c1.
    const Eigen::Vector2d c0 = B * (T * rep.line.centroid - a);
    const Eigen::Vector2d c1 = B * (R * rep.line.direction);
    const Eigen::Vector3d shift = rep.line.centroid;  // near the mean: accurate shifted moments
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Matrix3d sum_dd = Eigen::Matrix3d::Zero();
    double b_sq = 0.0, a_sq = 0.0;
    for (Eigen::Index k = 0; k < n; ++k) {
      const Eigen::Vector3d p = points.col(k);
      const Eigen::Vector2d c = B * (T * p - a);
      magnitudes.push_back(std::abs(c[0]));
      magnitudes.push_back(std::abs(c[1]));
      rep.distances_mm[k] = c.norm();
      b_sq += c.squaredNorm();
      a_sq += (c0 + rep.line.projections_mm[k] * c1).squaredNorm();
      const Eigen::Vector3d d = p - shift;
      sum += d;
      sum_dd.noalias() += d * d.transpose();
    }
    before_ss += b_sq;
    after_ss += a_sq;
    rep.fle_before_mm = std::sqrt(b_sq / static_cast<double>(n));
    rep.fle_after_mm = std::sqrt(a_sq / static_cast<double>(n));
    GrooveMoments& m = moments[g];
    m.count = static_cast<double>(n);
    const Eigen::Vector3d offset = sum / m.count;
    m.mean = shift + offset;
    m.scatter = sum_dd - m.count * offset * offset.transpose();
  }
  if (total > 0) result.sigma_mm = detail::robust_sigma_of_magnitudes(magnitudes);

  // Landmarks: residuals T q − l (robust σ from 3 of them on).
  std::vector<double> landmark_magnitudes;
  landmark_magnitudes.reserve(3 * f.landmarks.size());
  for (const LandmarkFeature& l : f.landmarks) {
    const Eigen::Vector3d r = T * l.marker_mm - l.cad_mm;
    for (int i = 0; i < 3; ++i) landmark_magnitudes.push_back(std::abs(r[i]));
  }
  if (f.landmarks.size() >= 3) result.landmark_sigma_mm = detail::robust_sigma_of_magnitudes(landmark_magnitudes);
  if (total == 0) result.sigma_mm = result.landmark_sigma_mm;
  if (options.refinement.landmark_sigma_mm > 0.0 && refine) result.landmark_sigma_mm = options.refinement.landmark_sigma_mm;
  const double thr = options.robust_options.outlier_threshold;
  const double lm_sigma = result.landmark_sigma_mm > 0.0 ? result.landmark_sigma_mm : result.sigma_mm;

  result.landmarks.reserve(f.landmarks.size());
  for (const LandmarkFeature& l : f.landmarks) {
    LandmarkReport rep{l.name, (T * l.marker_mm - l.cad_mm).norm(), l.cad_mm};
    if (refine) rep.weight = refined->landmark_weights.at(l.name);
    rep.outlier = rep.residual_mm > thr * lm_sigma;
    result.landmarks.push_back(rep);
  }

  // Outlier flags and the sampled-pair residuals (Fig. 8): the closed-form registration already
  // has them for its own pairs, in pair order (landmarks first when it used them).
  const bool pairs_have_grooves = !refine && uses_grooves(closed);
  Eigen::Index pair = pairs_have_grooves && uses_landmarks(closed) ? static_cast<Eigen::Index>(f.landmarks.size()) : 0;
  const Eigen::Index spg = options.samples_per_groove;
  for (std::size_t g = 0; g < f.grooves.size(); ++g) {
    GrooveReport& rep = result.grooves[g];
    for (Eigen::Index k = 0; k < rep.distances_mm.size(); ++k) {
      if (rep.distances_mm[k] > thr * result.sigma_mm) rep.outliers.push_back(static_cast<int>(k));
    }
    if (pairs_have_grooves) {
      rep.residual_mm = reg.pairs.residuals_mm.segment(pair, spg).mean();
      pair += spg;
    } else {
      const GrooveSamples samples = sample_groove(*f.grooves[g].cad, rep.line, options.samples_per_groove, reversed[g]);
      rep.residual_mm = ((T * samples.measured) - samples.model).colwise().norm().mean();
    }
  }
  if (total > 0) {
    result.fle_before_mm = std::sqrt(before_ss / static_cast<double>(total));
    result.fle_after_mm = std::sqrt(after_ss / static_cast<double>(total));
  }

  if (refine) {
    double ss = before_ss;
    for (const auto& l : result.landmarks) ss += l.residual_mm * l.residual_mm;
    result.num_pairs = static_cast<int>(total + result.landmarks.size());
    result.fre_mm = std::sqrt(ss / static_cast<double>(result.num_pairs));
  } else if (options.method == CalibrationMethod::Landmarks) {
    result.covariance = landmark_covariance(detail::pose_terms(f, false, true), T);
  }
  // The point-to-line / point-to-point terms of the features the method used.
  result.observability = used_observability(f, moments, refine || uses_grooves(closed), refine || uses_landmarks(closed),
                                            T, options.refinement.observability_tolerance);
  return result;
}

}  // namespace

std::string to_string(CalibrationMethod method) {
  switch (method) {
    case CalibrationMethod::Landmarks: return "landmarks";
    case CalibrationMethod::Grooves: return "grooves";
    case CalibrationMethod::Combined: return "combined";
    case CalibrationMethod::Refine: return "refine";
  }
  return "unknown";
}

CalibrationMethod calibration_method_from_string(const std::string& name) {
  return detail::from_name(kCalibrationMethods, name, "calibration method");
}

std::string to_string(GrooveOrientation orientation) {
  switch (orientation) {
    case GrooveOrientation::DigitizationOrder: return "digitization-order";
    case GrooveOrientation::BestFit: return "best-fit";
  }
  return "unknown";
}

GrooveOrientation groove_orientation_from_string(const std::string& name) {
  return detail::from_name(kGrooveOrientations, name, "groove orientation");
}

std::string to_string(ReportDetail report) {
  switch (report) {
    case ReportDetail::Full: return "full";
    case ReportDetail::Transform: return "transform";
  }
  return "unknown";
}

ReportDetail report_detail_from_string(const std::string& name) {
  return detail::from_name(kReportDetails, name, "report detail");
}

CalibrationResult calibrate(const ToolModel& tool, const Digitization& digitization,
                            const CalibrationOptions& options) {
  return detail::calibrate_timed(tool, detail::view_of(digitization), options, nullptr);
}

CalibrationResult detail::calibrate_timed(const ToolModel& tool, const Digitization& digitization,
                                          const CalibrationOptions& options, CalibrationStageTimes* times) {
  return calibrate_timed(tool, view_of(digitization), options, times);
}

CalibrationResult detail::calibrate_timed(const ToolModel& tool, const DigitizationView& digitization,
                                          const CalibrationOptions& options, CalibrationStageTimes* times) {
  if (times) *times = CalibrationStageTimes{};
  Stopwatch fitting(times ? &times->fit_features_us : nullptr);
  const std::string who = "calibrate(method=" + to_string(options.method) + ")";
  validate_options(options, who);
  const bool refine = options.method == CalibrationMethod::Refine;

  // 1. Fit features: match the digitization to the tool, fit a line to each trace.
  const bool transform_only_report = options.report == ReportDetail::Transform;
  Features features = detail::fit_features(tool, digitization, options.robust || refine, options.robust_options, who,
                                           transform_only_report);
  const CalibrationMethod closed = closed_form_method(options.method, features, who);
  fitting.stop();

  // 2, 3. Sample and pair, register (refine's start unless given).
  Registration reg;
  if (refine && options.refinement.initial_T_eff_marker) {
    reg.pairs.T_target_source = *options.refinement.initial_T_eff_marker;
    reg.reversed.assign(features.grooves.size(), false);
  } else {
    reg = register_features(features, options, closed, who, times);
  }
  Stopwatch reporting(times ? &times->report_us : nullptr);
  if (!refine) {
    CalibrationResult result =
        transform_only_report ? transform_only(options, reg) : report(features, options, closed, reg, nullptr);
    reporting.stop();
    return result;
  }

  // 4. Refine from there.
  Stopwatch refining(times ? &times->refine_us : nullptr);
  const RefinementResult refined =
      detail::refine_stage(features, reg.pairs.T_target_source, options.robust_options, options.refinement, who);
  refining.stop();
  // 5. Report.
  Stopwatch reporting_refined(times ? &times->report_us : nullptr);
  CalibrationResult result = report(features, options, closed, reg, &refined);
  reporting_refined.stop();
  return result;
}

namespace {
// A transform-only result has no diagnostics: say so rather than "no covariance".
void require_full_report(const CalibrationResult& r, const std::string& who) {
  if (r.report != ReportDetail::Full) {
    throw GbecError(who + ": this result was calibrated with report 'transform', which computes only "
                    "T_eff_marker, method, fre_mm and num_pairs; calibrate with report 'full' for " + who);
  }
}
}  // namespace

Eigen::Vector3d CalibrationResult::std_rotation_deg() const {
  require_full_report(*this, "std_rotation_deg");
  if (!covariance) {
    throw GbecError("std_rotation_deg: method '" + to_string(method) +
                    "' has no covariance; use method 'refine' (or 'landmarks')");
  }
  return covariance->diagonal().head<3>().cwiseMax(0.0).cwiseSqrt() * (180.0 / detail::kPi);
}

Eigen::Vector3d CalibrationResult::std_translation_mm() const {
  require_full_report(*this, "std_translation_mm");
  if (!covariance) {
    throw GbecError("std_translation_mm: method '" + to_string(method) +
                    "' has no covariance; use method 'refine' (or 'landmarks')");
  }
  return covariance->diagonal().tail<3>().cwiseMax(0.0).cwiseSqrt();
}

double CalibrationResult::predicted_tre_mm(const Eigen::Vector3d& point_eff) const {
  detail::require_finite(point_eff, "predicted_tre: point");
  require_full_report(*this, "predicted_tre");
  if (!covariance) {
    throw GbecError("predicted_tre: method '" + to_string(method) +
                    "' has no covariance (its sampled pairs are not independent measurements); use "
                    "method 'refine' (or 'landmarks')");
  }
  return std::sqrt(std::max(target_covariance(*covariance, T_eff_marker, point_eff).trace(), 0.0));
}

double CalibrationResult::fitzpatrick1998_tre_mm(const Eigen::Vector3d& point_eff) const {
  require_full_report(*this, "fitzpatrick1998_tre");
  if (method != CalibrationMethod::Landmarks) {
    throw GbecError("fitzpatrick1998_tre: the Fitzpatrick-West-Maurer formula is for paired points; method '" +
                    to_string(method) + "' is not 'landmarks' (use predicted_tre)");
  }
  const Eigen::Index n = static_cast<Eigen::Index>(landmarks.size());
  Eigen::Matrix3Xd fiducials(3, n);
  for (Eigen::Index i = 0; i < n; ++i) fiducials.col(i) = landmarks[static_cast<std::size_t>(i)].cad_mm;
  // E[FRE²] = (1 − 2/N)·FLE² for rigid paired-point registration (Fitzpatrick et al. 1998).
  const double fle = fre_mm * std::sqrt(static_cast<double>(n) / static_cast<double>(n - 2));
  return gbec::fitzpatrick1998_tre_mm(fiducials, fle, point_eff);
}

}  // namespace gbec
