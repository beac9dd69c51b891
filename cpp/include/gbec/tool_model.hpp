#pragma once
/// @file tool_model.hpp
/// The CAD model of a flange attachment: named landmarks and straight grooves, expressed in the
/// robot end-effector (flange) frame, in millimetres.

#include <Eigen/Core>
#include <string>
#include <string_view>
#include <vector>

namespace gbec {

/// A point feature (a divot or a groove end) in the end-effector frame, mm.
struct Landmark {
  std::string name;
  Eigen::Vector3d position_mm = Eigen::Vector3d::Zero();
};

/// A straight groove from `start_mm` to `end_mm` in the end-effector frame. Tracing it is
/// expected to start near `start_mm` (the grooves method pairs in that order by default).
struct Groove {
  std::string name;
  Eigen::Vector3d start_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d end_mm = Eigen::Vector3d::Zero();

  double length_mm() const { return (end_mm - start_mm).norm(); }
  /// Unit vector from start to end.
  Eigen::Vector3d direction() const { return (end_mm - start_mm).normalized(); }
  /// Point at fraction s ∈ [0, 1] from start to end.
  Eigen::Vector3d point_at(double s) const { return start_mm + s * (end_mm - start_mm); }
};

/// A validated tool model. Invariants (checked by the constructor): every name is non-empty and
/// unique across landmarks and grooves, all coordinates are finite, every groove is longer than
/// 1e-6 mm, and the landmarks and groove ends together hold at least 3 non-collinear points.
class ToolModel {
 public:
  /// @throws std::invalid_argument when an invariant above does not hold (the message names it).
  ToolModel(std::vector<Landmark> landmarks, std::vector<Groove> grooves, std::string name = "");

  /// The circular flange of Liu et al. eq. (1): landmark i at (r cos θ_i, r sin θ_i, h_i) in the
  /// end-effector frame, named "L1", "L2", … in the given order.
  /// @param radius_mm  flange radius r > 0 (mm).
  /// @param thetas_deg angles θ_i about the flange axis z, from x, in degrees.
  /// @param heights_mm heights h_i along z (mm), one per angle.
  /// @param grooves    optional grooves to add (e.g. between landmarks).
  static ToolModel circular_flange(double radius_mm, const std::vector<double>& thetas_deg,
                                   const std::vector<double>& heights_mm,
                                   std::vector<Groove> grooves = {}, std::string name = "");

  const std::string& name() const { return name_; }
  const std::vector<Landmark>& landmarks() const { return landmarks_; }
  const std::vector<Groove>& grooves() const { return grooves_; }
  /// nullptr when there is no such feature.
  const Landmark* find_landmark(std::string_view name) const;
  const Groove* find_groove(std::string_view name) const;
  /// "a, b, c" lists for error messages.
  std::string landmark_names() const;
  std::string groove_names() const;

 private:
  std::string name_;
  std::vector<Landmark> landmarks_;
  std::vector<Groove> grooves_;
};

}  // namespace gbec
