// AX = XB on all N(N−1)/2 pose pairs in O(N) memory and, where the algebra allows, O(N) time.
//
// Every closed form accumulates normal equations that are linear in the second moments of a few
// quantities of each motion (i < j): x = [R_a, t_a, R_b, t_b, 1] (motion_gram) and, with the
// quaternion hemisphere (w >= 0) applied, y = [q_a, q'_a, q_b, q'_b] (quaternion_gram; q' the
// vector part of the dual part ½ (0, t) q). Each of these is bilinear in the two poses: x_ij = F_j g_i
// with F_j built from pose j and g_i from pose i, so Σ_{i<j} x xᵀ = Σ_j F_j (Σ_{i<j} g_i g_iᵀ) F_jᵀ,
// a prefix sum over i: O(N) work for all pairs. Andreff's Σ R_aᵀR_a ⊗ R_bᵀR_b factorises the same way.
// Exact in exact arithmetic; rounding differs from the per-pair sums at the 1e-15 level.
//
// What does not factorise, and is computed pair by pair (vectorised, on all cores): the rotation
// vectors (log maps) of the motions, for the rotation system Σ α αᵀ of every method and Park's
// M = Σ β αᵀ; the angle limits (which pairs are used); the quaternion hemisphere of both sides. The
// factorised sums run over all pairs with each pose's quaternion sign chosen so that the two sides'
// hemispheres agree; pairs outside the angle limits and pairs whose hemispheres still disagree are
// few (for consistent data) and are corrected one by one.
#include <gbec/errors.hpp>
#include <gbec/handeye.hpp>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <exception>
#include <limits>
#include <thread>
#include <utility>

#include "handeye_detail.hpp"

// x86-64 with GCC or Clang: the pair loop also as AVX2 + FMA code (four pairs per 256-bit vector),
// chosen at run time when the CPU has them; the Eigen version (SSE2, or whatever the build targets)
// otherwise. GCC vector extensions, so that no Eigen code is compiled for two instruction sets.
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(GBEC_NO_AVX2_KERNEL)
#define GBEC_AVX2_KERNEL 1
#include <immintrin.h>
#endif

namespace gbec::detail {

namespace {

// One group of four pairs (two SSE2 packets; eight spilled registers and ran slower).
constexpr int kLanes = 4;
using V = Eigen::Array<double, kLanes, 1>;

// θ/sin(θ/2) = 2 atan2(s, w)/s of unit quaternions with |vector part|² s2 and |scalar part| w: the
// rotation vector is this times the vector part (→ 2/w as s → 0, as rotation_parts). Two half-angle
// steps, atan2(s, w) = 4 atan(s / D), D = e + √(e² + s²), e = w + √(w² + s²), bring the argument into
// [0, tan(π/8)], where Cephes' atan r + r z P(z)/Q(z), z = r², is good to ~2e-16; no branches,
// selects or range reduction, and only s² is needed. √(w² + s²) = 1 + (w² + s² − 1)/2 to O(1e-32) for
// the unit quaternions here (|q|² = 1 to a few 1e-16); P and Q by Estrin's scheme.
EIGEN_ALWAYS_INLINE V log_scale(const V& s2, const V& w) {
  constexpr double P0 = -8.750608600031904122785E-1, P1 = -1.615753718733365076637E1,
                   P2 = -7.500855792314704667340E1, P3 = -1.228866684490136173410E2,
                   P4 = -6.485021904942025371773E1;
  constexpr double Q0 = 2.485846490142306297962E1, Q1 = 1.650270098316988542046E2,
                   Q2 = 4.328810604912902668951E2, Q3 = 4.853903996359136964868E2,
                   Q4 = 1.945506571482613964425E2;
  const V e = w + (0.5 + 0.5 * (w * w + s2));
  const V inv = (e + (e * e + s2).sqrt()).inverse();
  const V z = s2 * inv * inv;
  const V z2 = z * z;
  const V p = z2 * (z2 * P0 + (P1 * z + P2)) + (P3 * z + P4);
  const V q = z2 * (z2 * (z + Q0) + (Q1 * z + Q2)) + (Q3 * z + Q4);
  return 8.0 * inv * (q + z * p) / q;
}

// The pair loop with every call in it inlined (GCC left Eigen's small accumulations as calls);
// its cold exceptional path stays a call.
#if defined(__GNUC__)
#define GBEC_FLATTEN __attribute__((flatten))
#define GBEC_NOINLINE __attribute__((noinline))
#else
#define GBEC_FLATTEN
#define GBEC_NOINLINE
#endif

using MotionVec = Eigen::Matrix<double, kMotionTerms, 1>;
using QuatVec = Eigen::Matrix<double, kQuaternionTerms, 1>;

// x of a motion: [R_a row-major, t_a, R_b row-major, t_b, 1].
MotionVec motion_terms(const Motion& m) {
  MotionVec x;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) {
      x[3 * a + b] = m.Ra(a, b);
      x[12 + 3 * a + b] = m.Rb(a, b);
    }
  x.segment<3>(9) = m.ta;
  x.segment<3>(21) = m.tb;
  x[24] = 1.0;
  return x;
}

// y of a motion with quaternions qa, qb as given: [q_a (w, x, y, z), ½ ((0, t_a) q_a).vec, q_b, ½ ((0, t_b) q_b).vec].
QuatVec quaternion_terms(const Motion& m, const Eigen::Quaterniond& qa, const Eigen::Quaterniond& qb) {
  QuatVec y;
  const Eigen::Quaterniond ta(0.0, m.ta.x(), m.ta.y(), m.ta.z()), tb(0.0, m.tb.x(), m.tb.y(), m.tb.z());
  y << qa.w(), qa.vec(), 0.5 * (ta * qa).vec(), qb.w(), qb.vec(), 0.5 * (tb * qb).vec();
  return y;
}

// R_aᵀR_a ⊗ R_bᵀR_b (Kronecker, row-major vec as Andreff's K).
Eigen::Matrix<double, 9, 9> kron(const Eigen::Matrix3d& P, const Eigen::Matrix3d& Q) {
  Eigen::Matrix<double, 9, 9> K;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) K.block<3, 3>(3 * a, 3 * b) = P(a, b) * Q;
  return K;
}

bool uses_quaternions(AxxbMethod m) {
  return m == AxxbMethod::Tsai1989 || m == AxxbMethod::Horaud1995 || m == AxxbMethod::Daniilidis1999;
}

// L(q): q ⊗ p = L(q) p, quaternions as (w, x, y, z).
Eigen::Matrix4d left_matrix(double w, double x, double y, double z) {
  Eigen::Matrix4d L;
  L << w, -x, -y, -z,  //
      x, w, -z, y,     //
      y, z, w, -x,     //
      z, -y, x, w;
  return L;
}

// One pose as the pair loops read it (structure of arrays, padded by kLanes identity entries).
struct PoseArrays {
  std::vector<double> aw, ax, ay, az;  // quaternion of A_i
  std::vector<double> bw, bx, by, bz;  // quaternion of B'_i, sign chosen (see choose_signs)
};

// The state of one block of rows of the pair loop.
struct RowBlock {
  std::size_t begin = 0, end = 0;
  long long small = 0, near_180 = 0;
  Eigen::Matrix<double, 6, 1> scatter = Eigen::Matrix<double, 6, 1>::Zero();  // xx, xy, xz, yy, yz, zz
  Eigen::Matrix3d park = Eigen::Matrix3d::Zero();
  Eigen::Matrix<double, kMotionTerms, kMotionTerms> motion_fix = decltype(motion_fix)::Zero();
  Eigen::Matrix<double, kQuaternionTerms, kQuaternionTerms> quaternion_fix = decltype(quaternion_fix)::Zero();
  Eigen::Matrix<double, 9, 9> kk_fix = Eigen::Matrix<double, 9, 9>::Zero();
};

// Runs f(k) for k in [0, count) on up to hardware_concurrency threads (each k on one thread).
template <typename F>
void parallel_for(std::size_t count, const F& f) {
  const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
  const std::size_t threads = std::min<std::size_t>(count, hw);
  if (threads <= 1) {
    for (std::size_t k = 0; k < count; ++k) f(k);
    return;
  }
  std::vector<std::thread> pool;
  pool.reserve(threads - 1);
  std::vector<std::exception_ptr> errors(threads);
  for (std::size_t t = 1; t < threads; ++t) {
    pool.emplace_back([&, t] {
      try {
        for (std::size_t k = t; k < count; k += threads) f(k);
      } catch (...) {
        errors[t] = std::current_exception();
      }
    });
  }
  try {
    for (std::size_t k = 0; k < count; k += threads) f(k);
  } catch (...) {
    errors[0] = std::current_exception();
  }
  for (std::thread& th : pool) th.join();
  for (const std::exception_ptr& e : errors)
    if (e) std::rethrow_exception(e);
}

// Row blocks [begin, end) with about equal numbers of pairs (row i has n − 1 − i); a fixed number
// for a given n, so that the sums do not depend on the number of threads.
std::vector<std::pair<std::size_t, std::size_t>> row_blocks(std::size_t n, std::size_t blocks) {
  std::vector<std::pair<std::size_t, std::size_t>> out;
  const double total = 0.5 * static_cast<double>(n) * static_cast<double>(n - 1);
  std::size_t begin = 0;
  double done = 0.0;
  for (std::size_t b = 1; b <= blocks && begin < n; ++b) {
    std::size_t end = begin;
    const double target = total * static_cast<double>(b) / static_cast<double>(blocks);
    while (end < n && (done < target || end == begin)) {
      done += static_cast<double>(n - 1 - end);
      ++end;
    }
    if (b == blocks) end = n;
    out.emplace_back(begin, end);
    begin = end;
  }
  return out;
}

class AllPairs {
 public:
  AllPairs(const Poses& A, const Poses& Bp, AxxbMethod method, double min_rotation_deg, double max_rotation_deg)
      : A_(A), B_(Bp), n_(A.size()), method_(method), lo_(rad(min_rotation_deg)), hi_(rad(max_rotation_deg)) {
    qa_.resize(n_);
    qb_.resize(n_);
    for (std::size_t i = 0; i < n_; ++i) {
      qa_[i] = Eigen::Quaterniond(A[i].linear()).normalized();
      qb_[i] = Eigen::Quaterniond(Bp[i].linear()).normalized();
    }
    choose_signs();
    c_lo_ = std::cos(0.5 * lo_);
    c_hi_ = std::cos(0.5 * hi_);
  }

  AllPairSums run() {
    AllPairSums sums;
    const std::size_t total = n_ * (n_ - 1) / 2;
    row_used_.assign(n_, 0);
    std::vector<RowBlock> blocks;
    for (const auto& [b, e] : row_blocks(n_, n_ < 64 ? 1 : 16)) {
      blocks.emplace_back();
      blocks.back().begin = b;
      blocks.back().end = e;
    }
    parallel_for(blocks.size(), [&](std::size_t k) { pair_loop(blocks[k]); });
    Eigen::Matrix<double, 6, 1> s = Eigen::Matrix<double, 6, 1>::Zero();
    long long small = 0, near_180 = 0;
    for (const RowBlock& b : blocks) {
      s += b.scatter;
      sums.park += b.park;
      small += b.small;
      near_180 += b.near_180;
    }
    sums.scatter << s[0], s[1], s[2], s[1], s[3], s[4], s[2], s[4], s[5];
    constexpr long long kIntMax = std::numeric_limits<int>::max();
    const long long used = static_cast<long long>(total) - small - near_180;
    sums.counts.total = static_cast<int>(std::min<long long>(static_cast<long long>(total), kIntMax));
    sums.counts.skipped_small_rotation = static_cast<int>(std::min(small, kIntMax));
    sums.counts.skipped_near_180 = static_cast<int>(std::min(near_180, kIntMax));
    sums.counts.used = static_cast<int>(std::min(used, kIntMax));
    mismatch_statistics(sums.counts, total);

    if (method_ != AxxbMethod::Daniilidis1999) sums.motion_gram = motion_gram();
    if (uses_quaternions(method_)) sums.quaternion_gram = quaternion_gram();
    if (method_ == AxxbMethod::Andreff1999) sums.andreff_kk = andreff_kk();
    for (const RowBlock& b : blocks) {
      sums.motion_gram += b.motion_fix;
      sums.quaternion_gram += b.quaternion_fix;
      sums.andreff_kk += b.kk_fix;
    }
    return sums;
  }

 private:
  // Quaternion signs of the B' poses such that for most pairs the scalar parts of the two sides'
  // relative quaternions have the same sign: relative to a reference pose r near the middle of the
  // rotations, sign(w_a(r, i)) = sign(w_b(r, i)). For A_i X B'_i = const this makes the hemispheres
  // agree for every pair whose rotation is not near 180 deg. Only the speed depends on this choice.
  void choose_signs() {
    Eigen::Matrix4d S = Eigen::Matrix4d::Zero();
    for (const Eigen::Quaterniond& q : qa_) S.noalias() += q.coeffs() * q.coeffs().transpose();
    const Eigen::Vector4d mean = Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d>(S).eigenvectors().col(3);
    std::size_t r = 0;
    double best = -1.0;
    for (std::size_t i = 0; i < n_; ++i) {
      const double d = std::abs(qa_[i].coeffs().dot(mean));
      if (d > best) {
        best = d;
        r = i;
      }
    }
    qs_.reserve(n_);
    for (std::size_t i = 0; i < n_; ++i) {
      const double wa = qa_[r].coeffs().dot(qa_[i].coeffs()), wb = qb_[r].coeffs().dot(qb_[i].coeffs());
      qs_.push_back((wa < 0.0) != (wb < 0.0) ? Eigen::Quaterniond(-qb_[i].coeffs()) : qb_[i]);
    }
    const std::size_t padded = n_ + kLanes;
    arrays_.aw.assign(padded, 1.0);
    for (auto* v : {&arrays_.ax, &arrays_.ay, &arrays_.az, &arrays_.bx, &arrays_.by, &arrays_.bz}) v->assign(padded, 0.0);
    arrays_.bw.assign(padded, 1.0);
    for (std::size_t i = 0; i < n_; ++i) {
      arrays_.aw[i] = qa_[i].w();
      arrays_.ax[i] = qa_[i].x();
      arrays_.ay[i] = qa_[i].y();
      arrays_.az[i] = qa_[i].z();
      arrays_.bw[i] = qs_[i].w();
      arrays_.bx[i] = qs_[i].x();
      arrays_.by[i] = qs_[i].y();
      arrays_.bz[i] = qs_[i].z();
    }
  }

  // The motion of pair (i, j), i < j, exactly as PairStream forms it.
  Motion motion(std::size_t i, std::size_t j) const {
    const Eigen::Matrix3d Ra = A_[j].linear().transpose() * A_[i].linear();
    const Eigen::Vector3d ta = A_[j].linear().transpose() * (A_[i].translation() - A_[j].translation());
    const Eigen::Matrix3d Rb = B_[j].linear() * B_[i].linear().transpose();
    const Eigen::Vector3d tb = B_[j].translation() - Rb * B_[i].translation();
    return motion_from_parts(Ra, ta, qa_[j].conjugate() * qa_[i], Rb, tb, qb_[j] * qb_[i].conjugate());
  }

  bool in_limits(const Motion& m) const {
    return !(m.angle_a < lo_ || m.angle_b < lo_ || m.angle_a > hi_ || m.angle_b > hi_);
  }

  // A pair the vectorised test could not settle (near an angle limit, outside the limits, or with
  // hemispheres that disagree): classified from its exact angles as PairStream does, and the
  // factorised sums corrected for it. Returns whether it is used.
  GBEC_NOINLINE bool exceptional_pair(RowBlock& blk, std::size_t i, std::size_t j, double wa, double wb) const {
    const Motion m = motion(i, j);
    const bool used = in_limits(m);
    if (!used) {
      if (m.angle_a < lo_ || m.angle_b < lo_) {
        ++blk.small;
      } else {
        ++blk.near_180;
      }
    }
    const bool flip = (wa < 0.0) != (wb < 0.0);  // hemispheres of the factorised sums disagree
    if (!used) {
      if (method_ != AxxbMethod::Daniilidis1999) {
        const MotionVec x = motion_terms(m);
        blk.motion_fix.noalias() -= x * x.transpose();
      }
      if (method_ == AxxbMethod::Andreff1999) {
        blk.kk_fix.noalias() -= kron(m.Ra.transpose() * m.Ra, m.Rb.transpose() * m.Rb);
      }
    }
    if (uses_quaternions(method_) && (!used || flip)) {
      // The factorised sums hold y(q_a, ±q_b) with − where the hemispheres of the pair disagree.
      const Eigen::Quaterniond qb_assumed = flip ? Eigen::Quaterniond(-m.qb.coeffs()) : m.qb;
      const QuatVec assumed = quaternion_terms(m, m.qa, qb_assumed);
      blk.quaternion_fix.noalias() -= assumed * assumed.transpose();
      if (used) {
        const QuatVec y = quaternion_terms(m, m.qa, m.qb);
        blk.quaternion_fix.noalias() += y * y.transpose();
      }
    }
    return used;
  }

  GBEC_FLATTEN void pair_loop(RowBlock& blk) {
#if GBEC_AVX2_KERNEL
    if (avx2_) {
      pair_loop_avx2(blk);
      return;
    }
#endif
    const PoseArrays& P = arrays_;
    const bool quats = uses_quaternions(method_);
    const bool park = method_ == AxxbMethod::Park1994;
    // A group of pairs needs no look lane by lane when every |w| is clear of both limits and
    // the two sides' scalar parts have the same sign (w_a w_b > 0).
    const double clear_hi = c_lo_ - kBorder, clear_lo = c_hi_ + kBorder;
    V acc_xx = V::Zero(), acc_xy = V::Zero(), acc_xz = V::Zero(), acc_yy = V::Zero(), acc_yz = V::Zero(),
      acc_zz = V::Zero();
    V m00 = V::Zero(), m01 = V::Zero(), m02 = V::Zero(), m10 = V::Zero(), m11 = V::Zero(), m12 = V::Zero(),
      m20 = V::Zero(), m21 = V::Zero(), m22 = V::Zero();
    for (std::size_t i = blk.begin; i < blk.end; ++i) {
      const double w2 = P.aw[i], x2 = P.ax[i], y2 = P.ay[i], z2 = P.az[i];
      const double u2 = P.bw[i], p2 = P.bx[i], q2 = P.by[i], r2 = P.bz[i];
      long long row_used = 0;
      for (std::size_t j = i + 1; j < n_; j += kLanes) {
        const V w1 = V::Map(&P.aw[j]), x1 = V::Map(&P.ax[j]), y1 = V::Map(&P.ay[j]), z1 = V::Map(&P.az[j]);
        const V u1 = V::Map(&P.bw[j]), p1 = V::Map(&P.bx[j]), q1 = V::Map(&P.by[j]), r1 = V::Map(&P.bz[j]);
        // q_a = conj(q_j) q_i, q_b = q'_j conj(q'_i): the same scalar part w1 w2 + v1·v2.
        const V wa = w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2;
        const V wb = u1 * u2 + p1 * p2 + q1 * q2 + r1 * r2;
        const V aa = wa.abs(), ab = wb.abs();
        const std::size_t valid = std::min<std::size_t>(kLanes, n_ - j);
        V mask = V::Ones(), sign = V::Ones();
        // Angle θ < lo ⟺ |w| > cos(lo/2); θ > hi ⟺ |w| < cos(hi/2).
        if (valid < kLanes || aa.max(ab).maxCoeff() >= clear_hi || aa.min(ab).minCoeff() <= clear_lo ||
            (wa * wb).minCoeff() <= 0.0) {
          for (std::size_t l = 0; l < kLanes; ++l) {
            const Eigen::Index k = static_cast<Eigen::Index>(l);
            if (l >= valid) {
              mask[k] = 0.0;
              continue;
            }
            const bool flip = (wa[k] < 0.0) != (wb[k] < 0.0);
            sign[k] = flip ? -1.0 : 1.0;
            if (settled(aa[k], ab[k]) && !(quats && flip)) continue;
            mask[k] = exceptional_pair(blk, i, j + l, wa[k], wb[k]) ? 1.0 : 0.0;
          }
        }
        row_used += static_cast<long long>(mask.sum());
        // Rotation vectors: α = sign(w_a) (θ/sin(θ/2)) v_a.
        const V cx = y1 * z2 - z1 * y2, cy = z1 * x2 - x1 * z2, cz = x1 * y2 - y1 * x2;
        const V vx = w1 * x2 - w2 * x1 - cx, vy = w1 * y2 - w2 * y1 - cy, vz = w1 * z2 - w2 * z1 - cz;
        const V ka = mask * log_scale(vx * vx + vy * vy + vz * vz, aa);
        const V ax = ka * vx, ay = ka * vy, az = ka * vz;
        acc_xx += ax * ax;
        acc_xy += ax * ay;
        acc_xz += ax * az;
        acc_yy += ay * ay;
        acc_yz += ay * az;
        acc_zz += az * az;
        if (park) {
          const V dx = q1 * r2 - r1 * q2, dy = r1 * p2 - p1 * r2, dz = p1 * q2 - q1 * p2;
          const V bx = u2 * p1 - u1 * p2 - dx, by = u2 * q1 - u1 * q2 - dy, bz = u2 * r1 - u1 * r2 - dz;
          const V kb = sign * log_scale(bx * bx + by * by + bz * bz, ab);
          const V gx = kb * bx, gy = kb * by, gz = kb * bz;
          m00 += gx * ax;
          m01 += gx * ay;
          m02 += gx * az;
          m10 += gy * ax;
          m11 += gy * ay;
          m12 += gy * az;
          m20 += gz * ax;
          m21 += gz * ay;
          m22 += gz * az;
        }
      }
      row_used_[i] = row_used;
    }
    blk.scatter << acc_xx.sum(), acc_xy.sum(), acc_xz.sum(), acc_yy.sum(), acc_yz.sum(), acc_zz.sum();
    blk.park << m00.sum(), m01.sum(), m02.sum(), m10.sum(), m11.sum(), m12.sum(), m20.sum(), m21.sum(), m22.sum();
  }

#if GBEC_AVX2_KERNEL
  typedef double v4d __attribute__((vector_size(32)));

  // log_scale on four pairs (see there).
  __attribute__((target("avx2,fma"), always_inline)) static inline v4d log_scale_avx2(v4d s2, v4d w) {
    constexpr double P0 = -8.750608600031904122785E-1, P1 = -1.615753718733365076637E1,
                     P2 = -7.500855792314704667340E1, P3 = -1.228866684490136173410E2,
                     P4 = -6.485021904942025371773E1;
    constexpr double Q0 = 2.485846490142306297962E1, Q1 = 1.650270098316988542046E2,
                     Q2 = 4.328810604912902668951E2, Q3 = 4.853903996359136964868E2,
                     Q4 = 1.945506571482613964425E2;
    const v4d e = w + (0.5 + 0.5 * (w * w + s2));
    const v4d inv = 1.0 / (e + (v4d)_mm256_sqrt_pd((__m256d)(e * e + s2)));
    const v4d z = s2 * inv * inv;
    const v4d z2 = z * z;
    const v4d p = z2 * (z2 * P0 + (P1 * z + P2)) + (P3 * z + P4);
    const v4d q = z2 * (z2 * (z + Q0) + (Q1 * z + Q2)) + (Q3 * z + Q4);
    return 8.0 * inv * (q + z * p) / q;
  }

  __attribute__((target("avx2,fma"), always_inline)) static inline v4d load(const std::vector<double>& v,
                                                                            std::size_t j) {
    return (v4d)_mm256_loadu_pd(v.data() + j);
  }
  __attribute__((target("avx2,fma"), always_inline)) static inline double sum(const v4d& v) {
    return (v[0] + v[1]) + (v[2] + v[3]);
  }

  // pair_loop in AVX2 + FMA: the same decisions (the flagged lanes go through the same scalar code).
  __attribute__((target("avx2,fma"))) void pair_loop_avx2(RowBlock& blk) {
    const PoseArrays& P = arrays_;
    const bool quats = uses_quaternions(method_);
    const bool park = method_ == AxxbMethod::Park1994;
    const __m256d clear_hi = _mm256_set1_pd(c_lo_ - kBorder), clear_lo = _mm256_set1_pd(c_hi_ + kBorder);
    const __m256d zero = _mm256_setzero_pd(), sign_bit = _mm256_set1_pd(-0.0);
    v4d sxx = {0, 0, 0, 0}, sxy = sxx, sxz = sxx, syy = sxx, syz = sxx, szz = sxx;
    v4d m00 = sxx, m01 = sxx, m02 = sxx, m10 = sxx, m11 = sxx, m12 = sxx, m20 = sxx, m21 = sxx, m22 = sxx;
    for (std::size_t i = blk.begin; i < blk.end; ++i) {
      const double w2 = P.aw[i], x2 = P.ax[i], y2 = P.ay[i], z2 = P.az[i];
      const double u2 = P.bw[i], p2 = P.bx[i], q2 = P.by[i], r2 = P.bz[i];
      long long row_used = 0;
      for (std::size_t j = i + 1; j < n_; j += 4) {
        const v4d w1 = load(P.aw, j), x1 = load(P.ax, j), y1 = load(P.ay, j), z1 = load(P.az, j);
        const v4d u1 = load(P.bw, j), p1 = load(P.bx, j), q1 = load(P.by, j), r1 = load(P.bz, j);
        const v4d wa = w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2;
        const v4d wb = u1 * u2 + p1 * p2 + q1 * q2 + r1 * r2;
        const v4d aa = (v4d)_mm256_andnot_pd(sign_bit, (__m256d)wa), ab = (v4d)_mm256_andnot_pd(sign_bit, (__m256d)wb);
        const std::size_t valid = std::min<std::size_t>(4, n_ - j);
        v4d mask = {1.0, 1.0, 1.0, 1.0}, sign = mask;
        const __m256d ok = _mm256_and_pd(
            _mm256_and_pd(_mm256_cmp_pd(_mm256_max_pd((__m256d)aa, (__m256d)ab), clear_hi, _CMP_LT_OQ),
                          _mm256_cmp_pd(_mm256_min_pd((__m256d)aa, (__m256d)ab), clear_lo, _CMP_GT_OQ)),
            _mm256_cmp_pd((__m256d)(wa * wb), zero, _CMP_GT_OQ));
        if (valid < 4 || _mm256_movemask_pd(ok) != 0xF) {
          for (std::size_t l = 0; l < 4; ++l) {
            if (l >= valid) {
              mask[l] = 0.0;
              continue;
            }
            const bool flip = (wa[l] < 0.0) != (wb[l] < 0.0);
            sign[l] = flip ? -1.0 : 1.0;
            if (settled(aa[l], ab[l]) && !(quats && flip)) continue;
            mask[l] = exceptional_pair(blk, i, j + l, wa[l], wb[l]) ? 1.0 : 0.0;
          }
        }
        row_used += static_cast<long long>(mask[0] + mask[1] + mask[2] + mask[3]);
        const v4d cx = y1 * z2 - z1 * y2, cy = z1 * x2 - x1 * z2, cz = x1 * y2 - y1 * x2;
        const v4d vx = w1 * x2 - w2 * x1 - cx, vy = w1 * y2 - w2 * y1 - cy, vz = w1 * z2 - w2 * z1 - cz;
        const v4d ka = mask * log_scale_avx2(vx * vx + vy * vy + vz * vz, aa);
        const v4d ax = ka * vx, ay = ka * vy, az = ka * vz;
        sxx += ax * ax;
        sxy += ax * ay;
        sxz += ax * az;
        syy += ay * ay;
        syz += ay * az;
        szz += az * az;
        if (park) {
          const v4d dx = q1 * r2 - r1 * q2, dy = r1 * p2 - p1 * r2, dz = p1 * q2 - q1 * p2;
          const v4d bx = u2 * p1 - u1 * p2 - dx, by = u2 * q1 - u1 * q2 - dy, bz = u2 * r1 - u1 * r2 - dz;
          const v4d kb = sign * log_scale_avx2(bx * bx + by * by + bz * bz, ab);
          const v4d gx = kb * bx, gy = kb * by, gz = kb * bz;
          m00 += gx * ax;
          m01 += gx * ay;
          m02 += gx * az;
          m10 += gy * ax;
          m11 += gy * ay;
          m12 += gy * az;
          m20 += gz * ax;
          m21 += gz * ay;
          m22 += gz * az;
        }
      }
      row_used_[i] = row_used;
    }
    blk.scatter << sum(sxx), sum(sxy), sum(sxz), sum(syy), sum(syz), sum(szz);
    blk.park << sum(m00), sum(m01), sum(m02), sum(m10), sum(m11), sum(m12), sum(m20), sum(m21), sum(m22);
  }
#endif

  // Whether |w| of both sides is clear of the angle limits (more than kBorder inside them), so
  // that the pair is used without a look at its exact angles.
  bool settled(double aa, double ab) const {
    return aa < c_lo_ - kBorder && ab < c_lo_ - kBorder && aa > c_hi_ + kBorder && ab > c_hi_ + kBorder;
  }

  // Whether pair (i, j) is used, as pair_loop decided (the same arithmetic, then the exact angles).
  bool used_pair(std::size_t i, std::size_t j) const {
    const PoseArrays& P = arrays_;
    const double aa = std::abs(P.aw[j] * P.aw[i] + P.ax[j] * P.ax[i] + P.ay[j] * P.ay[i] + P.az[j] * P.az[i]);
    const double ab = std::abs(P.bw[j] * P.bw[i] + P.bx[j] * P.bx[i] + P.by[j] * P.by[i] + P.bz[j] * P.bz[i]);
    return settled(aa, ab) || in_limits(motion(i, j));
  }

  // The mismatch medians and maxima over the used motions in PairStream's order (i, then j > i):
  // all of them up to 2^20, else every stride-th (the same systematic sample as PairStream), each
  // computed as PairStream's motion does.
  void mismatch_statistics(PairCounts& counts, std::size_t total) const {
    constexpr std::size_t kMedianSample = std::size_t{1} << 20;
    const long long s = static_cast<long long>((total + kMedianSample - 1) / kMedianSample);
    std::vector<long long> start(n_ + 1, 0);
    for (std::size_t i = 0; i < n_; ++i) start[i + 1] = start[i] + row_used_[i];
    auto samples_below = [s](long long used_index) { return (used_index + s - 1) / s; };  // multiples of s below
    std::vector<double> mismatch(static_cast<std::size_t>(samples_below(start[n_]))), screw(mismatch.size());
    if (mismatch.empty()) return;
    const auto blocks = row_blocks(n_, n_ < 64 ? 1 : 16);
    parallel_for(blocks.size(), [&](std::size_t b) {
      for (std::size_t i = blocks[b].first; i < blocks[b].second; ++i) {
        std::size_t out = static_cast<std::size_t>(samples_below(start[i]));
        auto sample = [&](std::size_t j) {
          Eigen::Quaterniond qa = qa_[j].conjugate() * qa_[i], qb = qb_[j] * qb_[i].conjugate();
          if (qa.w() < 0.0) qa.coeffs() = -qa.coeffs();
          if (qb.w() < 0.0) qb.coeffs() = -qb.coeffs();
          const Eigen::Vector3d ta = A_[j].linear().transpose() * (A_[i].translation() - A_[j].translation());
          const Eigen::Matrix3d Rb = B_[j].linear() * B_[i].linear().transpose();
          const Eigen::Vector3d tb = B_[j].translation() - Rb * B_[i].translation();
          const double angle_a = 2.0 * std::atan2(qa.vec().norm(), qa.w());
          const double angle_b = 2.0 * std::atan2(qb.vec().norm(), qb.w());
          mismatch[out] = std::abs(angle_a - angle_b);
          screw[out] = std::abs(qa.vec().dot(ta) - qb.vec().dot(tb));
          ++out;
        };
        long long k = start[i];  // used index of the next used pair of row i
        if (row_used_[i] == static_cast<long long>(n_ - 1 - i)) {
          // Every pair of the row is used: used index u is j = i + 1 + (u − start).
          for (long long u = samples_below(k) * s; u < start[i + 1]; u += s) sample(i + 1 + static_cast<std::size_t>(u - k));
        } else {
          for (std::size_t j = i + 1; j < n_ && k < start[i + 1]; ++j) {
            if (!used_pair(i, j)) continue;
            if (k % s == 0) sample(j);
            ++k;
          }
        }
      }
    });
    counts.angle_mismatch_max_deg = deg(*std::max_element(mismatch.begin(), mismatch.end()));
    counts.angle_mismatch_median_deg = deg(median_in_place(mismatch));
    counts.screw_mismatch_max_mm = *std::max_element(screw.begin(), screw.end());
    counts.screw_mismatch_median_mm = median_in_place(screw);
  }

  // Σ_{i<j} x xᵀ for x_ij = F_j g_i with F_j = blockdiag(FA_j, FB_j) (the two sides) and
  // g_i = [gA_i; gB_i]: Σ_j F_j (Σ_{i<j} g_i g_iᵀ) F_jᵀ by prefix sums over i, in blocks of j (fixed
  // for a given n), one product per block of the result.
  template <int RA, int CA, int RB, int CB, typename MakeF, typename MakeG>
  Eigen::Matrix<double, RA + RB, RA + RB> ordered_gram(const MakeF& make_f, const MakeG& make_g) const {
    using Gram = Eigen::Matrix<double, CA + CB, CA + CB>;
    using Out = Eigen::Matrix<double, RA + RB, RA + RB>;
    const std::size_t blocks = n_ < 256 ? 1 : 16;
    std::vector<std::size_t> edge(blocks + 1);
    for (std::size_t b = 0; b <= blocks; ++b) edge[b] = n_ * b / blocks;
    std::vector<Gram> block_sum(blocks, Gram::Zero());
    parallel_for(blocks, [&](std::size_t b) {
      for (std::size_t i = edge[b]; i < edge[b + 1]; ++i) {
        const Eigen::Matrix<double, CA + CB, 1> g = make_g(i);
        block_sum[b].noalias() += g * g.transpose();
      }
    });
    std::vector<Out> out(blocks, Out::Zero());
    parallel_for(blocks, [&](std::size_t b) {
      Gram prefix = Gram::Zero();
      for (std::size_t c = 0; c < b; ++c) prefix += block_sum[c];
      Eigen::Matrix<double, RA, CA> FA;
      Eigen::Matrix<double, RB, CB> FB;
      Eigen::Matrix<double, RA, RA> aa = Eigen::Matrix<double, RA, RA>::Zero();
      Eigen::Matrix<double, RA, RB> ab = Eigen::Matrix<double, RA, RB>::Zero();
      Eigen::Matrix<double, RB, RB> bb = Eigen::Matrix<double, RB, RB>::Zero();
      for (std::size_t j = edge[b]; j < edge[b + 1]; ++j) {
        make_f(j, FA, FB);
        const Eigen::Matrix<double, RA, CA> TA = FA.lazyProduct(prefix.template topLeftCorner<CA, CA>());
        aa.noalias() += TA.lazyProduct(FA.transpose());
        const Eigen::Matrix<double, RA, CB> TAB = FA.lazyProduct(prefix.template topRightCorner<CA, CB>());
        ab.noalias() += TAB.lazyProduct(FB.transpose());
        const Eigen::Matrix<double, RB, CB> TB = FB.lazyProduct(prefix.template bottomRightCorner<CB, CB>());
        bb.noalias() += TB.lazyProduct(FB.transpose());
        const Eigen::Matrix<double, CA + CB, 1> g = make_g(j);
        prefix.noalias() += g * g.transpose();
      }
      out[b].template topLeftCorner<RA, RA>() = aa;
      out[b].template topRightCorner<RA, RB>() = ab;
      out[b].template bottomLeftCorner<RB, RA>() = ab.transpose();
      out[b].template bottomRightCorner<RB, RB>() = bb;
    });
    Out sum = Out::Zero();
    for (const Out& o : out) sum += o;
    return sum;
  }

  // x_ij = F_j g_i with gA_i = [R_i row-major, t_i, 1], gB_i = [(R'_iᵀ) row-major, −R'_iᵀ t'_i, 1]:
  // R_a = R_jᵀ R_i, t_a = R_jᵀ t_i − R_jᵀ t_j, 1 (side A: 13 rows), R_b = R'_j R'_iᵀ,
  // t_b = R'_j (−R'_iᵀ t'_i) + t'_j (side B: 12 rows); reordered into motion_terms' order.
  Eigen::Matrix<double, kMotionTerms, kMotionTerms> motion_gram() const {
    auto make_g = [this](std::size_t i) {
      Eigen::Matrix<double, 26, 1> g;
      const Eigen::Matrix3d& R = A_[i].linear();
      const Eigen::Matrix3d Rt = B_[i].linear().transpose();
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) {
          g[3 * a + b] = R(a, b);
          g[13 + 3 * a + b] = Rt(a, b);
        }
      g.segment<3>(9) = A_[i].translation();
      g[12] = 1.0;
      g.segment<3>(22) = -(Rt * B_[i].translation());
      g[25] = 1.0;
      return g;
    };
    auto make_f = [this](std::size_t j, Eigen::Matrix<double, 13, 13>& FA, Eigen::Matrix<double, 12, 13>& FB) {
      const Eigen::Matrix3d& R = A_[j].linear();
      const Eigen::Matrix3d& Rp = B_[j].linear();
      FA.setZero();
      FB.setZero();
      for (int a = 0; a < 3; ++a)
        for (int c = 0; c < 3; ++c) {
          for (int b = 0; b < 3; ++b) {
            FA(3 * a + b, 3 * c + b) = R(c, a);
            FB(3 * a + b, 3 * c + b) = Rp(a, c);
          }
          FA(9 + a, 9 + c) = R(c, a);
          FB(9 + a, 9 + c) = Rp(a, c);
        }
      FA.block<3, 1>(9, 12) = -(R.transpose() * A_[j].translation());
      FA(12, 12) = 1.0;
      FB.block<3, 1>(9, 12) = B_[j].translation();
    };
    const Eigen::Matrix<double, 25, 25> G = ordered_gram<13, 13, 12, 13>(make_f, make_g);
    // Side A rows 0..11 → terms 0..11, its 1 (row 12) → term 24, side B rows 13..24 → terms 12..23.
    std::array<int, 25> term{};
    for (int k = 0; k < 12; ++k) term[static_cast<std::size_t>(k)] = k;
    term[12] = 24;
    for (int k = 13; k < 25; ++k) term[static_cast<std::size_t>(k)] = k - 1;
    Eigen::Matrix<double, kMotionTerms, kMotionTerms> out;
    for (int a = 0; a < 25; ++a)
      for (int b = 0; b < 25; ++b) out(term[static_cast<std::size_t>(a)], term[static_cast<std::size_t>(b)]) = G(a, b);
    return out;
  }

  // y_ij (before the hemisphere) = F_j g_i with gA_i = [q_i, τ_i ⊗ q_i], τ_i = (t_i, 1), and
  // gB_i = [c_i, υ_i ⊗ c_i], c_i = conj(q'_i), υ_i = (1, −R'_iᵀ t'_i): q_a = L(conj q_j) q_i,
  // t_a = [R_jᵀ, −R_jᵀ t_j] τ_i, q_b = L(q'_j) c_i, t_b = [t'_j, R'_j] υ_i, (0, t) q = Σ_m t_m L(e_m) q.
  Eigen::Matrix<double, kQuaternionTerms, kQuaternionTerms> quaternion_gram() const {
    auto make_g = [this](std::size_t i) {
      Eigen::Matrix<double, 40, 1> g;
      const Eigen::Quaterniond& q = qa_[i];
      const Eigen::Vector4d p(q.w(), q.x(), q.y(), q.z());
      const Eigen::Quaterniond& s = qs_[i];
      const Eigen::Vector4d c(s.w(), -s.x(), -s.y(), -s.z());
      const Eigen::Vector3d t = A_[i].translation();
      const Eigen::Vector3d w = -(B_[i].linear().transpose() * B_[i].translation());
      const Eigen::Vector4d tau(t.x(), t.y(), t.z(), 1.0), ups(1.0, w.x(), w.y(), w.z());
      g.segment<4>(0) = p;
      for (int m = 0; m < 4; ++m) g.segment<4>(4 + 4 * m) = tau[m] * p;
      g.segment<4>(20) = c;
      for (int m = 0; m < 4; ++m) g.segment<4>(24 + 4 * m) = ups[m] * c;
      return g;
    };
    auto make_f = [this](std::size_t j, Eigen::Matrix<double, 7, 20>& FA, Eigen::Matrix<double, 7, 20>& FB) {
      FA.setZero();
      FB.setZero();
      const Eigen::Quaterniond& q = qa_[j];
      const Eigen::Matrix4d Lc = left_matrix(q.w(), -q.x(), -q.y(), -q.z());
      const Eigen::Quaterniond& s = qs_[j];
      const Eigen::Matrix4d Lb = left_matrix(s.w(), s.x(), s.y(), s.z());
      const Eigen::Matrix3d Rt = A_[j].linear().transpose();
      Eigen::Matrix<double, 3, 4> T, U;
      T << Rt, -(Rt * A_[j].translation());
      U << B_[j].translation(), B_[j].linear();
      FA.block<4, 4>(0, 0) = Lc;
      FB.block<4, 4>(0, 0) = Lb;
      for (int m = 0; m < 4; ++m) {
        const Eigen::Matrix4d La = left_matrix(0.0, T(0, m), T(1, m), T(2, m)) * Lc;
        const Eigen::Matrix4d Lu = left_matrix(0.0, U(0, m), U(1, m), U(2, m)) * Lb;
        FA.block<3, 4>(4, 4 + 4 * m) = 0.5 * La.bottomRows<3>();
        FB.block<3, 4>(4, 4 + 4 * m) = 0.5 * Lu.bottomRows<3>();
      }
    };
    return ordered_gram<7, 20, 7, 20>(make_f, make_g);
  }

  // Σ_{i<j} R_aᵀR_a ⊗ R_bᵀR_b = Σ_i Φ_iᵀ (Σ_{j>i} R_jR_jᵀ ⊗ R'_jᵀR'_j) Φ_i, Φ_i = R_i ⊗ R'_iᵀ.
  Eigen::Matrix<double, 9, 9> andreff_kk() const {
    using M9 = Eigen::Matrix<double, 9, 9>;
    const std::size_t blocks = n_ < 256 ? 1 : 16;
    std::vector<std::size_t> edge(blocks + 1);
    for (std::size_t b = 0; b <= blocks; ++b) edge[b] = n_ * b / blocks;
    auto psi = [this](std::size_t j) {
      const Eigen::Matrix3d& R = A_[j].linear();
      const Eigen::Matrix3d& Rp = B_[j].linear();
      return kron(R * R.transpose(), Rp.transpose() * Rp);
    };
    std::vector<M9> block_sum(blocks, M9::Zero()), out(blocks, M9::Zero());
    parallel_for(blocks, [&](std::size_t b) {
      for (std::size_t j = edge[b]; j < edge[b + 1]; ++j) block_sum[b] += psi(j);
    });
    parallel_for(blocks, [&](std::size_t b) {
      M9 suffix = M9::Zero();
      for (std::size_t c = b + 1; c < blocks; ++c) suffix += block_sum[c];
      for (std::size_t i = edge[b + 1]; i-- > edge[b];) {
        const M9 phi = kron(A_[i].linear(), B_[i].linear().transpose());
        out[b].noalias() += phi.transpose() * suffix * phi;
        suffix += psi(i);
      }
    });
    M9 sum = M9::Zero();
    for (const M9& o : out) sum += o;
    return sum;
  }

  static double median_in_place(std::vector<double>& v) {
    const std::size_t mid = v.size() / 2;
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
    double median = v[mid];
    if (v.size() % 2 == 0) {
      median = 0.5 * (median + *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid)));
    }
    return median;
  }

#if GBEC_AVX2_KERNEL
  // GBEC_DISABLE_AVX2 (set, any value) keeps the portable loop, so that its tests can run on AVX2 CPUs.
  const bool avx2_ = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") &&
                     std::getenv("GBEC_DISABLE_AVX2") == nullptr;
#endif
  static constexpr double kBorder = 1e-12;  // |w| this close to a limit: decided by the exact angles
  const Poses& A_;
  const Poses& B_;
  std::size_t n_;
  AxxbMethod method_;
  double lo_, hi_, c_lo_ = 1.0, c_hi_ = 0.0;
  std::vector<Eigen::Quaterniond> qa_, qb_, qs_;  // qs_: qb_ with the signs of choose_signs
  PoseArrays arrays_;
  std::vector<long long> row_used_;
};

}  // namespace

AllPairSums all_pair_sums(const Poses& A, const Poses& B_inverse_side, AxxbMethod method, double min_rotation_deg,
                          double max_rotation_deg) {
  return AllPairs(A, B_inverse_side, method, min_rotation_deg, max_rotation_deg).run();
}

AllPairSums direct_pair_sums(const std::vector<Motion>& motions, AxxbMethod method) {
  AllPairSums s;
  for (const Motion& m : motions) {
    s.scatter.noalias() += m.alpha * m.alpha.transpose();
    if (method == AxxbMethod::Park1994) s.park.noalias() += m.beta * m.alpha.transpose();
    if (method != AxxbMethod::Daniilidis1999) {
      const MotionVec x = motion_terms(m);
      s.motion_gram.noalias() += x * x.transpose();
    }
    if (uses_quaternions(method)) {
      const QuatVec y = quaternion_terms(m, m.qa, m.qb);
      s.quaternion_gram.noalias() += y * y.transpose();
    }
    if (method == AxxbMethod::Andreff1999) s.andreff_kk.noalias() += kron(m.Ra.transpose() * m.Ra, m.Rb.transpose() * m.Rb);
  }
  s.counts.total = s.counts.used = static_cast<int>(motions.size());
  return s;
}

}  // namespace gbec::detail
