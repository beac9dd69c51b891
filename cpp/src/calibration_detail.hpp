#pragma once
// Internal: calibrate() with the time of each of its stages, for bench/bench_core (C++) and the
// extension's _calibrate_stage_times (Python); not installed.

#include <gbec/calibration.hpp>

#include "digitization_view.hpp"

namespace gbec::detail {

/// Wall-clock time of each stage of one calibrate() call, microseconds (steady_clock).
struct CalibrationStageTimes {
  double fit_features_us = 0.0;  ///< match the digitization to the tool, fit the lines
  double pair_us = 0.0;          ///< sample the lines and CAD grooves, pair the samples
  double register_us = 0.0;      ///< the closed-form registrations (2^G of them for best-fit)
  double refine_us = 0.0;        ///< the refine stage (refine only)
  double report_us = 0.0;        ///< σ, flags, reports, covariance, observability
};

/// calibrate(), filling `times` when it is not null.
CalibrationResult calibrate_timed(const ToolModel& tool, const Digitization& digitization,
                                  const CalibrationOptions& options, CalibrationStageTimes* times);
/// The same on a view of the digitization (what calibrate() calls; the Python extension gives
/// it the arrays' own storage).
CalibrationResult calibrate_timed(const ToolModel& tool, const DigitizationView& digitization,
                                  const CalibrationOptions& options, CalibrationStageTimes* times);

}  // namespace gbec::detail
