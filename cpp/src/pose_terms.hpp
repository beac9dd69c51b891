#pragma once
// Internal: the residual terms of the point-to-line / point-to-point pose problem and their
// information matrix, shared by the refinement, the observability analysis and the reports.
// Not installed.

#include <gbec/tool_model.hpp>
#include <gbec/uncertainty.hpp>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "features.hpp"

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
void add_groove(PoseTerms& terms, const Groove& cad, const Eigen::Ref<const Eigen::Matrix3Xd>& points_marker);
/// Adds one landmark.
void add_landmark(PoseTerms& terms, const std::string& name, const Eigen::Vector3d& marker,
                  const Eigen::Vector3d& eff);
/// The terms of the features' grooves (all their points, in order) and/or landmarks.
PoseTerms pose_terms(const Features& features, bool grooves, bool landmarks);

/// Residual vectors (mm) at T: 2 per line term, 3 per point term.
Eigen::Matrix2Xd line_residuals(const PoseTerms& terms, const Eigen::Isometry3d& T);
Eigen::Matrix3Xd point_residuals(const PoseTerms& terms, const Eigen::Isometry3d& T);

/// d(T p)/dξ = [−[R̂p]×, I] for the perturbation of uncertainty.hpp.
Eigen::Matrix<double, 3, 6> point_jacobian(const Eigen::Isometry3d& T, const Eigen::Vector3d& p_marker);

/// Σ_i w_i J_iᵀJ_i (6×6, order of uncertainty.hpp) of point-to-line terms on one line of unit
/// direction u, J_i = B[−[x_i]×, I] (BᵀB = I − uuᵀ, x_i = R̂ p_i), from the moments of the x_i:
/// sum_xx = Σ w_i x_i x_iᵀ, sum_x = Σ w_i x_i, sum_w = Σ w_i. Blocks: rotation
/// tr(S)I − S − [u]×S[u]×ᵀ, mixed [Σx]×(I − uuᵀ), translation Σw (I − uuᵀ).
Matrix6d line_information(const Eigen::Matrix3d& sum_xx, const Eigen::Vector3d& sum_x, double sum_w,
                          const Eigen::Vector3d& u);

/// JᵀJ (6×6, order of uncertainty.hpp) of line terms / σ_line, point terms / σ_point and
/// endpoint terms / σ_end (σ ≤ 0 leaves that group out), with optional per-term weights
/// (empty: ones) for the line and point terms. The line terms of one groove (consecutive terms
/// of one feature) enter through line_information, in O(1) per term.
Matrix6d information(const PoseTerms& terms, const Eigen::Isometry3d& T, double sigma_line, double sigma_point,
                     double sigma_end, const Eigen::VectorXd& line_weights = Eigen::VectorXd(),
                     const Eigen::VectorXd& point_weights = Eigen::VectorXd());

}  // namespace gbec::detail
