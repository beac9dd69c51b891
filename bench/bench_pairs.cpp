// Time and peak memory of the AX = XB closed forms on all N(N−1)/2 pose pairs (not a test): one
// (poses, method, path) per process, run by bench/bench_pairs.py. Paths: "all" = calibrate_hand_eye
// with pairs = all (the sums of axxb_pairs.cpp), "stream" = the per-pair streamed sums it replaced
// (PairStream + axxb_closed_form, closed form only; also prints its largest difference from "all"),
// "consecutive" = pairs = consecutive, "ml" = pairs = all then the maximum-likelihood refine.
// Marker-in-hand scene with 1 mrad / 0.2 mm tracker noise, tilts up to 55 deg, seeded.
// Output: one line "poses method path best_s median_s peak_mb growth_mb max_diff".
#include <gbec/handeye.hpp>
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "handeye_detail.hpp"

namespace {

using Poses = std::vector<Eigen::Isometry3d>;

Eigen::Matrix3d random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  return Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized().toRotationMatrix();
}

double peak_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // kB on Linux
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: bench_pairs POSES METHOD all|stream|consecutive|ml [REPEATS]\n");
    return 2;
  }
  const int n = std::atoi(argv[1]);
  const std::string method = argv[2], path = argv[3];
  const int repeats = argc > 4 ? std::atoi(argv[4]) : 3;
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> tilt(0.0, 55.0 * 3.14159265358979323846 / 180.0), u(-300.0, 300.0);
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity(), Z = Eigen::Isometry3d::Identity();
  X.linear() = random_rotation(rng);
  X.translation() = Eigen::Vector3d(40.0, -60.0, 90.0);
  Z.linear() = random_rotation(rng);
  Z.translation() = Eigen::Vector3d(1500.0, 100.0, 300.0);
  const Eigen::Matrix3d nominal = random_rotation(rng);
  Poses A, C;
  for (int i = 0; i < n; ++i) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    const Eigen::Vector3d axis = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    T.linear() = Eigen::AngleAxisd(tilt(rng), axis).toRotationMatrix() * nominal;
    T.translation() = Eigen::Vector3d(500.0 + u(rng), u(rng), 400.0 + u(rng));
    Eigen::Isometry3d M = Z.inverse() * T * X;
    const Eigen::Vector3d noise_axis = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    M.linear() = Eigen::AngleAxisd(1e-3 * g(rng), noise_axis).toRotationMatrix() * M.linear();
    M.translation() += 0.2 * Eigen::Vector3d(g(rng), g(rng), g(rng));
    A.push_back(T);
    C.push_back(M);
  }
  gbec::HandEyeOptions o;
  o.method = gbec::hand_eye_method_from_string(method);
  o.pairs = path == "consecutive" ? gbec::PairSelection::Consecutive : gbec::PairSelection::All;
  o.refine.enabled = path == "ml";
  o.diagnose_residual_mm = 1e300;
  Poses Bp(C.size());
  for (std::size_t i = 0; i < C.size(); ++i) Bp[i] = C[i].inverse(Eigen::Isometry);

  Eigen::Isometry3d result = Eigen::Isometry3d::Identity();
  std::function<void()> run;
  if (path == "stream") {
    run = [&] {
      const gbec::detail::PairStream stream(A, Bp, false, o.min_rotation_deg, o.max_rotation_deg);
      result = gbec::detail::axxb_closed_form(gbec::axxb_method_from_string(method),
                                              gbec::detail::MotionSource(std::cref(stream)));
    };
  } else {
    run = [&] { result = gbec::calibrate_hand_eye(A, C, o).T_eff_sensor; };
  }
  const double before = peak_mb();
  std::vector<double> t;
  for (int r = 0; r < repeats; ++r) {
    const auto a = std::chrono::steady_clock::now();
    run();
    t.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - a).count());
  }
  const double after = peak_mb();
  double diff = 0.0;
  if (path == "stream") {
    o.pairs = gbec::PairSelection::All;
    diff = (gbec::calibrate_hand_eye(A, C, o).T_eff_sensor.matrix() - result.matrix()).cwiseAbs().maxCoeff();
  }
  std::sort(t.begin(), t.end());
  std::printf("%d %s %s %.4f %.4f %.1f %.1f %.2e\n", n, method.c_str(), path.c_str(), t.front(), t[t.size() / 2], after,
              after - before, diff);
  return 0;
}
