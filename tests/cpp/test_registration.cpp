#include <gbec/errors.hpp>
#include <gbec/registration.hpp>
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <cmath>
#include <string>
#include <limits>

#include "test_support.hpp"

using gbec::nearest_rotation;
using gbec::register_points;

TEST(Registration, RecoversRandomRigidTransformsExactly) {
  std::mt19937 rng(1);
  for (int trial = 0; trial < 200; ++trial) {
    const int n = 3 + trial % 40;
    const Eigen::Isometry3d T = gbec::test::random_transform(rng);
    const Eigen::Matrix3Xd src = gbec::test::random_points(rng, n);
    const Eigen::Matrix3Xd dst = T * src;
    const auto r = register_points(src, dst);
    EXPECT_LT((r.T_target_source.matrix() - T.matrix()).cwiseAbs().maxCoeff(), 1e-9) << "trial " << trial;
    EXPECT_LT(r.fre_mm, 1e-9);
    EXPECT_EQ(r.residuals_mm.size(), n);
    EXPECT_NEAR(r.T_target_source.linear().determinant(), 1.0, 1e-12);
  }
}

// Against Arun's method written out plainly (one pair at a time, Eigen's SVD of the
// cross-covariance), on noisy pairs of every count from 3 to 42, weighted and not: exact data
// would not notice a pair left out of a sum (the rest still give the exact transform).
TEST(Registration, MatchesAPlainArunOnNoisyPairsOfEveryCount) {
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0.0, 0.3);
  std::uniform_real_distribution<double> weight(0.1, 2.0);
  for (int trial = 0; trial < 160; ++trial) {
    const int n = 3 + trial % 40;
    const bool weighted = trial >= 80;
    const Eigen::Isometry3d T = gbec::test::random_transform(rng);
    const Eigen::Matrix3Xd src = gbec::test::random_points(rng, n);
    Eigen::Matrix3Xd dst = T * src;
    for (int j = 0; j < n; ++j) dst.col(j) += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    Eigen::VectorXd w = Eigen::VectorXd::Ones(n);
    if (weighted) {
      for (int j = 0; j < n; ++j) w[j] = weight(rng);
    }
    double w_sum = 0.0;
    Eigen::Vector3d ms = Eigen::Vector3d::Zero(), mq = Eigen::Vector3d::Zero();
    for (int j = 0; j < n; ++j) {
      w_sum += w[j];
      ms += w[j] * src.col(j);
      mq += w[j] * dst.col(j);
    }
    ms /= w_sum;
    mq /= w_sum;
    Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
    for (int j = 0; j < n; ++j) H += w[j] * (src.col(j) - ms) * (dst.col(j) - mq).transpose();
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
    D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0.0 ? -1.0 : 1.0;
    const Eigen::Matrix3d R = svd.matrixV() * D * svd.matrixU().transpose();
    const Eigen::Vector3d t = mq - R * ms;
    double ss = 0.0;
    Eigen::VectorXd residuals(n);
    for (int j = 0; j < n; ++j) {
      residuals[j] = (R * src.col(j) + t - dst.col(j)).norm();
      ss += w[j] * residuals[j] * residuals[j];
    }
    const auto r = weighted ? register_points(src, dst, w) : register_points(src, dst);
    EXPECT_LT((r.T_target_source.linear() - R).cwiseAbs().maxCoeff(), 1e-12) << "trial " << trial << ", n " << n;
    EXPECT_LT((r.T_target_source.translation() - t).cwiseAbs().maxCoeff(), 1e-10) << "trial " << trial;
    ASSERT_EQ(r.residuals_mm.size(), n);
    EXPECT_LT((r.residuals_mm - residuals).cwiseAbs().maxCoeff(), 1e-10) << "trial " << trial;
    EXPECT_NEAR(r.fre_mm, std::sqrt(ss / w_sum), 1e-12) << "trial " << trial;
    // The source's singular values are those of its weighted, centred points (compared as their
    // squares, the scatter's eigenvalues: with 3 points the third is rounding, and so its root).
    Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
    for (int j = 0; j < n; ++j) S += w[j] * (src.col(j) - ms) * (src.col(j) - ms).transpose();
    const Eigen::Vector3d eig = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(S).eigenvalues().reverse();
    EXPECT_LT((r.source_singular_values_mm.cwiseAbs2() - eig).cwiseAbs().maxCoeff(), 1e-12 * eig[0])
        << "trial " << trial;
    if (!weighted) {
      // Unit weights given explicitly take the weighted branch: the same answer to rounding.
      const auto ones = register_points(src, dst, Eigen::VectorXd::Ones(n));
      EXPECT_LT((ones.T_target_source.matrix() - r.T_target_source.matrix()).cwiseAbs().maxCoeff(), 1e-10);
    }
  }
}

// A non-finite coordinate is found wherever it is, the last point of an odd count included.
TEST(Registration, NamesANonFinitePointAtEveryPosition) {
  std::mt19937 rng(12);
  for (const int n : {3, 4, 7}) {
    const Eigen::Matrix3Xd p = gbec::test::random_points(rng, n);
    for (int j = 0; j < n; ++j) {
      for (int side = 0; side < 2; ++side) {
        Eigen::Matrix3Xd bad = p;
        bad(j % 3, j) = side ? std::numeric_limits<double>::infinity() : std::numeric_limits<double>::quiet_NaN();
        gbec::test::expect_error<std::invalid_argument>(
            [&] { side ? register_points(p, bad) : register_points(bad, p); },
            std::string(side ? "target" : "source") + " contains a non-finite value");
        gbec::test::expect_error<std::invalid_argument>(
            [&] { side ? register_points(p, bad) : register_points(bad, p); }, "at point " + std::to_string(j));
      }
    }
  }
}

TEST(Registration, PlanarPointsGiveARotationNotAReflection) {
  std::mt19937 rng(2);
  for (int trial = 0; trial < 100; ++trial) {
    Eigen::Matrix3Xd src = gbec::test::random_points(rng, 6);
    src.row(2).setZero();  // planar: H has rank 2, the unconstrained optimum may reflect
    const Eigen::Isometry3d T = gbec::test::random_transform(rng);
    const auto r = register_points(src, T * src);
    const Eigen::Matrix3d R = r.T_target_source.linear();
    EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
    EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    EXPECT_LT((r.T_target_source.matrix() - T.matrix()).cwiseAbs().maxCoeff(), 1e-9);
  }
}

TEST(Registration, MirroredTargetStillYieldsAProperRotation) {
  // target = a reflection of source: the best orthogonal map would be det −1; gbec must return
  // the best proper rotation instead.
  std::mt19937 rng(3);
  const Eigen::Matrix3Xd src = gbec::test::random_points(rng, 10);
  Eigen::Matrix3Xd dst = src;
  dst.row(0) *= -1.0;
  const auto r = register_points(src, dst);
  EXPECT_NEAR(r.T_target_source.linear().determinant(), 1.0, 1e-12);
  EXPECT_GT(r.fre_mm, 1.0);
}

TEST(Registration, WeightsSelectTheTrustedPoints) {
  std::mt19937 rng(4);
  const Eigen::Isometry3d T = gbec::test::random_transform(rng);
  const Eigen::Matrix3Xd src = gbec::test::random_points(rng, 8);
  Eigen::Matrix3Xd dst = T * src;
  dst.col(7) += Eigen::Vector3d(20, -10, 5);  // corrupted pair, weight 0
  Eigen::VectorXd w = Eigen::VectorXd::Ones(8);
  w[7] = 0.0;
  const auto r = register_points(src, dst, w);
  EXPECT_LT((r.T_target_source.matrix() - T.matrix()).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_NEAR(r.residuals_mm[7], std::sqrt(400.0 + 100.0 + 25.0), 1e-9);
}

TEST(Registration, MeanSquaredFreMatchesFitzpatrickPrediction) {
  // E[FRE²] = (1 − 2/N) · FLE² with FLE² = 3σ² for isotropic noise σ per axis on the target.
  const double sigma = 0.3;
  for (int n : {6, 16, 80}) {
    std::mt19937 rng(100 + n);
    std::normal_distribution<double> noise(0.0, sigma);
    const int trials = 4000;
    double sum = 0.0;
    for (int t = 0; t < trials; ++t) {
      const Eigen::Isometry3d T = gbec::test::random_transform(rng);
      const Eigen::Matrix3Xd src = gbec::test::random_points(rng, n);
      Eigen::Matrix3Xd dst = T * src;
      for (int j = 0; j < n; ++j) dst.col(j) += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
      const double fre = register_points(src, dst).fre_mm;
      sum += fre * fre;
    }
    const double predicted = (1.0 - 2.0 / n) * 3.0 * sigma * sigma;
    EXPECT_NEAR(sum / trials / predicted, 1.0, 0.03) << "N = " << n;
  }
}

TEST(Registration, RejectsBadInput) {
  std::mt19937 rng(5);
  const Eigen::Matrix3Xd p = gbec::test::random_points(rng, 5);
  EXPECT_THROW(register_points(p.leftCols(2), p.leftCols(2)), std::invalid_argument);
  EXPECT_THROW(register_points(p, p.leftCols(4)), std::invalid_argument);
  Eigen::Matrix3Xd bad = p;
  bad(1, 3) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(register_points(bad, p), std::invalid_argument);
  EXPECT_THROW(register_points(p, bad), std::invalid_argument);
  bad(1, 3) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(register_points(p, bad), std::invalid_argument);
  Eigen::VectorXd w = Eigen::VectorXd::Ones(5);
  w[2] = -1.0;
  EXPECT_THROW(register_points(p, p, w), std::invalid_argument);
  EXPECT_THROW(register_points(p, p, Eigen::VectorXd::Zero(5)), std::invalid_argument);
  EXPECT_THROW(register_points(p, p, Eigen::VectorXd::Ones(4)), std::invalid_argument);
}

TEST(Registration, RejectsCollinearAndCoincidentPointsWithSingularValues) {
  Eigen::Matrix3Xd line(3, 5);
  for (int j = 0; j < 5; ++j) line.col(j) = Eigen::Vector3d(1, 2, 3) * j + Eigen::Vector3d(4, 5, 6);
  try {
    register_points(line, line);
    FAIL() << "collinear points were accepted";
  } catch (const gbec::DegenerateGeometryError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("collinear"), std::string::npos) << msg;
    EXPECT_NE(msg.find("singular values"), std::string::npos) << msg;
  }
  Eigen::Matrix3Xd nearly = line;
  nearly(0, 2) += 1e-9;  // still collinear to 1e-6 relative
  EXPECT_THROW(register_points(nearly, nearly), gbec::DegenerateGeometryError);
  const Eigen::Matrix3Xd same = Eigen::Vector3d(1, 1, 1).replicate(1, 4);
  try {
    register_points(same, same);
    FAIL() << "coincident points were accepted";
  } catch (const gbec::DegenerateGeometryError& e) {
    EXPECT_NE(std::string(e.what()).find("coincident"), std::string::npos);
  }
}

TEST(NearestRotation, IsThePolarFactorAndAlwaysProper) {
  std::mt19937 rng(21);
  std::normal_distribution<double> n(0.0, 1.0);
  int negative = 0;
  for (int trial = 0; trial < 200; ++trial) {
    Eigen::Matrix3d M;
    for (int i = 0; i < 9; ++i) M(i) = n(rng);
    const Eigen::Matrix3d R = nearest_rotation(M);
    EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
    if (M.determinant() > 0.0) {
      // Independent formula: the orthogonal polar factor M (MᵀM)^(-1/2).
      const Eigen::Matrix3d P = M * Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(M.transpose() * M).operatorInverseSqrt();
      EXPECT_LT((R - P).cwiseAbs().maxCoeff(), 1e-9);
    } else {
      ++negative;
      // Nearest among the rotations: no random rotation comes closer.
      for (int k = 0; k < 50; ++k) {
        const Eigen::Matrix3d Q = gbec::test::random_rotation(rng);
        EXPECT_LE((M - R).norm(), (M - Q).norm() + 1e-12);
      }
    }
  }
  EXPECT_GT(negative, 50);
  const Eigen::Matrix3d R = gbec::test::random_rotation(rng);
  EXPECT_LT((nearest_rotation(R) - R).cwiseAbs().maxCoeff(), 1e-12);
  Eigen::Matrix3d bad = R;
  bad(1, 2) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(nearest_rotation(bad), std::invalid_argument);
}
