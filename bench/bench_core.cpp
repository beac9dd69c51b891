// C++ timings of the GBEC core (not a test): median time per call of register_points with 16
// and 80 points and of calibrate (grooves method, 8 grooves x 52 points), on seeded data.
// Built with the tests (target bench_core); run by bench/bench_core.py.
#include <gbec/gbec.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <random>
#include <vector>

namespace {

double median_us(const std::function<void()>& f, int reps) {
  std::vector<double> t;
  for (int i = 0; i < reps; ++i) {
    const auto a = std::chrono::steady_clock::now();
    f();
    const auto b = std::chrono::steady_clock::now();
    t.push_back(std::chrono::duration<double, std::micro>(b - a).count());
  }
  std::nth_element(t.begin(), t.begin() + reps / 2, t.end());
  return t[reps / 2];
}

volatile double sink = 0.0;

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

  // The example TMS holder: flange r = 50 mm, 16 landmarks, 8 grooves.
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
  const gbec::ToolModel tool(flange.landmarks(), grooves);
  gbec::Digitization d;
  const Eigen::Isometry3d Tinv = T.inverse();
  for (const auto& g : tool.grooves()) {
    Eigen::Matrix3Xd p(3, 52);
    for (int i = 0; i < 52; ++i)
      p.col(i) = Tinv * g.point_at(i / 51.0) + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    d.grooves[g.name] = p;
  }
  const double us = median_us([&] { sink = sink + gbec::calibrate(tool, d).fre_mm; }, 5001);
  std::printf("calibrate_grooves_8x52 %.3f\n", us);
  return 0;
}
