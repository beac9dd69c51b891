// AX = XB solvers and calibrate_hand_eye: noise-free recovery, pair bookkeeping, refinement, errors.
#include <gbec/errors.hpp>
#include <gbec/handeye.hpp>
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <type_traits>
#include <vector>

#include "test_support.hpp"

namespace gbec {
namespace {

using Poses = std::vector<Eigen::Isometry3d>;
using test::kDeg;

// Every method: the library's tables (kAxxbMethods, kHandEyeMethods), whose contents
// NamesRoundTrip checks against a list written out here.
template <typename Enum, std::size_t N>
std::vector<std::string> names(const std::array<Enum, N>& all) {
  std::vector<std::string> out;
  for (Enum e : all) out.push_back(to_string(e));
  return out;
}

Eigen::Vector3d random_axis(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
}

Eigen::Isometry3d rotation_about(const Eigen::Vector3d& axis, double angle_rad, const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(angle_rad, axis.normalized()).toRotationMatrix();
  T.translation() = t;
  return T;
}

// Motions A_k with angles uniform in [lo, hi] degrees and B_k = X⁻¹ A_k X.
void make_motions(std::mt19937& rng, const Eigen::Isometry3d& X, int n, double lo_deg, double hi_deg, Poses& A,
                  Poses& B) {
  std::uniform_real_distribution<double> angle(lo_deg * kDeg, hi_deg * kDeg), u(-200.0, 200.0);
  A.clear();
  B.clear();
  for (int k = 0; k < n; ++k) {
    A.push_back(rotation_about(random_axis(rng), angle(rng), Eigen::Vector3d(u(rng), u(rng), u(rng))));
    B.push_back(X.inverse() * A.back() * X);
  }
}

void expect_near(const Eigen::Isometry3d& got, const Eigen::Isometry3d& want, double tol, const std::string& what) {
  EXPECT_LT(test::rotation_error_rad(got.linear(), want.linear()), tol) << what;
  EXPECT_LT((got.translation() - want.translation()).norm(), tol) << what;
  EXPECT_NEAR(got.linear().determinant(), 1.0, 1e-12) << what;
}

// A marker-in-hand data set: T_base_eff_i random around a workspace, T_cam_marker_i exact.
struct Scene {
  Eigen::Isometry3d T_eff_marker, T_base_cam;
  Poses T_base_eff, T_cam_marker;
};

Scene marker_in_hand_scene(std::mt19937& rng, int n, double max_tilt_deg = 60.0) {
  Scene s;
  s.T_eff_marker = test::random_transform(rng, 80.0);
  s.T_base_cam = test::random_transform(rng, 1500.0);
  std::uniform_real_distribution<double> tilt(0.0, max_tilt_deg * kDeg), u(-300.0, 300.0);
  const Eigen::Matrix3d nominal = test::random_rotation(rng);
  for (int i = 0; i < n; ++i) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(tilt(rng), random_axis(rng)).toRotationMatrix() * nominal;
    T.translation() = Eigen::Vector3d(500.0 + u(rng), u(rng), 400.0 + u(rng));
    s.T_base_eff.push_back(T);
    s.T_cam_marker.push_back(s.T_base_cam.inverse() * T * s.T_eff_marker);
  }
  return s;
}

/// The camera-in-hand counterpart of a scene's robot poses: a random T_eff_cam and fixed
/// T_base_marker, T_cam_marker_i = T_eff_cam⁻¹ T_base_eff_i⁻¹ T_base_marker.
struct CameraInHand {
  Eigen::Isometry3d T_eff_cam, T_base_marker;
  Poses T_cam_marker;
};

CameraInHand camera_in_hand(std::mt19937& rng, const Poses& T_base_eff) {
  CameraInHand c;
  c.T_eff_cam = test::random_transform(rng, 80.0);
  c.T_base_marker = test::random_transform(rng, 800.0);
  for (const auto& T : T_base_eff) c.T_cam_marker.push_back(c.T_eff_cam.inverse() * T.inverse() * c.T_base_marker);
  return c;
}

TEST(SolveAxxb, EveryMethodRecoversXNoiseFree) {
  std::mt19937 rng(1);
  const Eigen::Isometry3d X = test::random_transform(rng, 150.0);
  Poses A, B;
  // Angles up to 178°: beyond 120° OpenCV's quaternion branches can disagree in sign; ours cannot.
  make_motions(rng, X, 12, 5.0, 178.0, A, B);
  for (AxxbMethod m : kAxxbMethods) {
    AxxbOptions o;
    o.method = m;
    const AxxbResult r = solve_axxb(A, B, o);
    expect_near(r.transform, X, 1e-9, to_string(m));
    EXPECT_EQ(r.pairs.used, 12) << to_string(m);
    EXPECT_EQ(r.pairs.skipped_small_rotation + r.pairs.skipped_near_180, 0);
    EXPECT_EQ(r.rotation_system.rank, 3);
    ASSERT_EQ(r.rotation_residuals_rad.size(), 12);
    EXPECT_LT(r.rotation_residuals_rad.maxCoeff(), 1e-9);
    EXPECT_LT(r.translation_residuals_mm.maxCoeff(), 1e-9);
    EXPECT_LT(r.pairs.angle_mismatch_max_deg, 1e-9);
  }
}

TEST(SolveAxxb, TwoMotionsAboutDifferentAxesSuffice) {
  std::mt19937 rng(2);
  const Eigen::Isometry3d X = test::random_transform(rng, 150.0);
  Poses A = {rotation_about(Eigen::Vector3d::UnitZ(), 40 * kDeg, Eigen::Vector3d(10, 20, 30)),
             rotation_about(Eigen::Vector3d::UnitX(), 30 * kDeg, Eigen::Vector3d(-50, 5, 8))};
  Poses B = {X.inverse() * A[0] * X, X.inverse() * A[1] * X};
  for (AxxbMethod m : kAxxbMethods) {
    AxxbOptions o;
    o.method = m;
    const AxxbResult r = solve_axxb(A, B, o);
    expect_near(r.transform, X, 1e-9, to_string(m));
    EXPECT_EQ(r.rotation_system.rank, 2) << "axes z and x span a plane";
  }
}

TEST(SolveAxxb, RotationSystemReportsTheAxisSpread) {
  // Two motions of equal angle whose axes are 30° apart: spread 30°, σ2/σ1 = tan²(15°).
  const double phi = 30.0 * kDeg;
  const Eigen::Vector3d n1 = Eigen::Vector3d::UnitZ(), n2(std::sin(phi), 0.0, std::cos(phi));
  const Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  Poses A = {rotation_about(n1, 0.5, Eigen::Vector3d::Zero()), rotation_about(n2, 0.5, Eigen::Vector3d(1, 0, 0))};
  Poses B = A;
  (void)X;
  const AxxbResult r = solve_axxb(A, B);
  EXPECT_NEAR(r.rotation_system.axis_spread_deg, 30.0, 1e-9);
  EXPECT_NEAR(r.rotation_system.singular_values[1] / r.rotation_system.singular_values[0],
              std::pow(std::tan(15.0 * kDeg), 2), 1e-12);
  EXPECT_NEAR(r.rotation_system.condition, 1.0 / std::pow(std::tan(15.0 * kDeg), 2), 1e-9);
  EXPECT_EQ(r.rotation_system.rank, 2);
}

TEST(SolveAxxb, SkipsSmallAndNear180RotationsAndCountsThem) {
  std::mt19937 rng(3);
  const Eigen::Isometry3d X = test::random_transform(rng, 150.0);
  Poses A, B;
  make_motions(rng, X, 6, 20.0, 150.0, A, B);
  const Eigen::Vector3d t(5, 6, 7);
  A.push_back(rotation_about(random_axis(rng), 0.5 * kDeg, t));    // below 1°
  A.push_back(rotation_about(random_axis(rng), 0.0, t));           // pure translation
  A.push_back(rotation_about(random_axis(rng), 179.5 * kDeg, t));  // near 180°
  for (std::size_t k = B.size(); k < A.size(); ++k) B.push_back(X.inverse() * A[k] * X);
  const AxxbResult r = solve_axxb(A, B);
  EXPECT_EQ(r.pairs.total, 9);
  EXPECT_EQ(r.pairs.used, 6);
  EXPECT_EQ(r.pairs.skipped_small_rotation, 2);
  EXPECT_EQ(r.pairs.skipped_near_180, 1);
  EXPECT_EQ(r.used_motions, (std::vector<int>{0, 1, 2, 3, 4, 5}));
  expect_near(r.transform, X, 1e-9, "with skipped motions");

  AxxbOptions wide;
  wide.min_rotation_deg = 0.1;
  wide.max_rotation_deg = 180.0;
  const AxxbResult r2 = solve_axxb(A, B, wide);
  EXPECT_EQ(r2.pairs.skipped_small_rotation, 1);
  EXPECT_EQ(r2.pairs.skipped_near_180, 0);
}

TEST(SolveAxxb, AllAxesParallelIsDegenerateAndSaysWhatToAdd) {
  std::mt19937 rng(4);
  const Eigen::Isometry3d X = test::random_transform(rng, 150.0);
  Poses A, B;
  for (int k = 0; k < 5; ++k) {
    A.push_back(rotation_about(Eigen::Vector3d::UnitZ(), (20.0 + 10 * k) * kDeg, Eigen::Vector3d(k, 2 * k, 0)));
    B.push_back(X.inverse() * A.back() * X);
  }
  for (AxxbMethod m : kAxxbMethods) {
    AxxbOptions o;
    o.method = m;
    try {
      solve_axxb(A, B, o);
      FAIL() << "expected DegenerateGeometryError for " << to_string(m);
    } catch (const DegenerateGeometryError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find("rank 1 of 3"), std::string::npos) << msg;
      EXPECT_NE(msg.find("parallel to [0, 0, 1]"), std::string::npos) << msg;
      EXPECT_NE(msg.find("perpendicular"), std::string::npos) << msg;
    }
  }
}

TEST(SolveAxxb, TooFewUsableMotionsIsDegenerate) {
  std::mt19937 rng(5);
  const Eigen::Isometry3d X = test::random_transform(rng, 150.0);
  Poses A = {rotation_about(Eigen::Vector3d::UnitZ(), 40 * kDeg, Eigen::Vector3d(1, 2, 3)),
             rotation_about(Eigen::Vector3d::UnitX(), 0.2 * kDeg, Eigen::Vector3d(4, 5, 6)),
             rotation_about(Eigen::Vector3d::UnitY(), 0.3 * kDeg, Eigen::Vector3d(7, 8, 9))};
  Poses B;
  for (const auto& a : A) B.push_back(X.inverse() * a * X);
  try {
    solve_axxb(A, B);
    FAIL() << "expected DegenerateGeometryError";
  } catch (const DegenerateGeometryError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("only 1 of 3 motions are usable (2 rotate less than 1 deg"), std::string::npos) << msg;
    EXPECT_NE(msg.find("rank 1 of 3"), std::string::npos) << msg;
  }
}

TEST(SolveAxxb, RejectsBadInput) {
  std::mt19937 rng(6);
  const Eigen::Isometry3d X = test::random_transform(rng, 150.0);
  Poses A, B;
  make_motions(rng, X, 4, 20.0, 150.0, A, B);

  EXPECT_THROW(solve_axxb(Poses(A.begin(), A.begin() + 1), Poses(B.begin(), B.begin() + 1)), std::invalid_argument);
  try {
    solve_axxb(A, Poses(B.begin(), B.begin() + 3));
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("A has 4 motions but B has 3"), std::string::npos) << e.what();
  }
  Poses bad = A;
  bad[2].matrix()(0, 3) = std::numeric_limits<double>::quiet_NaN();
  try {
    solve_axxb(bad, B);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("A[2] contains a non-finite value"), std::string::npos) << e.what();
  }
  bad = A;
  bad[1].linear() *= 1.001;
  try {
    solve_axxb(A, bad);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("B[1] is not a rigid transform: its rotation block is off orthonormal by 0.002"),
              std::string::npos)
        << e.what();
  }
  AxxbOptions o;
  o.min_rotation_deg = 10.0;
  o.max_rotation_deg = 5.0;
  EXPECT_THROW(solve_axxb(A, B, o), std::invalid_argument);
  o = AxxbOptions{};
  o.refine.rotation_scale_mm = 0.0;
  EXPECT_THROW(solve_axxb(A, B, o), std::invalid_argument);
}

TEST(SolveAxxb, InconsistentAnglesAreRefused) {
  std::mt19937 rng(7);
  const Eigen::Isometry3d X = test::random_transform(rng, 150.0);
  Poses A, B;
  make_motions(rng, X, 6, 20.0, 150.0, A, B);
  std::rotate(B.begin(), B.begin() + 1, B.end());  // B out of order
  try {
    solve_axxb(A, B);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("rotation angles of the two sides of the motions differ by"), std::string::npos)
        << e.what();
  }
  AxxbOptions o;
  o.max_angle_mismatch_deg = std::numeric_limits<double>::infinity();
  o.max_screw_mismatch_mm = std::numeric_limits<double>::infinity();
  EXPECT_NO_THROW(solve_axxb(A, B, o));
}

TEST(SolveAxxb, RefinementKeepsTheExactSolutionAndLowersTheNoisyCost) {
  std::mt19937 rng(8);
  const Eigen::Isometry3d X = test::random_transform(rng, 150.0);
  Poses A, B;
  make_motions(rng, X, 20, 10.0, 120.0, A, B);
  AxxbOptions o;
  o.method = AxxbMethod::Tsai1989;
  o.refine.enabled = true;
  const AxxbResult exact = solve_axxb(A, B, o);
  EXPECT_TRUE(exact.refined);
  expect_near(exact.transform, X, 1e-9, "refined noise-free");

  std::normal_distribution<double> noise(0.0, 1.0);
  for (auto& b : B) {
    b.linear() = b.linear() * Eigen::AngleAxisd(2e-3, random_axis(rng)).toRotationMatrix();
    b.translation() += 0.2 * Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  }
  o.refine.enabled = false;
  const AxxbResult closed = solve_axxb(A, B, o);
  o.refine.enabled = true;
  const AxxbResult refined = solve_axxb(A, B, o);
  auto cost = [&](const AxxbResult& r) {
    const double s = o.refine.rotation_scale_mm;
    return (s * s) * r.rotation_residuals_rad.squaredNorm() + r.translation_residuals_mm.squaredNorm();
  };
  EXPECT_LT(cost(refined), cost(closed));
  EXPECT_LT(test::rotation_error_rad(refined.transform.linear(), X.linear()), 2e-3);
}

// ---------------------------------------------------------------------------------------------

TEST(HandEye, EveryMethodRecoversBothTransformsInBothSetups) {
  std::mt19937 rng(11);
  const Scene s = marker_in_hand_scene(rng, 12, 70.0);
  const CameraInHand cih = camera_in_hand(rng, s.T_base_eff);

  for (HandEyeMethod m : kHandEyeMethods) {
    for (PairSelection pairs : {PairSelection::All, PairSelection::Consecutive}) {
      HandEyeOptions o;
      o.method = m;
      o.pairs = pairs;
      const std::string what = to_string(m) + (pairs == PairSelection::All ? " all" : " consecutive");
      const HandEyeResult r = calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o);
      expect_near(r.T_eff_sensor, s.T_eff_marker, 1e-9, what + " T_eff_marker");
      expect_near(r.T_base_world, s.T_base_cam, 1e-9, what + " T_base_cam");
      EXPECT_LT(r.translation_residuals_mm.maxCoeff(), 1e-9) << what;
      EXPECT_LT(r.rotation_residuals_rad.maxCoeff(), 1e-9) << what;
      EXPECT_EQ(r.rotation_residuals_rad.size(), 12);

      o.setup = HandEyeSetup::CameraInHand;
      const HandEyeResult c = calibrate_hand_eye(s.T_base_eff, cih.T_cam_marker, o);
      expect_near(c.T_eff_sensor, cih.T_eff_cam, 1e-9, what + " T_eff_camera");
      expect_near(c.T_base_world, cih.T_base_marker, 1e-9, what + " T_base_marker");
      EXPECT_LT(c.translation_residuals_mm.maxCoeff(), 1e-9) << what;
    }
  }
}

TEST(HandEye, PairCountsForAllAndConsecutive) {
  std::mt19937 rng(12);
  Scene s = marker_in_hand_scene(rng, 10);
  // Pose 5 repeats pose 4 (no rotation between them).
  s.T_base_eff[5] = s.T_base_eff[4];
  s.T_cam_marker[5] = s.T_cam_marker[4];
  HandEyeOptions o;
  const HandEyeResult all = calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o);
  EXPECT_EQ(all.pairs.total, 45);
  EXPECT_EQ(all.pairs.skipped_small_rotation, 1);
  EXPECT_EQ(all.pairs.used, 44);
  o.pairs = PairSelection::Consecutive;
  const HandEyeResult cons = calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o);
  EXPECT_EQ(cons.pairs.total, 9);
  EXPECT_EQ(cons.pairs.skipped_small_rotation, 1);
  EXPECT_EQ(cons.pairs.used, 8);
  expect_near(cons.T_eff_sensor, s.T_eff_marker, 1e-9, "consecutive");
}

TEST(HandEye, RefinementFromEveryStartReachesTheSameOptimum) {
  std::mt19937 rng(13);
  Scene s = marker_in_hand_scene(rng, 25);
  std::normal_distribution<double> noise(0.0, 1.0);
  for (auto& T : s.T_cam_marker) {
    T.linear() = T.linear() * Eigen::AngleAxisd(1e-3, random_axis(rng)).toRotationMatrix();
    T.translation() += 0.1 * Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  }
  HandEyeOptions o;
  o.refine.enabled = true;
  o.refine.model = RefineModel::FixedScale;  // this test is about the fixed-scale cost
  o.method = HandEyeMethod::Park1994;
  const HandEyeResult ref = calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o);
  EXPECT_TRUE(ref.refined);
  for (HandEyeMethod m : kHandEyeMethods) {
    o.method = m;
    const HandEyeResult r = calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o);
    expect_near(r.T_eff_sensor, ref.T_eff_sensor, 1e-6, to_string(m) + " refined");
    expect_near(r.T_base_world, ref.T_base_world, 1e-6, to_string(m) + " refined");
  }
  // The optimum is not worse than any closed-form solution on its own cost.
  auto cost = [&](const HandEyeResult& r) {
    const double sc = o.refine.rotation_scale_mm;
    return sc * sc * r.rotation_residuals_rad.squaredNorm() + r.translation_residuals_mm.squaredNorm();
  };
  for (HandEyeMethod m : kHandEyeMethods) {
    o.method = m;
    o.refine.enabled = false;
    EXPECT_LE(cost(ref), cost(calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o)) * (1 + 1e-12)) << to_string(m);
  }
}

TEST(HandEye, RobustLossResistsAnOutlierPose) {
  std::mt19937 rng(14);
  Scene s = marker_in_hand_scene(rng, 20);
  s.T_cam_marker[7].translation() += Eigen::Vector3d(30.0, -20.0, 10.0);  // a 38 mm blunder
  HandEyeOptions o;
  o.refine.enabled = true;
  o.refine.model = RefineModel::FixedScale;  // its loss on mm residuals
  const HandEyeResult plain = calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o);
  o.refine.loss = RobustLoss::Cauchy;
  o.refine.loss_scale_mm = 0.5;
  const HandEyeResult robust = calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o);
  const double err_plain = (plain.T_eff_sensor.translation() - s.T_eff_marker.translation()).norm();
  const double err_robust = (robust.T_eff_sensor.translation() - s.T_eff_marker.translation()).norm();
  EXPECT_GT(err_plain, 0.1);
  EXPECT_LT(err_robust, err_plain / 50.0);
  EXPECT_GT(robust.translation_residuals_mm[7], 30.0);
}

TEST(HandEye, RejectsBadInput) {
  std::mt19937 rng(15);
  const Scene s = marker_in_hand_scene(rng, 6);
  const Poses two_a(s.T_base_eff.begin(), s.T_base_eff.begin() + 2), two_b(s.T_cam_marker.begin(), s.T_cam_marker.begin() + 2);
  try {
    calibrate_hand_eye(two_a, two_b);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("needs at least 3 poses, got 2"), std::string::npos) << e.what();
  }
  try {
    calibrate_hand_eye(s.T_base_eff, two_b);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("T_base_eff has 6 poses but T_cam_marker has 2"), std::string::npos) << e.what();
  }
  Poses bad = s.T_cam_marker;
  bad[3].matrix()(1, 1) = std::numeric_limits<double>::infinity();
  try {
    calibrate_hand_eye(s.T_base_eff, bad);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("T_cam_marker[3] contains a non-finite value"), std::string::npos) << e.what();
  }
  bad = s.T_base_eff;
  bad[4].linear().col(0) *= -1.0;  // a reflection
  try {
    calibrate_hand_eye(bad, s.T_cam_marker);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("T_base_eff[4] is not a rigid transform"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("det -1"), std::string::npos) << e.what();
  }
}

TEST(HandEye, InvertedTrackerPosesOrWrongSetupAreRefused) {
  std::mt19937 rng(16);
  const Scene s = marker_in_hand_scene(rng, 10);
  Poses inverted;
  for (const auto& T : s.T_cam_marker) inverted.push_back(T.inverse());
  for (HandEyeMethod m : {HandEyeMethod::Park1994, HandEyeMethod::Shah2013}) {
    HandEyeOptions o;
    o.method = m;
    try {
      calibrate_hand_eye(s.T_base_eff, inverted, o);
      FAIL() << to_string(m);
    } catch (const std::invalid_argument& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find("but with T_cam_marker inverted (equivalently, setup 'camera-in-hand') they would be"),
                std::string::npos)
          << msg;
    }
    o.setup = HandEyeSetup::CameraInHand;
    try {
      calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o);
      FAIL() << to_string(m);
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("but with T_cam_marker inverted (equivalently, setup 'marker-in-hand')"),
                std::string::npos)
          << e.what();
    }
    o.diagnose_residual_mm = std::numeric_limits<double>::infinity();
    const HandEyeResult accepted = calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o);
    EXPECT_GT(accepted.translation_residuals_mm.maxCoeff(), 50.0);
  }
}

/// Eight poses rotating about one end-effector axis (step_deg apart) and the marker poses of a
/// random T_eff_marker seen from a random T_base_cam: degenerate motion.
std::pair<Poses, Poses> turntable(std::mt19937& rng, const Eigen::Vector3d& axis, double step_deg) {
  const Eigen::Isometry3d T_eff_marker = test::random_transform(rng, 80.0);
  const Eigen::Isometry3d T_base_cam = test::random_transform(rng, 1500.0);
  Poses T_base_eff, T_cam_marker;
  for (int i = 0; i < 8; ++i) {
    T_base_eff.push_back(rotation_about(axis, step_deg * i * kDeg, Eigen::Vector3d(100 + 10 * i, 5 * i, 300)));
    T_cam_marker.push_back(T_base_cam.inverse() * T_base_eff.back() * T_eff_marker);
  }
  return {T_base_eff, T_cam_marker};
}

TEST(HandEye, RotationsAboutOneAxisAreDegenerateForEveryMethod) {
  std::mt19937 rng(17);
  // A turntable: every pose rotates about the end effector's own y axis.
  const auto [T_base_eff, T_cam_marker] = turntable(rng, Eigen::Vector3d::UnitY(), 15.0);
  for (HandEyeMethod m : kHandEyeMethods) {
    HandEyeOptions o;
    o.method = m;
    try {
      calibrate_hand_eye(T_base_eff, T_cam_marker, o);
      FAIL() << to_string(m);
    } catch (const DegenerateGeometryError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find("rank 1 of 3"), std::string::npos) << msg;
      EXPECT_NE(msg.find("(end-effector frame)"), std::string::npos) << msg;
    }
  }
}

TEST(HandEye, NamesRoundTrip) {
  using V = std::vector<std::string>;
  EXPECT_EQ(names(kAxxbMethods), (V{"tsai1989", "park1994", "horaud1995", "andreff1999", "daniilidis1999"}));
  EXPECT_EQ(names(kAxzbMethods), (V{"shah2013", "li2010", "ernst2012"}));
  EXPECT_EQ(names(kHandEyeMethods), (V{"tsai1989", "park1994", "horaud1995", "andreff1999", "daniilidis1999",
                                       "shah2013", "li2010", "ernst2012"}));
  EXPECT_EQ(names(kHandEyeSetups), (V{"marker-in-hand", "camera-in-hand"}));
  EXPECT_EQ(names(kPairSelections), (V{"all", "consecutive"}));
  EXPECT_EQ(names(kRobustLosses), (V{"huber", "cauchy", "none"}));
  for (AxzbMethod m : kAxzbMethods) EXPECT_EQ(axzb_method_from_string(to_string(m)), m);
  for (HandEyeSetup s : kHandEyeSetups) EXPECT_EQ(hand_eye_setup_from_string(to_string(s)), s);
  for (PairSelection p : kPairSelections) EXPECT_EQ(pair_selection_from_string(to_string(p)), p);
  for (RobustLoss l : kRobustLosses) EXPECT_EQ(robust_loss_from_string(to_string(l)), l);
  try {
    hand_eye_setup_from_string("eye-in-hand");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("unknown setup 'eye-in-hand'; choose one of: marker-in-hand, camera-in-hand ("),
              std::string::npos)
        << e.what();
  }
  for (HandEyeMethod m : kHandEyeMethods) EXPECT_EQ(hand_eye_method_from_string(to_string(m)), m);
  for (AxxbMethod m : kAxxbMethods) EXPECT_EQ(axxb_method_from_string(to_string(m)), m);
  EXPECT_EQ(hand_eye_setup_from_string("camera-in-hand"), HandEyeSetup::CameraInHand);
  EXPECT_EQ(pair_selection_from_string("consecutive"), PairSelection::Consecutive);
  EXPECT_EQ(robust_loss_from_string("huber"), RobustLoss::Huber);
  EXPECT_THROW(hand_eye_method_from_string("tsai"), std::invalid_argument);
  EXPECT_THROW(hand_eye_setup_from_string("eye-in-hand"), std::invalid_argument);
  EXPECT_THROW(pair_selection_from_string("random"), std::invalid_argument);
}

// The names of the previous release still compile (and mean the same) for one release.
#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
#endif
TEST(HandEye, DeprecatedNamesStillWork) {
  static_assert(std::is_same_v<RefineLoss, RobustLoss>);
  EXPECT_EQ(refine_loss_from_string("cauchy"), RobustLoss::Cauchy);
  EXPECT_THROW(refine_loss_from_string("l1"), std::invalid_argument);
  // HandEyeOptions holds the AxxbOptions of solve_axxb; its fields read as before.
  static_assert(std::is_base_of_v<AxxbOptions, HandEyeOptions>);
  HandEyeOptions o;
  o.min_rotation_deg = 2.0;
  o.refine.loss = RefineLoss::Huber;
  const AxxbOptions& shared = o;
  EXPECT_EQ(shared.min_rotation_deg, 2.0);
  EXPECT_EQ(shared.refine.loss, RobustLoss::Huber);
}
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif


// --- the maximum-likelihood refinement ---------------------------------------------------------

// The noise of RefineModel::MaximumLikelihood, drawn: robot R exp([φ]×) (eff frame), t + ρ; tracker
// exp([φ]×) R, t + ρ (camera frame, per-axis σ).
void add_pose_noise(std::mt19937& rng, const HandEyeNoise& n, Poses& T_base_eff, Poses& T_cam_marker) {
  std::normal_distribution<double> g(0.0, 1.0);
  auto gv = [&] { return Eigen::Vector3d(g(rng), g(rng), g(rng)); };
  auto rot = [](const Eigen::Vector3d& w) {
    const double a = w.norm();
    return a > 0.0 ? Eigen::AngleAxisd(a, w / a).toRotationMatrix() : Eigen::Matrix3d::Identity();
  };
  for (std::size_t i = 0; i < T_base_eff.size(); ++i) {
    T_base_eff[i].linear() = T_base_eff[i].linear() * rot(n.robot_rotation_rad * gv());
    T_base_eff[i].translation() += n.robot_translation_mm * gv();
    T_cam_marker[i].linear() = rot(n.tracker_rotation_rad * gv()) * T_cam_marker[i].linear();
    T_cam_marker[i].translation() += n.tracker_translation_mm.cwiseProduct(gv());
  }
}

// [φ; ρ] with T = (exp([φ]×) R_ref, t_ref + ρ).
Eigen::Matrix<double, 6, 1> perturbation(const Eigen::Isometry3d& T, const Eigen::Isometry3d& ref) {
  const Eigen::AngleAxisd aa(T.linear() * ref.linear().transpose());
  Eigen::Matrix<double, 6, 1> d;
  d << aa.angle() * aa.axis(), T.translation() - ref.translation();
  return d;
}

TEST(HandEyeMl, ExactDataStayExactInBothSetups) {
  std::mt19937 rng(31);
  const Scene s = marker_in_hand_scene(rng, 15, 60.0);
  const CameraInHand cih = camera_in_hand(rng, s.T_base_eff);
  for (HandEyeMethod m : kHandEyeMethods) {
    HandEyeOptions o;
    o.method = m;
    o.refine.enabled = true;
    const HandEyeResult r = calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o);
    EXPECT_TRUE(r.refined);
    EXPECT_EQ(r.refine_model, RefineModel::MaximumLikelihood);
    expect_near(r.T_eff_sensor, s.T_eff_marker, 1e-9, to_string(m) + " ml T_eff_marker");
    expect_near(r.T_base_world, s.T_base_cam, 1e-9, to_string(m) + " ml T_base_cam");
    EXPECT_TRUE(r.covariance_eff_sensor.allFinite());
    EXPECT_LT(r.sigma_eff_sensor.maxCoeff(), 1e-6) << to_string(m);
    o.setup = HandEyeSetup::CameraInHand;
    const HandEyeResult c = calibrate_hand_eye(s.T_base_eff, cih.T_cam_marker, o);
    expect_near(c.T_eff_sensor, cih.T_eff_cam, 1e-9, to_string(m) + " ml T_eff_camera");
    expect_near(c.T_base_world, cih.T_base_marker, 1e-9, to_string(m) + " ml T_base_marker");
  }
}

// A robot whose translations read 0.15 % long: the ml refine estimates the scale (fitted model
// T_base_eff = (R, s t)) and recovers T_eff_marker; without the scale error it stays exactly 1.
TEST(HandEyeMl, EstimatesARobotTranslationScaleOnlyWhereTheDataShowOne) {
  std::mt19937 rng(34);
  const Scene s = marker_in_hand_scene(rng, 30, 50.0);
  HandEyeNoise noise;
  noise.robot_rotation_rad = 2e-5;
  noise.robot_translation_mm = 0.005;
  noise.tracker_rotation_rad = 3e-4;
  noise.tracker_translation_mm = Eigen::Vector3d::Constant(0.05);
  HandEyeOptions o;
  o.method = HandEyeMethod::Ernst2012;
  o.diagnose_residual_mm = std::numeric_limits<double>::infinity();
  for (double scale : {1.0015, 1.0}) {
    Poses A = s.T_base_eff, B = s.T_cam_marker;
    for (auto& T : A) T.translation() *= scale;
    add_pose_noise(rng, noise, A, B);
    o.refine.enabled = false;
    const HandEyeResult rigid = calibrate_hand_eye(A, B, o);
    o.refine.enabled = true;
    const HandEyeResult r = calibrate_hand_eye(A, B, o);
    const double err = (r.T_eff_sensor.translation() - s.T_eff_marker.translation()).norm();
    if (scale != 1.0) {
      EXPECT_NEAR(r.robot_translation_scale, 1.0 / scale, 4.0 * r.robot_translation_scale_sigma);
      EXPECT_GT(r.robot_translation_scale_sigma, 0.0);
      EXPECT_LT(err, 0.1);
      EXPECT_GT((rigid.T_eff_sensor.translation() - s.T_eff_marker.translation()).norm(), 2.0 * err);
    } else {
      EXPECT_EQ(r.robot_translation_scale, 1.0);
      EXPECT_EQ(r.robot_translation_scale_sigma, 0.0);
    }
    const Eigen::Matrix3d R = r.T_eff_sensor.linear();
    EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_GT(R.determinant(), 0.0);
  }
}

// The reported covariance against the spread of the estimates over noise draws on fixed poses, and
// against the Cramér–Rao bound of the noise model (hand_eye_covariance at the truth): within 20 %.
TEST(HandEyeMl, CovarianceMatchesMonteCarlo) {
  for (HandEyeSetup setup : {HandEyeSetup::MarkerInHand, HandEyeSetup::CameraInHand}) {
    std::mt19937 rng(setup == HandEyeSetup::MarkerInHand ? 32 : 33);
    const Scene s = marker_in_hand_scene(rng, 30, 50.0);
    Poses cams = s.T_cam_marker;
    Eigen::Isometry3d X = s.T_eff_marker, Z = s.T_base_cam;
    if (setup == HandEyeSetup::CameraInHand) {
      Z = test::random_transform(rng, 800.0);
      for (std::size_t i = 0; i < cams.size(); ++i) cams[i] = X.inverse() * s.T_base_eff[i].inverse() * Z;
    }
    HandEyeNoise noise;
    noise.robot_rotation_rad = 3e-4;
    noise.robot_translation_mm = 0.05;
    noise.tracker_rotation_rad = 8e-4;
    noise.tracker_translation_mm = Eigen::Vector3d(0.05, 0.08, 0.4);
    const Eigen::Matrix<double, 12, 12> bound = hand_eye_covariance(s.T_base_eff, cams, X, Z, noise, setup);
    HandEyeOptions o;
    o.setup = setup;
    o.refine.enabled = true;
    const int draws = 200;
    Eigen::Matrix<double, 6, 6> scatter = Eigen::Matrix<double, 6, 6>::Zero(), reported = scatter;
    Eigen::Vector3d tracker_sigma = Eigen::Vector3d::Zero();
    for (int k = 0; k < draws; ++k) {
      Poses A = s.T_base_eff, B = cams;
      add_pose_noise(rng, noise, A, B);
      const HandEyeResult r = calibrate_hand_eye(A, B, o);
      const Eigen::Matrix<double, 6, 1> d = perturbation(r.T_eff_sensor, X);
      scatter += d * d.transpose() / draws;
      reported += r.covariance_eff_sensor / draws;
      tracker_sigma += r.noise.tracker_translation_mm / draws;
    }
    for (int a = 0; a < 6; ++a) {
      const double empirical = std::sqrt(scatter(a, a));
      EXPECT_NEAR(std::sqrt(reported(a, a)) / empirical, 1.0, 0.2) << to_string(setup) << " axis " << a;
      EXPECT_NEAR(std::sqrt(bound(a, a)) / empirical, 1.0, 0.2) << to_string(setup) << " axis " << a;
    }
    // The anisotropic tracker noise is recovered (the depth axis dominates the translation residuals).
    EXPECT_NEAR(tracker_sigma[2] / noise.tracker_translation_mm[2], 1.0, 0.1) << to_string(setup);
  }
}

TEST(HandEyeMl, BeatsTheClosedFormUnderAnisotropicTrackerNoise) {
  std::vector<double> ml, park, shah;
  for (int seed = 0; seed < 30; ++seed) {
    std::mt19937 rng(400 + seed);
    Scene s = marker_in_hand_scene(rng, 25, 55.0);
    HandEyeNoise noise;
    noise.tracker_rotation_rad = 5e-4;
    noise.tracker_translation_mm = Eigen::Vector3d(0.05, 0.05, 0.5);
    add_pose_noise(rng, noise, s.T_base_eff, s.T_cam_marker);
    HandEyeOptions o;
    const auto err = [&](const HandEyeResult& r) { return (r.T_eff_sensor.translation() - s.T_eff_marker.translation()).norm(); };
    park.push_back(err(calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o)));
    o.method = HandEyeMethod::Shah2013;
    shah.push_back(err(calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o)));
    o.method = HandEyeMethod::Park1994;
    o.refine.enabled = true;
    ml.push_back(err(calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o)));
  }
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  EXPECT_LT(median(ml), 0.8 * std::min(median(park), median(shah)));
}

// The noise model is as rich as the data say (least BIC): isotropic tracker noise gets one
// translation σ for the three camera axes, a depth axis 10x noisier its own. Per-axis σ fitted to
// isotropic noise followed the realised residuals (three different σ, an over-confident covariance).
TEST(HandEyeMl, NoiseModelIsAsRichAsTheDataSay) {
  for (bool anisotropic : {false, true}) {
    std::mt19937 rng(anisotropic ? 37 : 38);
    Scene s = marker_in_hand_scene(rng, 30, 55.0);
    HandEyeNoise noise;
    noise.robot_rotation_rad = 5e-5;
    noise.robot_translation_mm = 0.02;
    noise.tracker_rotation_rad = 1e-3;
    noise.tracker_translation_mm = anisotropic ? Eigen::Vector3d(0.05, 0.05, 0.5) : Eigen::Vector3d::Constant(0.2);
    add_pose_noise(rng, noise, s.T_base_eff, s.T_cam_marker);
    HandEyeOptions o;
    o.refine.enabled = true;
    const Eigen::Vector3d t = calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o).noise.tracker_translation_mm;
    if (anisotropic) {
      EXPECT_GT(t[2], 5.0 * t.head<2>().maxCoeff());
      EXPECT_NEAR(t[2] / 0.5, 1.0, 0.25);
    } else {
      EXPECT_EQ(t[0], t[1]);
      EXPECT_EQ(t[1], t[2]);
    }
  }
}

TEST(HandEyeMl, OutlierPosesAreDownWeightedAndNamed) {
  std::mt19937 rng(34);
  Scene s = marker_in_hand_scene(rng, 20);
  HandEyeNoise noise;
  noise.tracker_rotation_rad = 3e-4;
  noise.tracker_translation_mm = Eigen::Vector3d::Constant(0.05);
  add_pose_noise(rng, noise, s.T_base_eff, s.T_cam_marker);
  s.T_cam_marker[7].translation() += Eigen::Vector3d(30.0, -20.0, 10.0);
  HandEyeOptions o;
  o.refine.enabled = true;
  const HandEyeResult r = calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o);
  EXPECT_LT((r.T_eff_sensor.translation() - s.T_eff_marker.translation()).norm(), 0.2);
  ASSERT_FALSE(r.outlier_poses.empty());
  EXPECT_EQ(r.outlier_poses.front(), 7);
  EXPECT_LT(r.noise.tracker_translation_mm.maxCoeff(), 0.1);  // the blunder is kept out of the noise estimate
}

TEST(HandEyeMl, RefusesWhatItCannotDo) {
  std::mt19937 rng(35);
  const Scene s = marker_in_hand_scene(rng, 6);
  // solve_axxb has motions, not poses.
  Poses A, B;
  make_motions(rng, s.T_eff_marker, 5, 10.0, 90.0, A, B);
  AxxbOptions xo;
  xo.refine.enabled = true;
  EXPECT_NO_THROW(solve_axxb(A, B, xo));  // fixed-scale is solve_axxb's default
  xo.refine.model = RefineModel::MaximumLikelihood;
  EXPECT_THROW(solve_axxb(A, B, xo), std::invalid_argument);
  HandEyeNoise bad;
  bad.tracker_rotation_rad = -1.0;
  EXPECT_THROW(hand_eye_covariance(s.T_base_eff, s.T_cam_marker, s.T_eff_marker, s.T_base_cam, bad), std::invalid_argument);
  const Poses two(s.T_cam_marker.begin(), s.T_cam_marker.begin() + 2);
  EXPECT_THROW(hand_eye_covariance(s.T_base_eff, two, s.T_eff_marker, s.T_base_cam, HandEyeNoise{}), std::invalid_argument);
  HandEyeOptions o;
  o.refine.enabled = true;
  o.refine.noise_rounds = 0;
  EXPECT_THROW(calibrate_hand_eye(s.T_base_eff, s.T_cam_marker, o), std::invalid_argument);
  EXPECT_EQ(refine_model_from_string("fixed-scale"), RefineModel::FixedScale);
  EXPECT_THROW(refine_model_from_string("ceres"), std::invalid_argument);
}

TEST(HandEyeMl, DegenerateMotionIsRefusedBeforeRefining) {
  std::mt19937 rng(36);
  const auto [T_base_eff, T_cam_marker] = turntable(rng, Eigen::Vector3d::UnitZ(), 12.0);
  for (HandEyeMethod m : {HandEyeMethod::Park1994, HandEyeMethod::Shah2013}) {
    HandEyeOptions o;
    o.method = m;
    o.refine.enabled = true;
    try {
      calibrate_hand_eye(T_base_eff, T_cam_marker, o);
      FAIL() << to_string(m);
    } catch (const DegenerateGeometryError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find("parallel to [0, 0, 1]"), std::string::npos) << msg;
    }
  }
}

}  // namespace
}  // namespace gbec
