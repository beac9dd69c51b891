// The refine stage (refinement.hpp): robust point-to-line / point-to-point least squares over
// T_eff_marker, solved by Levenberg–Marquardt on the 6-DoF pose with analytic Jacobians (the
// same cost and stopping rules as the Ceres problem it replaced; tests/cpp/test_refinement.cpp
// keeps that Ceres formulation and checks both agree), with its σ estimate, endpoint terms,
// observability check and covariance.
#include <gbec/errors.hpp>
#include <gbec/refinement.hpp>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>

#include "ceres_solve.hpp"
#include "checks.hpp"
#include "features.hpp"
#include "geometry.hpp"
#include "observability_detail.hpp"
#include "pose_terms.hpp"
#include "refinement_detail.hpp"

namespace gbec::detail {
namespace {

// One minimisation at fixed σ: the pose, the robust weights and covariance at the solution.
struct Solution {
  Eigen::Isometry3d T_eff_marker = Eigen::Isometry3d::Identity();
  Eigen::VectorXd line_weights;   // ρ' per line term
  Eigen::VectorXd point_weights;  // ρ' per point term
  std::optional<Matrix6d> covariance;
  RefinementSummary summary;      // without the start → result change
};

// The cost ½ Σ ρ(s) (s = squared normalised residual; endpoint terms plain squares), its gradient
// g = Σ ρ' Jᵀr and the Gauss-Newton matrix H = Σ ρ' JᵀJ in the left perturbation of
// uncertainty.hpp, ξ = [δθ, δt] with R = Exp(δθ)·R̂, t = t̂ + δt. (Ceres' robust loss "corrector"
// makes the same model for losses with ρ'' ≤ 0, which Huber and Cauchy are.) The line terms of
// a groove enter H through their weighted moments (line_information), so a term costs O(1).
struct Evaluation {
  double cost = 0.0;
  Matrix6d H = Matrix6d::Zero();
  Vector6d g = Vector6d::Zero();
};

Evaluation evaluate(const PoseTerms& terms, const Eigen::Matrix3d& R, const Eigen::Vector3d& t, double sigma_line,
                    double sigma_point, double sigma_end, RobustLoss loss, double k) {
  Evaluation e;
  const double inv_line = 1.0 / (sigma_line * sigma_line), inv_point = 1.0 / (sigma_point * sigma_point);
  for (std::size_t i = 0; i < terms.lines.size();) {
    const LineTerm& first = terms.lines[i];
    Eigen::Matrix3d sum_xx = Eigen::Matrix3d::Zero();
    Eigen::Vector3d sum_x = Eigen::Vector3d::Zero();
    double sum_w = 0.0;
    for (; i < terms.lines.size() && terms.lines[i].feature == first.feature; ++i) {
      const LineTerm& l = terms.lines[i];
      const Eigen::Vector3d x = R * l.p_marker;
      const Eigen::Vector2d r = l.basis * (x + t - l.a_eff);
      const Eigen::Vector3d rho = evaluate_loss(loss, k, r.squaredNorm() * inv_line);
      e.cost += 0.5 * rho[0];
      const double w = rho[1] * inv_line;
      const Eigen::Vector3d perpendicular = l.basis.transpose() * r;  // (I − uuᵀ)(T p − a)
      e.g.head<3>() += w * x.cross(perpendicular);
      e.g.tail<3>() += w * perpendicular;
      sum_xx.noalias() += (w * x) * x.transpose();
      sum_x += w * x;
      sum_w += w;
    }
    e.H += line_information(sum_xx, sum_x, sum_w, first.u_eff);
  }
  for (const PointTerm& p : terms.points) {
    const Eigen::Vector3d x = R * p.p_marker;
    const Eigen::Vector3d r = x + t - p.target_eff;
    const Eigen::Vector3d rho = evaluate_loss(loss, k, r.squaredNorm() * inv_point);
    e.cost += 0.5 * rho[0];
    const double w = rho[1] * inv_point;
    Eigen::Matrix<double, 3, 6> J;
    J.leftCols<3>() = -skew(x);
    J.rightCols<3>().setIdentity();
    e.g.noalias() += w * J.transpose() * r;
    e.H.noalias() += w * J.transpose() * J;
  }
  if (sigma_end > 0.0) {
    for (const EndpointTerm& end : terms.ends) {
      const Eigen::Vector3d x = R * end.p_marker;
      const double r = (end.u_eff.dot(x + t - end.a_eff) - end.s_target_mm) / sigma_end;
      e.cost += 0.5 * r * r;
      Vector6d J;
      J.head<3>() = x.cross(end.u_eff) / sigma_end;  // uᵀ(−[x]×) = (x × u)ᵀ
      J.tail<3>() = end.u_eff / sigma_end;
      e.g += J * r;
      e.H.noalias() += J * J.transpose();
    }
  }
  return e;
}

// Levenberg–Marquardt on SO(3) × R³ (rotation updated on the left through a unit quaternion),
// with the stopping rules of detail::SolveSettings as Ceres applies them: the step
// (‖δ‖ ≤ tol_x·(‖x‖ + tol_x)), the relative cost change or the gradient's largest component.
// Iterations are counted as Ceres counts them: the start and every step tried.
Solution minimise(const PoseTerms& terms, const Eigen::Isometry3d& T_start, double sigma_line, double sigma_point,
                  const RobustOptions& robust, const RefinementOptions& options, const std::string& who) {
  if (!(sigma_line > 0.0 && sigma_point > 0.0)) throw std::invalid_argument(who + ": internal: sigma must be > 0");
  const double k = robust.loss_scale;
  const bool ends = options.endpoint_sigma_mm > 0.0 && !terms.ends.empty();
  const double sigma_end = ends ? options.endpoint_sigma_mm : 0.0;
  const SolveSettings tol;
  const std::string advice = "; check the digitization for gross errors or start from a better estimate";

  Eigen::Quaterniond q(T_start.linear());
  q.normalize();
  Eigen::Vector3d t = T_start.translation();
  Eigen::Matrix3d R = q.toRotationMatrix();
  Evaluation current = evaluate(terms, R, t, sigma_line, sigma_point, sigma_end, robust.loss, k);
  if (!std::isfinite(current.cost)) throw GbecError(who + ": the refinement failed (the cost at the start is not finite)" + advice);
  const double initial_cost = current.cost;
  double mu = 1e-4;  // damping relative to diag(H) (Ceres' initial trust region radius 1e4)
  double nu = 2.0;
  int iterations = 1;
  bool converged = false;
  for (int it = 0; it < options.max_iterations; ++it) {
    if (current.g.cwiseAbs().maxCoeff() <= tol.gradient_tolerance) {
      converged = true;
      break;
    }
    Matrix6d A = current.H;
    A.diagonal() += mu * current.H.diagonal().cwiseMax(1e-6).cwiseMin(1e32);
    const Vector6d delta = A.ldlt().solve(-current.g);
    const double x_norm = std::sqrt(1.0 + t.squaredNorm());  // ‖(q, t)‖ with ‖q‖ = 1
    if (!delta.allFinite()) throw GbecError(who + ": the refinement failed (the linear solve gave a non-finite step)" + advice);
    if (delta.norm() <= tol.parameter_tolerance * (x_norm + tol.parameter_tolerance)) {
      converged = true;
      break;
    }
    ++iterations;
    const Eigen::Vector3d dtheta = delta.head<3>();
    const double angle = dtheta.norm();
    Eigen::Quaterniond q_new =
        angle > 0.0 ? Eigen::Quaterniond(Eigen::AngleAxisd(angle, dtheta / angle)) * q : q;
    q_new.normalize();
    const Eigen::Vector3d t_new = t + delta.tail<3>();
    const Eigen::Matrix3d R_new = q_new.toRotationMatrix();
    Evaluation next = evaluate(terms, R_new, t_new, sigma_line, sigma_point, sigma_end, robust.loss, k);
    const double model_decrease = -(current.g.dot(delta) + 0.5 * delta.dot(current.H * delta));
    const double actual_decrease = current.cost - next.cost;
    // Close to the minimum the predicted decrease falls below the rounding of the cost itself
    // (each residual rounds at ~1e-16 of the coordinates, hundreds of them add up): there the
    // cost cannot tell a good step from a bad one, and the gradient, which does not cancel that
    // way, decides instead.
    const bool below_rounding = model_decrease <= 1e-13 * current.cost;
    const bool better = std::isfinite(next.cost) &&
                        (below_rounding ? next.g.squaredNorm() < current.g.squaredNorm()
                                        : model_decrease > 0.0 && actual_decrease / model_decrease > 1e-3);
    if (better) {
      const double ratio = below_rounding ? 1.0 : actual_decrease / model_decrease;
      const bool small_change = !below_rounding && std::abs(actual_decrease) <= tol.function_tolerance * current.cost;
      q = q_new;
      t = t_new;
      R = R_new;
      current = next;
      mu *= std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * ratio - 1.0, 3));
      mu = std::max(mu, 1e-32);
      nu = 2.0;
      if (small_change) {
        converged = true;
        break;
      }
    } else {
      if (below_rounding) {
        converged = true;  // a step at the rounding level that no longer lowers the gradient
        break;
      }
      mu *= nu;
      nu *= 2.0;
      if (!(mu < 1e32)) {
        converged = true;  // the trust region has shrunk to nothing
        break;
      }
    }
  }
  if (!std::isfinite(current.cost)) throw GbecError(who + ": the refinement failed (non-finite cost)" + advice);

  Solution out;
  out.T_eff_marker = Eigen::Isometry3d::Identity();
  out.T_eff_marker.linear() = q.toRotationMatrix();
  out.T_eff_marker.translation() = t;
  const Eigen::Isometry3d& T = out.T_eff_marker;

  out.summary.iterations = iterations;
  out.summary.converged = converged;
  out.summary.initial_cost = initial_cost;
  out.summary.final_cost = current.cost;
  out.summary.loss = robust.loss;
  out.summary.loss_scale_mm = k * sigma_line;
  out.summary.start_sigma_mm = sigma_line;

  // Robust weights and the loss factors of the covariance at the solution.
  const Eigen::Matrix2Xd rl = line_residuals(terms, T);
  const Eigen::Matrix3Xd rp = point_residuals(terms, T);
  out.line_weights.resize(rl.cols());
  out.point_weights.resize(rp.cols());
  double curvature = 0.0, score = 0.0, dims = 0.0;
  auto accumulate = [&](double s, double dim) {
    const Eigen::Vector3d rho = evaluate_loss(robust.loss, k, s);
    curvature += dim * rho[1] + 2.0 * rho[2] * s;
    score += rho[1] * rho[1] * s;
    dims += dim;
    return rho[1];
  };
  for (Eigen::Index i = 0; i < rl.cols(); ++i) {
    out.line_weights[i] = accumulate(rl.col(i).squaredNorm() / (sigma_line * sigma_line), 2.0);
  }
  for (Eigen::Index i = 0; i < rp.cols(); ++i) {
    out.point_weights[i] = accumulate(rp.col(i).squaredNorm() / (sigma_point * sigma_point), 3.0);
  }

  // Covariance: sandwich A⁻¹ B A⁻¹ with A = a·H + H_e, B = b·H + H_e, where H = JᵀJ of the
  // normalised data residuals, a = mean loss curvature per residual component, b = mean squared
  // score per degree of freedom (for RobustLoss::None: a = 1, b = s² the a-posteriori variance
  // factor), and H_e the endpoint priors (known σ). Needs more residuals than the 6 parameters.
  if (dims > 6.0 && curvature > 0.0) {
    const double a = curvature / dims;
    const double b = score / (dims - 6.0);
    const Matrix6d H = information(terms, T, sigma_line, sigma_point, 0.0);
    const Matrix6d He = ends ? information(PoseTerms{{}, {}, terms.ends, {}, {}}, T, 0.0, 0.0, options.endpoint_sigma_mm)
                             : Matrix6d::Zero();
    const Matrix6d A = a * H + He;
    const Matrix6d B = b * H + He;
    Eigen::LDLT<Matrix6d> ldlt(A);
    if (ldlt.info() == Eigen::Success && ldlt.isPositive()) {
      const Matrix6d Ainv = ldlt.solve(Matrix6d::Identity());
      Matrix6d C = Ainv * B * Ainv;
      out.covariance = 0.5 * (C + C.transpose());
    }
  }
  return out;
}

// Each groove's two extreme (unflagged) points along its fitted line, paired with the CAD end
// they lie nearer to under the start pose.
void add_endpoint_terms(PoseTerms& terms, const Features& features, const Eigen::Isometry3d& T0) {
  for (const GrooveFeature& g : features.grooves) {
    const LineFit& f = g.line;
    Eigen::Index lo = -1, hi = -1;
    for (Eigen::Index k = 0; k < f.projections_mm.size(); ++k) {
      if (std::find(f.outliers.begin(), f.outliers.end(), static_cast<int>(k)) != f.outliers.end()) continue;
      if (lo < 0 || f.projections_mm[k] < f.projections_mm[lo]) lo = k;
      if (hi < 0 || f.projections_mm[k] > f.projections_mm[hi]) hi = k;
    }
    if (lo < 0) continue;
    const Groove& cad = *g.cad;
    const Points raw = g.points_marker();
    const Eigen::Vector3d u = cad.direction();
    const double len = cad.length_mm();
    const double s_lo = u.dot(T0 * raw.col(lo) - cad.start_mm);
    const double s_hi = u.dot(T0 * raw.col(hi) - cad.start_mm);
    const bool straight = std::abs(s_lo) + std::abs(s_hi - len) <= std::abs(s_lo - len) + std::abs(s_hi);
    terms.ends.push_back({raw.col(lo), cad.start_mm, u, straight ? 0.0 : len});
    terms.ends.push_back({raw.col(hi), cad.start_mm, u, straight ? len : 0.0});
  }
}

std::string join(const std::vector<std::string>& parts, const std::string& sep) {
  std::string out;
  for (std::size_t i = 0; i < parts.size(); ++i) out += (i ? sep : "") + parts[i];
  return out;
}

// Refuses a problem the data do not determine, naming the free direction.
void require_observable(const PoseTerms& terms, const Eigen::Isometry3d& T0, const RefinementOptions& options,
                        const std::string& who) {
  const double tolerance = options.observability_tolerance;
  const Observability obs0 = analyse(terms, T0, tolerance);
  if (obs0.observable()) return;
  const bool ends_on = options.endpoint_sigma_mm > 0.0;
  // Structural check (unit weights): does adding the endpoint terms remove the freedom at all?
  const Observability obs_e = ends_on ? analyse(terms, T0, tolerance, true, 1.0) : obs0;
  if (obs_e.observable()) return;
  throw DegenerateGeometryError(
      who + ": the digitized features leave T_eff_marker unconstrained: " + join(obs_e.free_directions, "; ") +
      " (end-effector frame; " + obs_e.summary().substr(0, obs_e.summary().find("; unconstrained")) + "); " +
      observability_advice(obs_e, ends_on));
}

}  // namespace

void validate(const RefinementOptions& o, const std::string& who) {
  // The message is built only when the check fails (formatting doubles costs more than the
  // whole of a small calibration's arithmetic).
  auto require = [&](bool ok, const auto& what) {
    if (!ok) throw std::invalid_argument(who + ": " + what());
  };
  auto sigma_ok = [](double s) { return std::isfinite(s) && (s == 0.0 || s >= kMinRobustSigmaMm); };
  require(sigma_ok(o.endpoint_sigma_mm), [&] {
    return "endpoint_sigma_mm must be 0 (disables the endpoint constraints) or >= " + std::to_string(kMinRobustSigmaMm) +
           " mm, got " + std::to_string(o.endpoint_sigma_mm);
  });
  require(sigma_ok(o.landmark_sigma_mm), [&] {
    return "landmark_sigma_mm must be 0 (uses the groove sigma) or >= " + std::to_string(kMinRobustSigmaMm) +
           " mm, got " + std::to_string(o.landmark_sigma_mm);
  });
  require(std::isfinite(o.observability_tolerance) && o.observability_tolerance > 0.0 && o.observability_tolerance < 1.0,
          [&] { return "observability_tolerance must be in (0, 1), got " + std::to_string(o.observability_tolerance); });
  require(o.max_iterations >= 1, [&] { return "max_iterations must be >= 1, got " + std::to_string(o.max_iterations); });
  if (o.initial_T_eff_marker) require_rigid(*o.initial_T_eff_marker, who + ": initial_T_eff_marker");
}

RefinementResult refine_stage(const Features& features, const Eigen::Isometry3d& T0, const RobustOptions& robust,
                              const RefinementOptions& options, const std::string& who) {
  PoseTerms terms = pose_terms(features, true, true);
  auto pooled_sigma = [&](const Eigen::Isometry3d& T) {
    const Eigen::Matrix2Xd rl = line_residuals(terms, T);
    const Eigen::Matrix3Xd rp = point_residuals(terms, T);
    Eigen::VectorXd c(rl.size() + rp.size());
    c << rl.reshaped(), rp.reshaped();
    return robust_sigma_mm(c);
  };
  const double sigma0 = robust.sigma_mm > 0.0 ? robust.sigma_mm : pooled_sigma(T0);
  const double sigma_point = options.landmark_sigma_mm > 0.0 ? options.landmark_sigma_mm : sigma0;
  if (options.endpoint_sigma_mm > 0.0) add_endpoint_terms(terms, features, T0);
  require_observable(terms, T0, options, who);

  Solution out = minimise(terms, T0, sigma0, sigma_point, robust, options, who);
  // A start pulled by gross errors inflates the MAD σ, and with it the loss threshold: when the
  // refined residuals say σ is clearly smaller, solve once more with that σ.
  if (robust.sigma_mm <= 0.0 && robust.loss != RobustLoss::None) {
    const double sigma1 = pooled_sigma(out.T_eff_marker);
    if (sigma1 < 0.8 * sigma0) {
      const double sigma_point1 = options.landmark_sigma_mm > 0.0 ? options.landmark_sigma_mm : sigma1;
      const RefinementSummary first = out.summary;
      out = minimise(terms, out.T_eff_marker, sigma1, sigma_point1, robust, options, who);
      out.summary.iterations += first.iterations;
      out.summary.initial_cost = first.initial_cost;
    }
  }

  RefinementResult result;
  result.T_eff_marker = out.T_eff_marker;
  result.covariance = out.covariance;
  result.summary = out.summary;
  result.summary.rotation_change_deg =
      deg(Eigen::AngleAxisd(out.T_eff_marker.linear() * T0.linear().transpose()).angle());
  result.summary.translation_change_mm = (out.T_eff_marker.translation() - T0.translation()).norm();
  Eigen::Index term = 0;
  for (const GrooveFeature& g : features.grooves) {
    const Eigen::Index n = g.count;
    result.groove_weights[g.cad->name] = out.line_weights.segment(term, n);
    term += n;
  }
  for (std::size_t i = 0; i < features.landmarks.size(); ++i) {
    result.landmark_weights[features.landmarks[i].name] = out.point_weights[static_cast<Eigen::Index>(i)];
  }
  return result;
}

}  // namespace gbec::detail

namespace gbec {

RefinementResult refine_calibration(const ToolModel& tool, const Digitization& digitization,
                                    const Eigen::Isometry3d& T_start, const RobustOptions& robust,
                                    const RefinementOptions& options) {
  const std::string who = "refine_calibration";
  validate(robust, who);
  detail::validate(options, who);
  detail::require_rigid(T_start, who + ": T_start");
  const detail::Features features = detail::fit_features(tool, detail::view_of(digitization), /*robust_lines=*/true, robust, who);
  if (features.grooves.empty() && features.landmarks.size() < 3) {
    throw std::invalid_argument(who + ": needs grooves or at least 3 landmarks, got " +
                                std::to_string(features.grooves.size()) + " grooves and " +
                                std::to_string(features.landmarks.size()) + " landmarks");
  }
  return detail::refine_stage(features, T_start, robust, options, who);
}

}  // namespace gbec
