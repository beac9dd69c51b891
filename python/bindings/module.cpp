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
  static py::exception<gbec::GbecError> gbec_error(m, "GbecError", PyExc_RuntimeError);
  static py::exception<gbec::DegenerateGeometryError> degenerate(m, "DegenerateGeometryError", gbec_error.ptr());

  gbec::python::bind_core(m);
  // Further areas register here, one line each (see bindings.hpp).
}
