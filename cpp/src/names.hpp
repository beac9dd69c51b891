#pragma once
// Internal: from_string over the public name tables (kCalibrationMethods, kRobustLosses, ...), so
// that the names a parser accepts, the names its message lists and the names the Python API
// exports are one list. Not installed.

#include <array>
#include <cstddef>
#include <stdexcept>
#include <string>

namespace gbec::detail {

/// "a, b, c": the to_string names of `all`, in table order.
template <typename Enum, std::size_t N>
std::string join_names(const std::array<Enum, N>& all) {
  std::string out;
  for (std::size_t i = 0; i < N; ++i) out += (i ? ", " : "") + to_string(all[i]);
  return out;
}

/// The entry of `all` whose to_string is `name`.
/// @throws std::invalid_argument "unknown <what> '<name>'; choose one of: <names><note>".
/// `what` and `note` are literals, made strings only for the message (a parser called per
/// calibration does not build them).
template <typename Enum, std::size_t N>
Enum from_name(const std::array<Enum, N>& all, const std::string& name, const char* what, const char* note = "") {
  for (Enum e : all) {
    if (to_string(e) == name) return e;
  }
  throw std::invalid_argument("unknown " + std::string(what) + " '" + name + "'; choose one of: " + join_names(all) +
                              note);
}

}  // namespace gbec::detail
