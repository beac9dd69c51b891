// Hostile and degenerate numeric input: every public entry point must refuse it with a message
// that names the problem (std::invalid_argument or DegenerateGeometryError), never return NaN/inf
// or a misleading diagnosis.
#include <gbec/calibration.hpp>
#include <gbec/errors.hpp>
#include <gbec/handeye.hpp>
#include <gbec/line_fit.hpp>
#include <gbec/observability.hpp>
#include <gbec/pivot.hpp>
#include <gbec/refinement.hpp>
#include <gbec/registration.hpp>
#include <gbec/uncertainty.hpp>
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <string>

#include "test_support.hpp"

namespace {

using gbec::test::expect_error;

gbec::Digitization tms_digitization(std::mt19937& rng, const Eigen::Isometry3d& T_eff_marker) {
  const gbec::ToolModel tool = gbec::test::tms_holder();
  const Eigen::Isometry3d T_marker_eff = T_eff_marker.inverse();
  gbec::Digitization d;
  for (const auto& g : tool.grooves()) d.grooves[g.name] = gbec::test::trace_groove(g, T_marker_eff, 30, 0.1, rng);
  for (const auto& l : tool.landmarks()) d.landmarks[l.name] = T_marker_eff * l.position_mm;
  return d;
}

TEST(Robustness, CoordinatesBeyondRangeAreRefusedNotCalledCoincident) {
  std::mt19937 rng(7);
  const Eigen::Matrix3Xd p = gbec::test::random_points(rng, 10);
  for (double scale : {1e160, 1e200, 1e300}) {
    expect_error<std::invalid_argument>([&] { gbec::register_points(p * scale, p * scale); }, "beyond the 1e+12 mm");
    expect_error<std::invalid_argument>([&] { gbec::register_points(p, p * scale); }, "target has a coordinate");
    expect_error<std::invalid_argument>([&] { gbec::fit_line(p * scale); }, "beyond the 1e+12 mm");
  }
  // Far from the origin but within range: still a clean, exact registration.
  const Eigen::Matrix3Xd far = p.colwise() + Eigen::Vector3d::Constant(1e9);
  const auto r = gbec::register_points(far, far);
  EXPECT_LT(r.fre_mm, 1e-6);
  EXPECT_TRUE(r.T_target_source.matrix().allFinite());
}

TEST(Robustness, ToolAndPoseTranslationsBeyondRangeAreRefused) {
  expect_error<std::invalid_argument>(
      [] {
        gbec::ToolModel({{"a", {0, 0, 1e300}}, {"b", {1e300, 0, 0}}, {"c", {0, 1e300, 0}}}, {}, "");
      },
      "landmark 'a' has a coordinate");
  std::mt19937 rng(3);
  std::vector<Eigen::Isometry3d> poses;
  for (int i = 0; i < 6; ++i) poses.push_back(gbec::test::random_transform(rng));
  poses[2].translation().x() = 1e200;
  expect_error<std::invalid_argument>([&] { gbec::pivot_calibration(poses); }, "pose 2 has a translation");
  expect_error<std::invalid_argument>([&] { gbec::solve_axxb(poses, poses); }, "A[2] has a translation");
}

TEST(Robustness, WeightScaleDoesNotChangeTheVerdict) {
  std::mt19937 rng(11);
  const Eigen::Matrix3Xd p = gbec::test::random_points(rng, 12);
  const Eigen::Isometry3d T = gbec::test::random_transform(rng);
  const Eigen::Matrix3Xd q = T * p;
  const Eigen::VectorXd tiny = Eigen::VectorXd::Constant(12, 1e-300);
  const auto r = gbec::register_points(p, q, tiny);
  EXPECT_LT((r.T_target_source.matrix() - T.matrix()).cwiseAbs().maxCoeff(), 1e-9);

  Eigen::Matrix3Xd line(3, 20);
  for (int k = 0; k < 20; ++k) line.col(k) = Eigen::Vector3d(k, 0.5 * k, -k);
  const auto fit = gbec::fit_line(line, Eigen::VectorXd::Constant(20, 1e-300));
  EXPECT_NEAR(std::abs(fit.direction.dot(Eigen::Vector3d(1, 0.5, -1).normalized())), 1.0, 1e-12);
}

TEST(Robustness, RobustFitRefusesSigmaBelowItsFloorAndSurvivesTinyLossScale) {
  Eigen::Matrix3Xd line(3, 20);
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, 0.1);
  for (int k = 0; k < 20; ++k) line.col(k) = Eigen::Vector3d(5.0 * k, noise(rng), noise(rng));
  gbec::RobustOptions o;
  o.sigma_mm = 1e-300;
  expect_error<std::invalid_argument>([&] { gbec::fit_line_robust(line, o); }, "sigma_mm must be 0 (estimates it) or >=");
  o.sigma_mm = 0.0;
  o.loss_scale = 1e-300;
  const auto fit = gbec::fit_line_robust(line, o);  // formerly "all 20 points coincide"
  EXPECT_NEAR(std::abs(fit.direction.x()), 1.0, 1e-3);
}

TEST(Robustness, SamplesPerGrooveIsCapped) {
  std::mt19937 rng(13);
  const gbec::ToolModel tool = gbec::test::tms_holder();
  const Eigen::Isometry3d T = gbec::test::random_transform(rng);
  const gbec::Digitization d = tms_digitization(rng, T);
  gbec::CalibrationOptions o;
  for (int n : {0, 1, gbec::kMaxSamplesPerGroove + 1, 1000000000}) {
    o.samples_per_groove = n;
    expect_error<std::invalid_argument>([&] { gbec::calibrate(tool, d, o); }, "samples_per_groove must be in [2, 10000]");
  }
  o.samples_per_groove = 2;
  EXPECT_TRUE(gbec::calibrate(tool, d, o).T_eff_marker.matrix().allFinite());
}

TEST(Robustness, RefinementSigmasBelowTheFloorAreRefused) {
  std::mt19937 rng(17);
  const gbec::ToolModel tool = gbec::test::tms_holder();
  const gbec::Digitization d = tms_digitization(rng, gbec::test::random_transform(rng));
  gbec::CalibrationOptions o;
  o.method = gbec::CalibrationMethod::Refine;
  o.refinement.endpoint_sigma_mm = 1e-300;  // formerly a NaN gradient inside Ceres
  expect_error<std::invalid_argument>([&] { gbec::calibrate(tool, d, o); }, "endpoint_sigma_mm must be 0");
  o.refinement.endpoint_sigma_mm = 0.0;
  o.refinement.landmark_sigma_mm = 1e-300;
  expect_error<std::invalid_argument>([&] { gbec::calibrate(tool, d, o); }, "landmark_sigma_mm must be 0");
}

TEST(Robustness, MotionsWithoutRotationAreNotCalledParallel) {
  const std::vector<Eigen::Isometry3d> id(4, Eigen::Isometry3d::Identity());
  gbec::AxxbOptions o;
  o.min_rotation_deg = 0.0;
  expect_error<gbec::DegenerateGeometryError>([&] { gbec::solve_axxb(id, id, o); }, "none of the 4 usable motions rotates");
}

TEST(Robustness, ObservabilityOfOnePointIsItsThreeTranslations) {
  const gbec::ToolModel tool = gbec::test::tms_holder();
  const Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  gbec::Digitization d;
  d.landmarks["L1"] = tool.landmarks().front().position_mm;
  const auto obs = gbec::analyse_observability(tool, d, T);
  EXPECT_EQ(obs.rank, 3);  // formerly 4: rounding under a 1e-9 mm length scale passed for a constraint
  EXPECT_TRUE(obs.eigenvalues.allFinite());
  expect_error<std::invalid_argument>([&] { gbec::analyse_observability(tool, d, T, 1.0); }, "tolerance must be in (0, 1)");
}

TEST(Robustness, TargetCovarianceRefusesNonFinitePoints) {
  const gbec::Matrix6d C = gbec::Matrix6d::Identity();
  expect_error<std::invalid_argument>(
      [&] {
        gbec::target_covariance(C, Eigen::Isometry3d::Identity(),
                                Eigen::Vector3d(std::numeric_limits<double>::quiet_NaN(), 0, 0));
      },
      "target_covariance: point contains a non-finite value");
}

}  // namespace
