// Bindings for registration, line fit, tool model and calibration.
#include <gbec/calibration.hpp>
#include <gbec/errors.hpp>
#include <gbec/observability.hpp>
#include <gbec/refinement.hpp>
#include <gbec/registration.hpp>
#include <gbec/tool_model.hpp>
#include <gbec/uncertainty.hpp>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <optional>
#include <string_view>

#include "calibration_detail.hpp"

#include "bindings.hpp"

namespace gbec::python {

namespace {

// Diagnostics of a transform-only result raise instead of returning empty values.
void require_full(const CalibrationResult& r, const char* field) {
  if (r.report != ReportDetail::Full) {
    throw GbecError(std::string("CalibrationResult.") + field +
                    ": this result was calibrated with report='transform', which computes only T_eff_marker, "
                    "method, fre_mm and num_pairs; calibrate with report='full' to get " + field);
  }
}

py::dict line_fits(const CalibrationResult& r) {
  require_full(r, "lines");
  py::dict d;
  for (const auto& g : r.grooves) d[py::str(g.name)] = g.line;
  return d;
}

py::array_t<int> indices_to_array(const std::vector<int>& v) {
  py::array_t<int> a(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

// A str's UTF-8, cached in the str object (valid while it lives); false, with the Python error
// set, for a str that has none (e.g. a lone surrogate).
bool utf8_of(const py::handle& str, std::string_view& name) {
  Py_ssize_t size = 0;
  const char* utf8 = PyUnicode_AsUTF8AndSize(str.ptr(), &size);
  if (utf8 == nullptr) return false;
  name = std::string_view(utf8, static_cast<std::size_t>(size));
  return true;
}

// The names of a feature mapping (the Python wrapper gives a dict with str keys), read straight
// from the str's UTF-8 (pybind11's caster copies it once more).
std::string feature_name(const py::handle& key, const char* what) {
  if (!PyUnicode_Check(key.ptr())) {
    throw py::type_error(std::string(what) + " names must be str, got " + std::string(py::str(py::type::handle_of(key).attr("__name__"))));
  }
  std::string_view name;
  if (!utf8_of(key, name)) throw py::error_already_set();
  return std::string(name);
}

// The Digitization of two feature dicts, converted the careful way: any array-like, with messages
// naming the feature (a C-contiguous float64 array is copied as it is).
Digitization digitization_from(const py::dict& grooves, const py::dict& landmarks) {
  Digitization d;
  // The dict's keys are distinct, so each name is new: insert at the end hint without a lookup
  // when the names come sorted (the tool's G1, G2, ...), else where they belong.
  for (const auto& [key, p] : grooves) {
    const std::string n = feature_name(key, "groove");
    Eigen::Matrix3Xd& points = d.grooves.try_emplace(d.grooves.end(), n)->second;
    if (!points_from_float64(p, points)) points = points_from_array(p, "groove '" + n + "' points");
  }
  for (const auto& [key, p] : landmarks) {
    const std::string n = feature_name(key, "landmark");
    Eigen::Vector3d& point = d.landmarks.try_emplace(d.landmarks.end(), n)->second;
    if (!point_from_float64(p, point)) point = point_from_array(p, "landmark '" + n + "'");
  }
  return d;
}

// A str key's UTF-8 (utf8_of); false, with no error set, for any other key or a str without
// UTF-8 (the careful path then names it).
bool utf8_name(const py::handle& key, std::string_view& name) {
  if (PyUnicode_Check(key.ptr()) && utf8_of(key, name)) return true;
  PyErr_Clear();
  return false;
}

// The fast path of a recalibration loop: a view straight over the arrays of two feature dicts
// whose every entry is a str key and an aligned, C-contiguous float64 (N, 3) array per groove (its
// memory is a column-major 3×N matrix's) or a float64 (3,) array per landmark (copied). False at
// the first entry that is not one, before any work. `keep` holds a reference to every key and
// value the view reads, so that they outlive the call even if another thread empties the dict
// while the GIL is released.
bool float64_view(const py::dict& grooves, const py::dict& landmarks, std::vector<py::object>& keep,
                  detail::DigitizationView& view) {
  keep.reserve(2 * (grooves.size() + landmarks.size()));
  view.grooves.reserve(grooves.size());
  for (const auto& [key, p] : grooves) {
    std::string_view name;
    if (!utf8_name(key, name) || !py::array_t<double>::check_(p)) return false;
    const auto a = py::reinterpret_borrow<py::array>(p);
    if (a.ndim() != 2 || a.shape(1) != 3 || !(a.flags() & py::array::c_style)) return false;
    const auto* data = static_cast<const double*>(a.data());
    if (reinterpret_cast<std::uintptr_t>(data) % alignof(double) != 0) return false;
    view.grooves.push_back({name, detail::Points(data, 3, static_cast<Eigen::Index>(a.shape(0)))});
    keep.push_back(py::reinterpret_borrow<py::object>(key));
    keep.push_back(py::reinterpret_borrow<py::object>(p));
  }
  view.landmarks.reserve(landmarks.size());
  for (const auto& [key, p] : landmarks) {
    std::string_view name;
    Eigen::Vector3d point;
    if (!utf8_name(key, name) || !point_from_float64(p, point)) return false;
    view.landmarks.push_back({name, point});
    keep.push_back(py::reinterpret_borrow<py::object>(key));
  }
  return true;
}

RobustOptions robust_options_from(const std::string& loss, double loss_scale, const py::object& sigma_mm,
                                  double outlier_threshold) {
  RobustOptions o;
  o.loss = robust_loss_from_string(loss);
  o.loss_scale = loss_scale;
  o.sigma_mm = sigma_mm.is_none() ? 0.0 : sigma_mm.cast<double>();
  if (!sigma_mm.is_none() && !(o.sigma_mm > 0.0)) {
    throw std::invalid_argument("sigma_mm must be > 0, or None to estimate it; got " + std::to_string(o.sigma_mm));
  }
  o.outlier_threshold = outlier_threshold;
  return o;
}

// The body of _core.calibrate (Float64Only = false: any array-like, copied, converted with
// messages naming the feature) and of _core._calibrate_float64 (true: None unless every entry
// takes the fast path, whose arrays are read where they lie).
template <bool Float64Only>
py::object calibrate_entry(const ToolModel& tool, const py::dict& grooves, const py::dict& landmarks,
                           const std::string& method, int samples_per_groove, const std::string& orientation,
                           bool robust, const std::string& loss, double loss_scale, const py::object& sigma_mm,
                           double outlier_threshold, const py::object& landmark_sigma_mm,
                           const py::object& endpoint_sigma_mm, const py::object& initial_T_eff_marker,
                           double observability_tolerance, int max_iterations, const std::string& report) {
  std::vector<py::object> keep;  // Float64Only: what the view reads (declared first: freed last, with the GIL)
  Digitization owned;
  detail::DigitizationView view;
  if constexpr (Float64Only) {
    if (!float64_view(grooves, landmarks, keep, view)) return py::none();  // an entry off the fast path
  } else {
    owned = digitization_from(grooves, landmarks);
    view = detail::view_of(owned);
  }
  CalibrationOptions opt;
  opt.method = calibration_method_from_string(method);
  opt.samples_per_groove = samples_per_groove;
  opt.orientation = groove_orientation_from_string(orientation);
  opt.robust = robust;
  opt.robust_options = robust_options_from(loss, loss_scale, sigma_mm, outlier_threshold);
  auto positive_or_none = [](const py::object& v, const char* what) {
    if (v.is_none()) return 0.0;
    const double x = v.cast<double>();
    if (!(x > 0.0)) throw std::invalid_argument(std::string(what) + " must be > 0, or None; got " + std::to_string(x));
    return x;
  };
  opt.refinement.landmark_sigma_mm = positive_or_none(landmark_sigma_mm, "landmark_sigma_mm");
  opt.refinement.endpoint_sigma_mm = positive_or_none(endpoint_sigma_mm, "endpoint_sigma_mm");
  if (!initial_T_eff_marker.is_none()) {
    opt.refinement.initial_T_eff_marker = isometry_from_array(initial_T_eff_marker, "initial_T_eff_marker");
  }
  opt.refinement.observability_tolerance = observability_tolerance;
  opt.refinement.max_iterations = max_iterations;
  opt.report = report_detail_from_string(report);
  CalibrationResult result;
  {
    py::gil_scoped_release release;
    result = detail::calibrate_timed(tool, view, opt, nullptr);
  }
  return py::cast(std::move(result));
}

template <typename D>
auto full_member(D CalibrationResult::*member, const char* field) {
  return [member, field](const CalibrationResult& r) -> const D& {
    require_full(r, field);
    return r.*member;
  };
}

template <typename D>
auto full_alias(D CalibrationResult::*member, const char* old_name, const char* new_name, const char* field) {
  return [alias = deprecated_alias(member, old_name, new_name), field](const CalibrationResult& r) -> D {
    require_full(r, field);
    return alias(r);
  };
}

}  // namespace

void bind_core(py::module_& m) {
  m.attr("MAX_SAMPLES_PER_GROOVE") = kMaxSamplesPerGroove;
  m.attr("CALIBRATION_METHODS") = names_of(kCalibrationMethods);
  m.attr("GROOVE_ORIENTATIONS") = names_of(kGrooveOrientations);
  m.attr("CALIBRATION_REPORTS") = names_of(kReportDetails);
  m.attr("ROBUST_LOSSES") = names_of(kRobustLosses);
  py::class_<RegistrationResult>(m, "RegistrationResult",
                                 "Paired-point registration result; see gbec.register_points.")
      .def_property_readonly(
          "T_target_source", [](const RegistrationResult& r) { return isometry_to_array(r.T_target_source); },
          "(4, 4) maps source-frame points into the target frame: target_i ≈ T_target_source @ [source_i, 1] (mm).")
      .def_readonly("residuals", &RegistrationResult::residuals_mm, "(N,) per-pair residuals, mm.")
      .def_readonly("fre_mm", &RegistrationResult::fre_mm, "RMS of the residuals (weighted when weighted), mm.")
      .def_property_readonly("transform",
                             [](const RegistrationResult& r) {
                               const Eigen::Isometry3d T =
                                   deprecated_alias(&RegistrationResult::T_target_source, "RegistrationResult.transform",
                                                    "T_target_source")(r);
                               return isometry_to_array(T);
                             },
                             "Deprecated alias of T_target_source (kept for one release).")
      .def_property_readonly("fre", deprecated_alias(&RegistrationResult::fre_mm, "RegistrationResult.fre", "fre_mm"),
                             "Deprecated alias of fre_mm (kept for one release).")
      .def_readonly("singular_values", &RegistrationResult::source_singular_values_mm,
                    "(3,) singular values of the centred source points, mm.")
      .def("__repr__", [](const RegistrationResult& r) {
        return "RegistrationResult(fre_mm=" + std::to_string(r.fre_mm) + ", n=" + std::to_string(r.residuals_mm.size()) + ")";
      });

  m.def(
      "register_points",
      [](const py::object& source, const py::object& target, const py::object& weights) {
        const Eigen::Matrix3Xd s = points_from_array(source, "source");
        const Eigen::Matrix3Xd t = points_from_array(target, "target");
        const Eigen::VectorXd w = vector_from_array(weights, "weights");
        py::gil_scoped_release release;
        return register_points(s, t, w);
      },
      py::arg("source"), py::arg("target"), py::arg("weights") = py::none());

  m.def(
      "nearest_rotation",
      [](const py::object& M) {
        bool batched = false;
        std::vector<Eigen::Matrix3d> ms = matrices_from_array(M, "M", batched);
        for (std::size_t k = 0; k < ms.size(); ++k) {
          if (!ms[k].allFinite()) {
            throw py::value_error(batched ? "M[" + std::to_string(k) + "] contains a non-finite value"
                                          : std::string("M contains a non-finite value"));
          }
        }
        {
          py::gil_scoped_release release;
          for (Eigen::Matrix3d& R : ms) R = nearest_rotation(R);
        }
        return matrices_to_array(ms, batched);
      },
      py::arg("M"),
      "Proper rotation(s) nearest to M in the Frobenius norm (det +1; U diag(1, 1, det(U V^T)) V^T of the "
      "SVD M = U S V^T): (3, 3) -> (3, 3), (N, 3, 3) -> (N, 3, 3).");

  py::class_<LineFit>(m, "LineFit", "Total-least-squares line fit; see gbec.fit_line.")
      .def_readonly("centroid", &LineFit::centroid, "(3,) centroid of the points, mm.")
      .def_readonly("direction", &LineFit::direction, "(3,) unit direction, oriented along the point order.")
      .def_readonly("distances", &LineFit::distances_mm, "(N,) perpendicular distance of each point, mm.")
      .def_readonly("projections", &LineFit::projections_mm, "(N,) along-line coordinate of each point, mm.")
      .def_readonly("rms_mm", &LineFit::rms_mm, "RMS perpendicular distance, mm.")
      .def_readonly("mean_mm", &LineFit::mean_mm, "Mean perpendicular distance, mm.")
      .def_readonly("max_mm", &LineFit::max_mm, "Largest perpendicular distance, mm.")
      .def_property_readonly("rms", deprecated_alias(&LineFit::rms_mm, "LineFit.rms", "rms_mm"),
                             "Deprecated alias of rms_mm (kept for one release).")
      .def_property_readonly("mean", deprecated_alias(&LineFit::mean_mm, "LineFit.mean", "mean_mm"),
                             "Deprecated alias of mean_mm (kept for one release).")
      .def_property_readonly("max", deprecated_alias(&LineFit::max_mm, "LineFit.max", "max_mm"),
                             "Deprecated alias of max_mm (kept for one release).")
      .def_property_readonly("extent", [](const LineFit& f) { return py::make_tuple(f.t_min_mm, f.t_max_mm); },
                             "(t_min, t_max): extreme along-line coordinates, mm.")
      .def_property_readonly("length", &LineFit::extent_mm, "t_max - t_min, mm.")
      .def_readonly("singular_values", &LineFit::singular_values_mm, "(3,) of the centred points, mm.")
      .def_readonly("weights", &LineFit::weights,
                    "(N,) weights of the final fit: the given ones (fit_line) or the IRLS weights (robust fit).")
      .def_readonly("sigma_mm", &LineFit::sigma_mm, "Robust per-axis sigma (MAD) of the perpendicular residuals, mm.")
      .def_property_readonly("sigma", deprecated_alias(&LineFit::sigma_mm, "LineFit.sigma", "sigma_mm"),
                             "Deprecated alias of sigma_mm (kept for one release).")
      .def_property_readonly("outliers", [](const LineFit& f) { return indices_to_array(f.outliers); },
                             "(K,) indices of points beyond outlier_threshold robust sigma (robust fit only).")
      .def("point_at", &LineFit::point_at, py::arg("t"), "Point centroid + t * direction, mm.")
      .def("__repr__", [](const LineFit& f) {
        return "LineFit(rms_mm=" + std::to_string(f.rms_mm) + ", length=" + std::to_string(f.extent_mm()) + " mm)";
      });

  m.def(
      "fit_line_robust",
      [](const py::object& points, const std::string& loss, double loss_scale, const py::object& sigma_mm,
         double outlier_threshold) {
        const Eigen::Matrix3Xd p = points_from_array(points, "points");
        const RobustOptions o = robust_options_from(loss, loss_scale, sigma_mm, outlier_threshold);
        py::gil_scoped_release release;
        return fit_line_robust(p, o);
      },
      py::arg("points"), py::arg("loss") = to_string(RobustOptions{}.loss),
      py::arg("loss_scale") = RobustOptions{}.loss_scale, py::arg("sigma_mm") = py::none(),
      py::arg("outlier_threshold") = RobustOptions{}.outlier_threshold);

  m.def(
      "fit_line",
      [](const py::object& points, const py::object& weights) {
        const Eigen::Matrix3Xd p = points_from_array(points, "points");
        const Eigen::VectorXd w = vector_from_array(weights, "weights");
        py::gil_scoped_release release;
        return fit_line(p, w);
      },
      py::arg("points"), py::arg("weights") = py::none());

  py::class_<ToolModel>(m, "ToolModel", "Validated tool CAD (end-effector frame, mm); use gbec.Tool.")
      .def(py::init([](const std::vector<std::pair<std::string, py::object>>& landmarks,
                       const std::vector<std::tuple<std::string, py::object, py::object>>& grooves,
                       const std::string& name) {
             std::vector<Landmark> ls;
             for (const auto& [n, p] : landmarks) ls.push_back({n, point_from_array(p, "landmark '" + n + "'")});
             std::vector<Groove> gs;
             for (const auto& [n, a, b] : grooves) {
               gs.push_back({n, point_from_array(a, "groove '" + n + "' start"), point_from_array(b, "groove '" + n + "' end")});
             }
             return ToolModel(std::move(ls), std::move(gs), name);
           }),
           py::arg("landmarks"), py::arg("grooves"), py::arg("name") = "")
      .def_static(
          "circular_flange",
          [](double radius, const std::vector<double>& thetas_deg, const std::vector<double>& heights,
             const std::vector<std::tuple<std::string, py::object, py::object>>& grooves, const std::string& name) {
            std::vector<Groove> gs;
            for (const auto& [n, a, b] : grooves) {
              gs.push_back({n, point_from_array(a, "groove '" + n + "' start"), point_from_array(b, "groove '" + n + "' end")});
            }
            return ToolModel::circular_flange(radius, thetas_deg, heights, std::move(gs), name);
          },
          py::arg("radius"), py::arg("thetas_deg"), py::arg("heights"), py::arg("grooves"), py::arg("name") = "")
      .def_property_readonly("name", &ToolModel::name)
      .def_property_readonly("landmarks",
                             [](const ToolModel& t) {
                               std::vector<std::pair<std::string, Eigen::Vector3d>> out;
                               for (const auto& l : t.landmarks()) out.emplace_back(l.name, l.position_mm);
                               return out;
                             })
      .def_property_readonly("grooves", [](const ToolModel& t) {
        std::vector<std::tuple<std::string, Eigen::Vector3d, Eigen::Vector3d>> out;
        for (const auto& g : t.grooves()) out.emplace_back(g.name, g.start_mm, g.end_mm);
        return out;
      });

  py::class_<GrooveReport>(m, "GrooveReport", "Per-groove calibration report (mm).")
      .def_readonly("name", &GrooveReport::name)
      .def_readonly("num_points", &GrooveReport::num_points)
      .def_readonly("line", &GrooveReport::line, "LineFit of the trace in the marker frame.")
      .def_readonly("reversed", &GrooveReport::reversed, "The trace was paired end-to-start.")
      .def_readonly("residual_mm", &GrooveReport::residual_mm, "Mean residual over the sampled pairs, mm.")
      .def_readonly("fle_before_mm", &GrooveReport::fle_before_mm, "RMS distance of raw points to the CAD line, mm.")
      .def_readonly("fle_after_mm", &GrooveReport::fle_after_mm, "Same for their projections on the fitted line, mm.")
      .def_property_readonly("residual", deprecated_alias(&GrooveReport::residual_mm, "GrooveReport.residual", "residual_mm"),
                             "Deprecated alias of residual_mm (kept for one release).")
      .def_property_readonly("fle_before", deprecated_alias(&GrooveReport::fle_before_mm, "GrooveReport.fle_before", "fle_before_mm"),
                             "Deprecated alias of fle_before_mm (kept for one release).")
      .def_property_readonly("fle_after", deprecated_alias(&GrooveReport::fle_after_mm, "GrooveReport.fle_after", "fle_after_mm"),
                             "Deprecated alias of fle_after_mm (kept for one release).")
      .def_readonly("distances", &GrooveReport::distances_mm,
                    "(N,) distance of each point to the CAD groove line under T_eff_marker, mm.")
      .def_readonly("weights", &GrooveReport::weights, "(N,) robust weights in (0, 1].")
      .def_property_readonly("outliers", [](const GrooveReport& g) { return indices_to_array(g.outliers); },
                             "(K,) indices of the flagged points.");

  py::class_<LandmarkReport>(m, "LandmarkReport", "Per-landmark calibration report (mm).")
      .def_readonly("name", &LandmarkReport::name)
      .def_readonly("residual_mm", &LandmarkReport::residual_mm, "||T_eff_marker @ digitized - cad||, mm.")
      .def_property_readonly("residual", deprecated_alias(&LandmarkReport::residual_mm, "LandmarkReport.residual", "residual_mm"),
                             "Deprecated alias of residual_mm (kept for one release).")
      .def_readonly("cad", &LandmarkReport::cad_mm, "(3,) CAD position, end-effector frame, mm.")
      .def_readonly("weight", &LandmarkReport::weight, "Robust weight in (0, 1].")
      .def_readonly("outlier", &LandmarkReport::outlier, "Flagged as an outlier.");

  py::class_<Observability>(m, "Observability",
                            "Which pose directions the features constrain (information matrix of the "
                            "point-to-line / point-to-point problem).")
      .def_readonly("eigenvalues", &Observability::eigenvalues,
                    "(6,) ascending eigenvalues of J^T J in (L*dtheta, dc), unit weights: effective numbers of "
                    "point measurements per direction.")
      .def_readonly("eigenvectors", &Observability::eigenvectors, "(6, 6) columns, same order.")
      .def_readonly("centre", &Observability::centre_mm, "(3,) centroid of the features, end-effector frame, mm.")
      .def_readonly("length_scale", &Observability::length_scale_mm, "L: RMS distance of the features from it, mm.")
      .def_readonly("tolerance", &Observability::tolerance, "Relative eigenvalue below which a direction is free.")
      .def_readonly("rank", &Observability::rank, "Constrained directions (6 = fully observable).")
      .def_property_readonly("observable", &Observability::observable)
      .def_readonly("free_directions", &Observability::free_directions,
                    "The unconstrained directions in words (end-effector frame).")
      .def_property_readonly(
          "free_twists",
          [](const Observability& o) {
            py::array_t<double> a({static_cast<py::ssize_t>(o.free_twists.size()), py::ssize_t{6}});
            auto v = a.mutable_unchecked<2>();
            for (std::size_t i = 0; i < o.free_twists.size(); ++i)
              for (int j = 0; j < 6; ++j) v(static_cast<py::ssize_t>(i), j) = o.free_twists[i][j];
            return a;
          },
          "(K, 6) free directions as twists [omega (rad), v (mm)]: a point x of the end-effector frame moves "
          "by omega x x + v.")
      .def_property_readonly("summary", &Observability::summary)
      .def("__repr__", [](const Observability& o) { return "Observability(" + o.summary() + ")"; });

  py::class_<RefinementSummary>(m, "RefinementSummary", "How the refine method's minimisation went.")
      .def_readonly("iterations", &RefinementSummary::iterations)
      .def_readonly("converged", &RefinementSummary::converged)
      .def_readonly("initial_cost", &RefinementSummary::initial_cost)
      .def_readonly("final_cost", &RefinementSummary::final_cost)
      .def_property_readonly("loss", [](const RefinementSummary& r) { return to_string(r.loss); })
      .def_readonly("loss_scale_mm", &RefinementSummary::loss_scale_mm)
      .def_readonly("sigma_mm", &RefinementSummary::start_sigma_mm, "sigma used to normalise the residuals, mm.")
      .def_readonly("rotation_change_deg", &RefinementSummary::rotation_change_deg)
      .def_readonly("translation_change_mm", &RefinementSummary::translation_change_mm)
      .def("__repr__", [](const RefinementSummary& r) {
        return "RefinementSummary(iterations=" + std::to_string(r.iterations) +
               ", converged=" + (r.converged ? "True" : "False") + ")";
      });

  py::class_<CalibrationResult>(m, "CalibrationResult", "Result of gbec.calibrate.")
      .def_property_readonly(
          "T_eff_marker", [](const CalibrationResult& r) { return isometry_to_array(r.T_eff_marker); },
          "(4, 4) maps marker-frame points to end-effector-frame points: p_eff = T_eff_marker @ p_marker (mm).")
      .def_property_readonly("method", [](const CalibrationResult& r) { return to_string(r.method); })
      .def_readonly("fre_mm", &CalibrationResult::fre_mm,
                    "RMS residual over all registered pairs (refine: of every groove point's distance to its CAD line "
                    "and every landmark residual), mm.")
      .def_property_readonly("fre", deprecated_alias(&CalibrationResult::fre_mm, "CalibrationResult.fre", "fre_mm"),
                             "Deprecated alias of fre_mm (kept for one release).")
      .def_readonly("num_pairs", &CalibrationResult::num_pairs)
      .def_property_readonly(
          "report", [](const CalibrationResult& r) { return to_string(r.report); },
          "\"full\", or \"transform\": only T_eff_marker, method, fre_mm and num_pairs were computed, and the "
          "diagnostics raise gbec.GbecError.")
      .def_property_readonly("grooves", full_member(&CalibrationResult::grooves, "grooves"), "list[GrooveReport], one per digitized groove.")
      .def_property_readonly(
          "groove_residuals",
          [](const CalibrationResult& r) {
            require_full(r, "groove_residuals");
            py::dict d;
            for (const auto& g : r.grooves) d[py::str(g.name)] = g.residual_mm;
            return d;
          },
          "{groove: mean residual of its sampled pairs, mm} (the paper's Fig. 8).")
      .def_property_readonly(
          "landmark_residuals",
          [](const CalibrationResult& r) {
            require_full(r, "landmark_residuals");
            py::dict d;
            for (const auto& l : r.landmarks) d[py::str(l.name)] = l.residual_mm;
            return d;
          },
          "{landmark: residual, mm}.")
      .def_property_readonly(
          "line_errors",
          [](const CalibrationResult& r) {
            require_full(r, "line_errors");
            py::dict d;
            for (const auto& g : r.grooves) d[py::str(g.name)] = g.line.rms_mm;
            return d;
          },
          "{groove: RMS distance of its points to their fitted line, mm} (the paper's Fig. 6).")
      .def_property_readonly("lines", &line_fits, "{groove: LineFit}.")
      .def_property_readonly("fle_before_mm", full_member(&CalibrationResult::fle_before_mm, "fle_before_mm"),
                    "RMS distance of all groove points to the CAD grooves in the marker frame, mm (None without grooves).")
      .def_property_readonly("fle_after_mm", full_member(&CalibrationResult::fle_after_mm, "fle_after_mm"),
                    "Same after projecting the points on their fitted lines, mm (None without grooves).")
      .def_property_readonly("fle_before", full_alias(&CalibrationResult::fle_before_mm, "CalibrationResult.fle_before", "fle_before_mm", "fle_before"),
                             "Deprecated alias of fle_before_mm (kept for one release).")
      .def_property_readonly("fle_after", full_alias(&CalibrationResult::fle_after_mm, "CalibrationResult.fle_after", "fle_after_mm", "fle_after"),
                             "Deprecated alias of fle_after_mm (kept for one release).")
      .def_property_readonly("landmarks", full_member(&CalibrationResult::landmarks, "landmarks"), "list[LandmarkReport], one per digitized landmark.")
      .def_property_readonly(
          "covariance",
          [](const CalibrationResult& r) -> py::object {
            require_full(r, "covariance");
            if (!r.covariance) return py::none();
            return py::cast(Eigen::MatrixXd(*r.covariance));
          },
          "(6, 6) covariance of T_eff_marker, order [rx, ry, rz (rad), tx, ty, tz (mm)], R = Exp(r) @ R_hat "
          "(left perturbation about the end-effector axes), t = t_hat + dt; None for grooves/combined.")
      .def_property_readonly(
          "std_rotation_deg",
          [](const CalibrationResult& r) -> py::object {
            require_full(r, "std_rotation_deg");
            if (!r.covariance) return py::none();
            return py::cast(Eigen::VectorXd(r.std_rotation_deg()));
          },
          "(3,) 1-sigma rotation about the end-effector x/y/z axes, deg (None without covariance).")
      .def_property_readonly(
          "std_translation_mm",
          [](const CalibrationResult& r) -> py::object {
            require_full(r, "std_translation_mm");
            if (!r.covariance) return py::none();
            return py::cast(Eigen::VectorXd(r.std_translation_mm()));
          },
          "(3,) 1-sigma translation along the end-effector x/y/z axes, mm (None without covariance).")
      .def(
          "predicted_tre",
          [](const CalibrationResult& r, const py::object& point) {
            require_full(r, "predicted_tre");
            return r.predicted_tre_mm(point_from_array(point, "point"));
          },
          py::arg("point"),
          "Predicted RMS target registration error (mm) at a point of the end-effector frame (mm), first-order.")
      .def(
          "target_covariance",
          [](const CalibrationResult& r, const py::object& point) {
            require_full(r, "target_covariance");
            const Eigen::Vector3d p = point_from_array(point, "point");
            if (!r.covariance) r.predicted_tre_mm(p);  // throws the explanatory GbecError
            return Eigen::Matrix3d(target_covariance(*r.covariance, r.T_eff_marker, p));
          },
          py::arg("point"), "(3, 3) covariance (mm^2) of the mapped point, end-effector frame.")
      .def(
          "fitzpatrick1998_tre",
          [](const CalibrationResult& r, const py::object& point) {
            require_full(r, "fitzpatrick1998_tre");
            return r.fitzpatrick1998_tre_mm(point_from_array(point, "point"));
          },
          py::arg("point"), "Fitzpatrick-West-Maurer 1998 TRE (mm) at a point (landmarks method only).")
      .def_property_readonly(
          "outliers",
          [](const CalibrationResult& r) {
            require_full(r, "outliers");
            py::dict d;
            for (const auto& g : r.grooves) d[py::str(g.name)] = indices_to_array(g.outliers);
            for (const auto& l : r.landmarks) {
              d[py::str(l.name)] = indices_to_array(l.outlier ? std::vector<int>{0} : std::vector<int>{});
            }
            return d;
          },
          "{feature: (K,) int indices of its flagged points}; a landmark is one point (index 0).")
      .def_property_readonly(
          "weights",
          [](const CalibrationResult& r) {
            require_full(r, "weights");
            py::dict d;
            for (const auto& g : r.grooves) d[py::str(g.name)] = g.weights;
            for (const auto& l : r.landmarks) d[py::str(l.name)] = Eigen::VectorXd::Constant(1, l.weight);
            return d;
          },
          "{feature: (N,) robust weights}.")
      .def_property_readonly("observability", full_member(&CalibrationResult::observability, "observability"))
      .def_property_readonly("sigma_mm", full_member(&CalibrationResult::sigma_mm, "sigma_mm"), "Robust per-axis sigma of the groove residuals, mm.")
      .def_property_readonly("landmark_sigma_mm", full_member(&CalibrationResult::landmark_sigma_mm, "landmark_sigma_mm"),
                    "Robust per-axis sigma of the landmark residuals, mm (0 with fewer than 3 landmarks).")
      .def_property_readonly("sigma", full_alias(&CalibrationResult::sigma_mm, "CalibrationResult.sigma", "sigma_mm", "sigma"),
                             "Deprecated alias of sigma_mm (kept for one release).")
      .def_property_readonly("landmark_sigma", full_alias(&CalibrationResult::landmark_sigma_mm, "CalibrationResult.landmark_sigma", "landmark_sigma_mm", "landmark_sigma"),
                             "Deprecated alias of landmark_sigma_mm (kept for one release).")
      .def_property_readonly("refinement", full_member(&CalibrationResult::refinement, "refinement"), "RefinementSummary (refine only) or None.");

  m.def(
      "analyse_observability",
      [](const ToolModel& tool, const py::dict& grooves,
         const py::dict& landmarks, const py::object& T_eff_marker, double tolerance) {
        const Digitization d = digitization_from(grooves, landmarks);
        const Eigen::Isometry3d T = isometry_from_array(T_eff_marker, "T_eff_marker");
        py::gil_scoped_release release;
        return analyse_observability(tool, d, T, tolerance);
      },
      py::arg("tool"), py::arg("grooves"), py::arg("landmarks"), py::arg("T_eff_marker"),
      py::arg("tolerance") = RefinementOptions{}.observability_tolerance);

  // For bench/bench_core.py only: the C++ time of each stage of one calibrate() call on inputs
  // already converted (so the Python-side overhead can be told apart), microseconds.
  m.def(
      "_calibrate_stage_times",
      [](const ToolModel& tool, const py::dict& grooves,
         const py::dict& landmarks, const std::string& method, int samples_per_groove,
         const std::string& report, int repeat) {
        if (repeat < 1) throw py::value_error("repeat must be >= 1");
        const Digitization d = digitization_from(grooves, landmarks);
        const detail::DigitizationView view = detail::view_of(d);
        CalibrationOptions opt;
        opt.method = calibration_method_from_string(method);
        opt.samples_per_groove = samples_per_groove;
        opt.report = report_detail_from_string(report);
        // `repeat` back-to-back calls inside the extension; the median of each figure.
        std::vector<std::array<double, 6>> runs(static_cast<std::size_t>(repeat));
        {
          py::gil_scoped_release release;
          for (auto& run : runs) {
            detail::CalibrationStageTimes st;
            const auto a = std::chrono::steady_clock::now();
            detail::calibrate_timed(tool, view, opt, &st);
            run = {std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - a).count(),
                   st.fit_features_us, st.pair_us, st.register_us, st.refine_us, st.report_us};
          }
        }
        py::dict out;
        const char* keys[] = {"total", "fit_features", "pair", "register", "refine", "report"};
        for (std::size_t k = 0; k < 6; ++k) {
          std::vector<double> v;
          for (const auto& run : runs) v.push_back(run[k]);
          std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
          out[keys[k]] = v[v.size() / 2];
        }
        return out;
      },
      py::arg("tool"), py::arg("grooves"), py::arg("landmarks"), py::arg("method") = "grooves",
      py::arg("samples_per_groove") = CalibrationOptions{}.samples_per_groove,
      py::arg("report") = to_string(CalibrationOptions{}.report), py::arg("repeat") = 1);

  m.def(
      "fitzpatrick1998_tre",
      [](const py::object& fiducials, double fle_rms, const py::object& target) {
        return fitzpatrick1998_tre_mm(points_from_array(fiducials, "fiducials"), fle_rms,
                                      point_from_array(target, "target"));
      },
      py::arg("fiducials"), py::arg("fle_rms"), py::arg("target"));

  // _core.calibrate converts any array-like (the careful way, with messages naming the feature);
  // _core._calibrate_float64 takes the same arguments but only the fast path's entries, and
  // returns None, before any work, when an entry is not one (gbec.calibrate then converts the
  // mappings and calls _core.calibrate): the per-entry type checks of a recalibration loop in C++.
  // Defaults are the C++ defaults; gbec.calibrate passes every argument positionally, in this
  // order (a loop of transform-only recalibrations pays for each keyword matched).
  auto def_calibrate = [&m](const char* name, auto function) {
    m.def(name, function, py::arg("tool"), py::arg("grooves"), py::arg("landmarks"),
          py::arg("method") = to_string(CalibrationOptions{}.method),
          py::arg("samples_per_groove") = CalibrationOptions{}.samples_per_groove,
          py::arg("orientation") = to_string(CalibrationOptions{}.orientation),
          py::arg("robust") = CalibrationOptions{}.robust, py::arg("loss") = to_string(RobustOptions{}.loss),
          py::arg("loss_scale") = RobustOptions{}.loss_scale, py::arg("sigma_mm") = py::none(),
          py::arg("outlier_threshold") = RobustOptions{}.outlier_threshold,
          py::arg("landmark_sigma_mm") = py::none(), py::arg("endpoint_sigma_mm") = py::none(),
          py::arg("initial_T_eff_marker") = py::none(),
          py::arg("observability_tolerance") = RefinementOptions{}.observability_tolerance,
          py::arg("max_iterations") = RefinementOptions{}.max_iterations,
          py::arg("report") = to_string(CalibrationOptions{}.report));
  };
  def_calibrate("calibrate", &calibrate_entry<false>);
  def_calibrate("_calibrate_float64", &calibrate_entry<true>);
}

}  // namespace gbec::python
