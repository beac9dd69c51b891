#include <gbec/tool_model.hpp>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <set>
#include <sstream>

#include "checks.hpp"
#include "geometry.hpp"

namespace gbec {
namespace {

std::string join_names(const std::vector<std::string>& names) {
  if (names.empty()) return "(none)";
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

}  // namespace

ToolModel::ToolModel(std::vector<Landmark> landmarks, std::vector<Groove> grooves, std::string name)
    : name_(std::move(name)), landmarks_(std::move(landmarks)), grooves_(std::move(grooves)) {
  std::set<std::string> seen;
  auto check_name = [&](const std::string& n, const char* kind) {
    if (n.empty()) throw std::invalid_argument(std::string("tool model: a ") + kind + " has an empty name");
    if (!seen.insert(n).second) {
      throw std::invalid_argument("tool model: the name '" + n +
                                  "' is used twice; landmark and groove names must be unique");
    }
  };
  std::vector<Eigen::Vector3d> points;
  for (const auto& l : landmarks_) {
    check_name(l.name, "landmark");
    detail::require_finite(l.position_mm, "tool model: landmark '" + l.name + "'");
    points.push_back(l.position_mm);
  }
  for (const auto& g : grooves_) {
    check_name(g.name, "groove");
    detail::require_finite(g.start_mm, "tool model: groove '" + g.name + "' start");
    detail::require_finite(g.end_mm, "tool model: groove '" + g.name + "' end");
    if (!(g.length_mm() > 1e-6)) {
      throw std::invalid_argument("tool model: groove '" + g.name +
                                  "' has coincident start and end; a groove needs a length");
    }
    points.push_back(g.start_mm);
    points.push_back(g.end_mm);
  }
  if (points.size() < 3) {
    throw std::invalid_argument("tool model: needs at least 3 non-collinear points (landmarks and groove "
                                "ends), got " + std::to_string(points.size()));
  }
  Eigen::Matrix3Xd m(3, static_cast<Eigen::Index>(points.size()));
  for (std::size_t i = 0; i < points.size(); ++i) m.col(static_cast<Eigen::Index>(i)) = points[i];
  const Eigen::Matrix3Xd centred = m.colwise() - m.rowwise().mean();
  // Singular values of the centred points, from the eigenvalues of their (symmetric) scatter
  // matrix: JacobiSVD leaves its singular values unset on non-finite input, which GCC 12 reports
  // as -Wmaybe-uninitialized here.
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(centred * centred.transpose());
  const Eigen::Vector3d sv = eig.eigenvalues().reverse().cwiseMax(0.0).cwiseSqrt();
  if (!(sv[1] > 1e-6 * sv[0]) || !(sv[0] > 1e-9)) {
    throw std::invalid_argument("tool model: all landmarks and groove ends are collinear (singular values " +
                                detail::format_vector(sv) +
                                " mm); no calibration could fix the rotation about that line");
  }
}

ToolModel ToolModel::circular_flange(double radius_mm, const std::vector<double>& thetas_deg,
                                     const std::vector<double>& heights_mm, std::vector<Groove> grooves,
                                     std::string name) {
  if (!(std::isfinite(radius_mm) && radius_mm > 0.0)) {
    std::ostringstream os;
    os << "circular flange: radius must be a positive number of mm, got " << radius_mm;
    throw std::invalid_argument(os.str());
  }
  if (thetas_deg.size() != heights_mm.size()) {
    std::ostringstream os;
    os << "circular flange: " << thetas_deg.size() << " angles but " << heights_mm.size()
       << " heights; give one height per angle";
    throw std::invalid_argument(os.str());
  }
  std::vector<Landmark> landmarks;
  for (std::size_t i = 0; i < thetas_deg.size(); ++i) {
    if (!std::isfinite(thetas_deg[i]) || !std::isfinite(heights_mm[i])) {
      throw std::invalid_argument("circular flange: angle/height " + std::to_string(i) + " is not finite");
    }
    const double th = detail::rad(thetas_deg[i]);
    landmarks.push_back({"L" + std::to_string(i + 1),
                         Eigen::Vector3d(radius_mm * std::cos(th), radius_mm * std::sin(th), heights_mm[i])});
  }
  return ToolModel(std::move(landmarks), std::move(grooves), std::move(name));
}

const Landmark* ToolModel::find_landmark(std::string_view n) const {
  for (const auto& l : landmarks_)
    if (l.name == n) return &l;
  return nullptr;
}

const Groove* ToolModel::find_groove(std::string_view n) const {
  for (const auto& g : grooves_)
    if (g.name == n) return &g;
  return nullptr;
}

std::string ToolModel::landmark_names() const {
  std::vector<std::string> names;
  for (const auto& l : landmarks_) names.push_back(l.name);
  return join_names(names);
}

std::string ToolModel::groove_names() const {
  std::vector<std::string> names;
  for (const auto& g : grooves_) names.push_back(g.name);
  return join_names(names);
}

}  // namespace gbec
