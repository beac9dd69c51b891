// Calibrates a circular-flange attachment from a noise-free simulated groove digitization with
// the installed gbec, and exits non-zero unless T_eff_marker is recovered to 1e-9.
#include <gbec/gbec.hpp>

#include <cmath>
#include <cstdio>
#include <iostream>

int main() {
  // Attachment CAD: 6 landmarks on a 45 mm flange, 3 slanted grooves joining them (eff frame, mm).
  const auto flange = gbec::ToolModel::circular_flange(45.0, {0, 60, 120, 180, 240, 300}, {0, 12, 0, 12, 0, 12});
  std::vector<gbec::Groove> grooves;
  for (int k = 0; k < 3; ++k) {
    grooves.push_back({"G" + std::to_string(k + 1), flange.landmarks()[2 * k].position_mm,
                       flange.landmarks()[2 * k + 1].position_mm});
  }
  const gbec::ToolModel tool(flange.landmarks(), grooves, "consumer_demo");

  // Ground truth: where the marker sits on the flange.
  Eigen::Isometry3d T_eff_marker = Eigen::Isometry3d::Identity();
  T_eff_marker.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  T_eff_marker.translation() = Eigen::Vector3d(12.5, -40.0, 85.0);
  const Eigen::Isometry3d T_marker_eff = T_eff_marker.inverse();

  // The probe traces each groove start → end; samples expressed in the marker frame.
  gbec::Digitization digitization;
  for (const auto& g : tool.grooves()) {
    Eigen::Matrix3Xd trace(3, 25);
    for (int i = 0; i < 25; ++i) trace.col(i) = T_marker_eff * g.point_at(i / 24.0);
    digitization.grooves[g.name] = trace;
  }

  const gbec::CalibrationResult result = gbec::calibrate(tool, digitization);
  const double err = (result.T_eff_marker.matrix() - T_eff_marker.matrix()).cwiseAbs().maxCoeff();
  std::cout << "gbec " << gbec::kVersion << " consumer: T_eff_marker =\n"
            << result.T_eff_marker.matrix() << "\nFRE " << result.fre_mm << " mm, max |error| " << err << "\n";
  return err < 1e-9 ? 0 : 1;
}
