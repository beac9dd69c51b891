// Residual terms of the pose problem and their information matrix.
#include "pose_terms.hpp"

#include "geometry.hpp"
#include "perpendicular.hpp"

namespace gbec::detail {

void add_groove(PoseTerms& terms, const Groove& cad, const Eigen::Ref<const Eigen::Matrix3Xd>& points_marker) {
  const int feature = static_cast<int>(terms.groove_names.size());
  terms.groove_names.push_back(cad.name);
  const Eigen::Vector3d u = cad.direction();
  const Eigen::Matrix<double, 2, 3> B = perpendicular_basis(u);
  for (Eigen::Index k = 0; k < points_marker.cols(); ++k) {
    terms.lines.push_back({points_marker.col(k), cad.start_mm, u, B, feature, static_cast<int>(k)});
  }
}

void add_landmark(PoseTerms& terms, const std::string& name, const Eigen::Vector3d& marker,
                  const Eigen::Vector3d& eff) {
  terms.points.push_back({marker, eff, static_cast<int>(terms.landmark_names.size())});
  terms.landmark_names.push_back(name);
}

PoseTerms pose_terms(const Features& features, bool grooves, bool landmarks) {
  PoseTerms terms;
  if (grooves) {
    for (const GrooveFeature& g : features.grooves) add_groove(terms, *g.cad, g.points_marker());
  }
  if (landmarks) {
    for (const LandmarkFeature& l : features.landmarks) add_landmark(terms, l.name, l.marker_mm, l.cad_mm);
  }
  return terms;
}

Eigen::Matrix2Xd line_residuals(const PoseTerms& terms, const Eigen::Isometry3d& T) {
  Eigen::Matrix2Xd r(2, static_cast<Eigen::Index>(terms.lines.size()));
  for (std::size_t i = 0; i < terms.lines.size(); ++i) {
    const LineTerm& l = terms.lines[i];
    r.col(static_cast<Eigen::Index>(i)) = l.basis * (T * l.p_marker - l.a_eff);
  }
  return r;
}

Eigen::Matrix3Xd point_residuals(const PoseTerms& terms, const Eigen::Isometry3d& T) {
  Eigen::Matrix3Xd r(3, static_cast<Eigen::Index>(terms.points.size()));
  for (std::size_t i = 0; i < terms.points.size(); ++i) {
    r.col(static_cast<Eigen::Index>(i)) = T * terms.points[i].p_marker - terms.points[i].target_eff;
  }
  return r;
}

Eigen::Matrix<double, 3, 6> point_jacobian(const Eigen::Isometry3d& T, const Eigen::Vector3d& p_marker) {
  Eigen::Matrix<double, 3, 6> J;
  J.leftCols<3>() = -skew(T.linear() * p_marker);
  J.rightCols<3>().setIdentity();
  return J;
}

Matrix6d line_information(const Eigen::Matrix3d& sum_xx, const Eigen::Vector3d& sum_x, double sum_w,
                          const Eigen::Vector3d& u) {
  const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - u * u.transpose();
  const Eigen::Matrix3d U = skew(u);
  Matrix6d H;
  H.topLeftCorner<3, 3>() = sum_xx.trace() * Eigen::Matrix3d::Identity() - sum_xx - U * sum_xx * U.transpose();
  H.topRightCorner<3, 3>() = skew(sum_x) * P;
  H.bottomLeftCorner<3, 3>() = H.topRightCorner<3, 3>().transpose();
  H.bottomRightCorner<3, 3>() = sum_w * P;
  return H;
}

Matrix6d information(const PoseTerms& terms, const Eigen::Isometry3d& T, double sigma_line, double sigma_point,
                     double sigma_end, const Eigen::VectorXd& line_weights, const Eigen::VectorXd& point_weights) {
  Matrix6d H = Matrix6d::Zero();
  const Eigen::Matrix3d R = T.linear();
  if (sigma_line > 0.0) {
    const double s2 = sigma_line * sigma_line;
    for (std::size_t i = 0; i < terms.lines.size();) {
      // One groove: its consecutive terms share the CAD line.
      const LineTerm& first = terms.lines[i];
      Eigen::Matrix3d sum_xx = Eigen::Matrix3d::Zero();
      Eigen::Vector3d sum_x = Eigen::Vector3d::Zero();
      double sum_w = 0.0;
      for (; i < terms.lines.size() && terms.lines[i].feature == first.feature; ++i) {
        const double w = line_weights.size() ? line_weights[static_cast<Eigen::Index>(i)] : 1.0;
        const Eigen::Vector3d x = R * terms.lines[i].p_marker;
        sum_xx.noalias() += (w * x) * x.transpose();
        sum_x += w * x;
        sum_w += w;
      }
      H.noalias() += line_information(sum_xx, sum_x, sum_w, first.u_eff) / s2;
    }
  }
  if (sigma_point > 0.0) {
    const double s2 = sigma_point * sigma_point;
    for (std::size_t i = 0; i < terms.points.size(); ++i) {
      const Eigen::Matrix<double, 3, 6> J = point_jacobian(T, terms.points[i].p_marker);
      const double w = point_weights.size() ? point_weights[static_cast<Eigen::Index>(i)] : 1.0;
      H.noalias() += (w / s2) * J.transpose() * J;
    }
  }
  if (sigma_end > 0.0) {
    const double s2 = sigma_end * sigma_end;
    for (const EndpointTerm& e : terms.ends) {
      const Eigen::Matrix<double, 1, 6> J = e.u_eff.transpose() * point_jacobian(T, e.p_marker);
      H.noalias() += (1.0 / s2) * J.transpose() * J;
    }
  }
  return H;
}

}  // namespace gbec::detail
