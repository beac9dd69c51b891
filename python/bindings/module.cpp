// gbec._core: the compiled half of the gbec package. The typed public API is python/gbec/.
#include <gbec/errors.hpp>
#include <gbec/version.hpp>

#include "bindings.hpp"

PYBIND11_MODULE(_core, m) {
  namespace py = pybind11;
  m.doc() = "gbec C++ core (Eigen/Ceres). Use the typed API in the gbec package instead.";
  m.attr("__version__") = gbec::kVersion;

  // std::invalid_argument already maps to ValueError. Derived types are registered after their
  // base so that pybind11 tries them first.
  auto& gbec_error = py::register_exception<gbec::GbecError>(m, "GbecError", PyExc_RuntimeError);
  py::register_exception<gbec::DegenerateGeometryError>(m, "DegenerateGeometryError", gbec_error.ptr());

  gbec::python::bind_core(m);
  // Further areas register here, one line each (see bindings.hpp).
  gbec::python::bind_handeye(m);
  gbec::python::bind_pivot(m);
  gbec::python::bind_io(m);
}
