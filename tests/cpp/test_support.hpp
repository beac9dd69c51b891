#pragma once
// Seeded synthetic ground truth shared by the C++ tests.

#include <gbec/tool_model.hpp>

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <exception>
#include <functional>
#include <random>
#include <string>
#include <vector>

namespace gbec::test {

/// Expects `call` to throw an `Error` whose message contains `fragment`.
template <typename Error>
void expect_error(const std::function<void()>& call, const std::string& fragment) {
  try {
    call();
    ADD_FAILURE() << "no exception; expected one mentioning '" << fragment << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "wrong exception type: " << e.what();
  }
}

/// π for the tests (the library's own lives in cpp/src/geometry.hpp, which is not installed).
inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kDeg = kPi / 180.0;  ///< one degree in radians

/// [v]×, written out independently of the library.
inline Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

inline Eigen::Matrix3d random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized().toRotationMatrix();
}

inline Eigen::Isometry3d random_transform(std::mt19937& rng, double translation_mm = 100.0) {
  std::uniform_real_distribution<double> u(-translation_mm, translation_mm);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = random_rotation(rng);
  T.translation() = Eigen::Vector3d(u(rng), u(rng), u(rng));
  return T;
}

inline Eigen::Matrix3Xd random_points(std::mt19937& rng, int n, double half_width_mm = 50.0) {
  std::uniform_real_distribution<double> u(-half_width_mm, half_width_mm);
  Eigen::Matrix3Xd p(3, n);
  for (int j = 0; j < n; ++j) p.col(j) = Eigen::Vector3d(u(rng), u(rng), u(rng));
  return p;
}

/// Rotation angle (rad) of Ra^T Rb.
inline double rotation_error_rad(const Eigen::Matrix3d& Ra, const Eigen::Matrix3d& Rb) {
  return Eigen::AngleAxisd(Ra.transpose() * Rb).angle();
}

/// The example TMS coil holder: 16 landmarks on a circular flange (r = 50 mm, every 22.5°, heights
/// alternating 0 / 15 mm) and 8 slanted grooves joining landmark 2k+1 to 2k+2.
inline ToolModel tms_holder() {
  std::vector<double> thetas, heights;
  for (int i = 0; i < 16; ++i) {
    thetas.push_back(22.5 * i);
    heights.push_back(i % 2 == 0 ? 0.0 : 15.0);
  }
  ToolModel flange = ToolModel::circular_flange(50.0, thetas, heights);
  std::vector<Groove> grooves;
  for (int k = 0; k < 8; ++k) {
    grooves.push_back({"G" + std::to_string(k + 1), flange.landmarks()[2 * k].position_mm,
                       flange.landmarks()[2 * k + 1].position_mm});
  }
  return ToolModel(flange.landmarks(), grooves, "tms_holder");
}

/// Points traced along a groove (start → end), in the marker frame, with isotropic noise σ.
inline Eigen::Matrix3Xd trace_groove(const Groove& g, const Eigen::Isometry3d& T_marker_eff, int n,
                                     double sigma_mm, std::mt19937& rng, double margin_mm = 0.0) {
  std::normal_distribution<double> noise(0.0, sigma_mm);
  Eigen::Matrix3Xd p(3, n);
  const double len = g.length_mm();
  for (int k = 0; k < n; ++k) {
    const double s = (margin_mm + (len - 2.0 * margin_mm) * k / (n - 1.0)) / len;
    p.col(k) = T_marker_eff * g.point_at(s) + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  }
  return p;
}

}  // namespace gbec::test
