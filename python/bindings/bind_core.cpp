// Bindings for registration, line fit, tool model and calibration.
#include <gbec/calibration.hpp>
#include <gbec/registration.hpp>
#include <gbec/tool_model.hpp>

#include "bindings.hpp"

namespace gbec::python {

namespace {

py::dict line_fits(const CalibrationResult& r) {
  py::dict d;
  for (const auto& g : r.grooves) d[py::str(g.name)] = g.line;
  return d;
}

GrooveOrientation orientation_from_string(const std::string& s) {
  if (s == "digitization-order") return GrooveOrientation::DigitizationOrder;
  if (s == "best-fit") return GrooveOrientation::BestFit;
  throw std::invalid_argument("unknown groove orientation '" + s + "'; choose 'digitization-order' or 'best-fit'");
}

}  // namespace

void bind_core(py::module_& m) {
  py::class_<RegistrationResult>(m, "RegistrationResult",
                                 "Paired-point registration result; see gbec.register_points.")
      .def_property_readonly("transform", [](const RegistrationResult& r) { return isometry_to_array(r.T_target_source); },
                             "(4, 4) T_target_source: target_i ≈ transform @ [source_i, 1].")
      .def_readonly("residuals", &RegistrationResult::residuals_mm, "(N,) per-pair residuals, mm.")
      .def_readonly("fre", &RegistrationResult::fre_mm, "RMS of the residuals (weighted when weighted), mm.")
      .def_readonly("singular_values", &RegistrationResult::source_singular_values_mm,
                    "(3,) singular values of the centred source points, mm.")
      .def("__repr__", [](const RegistrationResult& r) {
        return "RegistrationResult(fre=" + std::to_string(r.fre_mm) + " mm, n=" + std::to_string(r.residuals_mm.size()) + ")";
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

  py::class_<LineFit>(m, "LineFit", "Total-least-squares line fit; see gbec.fit_line.")
      .def_readonly("centroid", &LineFit::centroid, "(3,) centroid of the points, mm.")
      .def_readonly("direction", &LineFit::direction, "(3,) unit direction, oriented along the point order.")
      .def_readonly("distances", &LineFit::distances_mm, "(N,) perpendicular distance of each point, mm.")
      .def_readonly("projections", &LineFit::projections_mm, "(N,) along-line coordinate of each point, mm.")
      .def_readonly("rms", &LineFit::rms_mm, "RMS perpendicular distance, mm.")
      .def_readonly("mean", &LineFit::mean_mm, "Mean perpendicular distance, mm.")
      .def_readonly("max", &LineFit::max_mm, "Largest perpendicular distance, mm.")
      .def_property_readonly("extent", [](const LineFit& f) { return py::make_tuple(f.t_min_mm, f.t_max_mm); },
                             "(t_min, t_max): extreme along-line coordinates, mm.")
      .def_property_readonly("length", &LineFit::extent_mm, "t_max - t_min, mm.")
      .def_readonly("singular_values", &LineFit::singular_values_mm, "(3,) of the centred points, mm.")
      .def("point_at", &LineFit::point_at, py::arg("t"), "Point centroid + t * direction, mm.")
      .def("__repr__", [](const LineFit& f) {
        return "LineFit(rms=" + std::to_string(f.rms_mm) + " mm, length=" + std::to_string(f.extent_mm()) + " mm)";
      });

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
      .def_readonly("residual", &GrooveReport::residual_mm, "Mean residual over the sampled pairs, mm.")
      .def_readonly("fle_before", &GrooveReport::fle_before_mm, "RMS distance of raw points to the CAD line, mm.")
      .def_readonly("fle_after", &GrooveReport::fle_after_mm, "Same for their projections on the fitted line, mm.");

  py::class_<CalibrationResult>(m, "CalibrationResult", "Result of gbec.calibrate.")
      .def_property_readonly(
          "T_eff_marker", [](const CalibrationResult& r) { return isometry_to_array(r.T_eff_marker); },
          "(4, 4) maps marker-frame points to end-effector-frame points: p_eff = T_eff_marker @ p_marker (mm).")
      .def_property_readonly("method", [](const CalibrationResult& r) { return to_string(r.method); })
      .def_readonly("fre", &CalibrationResult::fre_mm, "RMS residual over all registered pairs, mm.")
      .def_readonly("num_pairs", &CalibrationResult::num_pairs)
      .def_readonly("grooves", &CalibrationResult::grooves, "list[GrooveReport], one per digitized groove.")
      .def_property_readonly(
          "groove_residuals",
          [](const CalibrationResult& r) {
            py::dict d;
            for (const auto& g : r.grooves) d[py::str(g.name)] = g.residual_mm;
            return d;
          },
          "{groove: mean residual of its sampled pairs, mm} (the paper's Fig. 8).")
      .def_property_readonly(
          "landmark_residuals",
          [](const CalibrationResult& r) {
            py::dict d;
            for (const auto& l : r.landmarks) d[py::str(l.name)] = l.residual_mm;
            return d;
          },
          "{landmark: residual, mm}.")
      .def_property_readonly(
          "line_errors",
          [](const CalibrationResult& r) {
            py::dict d;
            for (const auto& g : r.grooves) d[py::str(g.name)] = g.line.rms_mm;
            return d;
          },
          "{groove: RMS distance of its points to their fitted line, mm} (the paper's Fig. 6).")
      .def_property_readonly("lines", &line_fits, "{groove: LineFit}.")
      .def_readonly("fle_before", &CalibrationResult::fle_before_mm,
                    "RMS distance of all groove points to the CAD grooves in the marker frame, mm (None without grooves).")
      .def_readonly("fle_after", &CalibrationResult::fle_after_mm,
                    "Same after projecting the points on their fitted lines, mm (None without grooves).");

  m.def(
      "calibrate",
      [](const ToolModel& tool, const std::map<std::string, py::object>& grooves,
         const std::map<std::string, py::object>& landmarks, const std::string& method, int samples_per_groove,
         const std::string& orientation) {
        Digitization d;
        for (const auto& [n, p] : grooves) d.grooves[n] = points_from_array(p, "groove '" + n + "' points");
        for (const auto& [n, p] : landmarks) d.landmarks[n] = point_from_array(p, "landmark '" + n + "'");
        CalibrationOptions opt;
        opt.method = calibration_method_from_string(method);
        opt.samples_per_groove = samples_per_groove;
        opt.orientation = orientation_from_string(orientation);
        py::gil_scoped_release release;
        return calibrate(tool, d, opt);
      },
      py::arg("tool"), py::arg("grooves"), py::arg("landmarks"), py::arg("method"), py::arg("samples_per_groove"),
      py::arg("orientation"));
}

}  // namespace gbec::python
