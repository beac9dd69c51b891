// calibrate_hand_eye with pairs = all (all N(N−1)/2 pose pairs summed in O(N)) against the direct
// per-pair computation: solve_axxb on the explicitly formed motions A_j⁻¹ A_i, B'_j B'_i⁻¹ (i < j),
// which accumulates every method's normal equations motion by motion. Transform, pair counts,
// mismatch statistics and rotation system must agree to 1e-9 relative, on noisy data with pairs
// outside the angle limits, rotations near 180 deg (quaternion hemispheres that disagree between the
// two sides), rotation blocks off orthonormal within the rigidity tolerance, and sizes that exercise
// the blocked sums and the sampled mismatch medians (> 2^20 pairs).
#include <gbec/errors.hpp>
#include <gbec/handeye.hpp>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "test_support.hpp"

namespace gbec {
namespace {

using Poses = std::vector<Eigen::Isometry3d>;
using test::kDeg;

Eigen::Vector3d random_axis(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
}

struct Data {
  Poses T_base_eff, T_cam_marker;
};

// Marker in hand, tilts up to max_tilt_deg about random axes (180: rotations all over SO(3)), tracker
// noise of sigma_rad / sigma_mm, and optionally rotation blocks scaled off orthonormal by `skew`.
Data scene(std::mt19937& rng, int n, double max_tilt_deg, double sigma_rad, double sigma_mm, double skew = 0.0) {
  const Eigen::Isometry3d X = test::random_transform(rng, 80.0), Z = test::random_transform(rng, 1500.0);
  std::uniform_real_distribution<double> tilt(0.0, max_tilt_deg * kDeg), u(-300.0, 300.0), e(-1.0, 1.0);
  std::normal_distribution<double> g(0.0, 1.0);
  const Eigen::Matrix3d nominal = test::random_rotation(rng);
  Data d;
  for (int i = 0; i < n; ++i) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(tilt(rng), random_axis(rng)).toRotationMatrix() * nominal;
    T.translation() = Eigen::Vector3d(500.0 + u(rng), u(rng), 400.0 + u(rng));
    Eigen::Isometry3d C = Z.inverse() * T * X;
    if (sigma_rad > 0.0) C.linear() = Eigen::AngleAxisd(sigma_rad * g(rng), random_axis(rng)).toRotationMatrix() * C.linear();
    C.translation() += sigma_mm * Eigen::Vector3d(g(rng), g(rng), g(rng));
    if (skew > 0.0) {
      Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
      for (int k = 0; k < 3; ++k) S(k, k) += skew * e(rng);
      T.linear() = T.linear() * S;
      C.linear() = S * C.linear();
    }
    d.T_base_eff.push_back(T);
    d.T_cam_marker.push_back(C);
  }
  return d;
}

double relative(double got, double want) { return std::abs(got - want) / std::max(1.0, std::abs(want)); }

// The pairs calibrate_hand_eye forms, as explicit motions for solve_axxb.
void explicit_pairs(const Data& d, HandEyeSetup setup, Poses& A, Poses& B) {
  A.clear();
  B.clear();
  const std::size_t n = d.T_base_eff.size();
  Poses Bp(n);
  for (std::size_t i = 0; i < n; ++i) {
    Bp[i] = setup == HandEyeSetup::MarkerInHand ? d.T_cam_marker[i].inverse(Eigen::Isometry) : d.T_cam_marker[i];
  }
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = i + 1; j < n; ++j) {
      A.push_back(d.T_base_eff[j].inverse(Eigen::Isometry) * d.T_base_eff[i]);
      B.push_back(Bp[j] * Bp[i].inverse(Eigen::Isometry));
    }
}

const std::vector<HandEyeMethod> kAxxb = {HandEyeMethod::Tsai1989, HandEyeMethod::Park1994, HandEyeMethod::Horaud1995,
                                          HandEyeMethod::Andreff1999, HandEyeMethod::Daniilidis1999};

// stats_tol: for the mismatch statistics and the rotation system, which come from quaternions.
void expect_same(const Data& d, HandEyeOptions o, const std::string& what,
                 const std::vector<HandEyeMethod>& methods = kAxxb, double stats_tol = 1e-9) {
  Poses A, B;
  explicit_pairs(d, o.setup, A, B);
  for (HandEyeMethod m : methods) {
    o.method = m;
    o.pairs = PairSelection::All;
    o.diagnose_residual_mm = std::numeric_limits<double>::infinity();
    const std::string label = what + " " + to_string(m);
    const HandEyeResult fast = calibrate_hand_eye(d.T_base_eff, d.T_cam_marker, o);
    AxxbOptions ao;
    ao.method = axxb_method_from_string(to_string(m));
    ao.min_rotation_deg = o.min_rotation_deg;
    ao.max_rotation_deg = o.max_rotation_deg;
    ao.min_axis_spread_deg = o.min_axis_spread_deg;
    ao.rigidity_tolerance = 10.0 * o.rigidity_tolerance;  // a product of two poses is off by up to twice as much
    ao.max_angle_mismatch_deg = o.max_angle_mismatch_deg;
    ao.max_screw_mismatch_mm = o.max_screw_mismatch_mm;
    const AxxbResult ref = solve_axxb(A, B, ao);

    const Eigen::Isometry3d& X = fast.T_eff_sensor;
    const double scale = std::max(1.0, ref.transform.translation().norm());
    EXPECT_LT((X.linear() - ref.transform.linear()).cwiseAbs().maxCoeff(), 1e-9) << label;
    EXPECT_LT((X.translation() - ref.transform.translation()).norm() / scale, 1e-9) << label;
    EXPECT_LT((X.linear().transpose() * X.linear() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12) << label;
    EXPECT_NEAR(X.linear().determinant(), 1.0, 1e-12) << label;

    EXPECT_EQ(fast.pairs.total, ref.pairs.total) << label;
    EXPECT_EQ(fast.pairs.used, ref.pairs.used) << label;
    EXPECT_EQ(fast.pairs.skipped_small_rotation, ref.pairs.skipped_small_rotation) << label;
    EXPECT_EQ(fast.pairs.skipped_near_180, ref.pairs.skipped_near_180) << label;
    EXPECT_LT(relative(fast.pairs.angle_mismatch_median_deg, ref.pairs.angle_mismatch_median_deg), stats_tol) << label;
    EXPECT_LT(relative(fast.pairs.angle_mismatch_max_deg, ref.pairs.angle_mismatch_max_deg), stats_tol) << label;
    EXPECT_LT(relative(fast.pairs.screw_mismatch_median_mm, ref.pairs.screw_mismatch_median_mm), stats_tol) << label;
    EXPECT_LT(relative(fast.pairs.screw_mismatch_max_mm, ref.pairs.screw_mismatch_max_mm), stats_tol) << label;
    const RotationSystem &f = fast.rotation_system, &r = ref.rotation_system;
    EXPECT_EQ(f.rank, r.rank) << label;
    for (int k = 0; k < 3; ++k) {
      EXPECT_LT(std::abs(f.singular_values[k] - r.singular_values[k]) / r.singular_values[0], stats_tol) << label;
    }
    EXPECT_LT(relative(f.axis_spread_deg, r.axis_spread_deg), stats_tol) << label;
  }
}

TEST(AllPairs, MatchDirectPerPairSumsOnNoisyData) {
  std::mt19937 rng(101);
  HandEyeOptions o;
  expect_same(scene(rng, 7, 60.0, 1e-3, 0.2), o, "7 poses");
  expect_same(scene(rng, 90, 60.0, 1e-3, 0.2), o, "90 poses");
  o.setup = HandEyeSetup::CameraInHand;
  expect_same(scene(rng, 40, 60.0, 1e-3, 0.2), o, "camera in hand");
}

TEST(AllPairs, ThePortableLoopMatchesToo) {
  // On CPUs with AVX2 and FMA the pair loop runs as AVX2 code; GBEC_DISABLE_AVX2 selects the
  // portable one that other CPUs run.
#ifdef _WIN32
  _putenv_s("GBEC_DISABLE_AVX2", "1");
#else
  setenv("GBEC_DISABLE_AVX2", "1", 1);
#endif
  std::mt19937 rng(106);
  HandEyeOptions o;
  o.min_rotation_deg = 10.0;
  expect_same(scene(rng, 70, 60.0, 1e-3, 0.2), o, "portable loop, limits");
  o.min_rotation_deg = 1.0;
  o.max_rotation_deg = 179.9;
  o.max_angle_mismatch_deg = 180.0;
  expect_same(scene(rng, 70, 180.0, 2e-3, 0.5), o, "portable loop, all of SO(3)");
#ifdef _WIN32
  _putenv_s("GBEC_DISABLE_AVX2", "");
#else
  unsetenv("GBEC_DISABLE_AVX2");
#endif
}

TEST(AllPairs, MatchWithPairsOutsideTheAngleLimits) {
  std::mt19937 rng(102);
  HandEyeOptions o;
  o.min_rotation_deg = 17.25;  // OpenCV's Tsai filter: many pairs on both sides
  o.max_rotation_deg = 116.4;
  expect_same(scene(rng, 80, 60.0, 1e-3, 0.2), o, "limits 17-116 deg");
  // Rotations all over SO(3): pairs near 180 deg, whose quaternion hemispheres the noise can flip.
  o.min_rotation_deg = 1.0;
  o.max_rotation_deg = 179.9;
  o.max_angle_mismatch_deg = 180.0;
  expect_same(scene(rng, 120, 180.0, 2e-3, 0.5), o, "all of SO(3)");
  // No limits at all; repeated poses (pairs of zero rotation).
  Data d = scene(rng, 30, 60.0, 0.0, 0.0);
  d.T_base_eff[7] = d.T_base_eff[3];
  d.T_cam_marker[7] = d.T_cam_marker[3];
  o.min_rotation_deg = 0.0;
  o.max_rotation_deg = 180.0;
  expect_same(d, o, "no limits, a repeated pose");
}

TEST(AllPairs, MatchWithRotationsOffOrthonormalWithinTheTolerance) {
  // Rotation blocks off orthonormal by up to 4e-7: Andreff's normal equations come from the matrices
  // alone (no RᵀR = I in the sums) and must still agree to 1e-9. The reference's quaternions come
  // from the product matrices, pairs=all's from the products of the poses' quaternions (as
  // PairStream's), so the quaternion-based numbers agree only to the size of the skew.
  std::mt19937 rng(103);
  HandEyeOptions o;
  expect_same(scene(rng, 50, 60.0, 1e-3, 0.2, 2e-7), o, "off orthonormal by 4e-7", {HandEyeMethod::Andreff1999}, 1e-5);
}

TEST(AllPairs, MatchAtSizesWithBlockedSumsAndSampledMedians) {
  std::mt19937 rng(104);
  HandEyeOptions o;
  expect_same(scene(rng, 300, 60.0, 1e-3, 0.2), o, "300 poses");
  // 1500 poses: 1124250 pairs > 2^20, so the mismatch statistics come from every second used pair;
  // min_rotation_deg leaves some pairs out, so the sample's pairs depend on which are used.
  const Data d = scene(rng, 1500, 40.0, 1e-3, 0.2);
  o.min_rotation_deg = 5.0;
  o.method = HandEyeMethod::Park1994;
  const HandEyeResult fast = calibrate_hand_eye(d.T_base_eff, d.T_cam_marker, o);
  EXPECT_GT(fast.pairs.skipped_small_rotation, 100);
  // The sample PairStream takes: the used pairs in the order i, then j > i, every stride-th.
  const std::size_t n = d.T_base_eff.size(), total = n * (n - 1) / 2, stride = (total + (1u << 20) - 1) >> 20;
  ASSERT_EQ(stride, 2u);
  std::vector<double> mismatch, screw;
  std::size_t used = 0;
  auto parts = [](const Eigen::Matrix3d& R, Eigen::Quaterniond& q, double& angle) {
    q = Eigen::Quaterniond(R).normalized();
    if (q.w() < 0.0) q.coeffs() = -q.coeffs();
    angle = 2.0 * std::atan2(q.vec().norm(), q.w());
  };
  const double lo = o.min_rotation_deg * kDeg, hi = o.max_rotation_deg * kDeg;
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = i + 1; j < n; ++j) {
      const Eigen::Isometry3d A = d.T_base_eff[j].inverse(Eigen::Isometry) * d.T_base_eff[i];
      const Eigen::Isometry3d B = d.T_cam_marker[j].inverse(Eigen::Isometry) * d.T_cam_marker[i];
      Eigen::Quaterniond qa, qb;
      double ta, tb;
      parts(A.linear(), qa, ta);
      parts(B.linear(), qb, tb);
      if (ta < lo || tb < lo || ta > hi || tb > hi) continue;
      if (used++ % stride != 0) continue;
      mismatch.push_back(std::abs(ta - tb));
      screw.push_back(std::abs(qa.vec().dot(A.translation()) - qb.vec().dot(B.translation())));
    }
  EXPECT_EQ(static_cast<std::size_t>(fast.pairs.used), used);
  auto median = [](std::vector<double> v) {
    const std::size_t mid = v.size() / 2;
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
    double m = v[mid];
    if (v.size() % 2 == 0) m = 0.5 * (m + *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid)));
    return m;
  };
  EXPECT_LT(relative(fast.pairs.angle_mismatch_median_deg, median(mismatch) / kDeg), 1e-9);
  EXPECT_LT(relative(fast.pairs.angle_mismatch_max_deg, *std::max_element(mismatch.begin(), mismatch.end()) / kDeg), 1e-9);
  EXPECT_LT(relative(fast.pairs.screw_mismatch_median_mm, median(screw)), 1e-9);
  EXPECT_LT(relative(fast.pairs.screw_mismatch_max_mm, *std::max_element(screw.begin(), screw.end())), 1e-9);
}

TEST(AllPairs, ParallelAxesStillRefusedNamingTheFreeDirection) {
  // Every robot rotation about one axis (a turntable): all pair axes parallel.
  std::mt19937 rng(105);
  const Eigen::Isometry3d X = test::random_transform(rng, 80.0), Z = test::random_transform(rng, 1500.0);
  const Eigen::Vector3d axis(0.0, 0.0, 1.0);
  Data d;
  for (int i = 0; i < 400; ++i) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(0.01 * i, axis).toRotationMatrix();
    T.translation() = Eigen::Vector3d(500.0, 3.0 * i, 400.0);
    d.T_base_eff.push_back(T);
    d.T_cam_marker.push_back(Z.inverse() * T * X);
  }
  HandEyeOptions o;
  for (HandEyeMethod m : {HandEyeMethod::Tsai1989, HandEyeMethod::Park1994, HandEyeMethod::Horaud1995,
                          HandEyeMethod::Andreff1999, HandEyeMethod::Daniilidis1999}) {
    o.method = m;
    try {
      calibrate_hand_eye(d.T_base_eff, d.T_cam_marker, o);
      ADD_FAILURE() << to_string(m) << " accepted parallel axes";
    } catch (const DegenerateGeometryError& e) {
      EXPECT_NE(std::string(e.what()).find("parallel to [0, 0, 1]"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace gbec
