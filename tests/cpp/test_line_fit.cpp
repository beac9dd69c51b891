#include <gbec/errors.hpp>
#include <gbec/line_fit.hpp>
#include <gtest/gtest.h>

#include "test_support.hpp"

TEST(LineFit, RecoversAKnownLineWithoutNoise) {
  const Eigen::Vector3d origin(10, -20, 5);
  const Eigen::Vector3d dir = Eigen::Vector3d(1, 2, -2).normalized();
  Eigen::Matrix3Xd p(3, 30);
  for (int j = 0; j < 30; ++j) p.col(j) = origin + (-15.0 + j) * dir;
  const auto fit = gbec::fit_line(p);
  EXPECT_LT((fit.direction - dir).norm(), 1e-12);  // sign follows the point order
  EXPECT_LT(fit.distances_mm.maxCoeff(), 1e-9);
  EXPECT_NEAR(fit.extent_mm(), 29.0, 1e-9);
  EXPECT_LT((fit.point_at(fit.t_min_mm) - p.col(0)).norm(), 1e-9);
  EXPECT_LT((fit.point_at(fit.t_max_mm) - p.col(29)).norm(), 1e-9);
}

TEST(LineFit, DirectionFollowsPointOrder) {
  Eigen::Matrix3Xd p(3, 5);
  for (int j = 0; j < 5; ++j) p.col(j) = Eigen::Vector3d(-2.0 * j, 0, 0);
  EXPECT_LT((gbec::fit_line(p).direction - Eigen::Vector3d(-1, 0, 0)).norm(), 1e-12);
}

TEST(LineFit, NoisyFitMatchesPerpendicularNoiseLevel) {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.2);
  const int n = 2000;
  Eigen::Matrix3Xd p(3, n);
  for (int j = 0; j < n; ++j) p.col(j) = Eigen::Vector3d(0.05 * j, noise(rng), noise(rng));
  const auto fit = gbec::fit_line(p);
  EXPECT_LT(std::acos(std::abs(fit.direction.x())), 1e-3);
  // RMS perpendicular distance of 2-D isotropic noise: σ·√2 (less the 2 fitted dof, negligible).
  EXPECT_NEAR(fit.rms_mm, 0.2 * std::sqrt(2.0), 0.01);
  EXPECT_NEAR(fit.mean_mm, fit.distances_mm.mean(), 1e-15);
  EXPECT_DOUBLE_EQ(fit.max_mm, fit.distances_mm.maxCoeff());
}

TEST(LineFit, RejectsBadInput) {
  EXPECT_THROW(gbec::fit_line(Eigen::Matrix3Xd::Zero(3, 1)), std::invalid_argument);
  Eigen::Matrix3Xd p = Eigen::Matrix3Xd::Random(3, 4);
  p(0, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(gbec::fit_line(p), std::invalid_argument);
  EXPECT_THROW(gbec::fit_line(Eigen::Vector3d(1, 2, 3).replicate(1, 6)), gbec::DegenerateGeometryError);
}

TEST(LineFit, DistanceToLine) {
  EXPECT_NEAR(gbec::distance_to_line({0, 3, 4}, {0, 0, 0}, {7, 0, 0}), 5.0, 1e-12);
  EXPECT_THROW(gbec::distance_to_line({0, 3, 4}, {1, 1, 1}, {1, 1, 1}), std::invalid_argument);
}
