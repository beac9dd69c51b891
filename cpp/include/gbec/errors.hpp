#pragma once
/// @file errors.hpp
/// gbec's error types. Bad arguments (wrong sizes, non-finite values, unknown names) throw
/// std::invalid_argument; geometry that cannot determine the answer throws a GbecError subclass.
/// Python receives them as ValueError and gbec.GbecError / gbec.DegenerateGeometryError.

#include <stdexcept>
#include <string>

// The library is compiled with hidden symbol visibility (so that, linked into a shared object
// such as the Python extension, its internal calls are direct, not through the PLT); its
// exception types keep default visibility, so a catch in another shared object still matches.
#if defined(__GNUC__) || defined(__clang__)
#define GBEC_EXCEPTION_VISIBILITY __attribute__((visibility("default")))
#else
#define GBEC_EXCEPTION_VISIBILITY
#endif

namespace gbec {

/// Base class of gbec's own errors (everything that is not a plain bad argument).
class GBEC_EXCEPTION_VISIBILITY GbecError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The input is well formed but its geometry does not determine the result: coincident or
/// collinear points, parallel grooves, too little rotation. The message says what to add.
class GBEC_EXCEPTION_VISIBILITY DegenerateGeometryError : public GbecError {
 public:
  using GbecError::GbecError;
};

}  // namespace gbec
