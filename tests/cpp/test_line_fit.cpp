#include <gbec/errors.hpp>
#include <gbec/line_fit.hpp>
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "eigen3.hpp"
#include "line_fit_detail.hpp"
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

// The power iteration of the line fit against Eigen's QL solver: the same eigenvector (to the
// solver's own accuracy) whenever it answers; an answer wherever λ₂ ≤ λ₁/50 (a line's scatter:
// λ₂/λ₁ ~ 1e-3 and below), a refusal (found = false) wherever λ₂ + λ₃ > λ₁/2, and never an answer
// for a zero, negative or non-finite matrix. In between it answers when it has converged.
TEST(DominantEigen, MatchesTheQlSolverWhereSeparatedAndRefusesElsewhere) {
  std::mt19937 rng(11);
  std::normal_distribution<double> n(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int found = 0;
  for (int trial = 0; trial < 20000; ++trial) {
    const Eigen::Matrix3d Q =
        Eigen::Quaterniond(Eigen::Vector4d(n(rng), n(rng), n(rng), n(rng)).normalized()).toRotationMatrix();
    const double r2 = std::pow(10.0, -12.0 * u(rng)), r3 = r2 * u(rng);
    const double scale = std::pow(10.0, 40.0 * u(rng) - 20.0);
    const Eigen::Matrix3d A = Q * Eigen::Vector3d(scale, scale * r2, scale * r3).asDiagonal() * Q.transpose();
    const Eigen::Matrix3d S = 0.5 * (A + A.transpose());
    const gbec::detail::DominantEigen3 d = gbec::detail::dominant_eigen3(S);
    if (r2 <= 0.02) {
      ASSERT_TRUE(d.found) << "trial " << trial;
    }
    if (r2 + r3 > 0.55) {
      ASSERT_FALSE(d.found) << "trial " << trial;
    }
    if (!d.found) continue;
    ++found;
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> ql(S);
    EXPECT_LT(d.vector.cross(Q.col(0)).norm(), 4e-15) << "trial " << trial;
    EXPECT_LT(d.vector.cross(ql.eigenvectors().col(2)).norm(), 4e-15) << "trial " << trial;
    EXPECT_NEAR(d.value, ql.eigenvalues()[2], 1e-14 * ql.eigenvalues()[2]);
    EXPECT_NEAR(d.vector.norm(), 1.0, 1e-15);
  }
  EXPECT_GT(found, 17000);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(gbec::detail::dominant_eigen3(Eigen::Matrix3d::Zero()).found);
  EXPECT_FALSE(gbec::detail::dominant_eigen3(Eigen::Matrix3d::Identity()).found);            // λ₁ = λ₂ = λ₃
  EXPECT_FALSE(gbec::detail::dominant_eigen3(Eigen::Vector3d(1, 1, 0).asDiagonal()).found);  // a disc
  EXPECT_FALSE(gbec::detail::dominant_eigen3(-Eigen::Matrix3d::Identity()).found);
  EXPECT_FALSE(gbec::detail::dominant_eigen3(Eigen::Matrix3d::Constant(nan)).found);
  EXPECT_FALSE(gbec::detail::dominant_eigen3(Eigen::Matrix3d::Identity() * std::numeric_limits<double>::infinity()).found);
  // Rank one (a noise-free line): exact.
  const Eigen::Vector3d v = Eigen::Vector3d(1, -2, 2) / 3.0;
  const auto d = gbec::detail::dominant_eigen3(9.0 * v * v.transpose());
  ASSERT_TRUE(d.found);
  EXPECT_LT(d.vector.cross(v).norm(), 1e-15);
  EXPECT_NEAR(d.value, 9.0, 1e-14);
}

// Points that are not line-like (a disc, a ball) take the QL solver's eigenvector instead of the
// power iteration, and the lean fit of calibrate(report = Transform) agrees with fit_line there
// too; singular_values_mm[0] agrees to rounding, [1] and [2] are left 0.
TEST(LineFit, LeanExtentFitMatchesFitLineOnLinesDiscsAndBalls) {
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int shape = 0; shape < 3; ++shape) {
    for (int trial = 0; trial < 200; ++trial) {
      // Odd and even counts: the passes take points two at a time, the last of an odd count alone.
      const int count = 3 + trial % 40;
      Eigen::Matrix3Xd p(3, count);
      for (int j = 0; j < count; ++j) {
        const Eigen::Vector3d e(n(rng), n(rng), n(rng));
        const Eigen::Vector3d along = shape == 0 ? Eigen::Vector3d(30.0 * e[0], 0.2 * e[1], 0.2 * e[2])
                                      : shape == 1 ? Eigen::Vector3d(20.0 * e[0], 20.0 * e[1], 0.1 * e[2])
                                                   : Eigen::Vector3d(5.0 * e[0], 5.0 * e[1], 5.0 * e[2]);
        p.col(j) = Eigen::Vector3d(100, -40, 250) + along + Eigen::Vector3d(0.5 * j, 0, 0);
      }
      const gbec::LineFit full = gbec::fit_line(p);
      const gbec::LineFit lean = gbec::detail::fit_line_extent(p);
      ASSERT_EQ(lean.centroid, full.centroid);
      ASSERT_EQ(lean.direction, full.direction);
      ASSERT_EQ(lean.t_min_mm, full.t_min_mm);
      ASSERT_EQ(lean.t_max_mm, full.t_max_mm);
      EXPECT_NEAR(lean.singular_values_mm[0], full.singular_values_mm[0], 1e-12 * full.singular_values_mm[0]);
      EXPECT_EQ(lean.singular_values_mm[1], 0.0);
      // The direction is the principal axis: no other unit vector spreads the points more.
      const Eigen::Matrix3Xd c = p.colwise() - full.centroid;
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> ql(c * c.transpose());
      EXPECT_LT(full.direction.cross(ql.eigenvectors().col(2)).norm(), shape == 0 ? 1e-13 : 1e-9);
    }
  }
}

// fit_line_robust's lean IRLS steps give what the same loop written with the public fit_line
// gives, bit for bit: weights from the last distances and σ, stop when the line moves less than
// 1e-13 of the coordinate scale, then the line of the last weights.
TEST(LineFit, RobustFitIsTheIrlsOfFitLine) {
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0.0, 0.2);
  for (int trial = 0; trial < 50; ++trial) {
    Eigen::Matrix3Xd p(3, 52);
    const Eigen::Vector3d dir = Eigen::Vector3d(1.0, 0.3 * trial / 50.0, -0.5).normalized();
    for (int j = 0; j < 52; ++j) p.col(j) = Eigen::Vector3d(30, 60, -120) + j * dir + Eigen::Vector3d(n(rng), n(rng), n(rng));
    for (int j = 0; j < trial % 6; ++j) p.col(3 + 7 * j) += Eigen::Vector3d(0, 3.0 + j, -2.0);  // slips
    for (gbec::RobustLoss loss : {gbec::RobustLoss::Huber, gbec::RobustLoss::Cauchy}) {
      gbec::RobustOptions o;
      o.loss = loss;
      const gbec::LineFit robust = gbec::fit_line_robust(p, o);

      gbec::LineFit fit = gbec::fit_line(p);
      double sigma = fit.sigma_mm;
      const double scale = std::max(1.0, p.cwiseAbs().maxCoeff());
      Eigen::VectorXd w(52);
      for (int iteration = 0; iteration < 100; ++iteration) {
        for (int i = 0; i < 52; ++i) {
          const double d = fit.distances_mm[i] / sigma;
          w[i] = gbec::robust_weight(loss, o.loss_scale, d * d);
        }
        const gbec::LineFit next = gbec::fit_line(p, w);
        const double moved =
            (next.centroid - fit.centroid).norm() + scale * (1.0 - std::abs(next.direction.dot(fit.direction)));
        fit = next;
        sigma = fit.sigma_mm;
        if (moved <= 1e-13 * scale) break;
      }
      ASSERT_EQ(robust.centroid, fit.centroid) << "trial " << trial;
      ASSERT_EQ(robust.direction, fit.direction) << "trial " << trial;
      ASSERT_EQ(robust.distances_mm, fit.distances_mm) << "trial " << trial;
      ASSERT_EQ(robust.sigma_mm, fit.sigma_mm) << "trial " << trial;
      for (int i = 0; i < 52; ++i) {
        const double d = fit.distances_mm[i] / sigma;
        ASSERT_EQ(robust.weights[i], gbec::robust_weight(loss, o.loss_scale, d * d));
      }
    }
  }
}

// The fused first pass of the line fit still names the bad point.
using gbec::test::expect_error;

TEST(LineFit, NamesANonFiniteOrHugePoint) {
  Eigen::Matrix3Xd p = Eigen::Matrix3Xd::Random(3, 6) * 10.0;
  p(2, 4) = std::numeric_limits<double>::infinity();
  expect_error<std::invalid_argument>([&] { gbec::fit_line(p); }, "non-finite value (inf) at point 4");
  expect_error<std::invalid_argument>([&] { gbec::detail::fit_line_extent(p); }, "at point 4");
  p(2, 4) = 2e12;
  expect_error<std::invalid_argument>([&] { gbec::fit_line(p); }, "mm at point 4, beyond the");
  p(2, 4) = 1.0;
  p(0, 0) = std::numeric_limits<double>::quiet_NaN();
  Eigen::VectorXd w = Eigen::VectorXd::Ones(6);
  w[0] = 0.0;  // 0 · NaN is NaN: a zero weight does not hide it
  expect_error<std::invalid_argument>([&] { gbec::fit_line(p, w); }, "non-finite value (nan) at point 0");
}
