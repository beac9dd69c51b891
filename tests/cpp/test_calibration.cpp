#include <gbec/calibration.hpp>
#include <gbec/errors.hpp>
#include <gtest/gtest.h>

#include "test_support.hpp"

namespace {

using gbec::CalibrationMethod;
using gbec::CalibrationOptions;

gbec::Digitization digitize(const gbec::ToolModel& tool, const Eigen::Isometry3d& T_eff_marker, int n,
                            double sigma, std::mt19937& rng, double landmark_sigma = 0.0) {
  const Eigen::Isometry3d T_marker_eff = T_eff_marker.inverse();
  gbec::Digitization d;
  for (const auto& g : tool.grooves()) d.grooves[g.name] = gbec::test::trace_groove(g, T_marker_eff, n, sigma, rng);
  std::normal_distribution<double> noise(0.0, landmark_sigma > 0 ? landmark_sigma : 1.0);
  for (const auto& l : tool.landmarks()) {
    Eigen::Vector3d e = Eigen::Vector3d::Zero();
    if (landmark_sigma > 0) e = Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    d.landmarks[l.name] = T_marker_eff * l.position_mm + e;
  }
  return d;
}

double max_abs_diff(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.matrix() - b.matrix()).cwiseAbs().maxCoeff();
}

}  // namespace

TEST(Calibration, EveryMethodRecoversAKnownTransformWithoutNoise) {
  const auto tool = gbec::test::tms_holder();
  std::mt19937 rng(11);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Isometry3d T = gbec::test::random_transform(rng, 200.0);
    const auto d = digitize(tool, T, 52, 0.0, rng);
    for (auto method : {CalibrationMethod::Grooves, CalibrationMethod::Landmarks, CalibrationMethod::Combined}) {
      CalibrationOptions opt;
      opt.method = method;
      const auto r = gbec::calibrate(tool, d, opt);
      EXPECT_LT(max_abs_diff(r.T_eff_marker, T), 1e-9) << gbec::to_string(method);
      EXPECT_LT(r.fre_mm, 1e-9);
      EXPECT_NEAR(r.T_eff_marker.linear().determinant(), 1.0, 1e-12);
    }
  }
}

TEST(Calibration, GroovesMethodReportsWhatThePaperReports) {
  const auto tool = gbec::test::tms_holder();
  std::mt19937 rng(12);
  const Eigen::Isometry3d T = gbec::test::random_transform(rng, 200.0);
  auto d = digitize(tool, T, 52, 0.25, rng);
  d.landmarks.clear();
  const auto r = gbec::calibrate(tool, d);
  EXPECT_EQ(r.num_pairs, 80);
  ASSERT_EQ(r.grooves.size(), 8u);
  EXPECT_TRUE(r.landmarks.empty());
  ASSERT_TRUE(r.fle_before_mm && r.fle_after_mm);
  // Raw points scatter ≈ σ√2 = 0.354 mm about the CAD line; the fitted line far less (§IV-A).
  EXPECT_NEAR(*r.fle_before_mm, 0.25 * std::sqrt(2.0), 0.05);
  EXPECT_LT(*r.fle_after_mm, 0.5 * *r.fle_before_mm);
  for (const auto& g : r.grooves) {
    EXPECT_EQ(g.num_points, 52);
    EXPECT_FALSE(g.reversed);
    EXPECT_NEAR(g.line.rms_mm, 0.25 * std::sqrt(2.0), 0.1) << g.name;
    EXPECT_GT(g.residual_mm, 0.0);
    EXPECT_LT(g.residual_mm, 1.0);
  }
  EXPECT_LT(gbec::test::rotation_error_rad(r.T_eff_marker.linear(), T.linear()) / gbec::test::kDeg, 0.5);
  EXPECT_LT((r.T_eff_marker.translation() - T.translation()).norm(), 1.0);
}

TEST(Calibration, BestFitOrientationUndoesAReversedTrace) {
  const auto tool = gbec::test::tms_holder();
  std::mt19937 rng(13);
  const Eigen::Isometry3d T = gbec::test::random_transform(rng, 200.0);
  auto d = digitize(tool, T, 30, 0.0, rng);
  d.landmarks.clear();
  d.grooves["G3"] = d.grooves["G3"].rowwise().reverse().eval();  // traced end → start
  const auto in_order = gbec::calibrate(tool, d);
  EXPECT_GT(in_order.fre_mm, 1.0);  // the default trusts the order and pairs G3 backwards
  CalibrationOptions opt;
  opt.orientation = gbec::GrooveOrientation::BestFit;
  const auto best = gbec::calibrate(tool, d, opt);
  EXPECT_LT(max_abs_diff(best.T_eff_marker, T), 1e-9);
  for (const auto& g : best.grooves) EXPECT_EQ(g.reversed, g.name == "G3") << g.name;
}

TEST(Calibration, RejectsMissingDataAndUnknownNames) {
  const auto tool = gbec::test::tms_holder();
  std::mt19937 rng(14);
  const auto full = digitize(tool, Eigen::Isometry3d::Identity(), 10, 0.0, rng);
  auto expect_invalid = [&](const gbec::Digitization& d, CalibrationOptions opt, const std::string& fragment) {
    try {
      gbec::calibrate(tool, d, opt);
      FAIL() << "accepted (expected: " << fragment << ")";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
  };
  gbec::Digitization unknown = full;
  unknown.grooves["G42"] = full.grooves.at("G1");
  expect_invalid(unknown, {}, "no groove 'G42'; its grooves are: G1, G2");
  gbec::Digitization unknown_lm = full;
  unknown_lm.landmarks["tip"] = Eigen::Vector3d::Zero();
  expect_invalid(unknown_lm, {}, "no landmark 'tip'");
  gbec::Digitization no_grooves = full;
  no_grooves.grooves.clear();
  expect_invalid(no_grooves, {}, "no groove was digitized");
  CalibrationOptions lm;
  lm.method = CalibrationMethod::Landmarks;
  gbec::Digitization two = full;
  two.landmarks = {{"L1", full.landmarks.at("L1")}, {"L2", full.landmarks.at("L2")}};
  expect_invalid(two, lm, "at least 3 digitized landmarks");
  CalibrationOptions few;
  few.samples_per_groove = 1;
  expect_invalid(full, few, "samples_per_groove");
  gbec::Digitization one_point = full;
  one_point.grooves["G2"] = full.grooves.at("G2").leftCols(1);
  expect_invalid(one_point, {}, "groove 'G2'");
  gbec::Digitization nan = full;
  nan.grooves["G2"](1, 3) = std::numeric_limits<double>::quiet_NaN();
  expect_invalid(nan, {}, "non-finite");
  EXPECT_THROW(gbec::calibration_method_from_string("ransac"), std::invalid_argument);
}

TEST(Calibration, NameTablesRoundTrip) {
  std::vector<std::string> methods, orientations;
  for (auto m : gbec::kCalibrationMethods) {
    methods.push_back(gbec::to_string(m));
    EXPECT_EQ(gbec::calibration_method_from_string(methods.back()), m);
  }
  for (auto o : gbec::kGrooveOrientations) {
    orientations.push_back(gbec::to_string(o));
    EXPECT_EQ(gbec::groove_orientation_from_string(orientations.back()), o);
  }
  EXPECT_EQ(methods, (std::vector<std::string>{"grooves", "landmarks", "combined", "refine"}));
  EXPECT_EQ(orientations, (std::vector<std::string>{"digitization-order", "best-fit"}));
  try {
    gbec::groove_orientation_from_string("random");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "unknown groove orientation 'random'; choose one of: digitization-order, best-fit");
  }
}

TEST(Calibration, OneGrooveAloneIsDegenerate) {
  const auto tool = gbec::test::tms_holder();
  std::mt19937 rng(15);
  auto d = digitize(tool, Eigen::Isometry3d::Identity(), 10, 0.0, rng);
  d.landmarks.clear();
  d.grooves = {{"G1", d.grooves.at("G1")}};
  EXPECT_THROW(gbec::calibrate(tool, d), gbec::DegenerateGeometryError);
  d.grooves["G1"] = Eigen::Vector3d(1, 2, 3).replicate(1, 5);
  EXPECT_THROW(gbec::calibrate(tool, d), gbec::DegenerateGeometryError);
}

namespace {

// A random attachment: 3–8 grooves 20–80 mm long and 4–6 landmarks, within ±60 mm.
gbec::ToolModel random_tool(std::mt19937& rng) {
  std::uniform_real_distribution<double> coord(-60.0, 60.0), length(20.0, 80.0);
  std::uniform_int_distribution<int> grooves(3, 8), landmarks(4, 6);
  std::vector<gbec::Groove> g;
  const int ng = grooves(rng);
  for (int i = 0; i < ng; ++i) {
    const Eigen::Vector3d start(coord(rng), coord(rng), coord(rng));
    const Eigen::Vector3d dir = gbec::test::random_rotation(rng).col(0);
    g.push_back({"G" + std::to_string(i + 1), start, start + length(rng) * dir});
  }
  std::vector<gbec::Landmark> l;
  const int nl = landmarks(rng);
  for (int i = 0; i < nl; ++i) l.push_back({"L" + std::to_string(i + 1), Eigen::Vector3d(coord(rng), coord(rng), coord(rng))});
  return gbec::ToolModel(std::move(l), std::move(g), "random");
}

void expect_bit_identical(const gbec::CalibrationResult& full, const gbec::CalibrationResult& lean,
                          const std::string& what) {
  EXPECT_EQ(full.report, gbec::ReportDetail::Full) << what;
  EXPECT_EQ(lean.report, gbec::ReportDetail::Transform) << what;
  // Exact equality on purpose: the transform-only path must not change a bit of the result.
  EXPECT_TRUE((full.T_eff_marker.matrix().array() == lean.T_eff_marker.matrix().array()).all()) << what;
  EXPECT_EQ(full.fre_mm, lean.fre_mm) << what;
  EXPECT_EQ(full.num_pairs, lean.num_pairs) << what;
  EXPECT_EQ(full.method, lean.method) << what;
  EXPECT_NEAR(lean.T_eff_marker.linear().determinant(), 1.0, 1e-12) << what;
  EXPECT_LT((lean.T_eff_marker.linear().transpose() * lean.T_eff_marker.linear() - Eigen::Matrix3d::Identity())
                .cwiseAbs()
                .maxCoeff(),
            1e-12)
      << what;
}

}  // namespace

TEST(Calibration, TransformReportEqualsFullBitForBit) {
  std::mt19937 rng(31);
  std::uniform_int_distribution<int> points(3, 80), samples(2, 25);
  for (int trial = 0; trial < 40; ++trial) {
    const auto tool = random_tool(rng);
    const Eigen::Isometry3d T = gbec::test::random_transform(rng, 200.0);
    auto d = digitize(tool, T, points(rng), trial % 4 == 0 ? 0.0 : 0.3, rng, 0.2);
    if (trial % 3 == 1) d.grooves["G2"] = d.grooves["G2"].rowwise().reverse().eval();  // traced end → start
    for (auto method : {CalibrationMethod::Grooves, CalibrationMethod::Landmarks, CalibrationMethod::Combined}) {
      for (auto orientation : gbec::kGrooveOrientations) {
        for (bool robust : {false, true}) {
          CalibrationOptions opt;
          opt.method = method;
          opt.orientation = orientation;
          opt.robust = robust;
          opt.samples_per_groove = samples(rng);
          const auto full = gbec::calibrate(tool, d, opt);
          opt.report = gbec::ReportDetail::Transform;
          const auto lean = gbec::calibrate(tool, d, opt);
          const std::string what = "trial " + std::to_string(trial) + " " + gbec::to_string(method) + " " +
                                   gbec::to_string(orientation) + (robust ? " robust" : "");
          expect_bit_identical(full, lean, what);
          // Nothing else is computed.
          EXPECT_TRUE(lean.grooves.empty() && lean.landmarks.empty()) << what;
          EXPECT_FALSE(lean.fle_before_mm || lean.fle_after_mm || lean.covariance || lean.refinement) << what;
          EXPECT_EQ(lean.sigma_mm, 0.0) << what;
        }
      }
    }
  }
}

TEST(Calibration, TransformReportOnTheTmsHolderMatchesFullAndRefusesDiagnostics) {
  const auto tool = gbec::test::tms_holder();
  std::mt19937 rng(32);
  const Eigen::Isometry3d T = gbec::test::random_transform(rng, 200.0);
  const auto d = digitize(tool, T, 52, 0.25, rng, 0.2);
  CalibrationOptions opt;
  opt.method = CalibrationMethod::Landmarks;
  const auto full = gbec::calibrate(tool, d, opt);
  opt.report = gbec::ReportDetail::Transform;
  const auto lean = gbec::calibrate(tool, d, opt);
  expect_bit_identical(full, lean, "landmarks");
  ASSERT_TRUE(full.covariance.has_value());
  EXPECT_NO_THROW(full.std_rotation_deg());
  EXPECT_THROW(lean.std_rotation_deg(), gbec::GbecError);
  EXPECT_THROW(lean.std_translation_mm(), gbec::GbecError);
  EXPECT_THROW(lean.predicted_tre_mm(Eigen::Vector3d::Zero()), gbec::GbecError);
  EXPECT_THROW(lean.fitzpatrick1998_tre_mm(Eigen::Vector3d::Zero()), gbec::GbecError);
}

TEST(Calibration, TransformReportRefusesRefineAndInvalidValues) {
  const auto tool = gbec::test::tms_holder();
  std::mt19937 rng(33);
  const auto d = digitize(tool, gbec::test::random_transform(rng, 200.0), 20, 0.1, rng);
  CalibrationOptions opt;
  opt.method = CalibrationMethod::Refine;
  opt.report = gbec::ReportDetail::Transform;
  EXPECT_THROW(gbec::calibrate(tool, d, opt), std::invalid_argument);
  opt.method = CalibrationMethod::Grooves;
  opt.report = static_cast<gbec::ReportDetail>(7);
  EXPECT_THROW(gbec::calibrate(tool, d, opt), std::invalid_argument);
  EXPECT_EQ(gbec::report_detail_from_string("transform"), gbec::ReportDetail::Transform);
  EXPECT_EQ(gbec::to_string(gbec::report_detail_from_string("full")), "full");
  EXPECT_THROW(gbec::report_detail_from_string("lean"), std::invalid_argument);
  // A transform-only grooves result still refuses degenerate data as Full does.
  gbec::Digitization one;
  one.grooves["G1"] = d.grooves.at("G1");
  opt = CalibrationOptions{};
  opt.report = gbec::ReportDetail::Transform;
  EXPECT_THROW(gbec::calibrate(tool, one, opt), gbec::DegenerateGeometryError);
}
