#pragma once
// Internal: passes over 3 × N column-major points two at a time, in the two lanes of an SSE2 (or
// NEON) register; not installed. Lane 0 takes the even-indexed points (and, for an odd count,
// the last one after the loop), lane 1 the odd-indexed ones, and a sum is lane 0 + lane 1, so
// every caller that must agree bit for bit with another accumulates in this order. About half
// the instructions of one point at a time.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>

namespace gbec::detail {

using Lanes = Eigen::Array2d;

/// Coordinate k (0, 1, 2 for x, y, z) of points i and i + 1 of a 3 × N column-major array whose
/// point i starts at p.
inline Lanes coordinate_pair(const double* p, int k) { return Lanes(p[k], p[3 + k]); }

/// Unit weights for weighted_sums (1 · x is x, so the sums are the plain ones).
struct UnitWeights {
  double operator[](Eigen::Index) const { return 1.0; }
};

/// Σ wᵢ pᵢ, Σ wᵢ, max(1, the largest |coordinate|) and the largest weight of n points.
struct WeightedSums {
  double sx = 0.0, sy = 0.0, sz = 0.0, sw = 0.0, max_abs = 1.0, max_weight = 0.0;
};

template <typename Weights>
WeightedSums weighted_sums(const double* p, const Weights& w, Eigen::Index n) {
  Lanes sx = Lanes::Zero(), sy = Lanes::Zero(), sz = Lanes::Zero(), sw = Lanes::Zero();
  Lanes m = Lanes::Ones(), wmax = Lanes::Zero();
  Eigen::Index i = 0;
  for (; i + 1 < n; i += 2, p += 6) {
    const Lanes wi(w[i], w[i + 1]);
    const Lanes x = coordinate_pair(p, 0), y = coordinate_pair(p, 1), z = coordinate_pair(p, 2);
    sx += wi * x;
    sy += wi * y;
    sz += wi * z;
    sw += wi;
    m = m.max(x.abs()).max(y.abs()).max(z.abs());
    wmax = wmax.max(wi);
  }
  if (i < n) {
    const double wi = w[i];
    sx[0] += wi * p[0];
    sy[0] += wi * p[1];
    sz[0] += wi * p[2];
    sw[0] += wi;
    m[0] = std::max(m[0], std::max(std::abs(p[0]), std::max(std::abs(p[1]), std::abs(p[2]))));
    wmax[0] = std::max(wmax[0], wi);
  }
  // max is exact in any order; a NaN coordinate makes the sums NaN (the callers test those).
  return {sx[0] + sx[1], sy[0] + sy[1], sz[0] + sz[1], sw[0] + sw[1], m.maxCoeff(), wmax.maxCoeff()};
}

/// The upper triangle of Σ wᵢ aᵢ aᵢᵀ accumulated by lanes: add(w, x, y, z) per pair of points.
struct UpperLanes {
  Lanes xx = Lanes::Zero(), xy = Lanes::Zero(), xz = Lanes::Zero();
  Lanes yy = Lanes::Zero(), yz = Lanes::Zero(), zz = Lanes::Zero();

  void add(const Lanes& w, const Lanes& x, const Lanes& y, const Lanes& z) {
    const Lanes wx = w * x, wy = w * y, wz = w * z;
    xx += wx * x;
    xy += wx * y;
    xz += wx * z;
    yy += wy * y;
    yz += wy * z;
    zz += wz * z;
  }

  /// The sums, upper triangle (the lower is 0).
  Eigen::Matrix3d sum() const {
    Eigen::Matrix3d s = Eigen::Matrix3d::Zero();
    s(0, 0) = xx[0] + xx[1];
    s(0, 1) = xy[0] + xy[1];
    s(0, 2) = xz[0] + xz[1];
    s(1, 1) = yy[0] + yy[1];
    s(1, 2) = yz[0] + yz[1];
    s(2, 2) = zz[0] + zz[1];
    return s;
  }
};

}  // namespace gbec::detail
