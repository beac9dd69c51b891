// C++ timings of the GBEC core (not a test), on seeded data: median time per call of
// register_points with 16 and 80 points, of calibrate (every method) on the TMS holder's 8
// grooves with 52 points each, with the median time of each stage (fit features / pair /
// register / refine / report) and the minimum of the total, of the 3×3 decompositions, and of
// calibrate against the number of points per groove. Built with the tests (target bench_core);
// run by bench/bench_core.py. Output: one "key value" line per figure, microseconds.
//
// The landmarks method is timed on the 16 landmarks alone (what bench_core.py times from Python)
// and on a digitization that also holds the 8 grooves: calibrate reports every digitized groove
// whatever the method (line fit, distances, σ), so there it does the grooves' work too.
#include <gbec/gbec.hpp>

#include <Eigen/SVD>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "calibration_detail.hpp"
#include "eigen3.hpp"

namespace {

double median(std::vector<double> t) {
  std::nth_element(t.begin(), t.begin() + static_cast<std::ptrdiff_t>(t.size() / 2), t.end());
  return t[t.size() / 2];
}

double median_us(const std::function<void()>& f, int reps) {
  std::vector<double> t;
  for (int i = 0; i < reps; ++i) {
    const auto a = std::chrono::steady_clock::now();
    f();
    const auto b = std::chrono::steady_clock::now();
    t.push_back(std::chrono::duration<double, std::micro>(b - a).count());
  }
  return median(t);
}

volatile double sink = 0.0;

// The example TMS holder: flange r = 50 mm, 16 landmarks, 8 grooves.
gbec::ToolModel tms_holder() {
  std::vector<double> thetas, heights;
  for (int i = 0; i < 16; ++i) {
    thetas.push_back(22.5 * i);
    heights.push_back(i % 2 ? 15.0 : 0.0);
  }
  const auto flange = gbec::ToolModel::circular_flange(50.0, thetas, heights);
  std::vector<gbec::Groove> grooves;
  for (int k = 0; k < 8; ++k)
    grooves.push_back({"G" + std::to_string(k + 1), flange.landmarks()[2 * k].position_mm,
                       flange.landmarks()[2 * k + 1].position_mm});
  return gbec::ToolModel(flange.landmarks(), grooves);
}

gbec::Digitization digitize(const gbec::ToolModel& tool, const Eigen::Isometry3d& T, int points, bool landmarks,
                            std::mt19937& rng) {
  std::normal_distribution<double> noise(0.0, 0.25);
  const Eigen::Isometry3d Tinv = T.inverse();
  gbec::Digitization d;
  for (const auto& g : tool.grooves()) {
    Eigen::Matrix3Xd p(3, points);
    for (int i = 0; i < points; ++i)
      p.col(i) = Tinv * g.point_at(i / (points - 1.0)) + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    d.grooves[g.name] = p;
  }
  if (landmarks) {
    for (const auto& l : tool.landmarks())
      d.landmarks[l.name] = Tinv * l.position_mm + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  }
  return d;
}

// Median total and median of each stage over `reps` calls (the stage medians need not add up to
// the total's).
void time_calibrate(const std::string& key, const gbec::ToolModel& tool, const gbec::Digitization& d,
                    const gbec::CalibrationOptions& opt, int reps, bool breakdown) {
  std::vector<double> total, fit, pair, reg, refine, report;
  for (int i = 0; i < reps; ++i) {
    gbec::detail::CalibrationStageTimes st;
    const auto a = std::chrono::steady_clock::now();
    const auto r = breakdown ? gbec::detail::calibrate_timed(tool, d, opt, &st) : gbec::calibrate(tool, d, opt);
    const auto b = std::chrono::steady_clock::now();
    sink = sink + r.fre_mm;
    total.push_back(std::chrono::duration<double, std::micro>(b - a).count());
    fit.push_back(st.fit_features_us);
    pair.push_back(st.pair_us);
    reg.push_back(st.register_us);
    refine.push_back(st.refine_us);
    report.push_back(st.report_us);
  }
  std::printf("%s %.3f\n", key.c_str(), median(total));
  std::printf("%s.min %.3f\n", key.c_str(), *std::min_element(total.begin(), total.end()));
  if (breakdown) {
    std::printf("%s.fit_features %.3f\n", key.c_str(), median(fit));
    std::printf("%s.pair %.3f\n", key.c_str(), median(pair));
    std::printf("%s.register %.3f\n", key.c_str(), median(reg));
    std::printf("%s.refine %.3f\n", key.c_str(), median(refine));
    std::printf("%s.report %.3f\n", key.c_str(), median(report));
  }
}

}  // namespace

int main() {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.25);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.8, Eigen::Vector3d(1, -2, 0.5).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(20, -60, 110);

  for (int n : {16, 80}) {
    Eigen::Matrix3Xd src = Eigen::Matrix3Xd::Random(3, n) * 50.0;
    Eigen::Matrix3Xd dst = T * src;
    for (int j = 0; j < n; ++j) dst.col(j) += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    const double us = median_us([&] { sink = sink + gbec::register_points(src, dst).fre_mm; }, 20001);
    std::printf("register_points_%d %.3f\n", n, us);
  }

  // The 3×3 decompositions, 1000 calls each: Eigen's JacobiSVD (what the line fit once used), the
  // symmetric QL eigen-decomposition of a scatter matrix (the fallback; the registration's spread
  // checks take its eigenvalues only) and the power iteration the line fit uses now.
  {
    const Eigen::Matrix3Xd pts = Eigen::Matrix3Xd::Random(3, 52) * 50.0;
    const Eigen::Matrix3Xd c = pts.colwise() - pts.rowwise().mean();
    const Eigen::Matrix3d S = c * c.transpose();
    std::printf("jacobi_svd3_x1000 %.3f\n", median_us([&] {
                  for (int i = 0; i < 1000; ++i) {
                    Eigen::JacobiSVD<Eigen::Matrix3d> svd(S, Eigen::ComputeFullU);
                    sink = sink + svd.matrixU()(0, 0);
                  }
                }, 201));
    std::printf("symmetric_eigen3_x1000 %.3f\n", median_us([&] {
                  for (int i = 0; i < 1000; ++i) sink = sink + gbec::detail::symmetric_eigen3(S).vectors(0, 0);
                }, 201));
    std::printf("symmetric_eigenvalues3_x1000 %.3f\n", median_us([&] {
                  for (int i = 0; i < 1000; ++i) sink = sink + gbec::detail::symmetric_eigenvalues3(S)[0];
                }, 201));
    // (on a groove trace's scatter: 52 points along 51 mm, 0.25 mm noise; a cube's would be refused)
    Eigen::Matrix3Xd line(3, 52);
    for (int j = 0; j < 52; ++j)
      line.col(j) = Eigen::Vector3d(0.6, -0.48, 0.64) * j + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    const Eigen::Matrix3Xd lc = line.colwise() - line.rowwise().mean();
    const Eigen::Matrix3d L = lc * lc.transpose();
    if (!gbec::detail::dominant_eigen3(L).found) std::fprintf(stderr, "bench_core: the trace's scatter was refused\n");
    std::printf("dominant_eigen3_x1000 %.3f\n", median_us([&] {
                  for (int i = 0; i < 1000; ++i) sink = sink + gbec::detail::dominant_eigen3(L).vector[0];
                }, 201));
  }

  const gbec::ToolModel tool = tms_holder();
  const gbec::Digitization grooves_only = digitize(tool, T, 52, false, rng);
  const gbec::Digitization with_landmarks = digitize(tool, T, 52, true, rng);
  gbec::Digitization landmarks_only;
  landmarks_only.landmarks = with_landmarks.landmarks;
  gbec::CalibrationOptions opt;
  time_calibrate("calibrate_grooves_8x52", tool, grooves_only, opt, 5001, true);
  // The transform alone (ReportDetail::Transform): what a recalibration loop asks for.
  opt.report = gbec::ReportDetail::Transform;
  time_calibrate("calibrate_grooves_transform_8x52", tool, grooves_only, opt, 5001, true);
  opt.method = gbec::CalibrationMethod::Combined;
  time_calibrate("calibrate_combined_transform_8x52", tool, with_landmarks, opt, 5001, true);
  opt.report = gbec::ReportDetail::Full;
  time_calibrate("calibrate_combined_8x52", tool, with_landmarks, opt, 5001, true);
  opt.method = gbec::CalibrationMethod::Landmarks;
  time_calibrate("calibrate_landmarks_16", tool, landmarks_only, opt, 5001, true);
  time_calibrate("calibrate_landmarks_16_with_8x52_grooves", tool, with_landmarks, opt, 5001, true);
  opt.method = gbec::CalibrationMethod::Refine;
  time_calibrate("calibrate_refine_8x52", tool, grooves_only, opt, 301, true);
  opt = {};
  opt.orientation = gbec::GrooveOrientation::BestFit;
  time_calibrate("calibrate_grooves_bestfit_8x52", tool, grooves_only, opt, 301, true);

  // Time against the number of points per groove (8 grooves).
  for (int n : {10, 100, 1000, 10000}) {
    const gbec::Digitization d = digitize(tool, T, n, false, rng);
    const int reps = n >= 10000 ? 21 : n >= 1000 ? 101 : 1001;
    gbec::CalibrationOptions o;
    time_calibrate("size_grooves_8x" + std::to_string(n), tool, d, o, reps, true);
    o.method = gbec::CalibrationMethod::Refine;
    time_calibrate("size_refine_8x" + std::to_string(n), tool, d, o, n >= 10000 ? 5 : n >= 1000 ? 21 : 101, true);
  }
  return 0;
}
