#pragma once
// Internal: passes over 3 × N column-major points two at a time, in the two lanes of an SSE2 (or
// NEON) register; not installed. Lane 0 takes the even-indexed points (and, for an odd count,
// the last one after the loop), lane 1 the odd-indexed ones, and a sum is lane 0 + lane 1, so
// every caller that must agree bit for bit with another accumulates in this order. About half
// the instructions of one point at a time.

#include <Eigen/Core>

namespace gbec::detail {

using Lanes = Eigen::Array2d;

/// Coordinate k (0, 1, 2 for x, y, z) of points i and i + 1 of a 3 × N column-major array whose
/// point i starts at p.
inline Lanes coordinate_pair(const double* p, int k) { return Lanes(p[k], p[3 + k]); }

}  // namespace gbec::detail
