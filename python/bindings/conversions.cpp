#include <cmath>
#include <cstring>
#include <sstream>

#include "bindings.hpp"

namespace gbec::python {

namespace {
std::string shape_of(const py::array& a) {
  std::ostringstream os;
  os << "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) os << (i ? ", " : "") << a.shape(i);
  os << (a.ndim() == 1 ? ",)" : ")");
  return os.str();
}

py::array_t<double, py::array::c_style | py::array::forcecast> checked(const py::handle& obj,
                                                                        const std::string& what) {
  // numpy would cast these silently (True -> 1.0, dropping imaginary parts, parsing text):
  // refuse them by kind, whatever the container.
  if (auto raw = py::array::ensure(obj)) {
    const char kind = raw.dtype().kind();
    if (kind == 'b' || kind == 'c' || kind == 'U' || kind == 'S' || kind == 'M' || kind == 'm' || kind == 'V') {
      const char* name = kind == 'b' ? "booleans" : kind == 'c' ? "complex numbers" : (kind == 'U' || kind == 'S') ? "text" : "non-numeric values";
      throw py::value_error(what + " must be a real numeric array, got " + name + " (dtype " +
                            std::string(py::str(raw.dtype())) + ")");
    }
  }
  auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(obj);
  if (!a) throw py::value_error(what + " must be a numeric array");
  return a;
}
}  // namespace

Eigen::Matrix3Xd points_from_array(const py::handle& obj, const std::string& what) {
  auto a = checked(obj, what);
  if (a.ndim() != 2 || a.shape(1) != 3) {
    throw py::value_error(what + " must have shape (N, 3), got " + shape_of(a));
  }
  const auto n = a.shape(0);
  Eigen::Matrix3Xd out(3, n);
  auto r = a.unchecked<2>();
  for (py::ssize_t i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k) out(k, i) = r(i, k);
  return out;
}

bool points_from_float64(const py::handle& obj, Eigen::Matrix3Xd& out) {
  // array_t<double>::check_: an ndarray whose dtype is equivalent to native float64.
  if (!py::array_t<double>::check_(obj)) return false;
  const auto a = py::reinterpret_borrow<py::array>(obj);
  if (a.ndim() != 2 || a.shape(1) != 3 || !(a.flags() & py::array::c_style)) return false;
  out.resize(3, a.shape(0));
  if (out.size() > 0) std::memcpy(out.data(), a.data(), sizeof(double) * static_cast<std::size_t>(out.size()));
  return true;
}

bool point_from_float64(const py::handle& obj, Eigen::Vector3d& out) {
  if (!py::array_t<double>::check_(obj)) return false;
  const auto a = py::reinterpret_borrow<py::array>(obj);
  if (a.ndim() != 1 || a.shape(0) != 3) return false;
  const auto* base = static_cast<const char*>(a.data());
  for (int k = 0; k < 3; ++k) std::memcpy(&out[k], base + k * a.strides(0), sizeof(double));
  return true;
}

Eigen::Vector3d point_from_array(const py::handle& obj, const std::string& what) {
  auto a = checked(obj, what);
  if (a.ndim() != 1 || a.shape(0) != 3) throw py::value_error(what + " must have shape (3,), got " + shape_of(a));
  auto r = a.unchecked<1>();
  return Eigen::Vector3d(r(0), r(1), r(2));
}

Eigen::VectorXd vector_from_array(const py::handle& obj, const std::string& what) {
  if (obj.is_none()) return Eigen::VectorXd();
  auto a = checked(obj, what);
  if (a.ndim() != 1) throw py::value_error(what + " must have shape (N,), got " + shape_of(a));
  auto r = a.unchecked<1>();
  Eigen::VectorXd out(a.shape(0));
  for (py::ssize_t i = 0; i < a.shape(0); ++i) out[i] = r(i);
  return out;
}

namespace {
// Checks one 4x4 pose: finite, bottom row [0 0 0 1] and, when asked, an orthonormal rotation
// block with det +1 (all within `tolerance`).
Eigen::Isometry3d checked_isometry(const Eigen::Matrix4d& m, const std::string& what, double tolerance,
                                   bool check_rotation) {
  if (!m.allFinite()) throw py::value_error(what + " contains a non-finite value; every pose must be finite");
  const double off = (m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff();
  if (off > tolerance) {
    std::ostringstream os;
    os << what << " is not a rigid transform: its bottom row is not [0, 0, 0, 1] (off by " << off << ")";
    throw py::value_error(os.str());
  }
  const Eigen::Matrix3d R = m.topLeftCorner<3, 3>();
  if (check_rotation) {
    const double ortho = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
    if (ortho > tolerance || R.determinant() < 0.0) {
      std::ostringstream os;
      os << what << " is not a rigid transform: its rotation block is off orthonormal by " << ortho
         << " (det " << R.determinant() << "; tolerance " << tolerance << ")";
      throw py::value_error(os.str());
    }
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = m.topRightCorner<3, 1>();
  return T;
}
}  // namespace

Eigen::Isometry3d isometry_from_array(const py::handle& obj, const std::string& what, double tolerance) {
  auto a = checked(obj, what);
  if (a.ndim() != 2 || a.shape(0) != 4 || a.shape(1) != 4) {
    throw py::value_error(what + " must have shape (4, 4), got " + shape_of(a));
  }
  Eigen::Matrix4d m;
  auto r = a.unchecked<2>();
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) m(i, j) = r(i, j);
  return checked_isometry(m, what, tolerance, true);
}

std::vector<Eigen::Isometry3d> poses_from_array(const py::handle& obj, const std::string& what,
                                                bool check_rotation, double tolerance) {
  auto a = checked(obj, what);
  if (a.ndim() != 3 || a.shape(1) != 4 || a.shape(2) != 4) {
    throw py::value_error(what + " must have shape (N, 4, 4), got " + shape_of(a));
  }
  auto r = a.unchecked<3>();
  std::vector<Eigen::Isometry3d> out;
  out.reserve(static_cast<std::size_t>(a.shape(0)));
  for (py::ssize_t n = 0; n < a.shape(0); ++n) {
    Eigen::Matrix4d m;
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) m(i, j) = r(n, i, j);
    out.push_back(checked_isometry(m, what + "[" + std::to_string(n) + "]", tolerance, check_rotation));
  }
  return out;
}

std::vector<Eigen::Matrix3d> matrices_from_array(const py::handle& obj, const std::string& what, bool& batched) {
  auto a = checked(obj, what);
  batched = a.ndim() == 3;
  if (!(a.ndim() == 2 || batched) || a.shape(a.ndim() - 2) != 3 || a.shape(a.ndim() - 1) != 3) {
    throw py::value_error(what + " must have shape (3, 3) or (N, 3, 3), got " + shape_of(a));
  }
  const py::ssize_t n = batched ? a.shape(0) : 1;
  const double* data = a.data();
  std::vector<Eigen::Matrix3d> out(static_cast<std::size_t>(n));
  for (py::ssize_t k = 0; k < n; ++k) {
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) out[static_cast<std::size_t>(k)](i, j) = data[9 * k + 3 * i + j];
  }
  return out;
}

py::array_t<double> matrices_to_array(const std::vector<Eigen::Matrix3d>& matrices, bool batched) {
  const auto n = static_cast<py::ssize_t>(matrices.size());
  py::array_t<double> out = batched ? py::array_t<double>({n, py::ssize_t{3}, py::ssize_t{3}})
                                    : py::array_t<double>({py::ssize_t{3}, py::ssize_t{3}});
  double* w = out.mutable_data();
  for (py::ssize_t k = 0; k < n; ++k) {
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) w[9 * k + 3 * i + j] = matrices[static_cast<std::size_t>(k)](i, j);
  }
  return out;
}

py::array_t<double> points_to_array(const Eigen::Matrix3Xd& points) {
  py::array_t<double> out({static_cast<py::ssize_t>(points.cols()), static_cast<py::ssize_t>(3)});
  auto w = out.mutable_unchecked<2>();
  for (Eigen::Index i = 0; i < points.cols(); ++i)
    for (int k = 0; k < 3; ++k) w(i, k) = points(k, i);
  return out;
}

py::array_t<double> isometry_to_array(const Eigen::Isometry3d& T) {
  py::array_t<double> out({static_cast<py::ssize_t>(4), static_cast<py::ssize_t>(4)});
  auto w = out.mutable_unchecked<2>();
  const Eigen::Matrix4d m = T.matrix();
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) w(i, j) = m(i, j);
  return out;
}

}  // namespace gbec::python
