// Bindings for the AX = XB / AX = ZB baselines and calibrate_hand_eye (gbec.handeye).
#include <gbec/handeye.hpp>

#include <cmath>
#include <sstream>

#include "bindings.hpp"

namespace gbec::python {

namespace {

py::array_t<double> affine_to_array(const Eigen::Matrix<double, 3, 4>& m) {
  py::array_t<double> out({static_cast<py::ssize_t>(4), static_cast<py::ssize_t>(4)});
  auto w = out.mutable_unchecked<2>();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 4; ++j) w(i, j) = m(i, j);
  for (int j = 0; j < 4; ++j) w(3, j) = j == 3 ? 1.0 : 0.0;
  return out;
}

RefineOptions refine_options(bool refine, const std::string& loss, double loss_scale_mm, double rotation_scale_mm,
                             int max_iterations) {
  RefineOptions o;
  o.enabled = refine;
  o.model = RefineModel::FixedScale;
  o.loss = robust_loss_from_string(loss);
  o.loss_scale_mm = loss_scale_mm;
  o.rotation_scale_mm = rotation_scale_mm;
  o.max_iterations = max_iterations;
  return o;
}

// The maximum-likelihood settings on top of refine_options.
RefineOptions ml_options(RefineOptions o, const std::string& model, const std::string& outlier_loss,
                         double outlier_threshold, int noise_rounds, bool anisotropic_tracker) {
  o.model = refine_model_from_string(model);
  o.outlier_loss = robust_loss_from_string(outlier_loss);
  o.outlier_threshold = outlier_threshold;
  o.noise_rounds = noise_rounds;
  o.anisotropic_tracker = anisotropic_tracker;
  return o;
}

py::dict noise_dict(const HandEyeNoise& n) {
  py::dict d;
  d["robot_rotation_rad"] = n.robot_rotation_rad;
  d["robot_translation_mm"] = n.robot_translation_mm;
  d["tracker_rotation_rad"] = n.tracker_rotation_rad;
  d["tracker_translation_mm"] = Eigen::Vector3d(n.tracker_translation_mm);
  return d;
}

HandEyeNoise noise_from_dict(const py::dict& d) {
  HandEyeNoise n;
  for (auto item : d) {
    const std::string key = py::str(item.first);
    if (key == "robot_rotation_rad") {
      n.robot_rotation_rad = item.second.cast<double>();
    } else if (key == "robot_translation_mm") {
      n.robot_translation_mm = item.second.cast<double>();
    } else if (key == "tracker_rotation_rad") {
      n.tracker_rotation_rad = item.second.cast<double>();
    } else if (key == "tracker_translation_mm") {
      const py::array_t<double> a = py::array_t<double, py::array::forcecast>::ensure(item.second);
      if (!a || (a.size() != 1 && a.size() != 3)) {
        throw py::value_error("noise['tracker_translation_mm'] must be a number or 3 numbers (camera x, y, z), mm");
      }
      for (int k = 0; k < 3; ++k) n.tracker_translation_mm[k] = a.data()[a.size() == 3 ? k : 0];
    } else {
      throw py::value_error("unknown noise key '" + key +
                            "'; use robot_rotation_rad, robot_translation_mm, tracker_rotation_rad, "
                            "tracker_translation_mm");
    }
  }
  return n;
}

template <typename Class, typename Result>
void add_common(Class& cls) {
  cls.def_property_readonly("pairs_total", [](const Result& r) { return r.pairs.total; },
                            "Motions formed (AX = XB: pose pairs; AX = ZB: pose pairs (0, j) for the checks).")
      .def_property_readonly("pairs_used", [](const Result& r) { return r.pairs.used; }, "Motions that entered the solve.")
      .def_property_readonly(
          "pairs_skipped",
          [](const Result& r) { return r.pairs.skipped_small_rotation + r.pairs.skipped_near_180; },
          "Motions skipped: pairs_skipped_small_rotation + pairs_skipped_near_180.")
      .def_property_readonly("pairs_skipped_small_rotation", [](const Result& r) { return r.pairs.skipped_small_rotation; },
                             "Motions rotating less than min_rotation_deg (on either side).")
      .def_property_readonly("pairs_skipped_near_180", [](const Result& r) { return r.pairs.skipped_near_180; },
                             "Motions rotating more than max_rotation_deg (on either side).")
      .def_property_readonly("angle_mismatch_deg", [](const Result& r) { return r.pairs.angle_mismatch_median_deg; },
                             "Median |angle(A_k) - angle(B_k)| over the used motions, degrees.")
      .def_property_readonly("screw_mismatch_mm", [](const Result& r) { return r.pairs.screw_mismatch_median_mm; },
                             "Median |q_A.t_A - q_B.t_B| over the used motions, mm.")
      .def_property_readonly("rotation_rank", [](const Result& r) { return r.rotation_system.rank; },
                             "Rank (0..3) of the rotation system sum(alpha alpha^T) of the A-side rotation vectors; "
                             "the rotation is determined from rank 2.")
      .def_property_readonly("rotation_condition", [](const Result& r) { return r.rotation_system.condition; },
                             "sigma1/sigma2 of the rotation system (inf when all axes are parallel).")
      .def_property_readonly("rotation_singular_values", [](const Result& r) { return r.rotation_system.singular_values; },
                             "(3,) singular values of the rotation system, descending, rad^2.")
      .def_property_readonly("axis_spread_deg", [](const Result& r) { return r.rotation_system.axis_spread_deg; },
                             "2 atan(sqrt(sigma2/sigma1)): for two motions, the angle between their axes, degrees.")
      .def_property_readonly("dominant_axis", [](const Result& r) { return r.rotation_system.dominant_axis; },
                             "(3,) unit axis of the largest singular value, in the frame of A's motions.")
      .def_readonly("rotation_residuals", &Result::rotation_residuals_rad, "(K,) rotation residuals, rad.")
      .def_readonly("translation_residuals", &Result::translation_residuals_mm, "(K,) translation residuals, mm.")
      .def_readonly("refined", &Result::refined, "True when the Ceres refinement ran.");
}

}  // namespace

void bind_handeye(py::module_& m) {
  m.attr("AXXB_METHODS") = names_of(kAxxbMethods);
  m.attr("AXZB_METHODS") = names_of(kAxzbMethods);
  m.attr("HANDEYE_METHODS") = names_of(kHandEyeMethods);
  m.attr("HANDEYE_SETUPS") = names_of(kHandEyeSetups);
  m.attr("PAIR_SELECTIONS") = names_of(kPairSelections);
  m.attr("REFINE_MODELS") = names_of(kRefineModels);

  py::class_<AxxbResult> axxb(m, "AxxbResult", "Result of gbec.solve_axxb (A_k X = X B_k).");
  axxb.def_property_readonly("transform", [](const AxxbResult& r) { return isometry_to_array(r.transform); },
                             "(4, 4) the X of A_k @ X = X @ B_k; rotation orthonormal, det +1.")
      .def_property_readonly("method", [](const AxxbResult& r) { return to_string(r.method); })
      .def_readonly("used_motions", &AxxbResult::used_motions, "Indices of the motions that entered the solve.");
  add_common<decltype(axxb), AxxbResult>(axxb);
  axxb.def("__repr__", [](const AxxbResult& r) {
    return "AxxbResult(method=" + to_string(r.method) + ", motions used=" + std::to_string(r.pairs.used) + "/" +
           std::to_string(r.pairs.total) + ", rotation rank=" + std::to_string(r.rotation_system.rank) + ")";
  });

  py::class_<AxzbResult> axzb(m, "AxzbResult", "Result of gbec.solve_axzb (A_i X = Z B_i).");
  axzb.def_property_readonly("transform_x", [](const AxzbResult& r) { return isometry_to_array(r.transform_x); },
                             "(4, 4) the X of A_i @ X = Z @ B_i; rotation orthonormal, det +1.")
      .def_property_readonly("transform_z", [](const AxzbResult& r) { return isometry_to_array(r.transform_z); },
                             "(4, 4) the Z of A_i @ X = Z @ B_i; rotation orthonormal, det +1.")
      .def_property_readonly("raw_x", [](const AxzbResult& r) { return affine_to_array(r.raw_x); },
                             "(4, 4) X before orthonormalisation (ernst2012/li2010: the 24-unknown solution).")
      .def_property_readonly("raw_z", [](const AxzbResult& r) { return affine_to_array(r.raw_z); },
                             "(4, 4) Z before orthonormalisation.")
      .def_readonly("non_orthogonality_x", &AxzbResult::non_orthogonality_x,
                    "max |sigma_i - 1| of raw_x's 3x3 block.")
      .def_readonly("non_orthogonality_z", &AxzbResult::non_orthogonality_z,
                    "max |sigma_i - 1| of raw_z's 3x3 block.")
      .def_readonly("covariance_x", &AxzbResult::covariance_x,
                    "(6, 6) ml refinement: covariance of X, [phi (rad, left frame); rho (mm)]; zeros otherwise.")
      .def_readonly("covariance_z", &AxzbResult::covariance_z, "(6, 6) ml refinement: covariance of Z.")
      .def_property_readonly("noise", [](const AxzbResult& r) { return noise_dict(r.noise); },
                             "ml refinement: the estimated pose noise (B in the tracker's place).")
      .def_readonly("kept_start", &AxzbResult::kept_start)
      .def_readonly("robot_translation_scale", &AxzbResult::robot_translation_scale,
                    "ml refinement: the factor of A's translations in the fitted model (1 unless the data show one).")
      .def_readonly("robot_translation_scale_sigma", &AxzbResult::robot_translation_scale_sigma,
                    "ml refinement: 1-sigma of robot_translation_scale (0 when it was not estimated).")
      .def_property_readonly("method", [](const AxzbResult& r) { return to_string(r.method); });
  add_common<decltype(axzb), AxzbResult>(axzb);
  axzb.def("__repr__", [](const AxzbResult& r) {
    return "AxzbResult(method=" + to_string(r.method) + ", poses=" + std::to_string(r.rotation_residuals_rad.size()) +
           ", rotation rank=" + std::to_string(r.rotation_system.rank) + ")";
  });

  auto wrong = [](const HandEyeResult& r, const char* asked, const char* instead) {
    throw py::attribute_error(std::string("this is a ") + to_string(r.setup) + " result: it has no " + asked +
                              "; use " + instead);
  };
  py::class_<HandEyeResult> he(m, "HandEyeResult", "Result of gbec.handeye.");
  he.def_property_readonly(
        "T_eff_marker",
        [wrong](const HandEyeResult& r) {
          if (r.setup != HandEyeSetup::MarkerInHand) wrong(r, "T_eff_marker", "T_eff_camera");
          return isometry_to_array(r.T_eff_sensor);
        },
        "(4, 4) marker-in-hand: p_eff = T_eff_marker @ p_marker (mm).")
      .def_property_readonly(
          "T_eff_camera",
          [wrong](const HandEyeResult& r) {
            if (r.setup != HandEyeSetup::CameraInHand) wrong(r, "T_eff_camera", "T_eff_marker");
            return isometry_to_array(r.T_eff_sensor);
          },
          "(4, 4) camera-in-hand: p_eff = T_eff_camera @ p_cam (mm).")
      .def_property_readonly(
          "T_base_cam",
          [wrong](const HandEyeResult& r) {
            if (r.setup != HandEyeSetup::MarkerInHand) wrong(r, "T_base_cam", "T_base_marker");
            return isometry_to_array(r.T_base_world);
          },
          "(4, 4) marker-in-hand: the fixed camera in the robot base, p_base = T_base_cam @ p_cam (mm).")
      .def_property_readonly(
          "T_base_marker",
          [wrong](const HandEyeResult& r) {
            if (r.setup != HandEyeSetup::CameraInHand) wrong(r, "T_base_marker", "T_base_cam");
            return isometry_to_array(r.T_base_world);
          },
          "(4, 4) camera-in-hand: the fixed marker in the robot base, p_base = T_base_marker @ p_marker (mm).")
      .def_property_readonly("T_eff_sensor", [](const HandEyeResult& r) { return isometry_to_array(r.T_eff_sensor); },
                             "(4, 4) T_eff_marker or T_eff_camera, whichever the setup defines.")
      .def_property_readonly("T_base_world", [](const HandEyeResult& r) { return isometry_to_array(r.T_base_world); },
                             "(4, 4) T_base_cam or T_base_marker, whichever the setup defines.")
      .def_property_readonly("raw_eff_sensor", [](const HandEyeResult& r) { return affine_to_array(r.raw_eff_sensor); },
                             "(4, 4) AX = ZB methods: T_eff_sensor before orthonormalisation; zeros otherwise.")
      .def_property_readonly("raw_base_world", [](const HandEyeResult& r) { return affine_to_array(r.raw_base_world); },
                             "(4, 4) AX = ZB methods: T_base_world before orthonormalisation; zeros otherwise.")
      .def_readonly("non_orthogonality_eff_sensor", &HandEyeResult::non_orthogonality_eff_sensor)
      .def_readonly("non_orthogonality_base_world", &HandEyeResult::non_orthogonality_base_world)
      .def_property_readonly("refine_model", [](const HandEyeResult& r) { return to_string(r.refine_model); },
                             "The refinement model used when refined: 'ml' or 'fixed-scale'.")
      .def_readonly("covariance_eff_sensor", &HandEyeResult::covariance_eff_sensor,
                    "(6, 6) ml refinement: covariance of T_eff_sensor for R -> exp([phi]x) R, t -> t + rho, "
                    "[phi (rad, eff frame); rho (mm)]; zeros otherwise.")
      .def_readonly("covariance_base_world", &HandEyeResult::covariance_base_world,
                    "(6, 6) ml refinement: covariance of T_base_world, [phi (rad, base frame); rho (mm)].")
      .def_readonly("cross_covariance", &HandEyeResult::cross_covariance,
                    "(6, 6) ml refinement: cov(delta T_eff_sensor, delta T_base_world).")
      .def_readonly("sigma_eff_sensor", &HandEyeResult::sigma_eff_sensor,
                    "(6,) 1-sigma of T_eff_sensor: rotation about eff x, y, z (rad), translation x, y, z (mm).")
      .def_readonly("sigma_base_world", &HandEyeResult::sigma_base_world,
                    "(6,) 1-sigma of T_base_world: rotation about base x, y, z (rad), translation (mm).")
      .def_property_readonly("noise", [](const HandEyeResult& r) { return noise_dict(r.noise); },
                             "ml refinement: the pose noise estimated from the residuals (1-sigma per component): "
                             "robot_rotation_rad, robot_translation_mm, tracker_rotation_rad, "
                             "tracker_translation_mm (3,) along the camera axes.")
      .def_readonly("outlier_poses", &HandEyeResult::outlier_poses,
                    "ml refinement: poses whose whitened residual exceeds outlier_threshold.")
      .def_readonly("kept_start", &HandEyeResult::kept_start,
                    "ml refinement: True when the closed-form start had the lower final-model cost and was kept.")
      .def_readonly("start_cost", &HandEyeResult::start_cost, "ml refinement: final-model cost of the start.")
      .def_readonly("final_cost", &HandEyeResult::final_cost, "ml refinement: final-model cost of the refined result.")
      .def_readonly("robot_translation_scale", &HandEyeResult::robot_translation_scale,
                    "ml refinement: the factor s of the robot's translations in the fitted model T_base_eff = (R, s t), "
                    "estimated where the data show a robot-to-tracker scale (a score test beyond log N and chi2_1 at 99.9 %, "
                    "22 poses or more); else 1.")
      .def_readonly("robot_translation_scale_sigma", &HandEyeResult::robot_translation_scale_sigma,
                    "ml refinement: 1-sigma of robot_translation_scale (0 when it was not estimated).")
      .def_property_readonly("setup", [](const HandEyeResult& r) { return to_string(r.setup); })
      .def_property_readonly("method", [](const HandEyeResult& r) { return to_string(r.method); });
  add_common<decltype(he), HandEyeResult>(he);
  he.def("__repr__", [](const HandEyeResult& r) {
    std::ostringstream os;
    os.precision(4);
    const auto& t = r.translation_residuals_mm;
    os << "HandEyeResult(setup=" << to_string(r.setup) << ", method=" << to_string(r.method)
       << ", poses=" << t.size() << ", pairs used=" << r.pairs.used << "/" << r.pairs.total
       << ", rms translation residual=" << std::sqrt(t.squaredNorm() / static_cast<double>(t.size())) << " mm"
       << (r.refined ? ", refined" : "") << ")";
    return os.str();
  });

  // Everything after the poses is a keyword argument whose default is the C++ default.
  const HandEyeOptions hd;
  const AxxbOptions xd;
  const AxzbOptions zd;
  m.def(
      "handeye",
      [](const py::object& T_base_eff, const py::object& T_cam_marker, const std::string& setup,
         const std::string& method, const std::string& pairs, bool refine, const std::string& loss,
         double loss_scale_mm, double rotation_scale_mm, int max_iterations, double min_rotation_deg,
         double max_rotation_deg, double min_axis_spread_deg, double max_angle_mismatch_deg,
         double max_screw_mismatch_mm, double diagnose_residual_mm, double rigidity_tolerance,
         const std::string& refine_model, const std::string& outlier_loss, double outlier_threshold, int noise_rounds,
         bool anisotropic_tracker) {
        const auto A = poses_from_array(T_base_eff, "T_base_eff", /*check_rotation=*/false);
        const auto B = poses_from_array(T_cam_marker, "T_cam_marker", /*check_rotation=*/false);
        HandEyeOptions o;
        o.setup = hand_eye_setup_from_string(setup);
        o.method = hand_eye_method_from_string(method);
        o.pairs = pair_selection_from_string(pairs);
        o.refine = ml_options(refine_options(refine, loss, loss_scale_mm, rotation_scale_mm, max_iterations),
                              refine_model, outlier_loss, outlier_threshold, noise_rounds, anisotropic_tracker);
        o.min_rotation_deg = min_rotation_deg;
        o.max_rotation_deg = max_rotation_deg;
        o.min_axis_spread_deg = min_axis_spread_deg;
        o.max_angle_mismatch_deg = max_angle_mismatch_deg;
        o.max_screw_mismatch_mm = max_screw_mismatch_mm;
        o.diagnose_residual_mm = diagnose_residual_mm;
        o.rigidity_tolerance = rigidity_tolerance;
        py::gil_scoped_release release;
        return calibrate_hand_eye(A, B, o);
      },
      py::arg("T_base_eff"), py::arg("T_cam_marker"), py::kw_only(), py::arg("setup") = to_string(hd.setup),
      py::arg("method") = to_string(hd.method), py::arg("pairs") = to_string(hd.pairs),
      py::arg("refine") = hd.refine.enabled, py::arg("loss") = to_string(hd.refine.loss),
      py::arg("loss_scale_mm") = hd.refine.loss_scale_mm, py::arg("rotation_scale_mm") = hd.refine.rotation_scale_mm,
      py::arg("max_iterations") = hd.refine.max_iterations, py::arg("min_rotation_deg") = hd.min_rotation_deg,
      py::arg("max_rotation_deg") = hd.max_rotation_deg, py::arg("min_axis_spread_deg") = hd.min_axis_spread_deg,
      py::arg("max_angle_mismatch_deg") = hd.max_angle_mismatch_deg,
      py::arg("max_screw_mismatch_mm") = hd.max_screw_mismatch_mm,
      py::arg("diagnose_residual_mm") = hd.diagnose_residual_mm, py::arg("rigidity_tolerance") = hd.rigidity_tolerance,
      py::arg("refine_model") = to_string(hd.refine.model), py::arg("outlier_loss") = to_string(hd.refine.outlier_loss),
      py::arg("outlier_threshold") = hd.refine.outlier_threshold, py::arg("noise_rounds") = hd.refine.noise_rounds,
      py::arg("anisotropic_tracker") = hd.refine.anisotropic_tracker);

  m.def(
      "handeye_covariance",
      [](const py::object& T_base_eff, const py::object& T_cam_marker, const py::object& T_eff_sensor,
         const py::object& T_base_world, const py::dict& noise, const std::string& setup) {
        const auto A = poses_from_array(T_base_eff, "T_base_eff", /*check_rotation=*/false);
        const auto B = poses_from_array(T_cam_marker, "T_cam_marker", /*check_rotation=*/false);
        const Eigen::Isometry3d X = isometry_from_array(T_eff_sensor, "T_eff_sensor");
        const Eigen::Isometry3d Z = isometry_from_array(T_base_world, "T_base_world");
        const HandEyeNoise n = noise_from_dict(noise);
        const HandEyeSetup su = hand_eye_setup_from_string(setup);
        py::gil_scoped_release release;
        return Eigen::Matrix<double, 12, 12>(hand_eye_covariance(A, B, X, Z, n, su));
      },
      py::arg("T_base_eff"), py::arg("T_cam_marker"), py::arg("T_eff_sensor"), py::arg("T_base_world"),
      py::arg("noise"), py::kw_only(), py::arg("setup") = to_string(hd.setup));

  m.def(
      "solve_axxb",
      [](const py::object& A_obj, const py::object& B_obj, const std::string& method, bool refine,
         const std::string& loss, double loss_scale_mm, double rotation_scale_mm, int max_iterations,
         double min_rotation_deg, double max_rotation_deg, double min_axis_spread_deg, double max_angle_mismatch_deg,
         double max_screw_mismatch_mm, double rigidity_tolerance, const std::string& refine_model) {
        const auto A = poses_from_array(A_obj, "A", /*check_rotation=*/false);
        const auto B = poses_from_array(B_obj, "B", /*check_rotation=*/false);
        AxxbOptions o;
        o.method = axxb_method_from_string(method);
        o.refine = refine_options(refine, loss, loss_scale_mm, rotation_scale_mm, max_iterations);
        o.refine.model = refine_model_from_string(refine_model);
        o.min_rotation_deg = min_rotation_deg;
        o.max_rotation_deg = max_rotation_deg;
        o.min_axis_spread_deg = min_axis_spread_deg;
        o.max_angle_mismatch_deg = max_angle_mismatch_deg;
        o.max_screw_mismatch_mm = max_screw_mismatch_mm;
        o.rigidity_tolerance = rigidity_tolerance;
        py::gil_scoped_release release;
        return solve_axxb(A, B, o);
      },
      py::arg("A"), py::arg("B"), py::kw_only(), py::arg("method") = to_string(xd.method),
      py::arg("refine") = xd.refine.enabled, py::arg("loss") = to_string(xd.refine.loss),
      py::arg("loss_scale_mm") = xd.refine.loss_scale_mm, py::arg("rotation_scale_mm") = xd.refine.rotation_scale_mm,
      py::arg("max_iterations") = xd.refine.max_iterations, py::arg("min_rotation_deg") = xd.min_rotation_deg,
      py::arg("max_rotation_deg") = xd.max_rotation_deg, py::arg("min_axis_spread_deg") = xd.min_axis_spread_deg,
      py::arg("max_angle_mismatch_deg") = xd.max_angle_mismatch_deg,
      py::arg("max_screw_mismatch_mm") = xd.max_screw_mismatch_mm, py::arg("rigidity_tolerance") = xd.rigidity_tolerance,
      py::arg("refine_model") = to_string(xd.refine.model));

  m.def(
      "solve_axzb",
      [](const py::object& A_obj, const py::object& B_obj, const std::string& method, bool refine,
         const std::string& loss, double loss_scale_mm, double rotation_scale_mm, int max_iterations,
         double min_axis_spread_deg, double max_angle_mismatch_deg, double max_screw_mismatch_mm,
         double rigidity_tolerance, const std::string& refine_model, const std::string& outlier_loss,
         double outlier_threshold, int noise_rounds, bool anisotropic_tracker) {
        const auto A = poses_from_array(A_obj, "A", /*check_rotation=*/false);
        const auto B = poses_from_array(B_obj, "B", /*check_rotation=*/false);
        AxzbOptions o;
        o.method = axzb_method_from_string(method);
        o.refine = ml_options(refine_options(refine, loss, loss_scale_mm, rotation_scale_mm, max_iterations),
                              refine_model, outlier_loss, outlier_threshold, noise_rounds, anisotropic_tracker);
        o.min_axis_spread_deg = min_axis_spread_deg;
        o.max_angle_mismatch_deg = max_angle_mismatch_deg;
        o.max_screw_mismatch_mm = max_screw_mismatch_mm;
        o.rigidity_tolerance = rigidity_tolerance;
        py::gil_scoped_release release;
        return solve_axzb(A, B, o);
      },
      py::arg("A"), py::arg("B"), py::kw_only(), py::arg("method") = to_string(zd.method),
      py::arg("refine") = zd.refine.enabled, py::arg("loss") = to_string(zd.refine.loss),
      py::arg("loss_scale_mm") = zd.refine.loss_scale_mm, py::arg("rotation_scale_mm") = zd.refine.rotation_scale_mm,
      py::arg("max_iterations") = zd.refine.max_iterations, py::arg("min_axis_spread_deg") = zd.min_axis_spread_deg,
      py::arg("max_angle_mismatch_deg") = zd.max_angle_mismatch_deg,
      py::arg("max_screw_mismatch_mm") = zd.max_screw_mismatch_mm, py::arg("rigidity_tolerance") = zd.rigidity_tolerance,
      py::arg("refine_model") = to_string(zd.refine.model), py::arg("outlier_loss") = to_string(zd.refine.outlier_loss),
      py::arg("outlier_threshold") = zd.refine.outlier_threshold, py::arg("noise_rounds") = zd.refine.noise_rounds,
      py::arg("anisotropic_tracker") = zd.refine.anisotropic_tracker);
}

}  // namespace gbec::python
