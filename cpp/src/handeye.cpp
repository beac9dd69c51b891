// Hand-eye calibration in the user's terms (robot poses, tracker poses, setup), the world-side fit,
// and the Ceres refinement on SE(3) shared by all solvers.
#include <gbec/errors.hpp>
#include <gbec/handeye.hpp>

#include <ceres/autodiff_cost_function.h>
#include <ceres/manifold.h>
#include <ceres/product_manifold.h>
#include <ceres/rotation.h>

#include <algorithm>
#include <array>
#include <functional>
#include <cmath>
#include <memory>
#include <sstream>

#include "ceres_solve.hpp"
#include "handeye_costs.hpp"
#include "handeye_detail.hpp"
#include "names.hpp"

namespace gbec {
namespace detail {

Eigen::Isometry3d fit_left_side(const Poses& P, const Poses& C, double rotation_scale_mm) {
  const double n = static_cast<double>(P.size());
  Eigen::Vector3d p_mean = Eigen::Vector3d::Zero(), c_mean = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < P.size(); ++i) {
    p_mean += P[i].translation();
    c_mean += C[i].translation();
  }
  p_mean /= n;
  c_mean /= n;
  Eigen::Matrix3d K = Eigen::Matrix3d::Zero();
  const double w = 0.5 * rotation_scale_mm * rotation_scale_mm;
  for (std::size_t i = 0; i < P.size(); ++i) {
    K.noalias() += (P[i].translation() - p_mean) * (C[i].translation() - c_mean).transpose();
    K.noalias() += w * P[i].linear() * C[i].linear().transpose();
  }
  Eigen::Isometry3d Z = Eigen::Isometry3d::Identity();
  Z.linear() = nearest_rotation(K);
  Z.translation() = p_mean - Z.linear() * c_mean;
  return Z;
}

namespace {

// E = (X B)⁻¹ (A X).
struct MotionCost {
  MotionCost(const Motion& m, double scale) : qa(m.qa), qb(m.qb), ta(m.ta), tb(m.tb), s(scale) {}

  template <typename T>
  bool operator()(const T* x, T* residual) const {
    const Eigen::Map<const Eigen::Quaternion<T>> qx(x);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> tx(x + 4);
    const Eigen::Quaternion<T> qA = qa.cast<T>(), qB = qb.cast<T>();
    const Eigen::Quaternion<T> q_qi = (qx * qB).conjugate();
    const Eigen::Matrix<T, 3, 1> t_p = qA * tx + ta.cast<T>();
    const Eigen::Matrix<T, 3, 1> t_q = qx * tb.cast<T>() + tx;
    write_residual<T>(q_qi * (qA * qx), q_qi * (t_p - t_q), s, residual);
    return true;
  }

  Eigen::Quaterniond qa, qb;
  Eigen::Vector3d ta, tb;
  double s;
};

SolveSettings solve_settings(const RefineOptions& o) {
  SolveSettings s;
  s.max_iterations = o.max_iterations;
  s.function_tolerance = 1e-15;
  s.gradient_tolerance = 1e-15;
  s.parameter_tolerance = 1e-15;
  return s;
}


}  // namespace

void refine_pose_chain(const Poses& A, const Poses& C, const Poses& D, Eigen::Isometry3d& X, Eigen::Isometry3d& Z,
                       const RefineOptions& options) {
  Block x = to_block(X), z = to_block(Z);
  const std::unique_ptr<ceres::LossFunction> loss = make_loss(options.loss, options.loss_scale_mm);
  ceres::Problem problem(problem_options());
  SE3Manifold manifold;
  problem.AddParameterBlock(x.data(), 7, &manifold);
  problem.AddParameterBlock(z.data(), 7, &manifold);
  for (std::size_t i = 0; i < A.size(); ++i) {
    auto* cost = new ceres::AutoDiffCostFunction<PoseChainCost, 6, 7, 7>(
        new PoseChainCost(A[i], C[i], D[i], options.rotation_scale_mm));
    problem.AddResidualBlock(cost, loss.get(), x.data(), z.data());
  }
  solve(problem, solve_settings(options), "refine", "");
  X = from_block(x);
  Z = from_block(z);
}

void refine_motions(const std::vector<Motion>& motions, Eigen::Isometry3d& X, const RefineOptions& options) {
  Block x = to_block(X);
  const std::unique_ptr<ceres::LossFunction> loss = make_loss(options.loss, options.loss_scale_mm);
  ceres::Problem problem(problem_options());
  SE3Manifold manifold;
  problem.AddParameterBlock(x.data(), 7, &manifold);
  for (const Motion& m : motions) {
    auto* cost = new ceres::AutoDiffCostFunction<MotionCost, 6, 7>(new MotionCost(m, options.rotation_scale_mm));
    problem.AddResidualBlock(cost, loss.get(), x.data());
  }
  solve(problem, solve_settings(options), "refine", "");
  X = from_block(x);
}

}  // namespace detail

namespace {

bool is_axxb(HandEyeMethod m) {
  return m == HandEyeMethod::Tsai1989 || m == HandEyeMethod::Park1994 || m == HandEyeMethod::Horaud1995 ||
         m == HandEyeMethod::Andreff1999 || m == HandEyeMethod::Daniilidis1999;
}

AxxbMethod as_axxb(HandEyeMethod m) {
  switch (m) {
    case HandEyeMethod::Tsai1989: return AxxbMethod::Tsai1989;
    case HandEyeMethod::Park1994: return AxxbMethod::Park1994;
    case HandEyeMethod::Horaud1995: return AxxbMethod::Horaud1995;
    case HandEyeMethod::Andreff1999: return AxxbMethod::Andreff1999;
    default: return AxxbMethod::Daniilidis1999;
  }
}

AxzbMethod as_axzb(HandEyeMethod m) {
  switch (m) {
    case HandEyeMethod::Shah2013: return AxzbMethod::Shah2013;
    case HandEyeMethod::Li2010: return AxzbMethod::Li2010;
    default: return AxzbMethod::Ernst2012;
  }
}

}  // namespace

namespace {

double median_copy(const Eigen::VectorXd& v) {
  std::vector<double> x(v.data(), v.data() + v.size());
  const std::size_t mid = x.size() / 2;
  std::nth_element(x.begin(), x.begin() + static_cast<std::ptrdiff_t>(mid), x.end());
  return x[mid];
}

HandEyeResult solve_hand_eye(const std::vector<Eigen::Isometry3d>& T_base_eff,
                             const std::vector<Eigen::Isometry3d>& T_cam_marker, const HandEyeOptions& options,
                             const std::string& who) {
  const bool marker_in_hand = options.setup == HandEyeSetup::MarkerInHand;
  const std::size_t n = T_base_eff.size();
  detail::Poses T_marker_cam(n);
  for (std::size_t i = 0; i < n; ++i) T_marker_cam[i] = T_cam_marker[i].inverse(Eigen::Isometry);
  const std::string hint =
      "T_base_eff[i] must be the end effector's pose in the robot base (maps eff to base coordinates) and "
      "T_cam_marker[i] the marker's pose in the camera (maps marker to camera coordinates), in the same pose "
      "order, and the setup must be right (" +
      to_string(options.setup) + " given); invert poses that come the other way round.";

  HandEyeResult result;
  result.setup = options.setup;
  result.method = options.method;
  Eigen::Isometry3d X, Z;
  // The chain compared per pose: A_i X C_i against Z D_i (both the marker pose in the base frame).
  const detail::Poses identity(n, Eigen::Isometry3d::Identity());
  const detail::Poses& C = marker_in_hand ? identity : T_cam_marker;
  const detail::Poses& D = marker_in_hand ? T_cam_marker : identity;

  if (is_axxb(options.method)) {
    // A_i X B'_i = const with B' = T_marker_cam (marker in hand) or T_cam_marker (camera in hand).
    const detail::Poses& Bp = marker_in_hand ? T_marker_cam : T_cam_marker;
    const AxxbMethod method = as_axxb(options.method);
    auto check = [&](const PairCounts& counts, const Eigen::Matrix3d& scatter) {
      result.pairs = counts;
      result.rotation_system = detail::rotation_system_of_scatter(scatter, options.min_axis_spread_deg);
      detail::require_determined(result.rotation_system, counts, options.min_rotation_deg, options.max_rotation_deg,
                                 who, "end-effector frame");
      detail::require_consistent_angles(counts, options.max_angle_mismatch_deg, options.max_screw_mismatch_mm, who,
                                        hint);
    };
    if (options.pairs == PairSelection::All) {
      // All N(N−1)/2 pairs through their sums: O(N) memory, and O(N) time but for the rotation vectors.
      const detail::AllPairSums sums =
          detail::all_pair_sums(T_base_eff, Bp, method, options.min_rotation_deg, options.max_rotation_deg);
      check(sums.counts, sums.scatter);
      X = detail::axxb_from_sums(method, sums);
    } else {
      const detail::PairStream stream(T_base_eff, Bp, true, options.min_rotation_deg, options.max_rotation_deg);
      check(stream.counts, stream.scatter);
      X = detail::axxb_closed_form(method, detail::MotionSource(std::cref(stream)));
    }
    detail::Poses P(n);
    for (std::size_t i = 0; i < n; ++i) P[i] = T_base_eff[i] * X * C[i];
    Z = detail::fit_left_side(P, D, options.refine.rotation_scale_mm);
  } else {
    // A_i X = Z B_i with B = T_cam_marker (marker in hand) or T_marker_cam (camera in hand).
    const detail::Poses& B = marker_in_hand ? T_cam_marker : T_marker_cam;
    std::vector<detail::Motion> star;
    star.reserve(n - 1);
    for (std::size_t j = 1; j < n; ++j) {
      star.push_back(detail::make_motion(T_base_eff[j].inverse(Eigen::Isometry) * T_base_eff[0],
                                         B[j].inverse(Eigen::Isometry) * B[0]));
    }
    detail::MotionSet set = detail::select_motions(std::move(star), 0.0, 180.0);
    result.pairs = set.counts;
    result.rotation_system = detail::rotation_system(set.motions, options.min_axis_spread_deg);
    detail::require_determined(result.rotation_system, set.counts, 0.0, 180.0, who, "end-effector frame");
    detail::require_consistent_angles(set.counts, options.max_angle_mismatch_deg, options.max_screw_mismatch_mm, who,
                                      hint);
    detail::AxzbEstimate e = detail::axzb_closed_form(as_axzb(options.method), T_base_eff, B);
    X = e.X;
    Z = e.Z;
    result.raw_eff_sensor = e.raw_x;
    result.raw_base_world = e.raw_z;
    result.non_orthogonality_eff_sensor = detail::non_orthogonality(e.raw_x.leftCols<3>());
    result.non_orthogonality_base_world = detail::non_orthogonality(e.raw_z.leftCols<3>());
  }

  result.refine_model = options.refine.model;
  if (options.refine.enabled && options.refine.model == RefineModel::FixedScale) {
    detail::refine_pose_chain(T_base_eff, C, D, X, Z, options.refine);
    result.refined = true;
  } else if (options.refine.enabled) {
    const detail::MlRefinement ml =
        detail::refine_maximum_likelihood(T_base_eff, C, D, !marker_in_hand, X, Z, options.refine);
    X = ml.X;
    Z = ml.Z;
    result.refined = true;
    result.covariance_eff_sensor = ml.covariance.topLeftCorner<6, 6>();
    result.covariance_base_world = ml.covariance.bottomRightCorner<6, 6>();
    result.cross_covariance = ml.covariance.topRightCorner<6, 6>();
    result.sigma_eff_sensor = result.covariance_eff_sensor.diagonal().cwiseSqrt();
    result.sigma_base_world = result.covariance_base_world.diagonal().cwiseSqrt();
    result.noise = ml.noise;
    result.outlier_poses = ml.outliers;
    result.kept_start = ml.kept_start;
    result.start_cost = ml.start_cost;
    result.final_cost = ml.final_cost;
    result.robot_translation_scale = ml.robot_scale;
    result.robot_translation_scale_sigma = ml.robot_scale_sigma;
  }
  result.T_eff_sensor = X;
  result.T_base_world = Z;
  result.rotation_residuals_rad.resize(static_cast<Eigen::Index>(n));
  result.translation_residuals_mm.resize(static_cast<Eigen::Index>(n));
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Index k = static_cast<Eigen::Index>(i);
    detail::discrepancy(T_base_eff[i] * X * C[i], Z * D[i], result.rotation_residuals_rad[k],
                        result.translation_residuals_mm[k]);
  }
  return result;
}

detail::Poses inverted(const detail::Poses& poses) {
  detail::Poses out(poses.size());
  for (std::size_t i = 0; i < poses.size(); ++i) out[i] = poses[i].inverse(Eigen::Isometry);
  return out;
}

}  // namespace

HandEyeResult calibrate_hand_eye(const std::vector<Eigen::Isometry3d>& T_base_eff,
                                 const std::vector<Eigen::Isometry3d>& T_cam_marker, const HandEyeOptions& options) {
  const std::string who = "handeye(" + to_string(options.method) + ", " + to_string(options.setup) + ")";
  detail::check_options(static_cast<const AxxbOptions&>(options));
  if (!(options.diagnose_residual_mm > 0.0)) throw std::invalid_argument("diagnose_residual_mm must be > 0 (inf disables)");
  detail::check_counts(T_base_eff, T_cam_marker, 3, who, "T_base_eff", "T_cam_marker", "poses");
  detail::check_rigid(T_base_eff, "T_base_eff", options.rigidity_tolerance);
  detail::check_rigid(T_cam_marker, "T_cam_marker", options.rigidity_tolerance);

  HandEyeResult result = solve_hand_eye(T_base_eff, T_cam_marker, options, who);
  const double given = median_copy(result.translation_residuals_mm);
  if (!(given > options.diagnose_residual_mm)) return result;

  // Residuals this large usually mean a convention mix-up, which AX = XB cannot see (an inverted input
  // gives motions with the same angles and screw pitches). Try the other readings of the input.
  const detail::Poses inv_eff = inverted(T_base_eff), inv_cam = inverted(T_cam_marker);
  // Inverting T_cam_marker is the same as swapping the setup (the two chains then have the same form),
  // so three readings remain; the simplest that fits wins.
  const HandEyeSetup other =
      options.setup == HandEyeSetup::MarkerInHand ? HandEyeSetup::CameraInHand : HandEyeSetup::MarkerInHand;
  const std::string cam_fix = "T_cam_marker inverted (equivalently, setup '" + to_string(other) + "')";
  const std::string eff_fix = "T_base_eff inverted (the base's pose in the end-effector frame was given)";
  const struct {
    bool eff, cam;
    std::string fix;
  } variants[] = {{false, true, cam_fix}, {true, false, eff_fix}, {true, true, eff_fix + " and " + cam_fix}};
  HandEyeOptions alt = options;
  alt.refine.enabled = false;
  // Every reading that explains the data is named: inverting both lists is the true chain with the two
  // unknowns swapped, so with AX = ZB in particular two readings can fit equally well.
  std::ostringstream fits;
  fits.precision(4);
  int n_fits = 0;
  for (const auto& v : variants) {
    try {
      const HandEyeResult r = solve_hand_eye(v.eff ? inv_eff : T_base_eff, v.cam ? inv_cam : T_cam_marker, alt, who);
      const double m = median_copy(r.translation_residuals_mm);
      if (m < 0.1 * given) {
        fits << (n_fits++ ? "; or with " : "with ") << v.fix << " they would be " << m << " mm";
      }
    } catch (const std::exception&) {
      // That reading is not solvable either; keep looking.
    }
  }
  if (n_fits > 0) {
    std::ostringstream os;
    os.precision(4);
    os << who << ": the per-pose residuals are " << given << " mm (median), but " << fits.str()
       << ": the input most likely follows another convention. T_base_eff[i] must map end-effector to base "
       << "coordinates, T_cam_marker[i] marker to camera coordinates. Fix the input, or set "
       << "diagnose_residual_mm to inf to accept the result as it is.";
    throw std::invalid_argument(os.str());
  }
  return result;
}

std::string to_string(HandEyeMethod method) {
  if (is_axxb(method)) return to_string(as_axxb(method));
  return to_string(as_axzb(method));
}

std::string to_string(HandEyeSetup setup) {
  return setup == HandEyeSetup::MarkerInHand ? "marker-in-hand" : "camera-in-hand";
}

std::string to_string(RefineModel model) { return model == RefineModel::MaximumLikelihood ? "ml" : "fixed-scale"; }

RefineModel refine_model_from_string(const std::string& name) {
  return detail::from_name(kRefineModels, name, "refine model",
                           " (ml: maximum likelihood with the pose noise estimated from the residuals; fixed-scale: "
                           "rotation weighted by rotation_scale_mm)");
}

std::string to_string(PairSelection pairs) { return pairs == PairSelection::All ? "all" : "consecutive"; }

HandEyeMethod hand_eye_method_from_string(const std::string& name) {
  static_assert(kHandEyeMethods.back() == HandEyeMethod::Ernst2012, "the message's (QR24) follows ernst2012");
  return detail::from_name(kHandEyeMethods, name, "hand-eye method",
                           " (QR24; the first five solve AX = XB, the last three AX = ZB)");
}

HandEyeSetup hand_eye_setup_from_string(const std::string& name) {
  return detail::from_name(kHandEyeSetups, name, "setup",
                           " (marker-in-hand: tracker fixed, marker on the end effector; camera-in-hand: camera on "
                           "the end effector, marker fixed)");
}

PairSelection pair_selection_from_string(const std::string& name) {
  return detail::from_name(kPairSelections, name, "pairs", " (all: every pose pair i < j; consecutive: (i, i+1))");
}

RobustLoss refine_loss_from_string(const std::string& name) { return robust_loss_from_string(name); }

}  // namespace gbec
