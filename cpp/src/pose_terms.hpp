#pragma once
// Internal: the residual terms of the point-to-line / point-to-point pose problem, their
// information matrix, observability analysis and the Ceres refinement. Not installed.

#include <gbec/calibration.hpp>
#include <gbec/robust.hpp>
#include <gbec/uncertainty.hpp>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>
#include <vector>

namespace gbec::detail {

/// A digitized groove point (marker frame) and its CAD line (eff frame).
struct LineTerm {
  Eigen::Vector3d p_marker;
  Eigen::Vector3d a_eff;                  // CAD start
  Eigen::Vector3d u_eff;                  // unit CAD direction
  Eigen::Matrix<double, 2, 3> basis;      // rows ⊥ u_eff
  int feature = 0;                        // index into PoseTerms::groove_names
  int index = 0;                          // point index within the groove
};

/// A digitized landmark (marker frame) and its CAD position (eff frame).
struct PointTerm {
  Eigen::Vector3d p_marker;
  Eigen::Vector3d target_eff;
  int feature = 0;  // index into PoseTerms::landmark_names
};

/// Weak endpoint constraint: u·(T p − a) should equal s_target_mm.
struct EndpointTerm {
  Eigen::Vector3d p_marker;
  Eigen::Vector3d a_eff;
  Eigen::Vector3d u_eff;
  double s_target_mm = 0.0;
};

struct PoseTerms {
  std::vector<LineTerm> lines;
  std::vector<PointTerm> points;
  std::vector<EndpointTerm> ends;
  std::vector<std::string> groove_names;
  std::vector<std::string> landmark_names;
};

/// Adds the points of one groove.
void add_groove(PoseTerms& terms, const Groove& cad, const Eigen::Matrix3Xd& points_marker);
/// Adds one landmark.
void add_landmark(PoseTerms& terms, const std::string& name, const Eigen::Vector3d& marker,
                  const Eigen::Vector3d& eff);

/// Residual vectors (mm) at T: 2 per line term, 3 per point term.
Eigen::Matrix2Xd line_residuals(const PoseTerms& terms, const Eigen::Isometry3d& T);
Eigen::Matrix3Xd point_residuals(const PoseTerms& terms, const Eigen::Isometry3d& T);

/// JᵀJ (6×6, order of uncertainty.hpp) of line terms / σ_line, point terms / σ_point and
/// endpoint terms / σ_end (σ ≤ 0 leaves that group out), with optional per-term weights
/// (empty: ones) for the line and point terms.
Matrix6d information(const PoseTerms& terms, const Eigen::Isometry3d& T, double sigma_line, double sigma_point,
                     double sigma_end, const Eigen::VectorXd& line_weights = Eigen::VectorXd(),
                     const Eigen::VectorXd& point_weights = Eigen::VectorXd());

/// Observability of the line and point terms (unit σ and weights) at T.
Observability analyse(const PoseTerms& terms, const Eigen::Isometry3d& T, double tolerance,
                      bool with_endpoints = false, double endpoint_weight = 0.0);

/// "what to add" advice for free directions.
std::string observability_advice(const Observability& obs, bool endpoints_enabled);

/// Output of refine().
struct RefineOutput {
  Eigen::Isometry3d T_eff_marker = Eigen::Isometry3d::Identity();
  Eigen::VectorXd line_weights;   // ρ' per line term
  Eigen::VectorXd point_weights;  // ρ' per point term
  std::optional<Matrix6d> covariance;
  RefinementSummary summary;
};

/// Minimise the robust cost from T_start (see refinement.hpp). sigma_line/sigma_point > 0.
RefineOutput refine(const PoseTerms& terms, const Eigen::Isometry3d& T_start, double sigma_line,
                    double sigma_point, const RobustOptions& robust, const RefinementOptions& options,
                    const std::string& who);

}  // namespace gbec::detail
