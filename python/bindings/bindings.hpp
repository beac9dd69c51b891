#pragma once
// Shared pieces of the gbec._core extension: numpy <-> Eigen conversions with messages that
// name the argument and its expected shape, and the per-area binding functions.

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstddef>
#include <string>
#include <vector>

namespace gbec::python {

namespace py = pybind11;

/// (N, 3) array-like → 3×N matrix. Raises ValueError naming `what` on a wrong shape.
Eigen::Matrix3Xd points_from_array(const py::handle& obj, const std::string& what);
/// The fast path of points_from_array: when `obj` is a C-contiguous float64 ndarray of shape
/// (N, 3), native byte order, copy it into `out` (its memory is that of a column-major 3×N
/// matrix) and return true; otherwise leave `out` alone and return false.
bool points_from_float64(const py::handle& obj, Eigen::Matrix3Xd& out);
/// (3,) array-like → vector.
Eigen::Vector3d point_from_array(const py::handle& obj, const std::string& what);
/// The fast path of point_from_array: a float64 ndarray of shape (3,), native byte order, read
/// into `out` (true); anything else leaves `out` alone (false).
bool point_from_float64(const py::handle& obj, Eigen::Vector3d& out);
/// (N,) array-like → vector (empty for None).
Eigen::VectorXd vector_from_array(const py::handle& obj, const std::string& what);
/// (4, 4) array-like → rigid transform; ValueError unless the bottom row is [0 0 0 1] and the
/// rotation block is orthonormal with det +1 within `tolerance`.
Eigen::Isometry3d isometry_from_array(const py::handle& obj, const std::string& what, double tolerance = 1e-6);
/// (N, 4, 4) array-like → N rigid transforms, each checked as isometry_from_array does (the
/// message names the index); `check_rotation = false` leaves the rotation blocks to a caller
/// that checks them with its own tolerance.
std::vector<Eigen::Isometry3d> poses_from_array(const py::handle& obj, const std::string& what,
                                                bool check_rotation = true, double tolerance = 1e-6);
/// (3, 3) or (N, 3, 3) array-like → the N matrices (one for (3, 3)); `batched` tells which shape
/// it was. Entries are not checked for finiteness.
std::vector<Eigen::Matrix3d> matrices_from_array(const py::handle& obj, const std::string& what, bool& batched);
/// The inverse of matrices_from_array: (3, 3) for one unbatched matrix, else (N, 3, 3) float64.
py::array_t<double> matrices_to_array(const std::vector<Eigen::Matrix3d>& matrices, bool batched);
/// 3×N → (N, 3) float64 array.
py::array_t<double> points_to_array(const Eigen::Matrix3Xd& points);
/// → (4, 4) float64 array.
py::array_t<double> isometry_to_array(const Eigen::Isometry3d& T);

/// The to_string names of one of the C++ name tables (kCalibrationMethods, kRobustLosses, ...) as a
/// tuple: the one list the Python API's METHODS, LOSSES, ... are taken from.
template <typename Enum, std::size_t N>
py::tuple names_of(const std::array<Enum, N>& all) {
  py::tuple t(N);
  for (std::size_t i = 0; i < N; ++i) t[i] = py::str(to_string(all[i]));
  return t;
}

/// Getter for an attribute kept for one release under its old name: reading it warns with a
/// DeprecationWarning that names the new attribute, then returns the member's value.
template <typename C, typename D>
auto deprecated_alias(D C::*member, const char* old_name, const char* new_name) {
  return [member, old_name, new_name](const C& self) -> D {
    const std::string msg = std::string(old_name) + " is deprecated (kept for one release); use " + new_name;
    if (PyErr_WarnEx(PyExc_DeprecationWarning, msg.c_str(), 1) != 0) throw py::error_already_set();
    return self.*member;
  };
}

// One function per area; each lives in its own bind_*.cpp and is called from module.cpp.
void bind_core(py::module_& m);     // registration, line fit, tool model, calibration
void bind_handeye(py::module_& m);  // AX=XB / AX=ZB baselines
void bind_pivot(py::module_& m);    // probe pivot calibration
void bind_io(py::module_& m);       // the fast path of the CSV readers

}  // namespace gbec::python
