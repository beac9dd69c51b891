// AX = XB: the closed-form hand-eye solvers on motion pairs, and the pieces shared with AX = ZB
// (input checks, quaternion hemisphere, motion selection, the rotation system and its messages).
#include <gbec/errors.hpp>
#include <gbec/handeye.hpp>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "checks.hpp"
#include "handeye_detail.hpp"
#include "names.hpp"

namespace gbec {
namespace detail {

void rotation_parts(const Eigen::Matrix3d& R, Eigen::Quaterniond& q, double& angle, Eigen::Vector3d& rotvec) {
  q = Eigen::Quaterniond(R);
  q.normalize();
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  const double s = q.vec().norm();
  angle = 2.0 * std::atan2(s, q.w());
  // θ/sin(θ/2) → 2/w as s → 0.
  rotvec = (s > 1e-300 ? angle / s : 2.0 / q.w()) * q.vec();
}

Motion make_motion(const Eigen::Isometry3d& A, const Eigen::Isometry3d& B) {
  Motion m;
  m.Ra = A.linear();
  m.ta = A.translation();
  m.Rb = B.linear();
  m.tb = B.translation();
  rotation_parts(m.Ra, m.qa, m.angle_a, m.alpha);
  rotation_parts(m.Rb, m.qb, m.angle_b, m.beta);
  return m;
}

void check_rigid(const Poses& poses, const std::string& what, double tolerance) {
  for (std::size_t i = 0; i < poses.size(); ++i) {
    const Eigen::Matrix4d& m = poses[i].matrix();
    if (!m.allFinite()) {
      std::ostringstream os;
      os << what << "[" << i << "] contains a non-finite value; every pose must be finite";
      throw std::invalid_argument(os.str());
    }
    require_translation(poses[i].translation(), what + "[" + std::to_string(i) + "]");
    const Eigen::Matrix3d R = m.topLeftCorner<3, 3>();
    const double off = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
    const double det = R.determinant();
    if (off > tolerance || det < 0.0) {
      std::ostringstream os;
      os << what << "[" << i << "] is not a rigid transform: its rotation block is off orthonormal by " << off
         << " (max |R^T R - I|; tolerance " << tolerance << ", det " << det
         << "); pass rotations, re-orthonormalised if they come from a text file with few digits";
      throw std::invalid_argument(os.str());
    }
  }
}

void check_counts(const Poses& A, const Poses& B, std::size_t minimum, const std::string& who,
                  const std::string& a_name, const std::string& b_name, const std::string& unit) {
  if (A.size() != B.size()) {
    std::ostringstream os;
    os << who << ": " << a_name << " has " << A.size() << " " << unit << " but " << b_name << " has " << B.size()
       << "; they must correspond one to one";
    throw std::invalid_argument(os.str());
  }
  if (A.size() < minimum) {
    std::ostringstream os;
    os << who << ": needs at least " << minimum << " " << unit << ", got " << A.size();
    throw std::invalid_argument(os.str());
  }
}

Eigen::Matrix3d normalize_rotation(const Eigen::Matrix3d& M, const std::string& who) {
  const double det = M.determinant();
  const double scale = M.norm();
  if (!(std::abs(det) > 1e-12 * scale * scale * scale)) {
    std::ostringstream os;
    os << who << ": the linear estimate of the rotation is singular (det " << det
       << "); the motions do not determine it";
    throw DegenerateGeometryError(os.str());
  }
  return nearest_rotation(det < 0.0 ? Eigen::Matrix3d(-M) : M);
}

double non_orthogonality(const Eigen::Matrix3d& M) {
  const Eigen::Vector3d sv = Eigen::JacobiSVD<Eigen::Matrix3d>(M).singularValues();
  return (sv.array() - 1.0).abs().maxCoeff();
}

namespace {
double median_of(std::vector<double>& v) {
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  double median = v[mid];
  if (v.size() % 2 == 0) median = 0.5 * (median + *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid)));
  return median;
}
}  // namespace

MotionSet select_motions(std::vector<Motion> all, double min_rotation_deg, double max_rotation_deg) {
  MotionSet set;
  set.counts.total = static_cast<int>(all.size());
  const double lo = rad(min_rotation_deg), hi = rad(max_rotation_deg);
  std::vector<double> mismatch, screw;
  set.motions.reserve(all.size());
  mismatch.reserve(all.size());
  screw.reserve(all.size());
  for (std::size_t k = 0; k < all.size(); ++k) {
    const Motion& m = all[k];
    if (m.angle_a < lo || m.angle_b < lo) {
      ++set.counts.skipped_small_rotation;
    } else if (m.angle_a > hi || m.angle_b > hi) {
      ++set.counts.skipped_near_180;
    } else {
      mismatch.push_back(std::abs(m.angle_a - m.angle_b));
      screw.push_back(std::abs(m.qa.vec().dot(m.ta) - m.qb.vec().dot(m.tb)));
      set.motions.push_back(m);
      set.index.push_back(static_cast<int>(k));
    }
  }
  set.counts.used = static_cast<int>(set.motions.size());
  if (!mismatch.empty()) {
    set.counts.angle_mismatch_max_deg = deg(*std::max_element(mismatch.begin(), mismatch.end()));
    set.counts.angle_mismatch_median_deg = deg(median_of(mismatch));
    set.counts.screw_mismatch_max_mm = *std::max_element(screw.begin(), screw.end());
    set.counts.screw_mismatch_median_mm = median_of(screw);
  }
  return set;
}

RotationSystem rotation_system(const std::vector<Motion>& motions, double min_axis_spread_deg) {
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  for (const Motion& m : motions) S.noalias() += m.alpha * m.alpha.transpose();
  return rotation_system_of_scatter(S, min_axis_spread_deg);
}

RotationSystem rotation_system_of_scatter(const Eigen::Matrix3d& S, double min_axis_spread_deg) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(S);
  RotationSystem rs;
  const Eigen::Vector3d ev = eig.eigenvalues().cwiseMax(0.0);  // ascending
  rs.singular_values = Eigen::Vector3d(ev[2], ev[1], ev[0]);
  // Sign fixed (largest component positive) and rounding dust cleared, so messages read "[0, 0, 1]".
  Eigen::Vector3d axis = eig.eigenvectors().col(2);
  Eigen::Index big = 0;
  axis.cwiseAbs().maxCoeff(&big);
  if (axis[big] < 0.0) axis = -axis;
  for (int k = 0; k < 3; ++k)
    if (std::abs(axis[k]) < 1e-12) axis[k] = 0.0;
  rs.dominant_axis = axis.normalized();
  const double s1 = rs.singular_values[0];
  if (!(s1 > 1e-24)) {
    rs.rank = 0;
    rs.condition = std::numeric_limits<double>::infinity();
    rs.axis_spread_deg = 0.0;
    return rs;
  }
  const double tol = std::pow(std::tan(rad(min_axis_spread_deg) / 2.0), 2);
  rs.rank = 1 + (rs.singular_values[1] > tol * s1 ? 1 : 0) + (rs.singular_values[2] > tol * s1 ? 1 : 0);
  rs.condition = rs.singular_values[1] > 0.0 ? s1 / rs.singular_values[1] : std::numeric_limits<double>::infinity();
  rs.axis_spread_deg = deg(2.0 * std::atan(std::sqrt(rs.singular_values[1] / s1)));
  return rs;
}

void require_determined(const RotationSystem& rs, const PairCounts& counts, double min_rotation_deg,
                        double max_rotation_deg, const std::string& who, const std::string& frame) {
  if (rs.rank >= 2) return;
  std::ostringstream os;
  os.precision(4);
  if (counts.used >= 2 && rs.rank == 0) {
    os << who << ": none of the " << counts.used << " usable motions rotates (the rotation system is zero, rank 0 of 3; "
       << "needs >= 2: two motions about non-parallel axes); add poses that rotate about at least two different axes ("
       << frame << ")";
  } else if (counts.used < 2) {
    os << who << ": only " << counts.used << " of " << counts.total << " motions are usable ("
       << counts.skipped_small_rotation << " rotate less than " << min_rotation_deg << " deg, "
       << counts.skipped_near_180 << " more than " << max_rotation_deg
       << " deg), so the rotation system has rank " << rs.rank
       << " of 3 (needs >= 2: two motions about non-parallel axes); add poses that rotate by more than "
       << min_rotation_deg << " deg about at least two different axes (" << frame << ")";
  } else {
    // A direction perpendicular to the dominant axis to suggest.
    const Eigen::Vector3d n = rs.dominant_axis;
    Eigen::Index least = 0;
    n.cwiseAbs().minCoeff(&least);
    const Eigen::Vector3d e = Eigen::Vector3d::Unit(least);
    const Eigen::Vector3d perp = (e - e.dot(n) * n).normalized();
    os << who << ": all " << counts.used << " usable rotation axes are parallel to " << format_vector(n) << " ("
       << frame << ") within " << rs.axis_spread_deg << " deg, so the rotation system has rank " << rs.rank
       << " of 3 (needs >= 2) and the rotation about that axis is undetermined; add poses that rotate about an "
       << "axis perpendicular to it, e.g. " << format_vector(perp);
  }
  throw DegenerateGeometryError(os.str());
}

void require_consistent_angles(const PairCounts& counts, double max_mismatch_deg, double max_screw_mm,
                               const std::string& who, const std::string& hint) {
  std::ostringstream os;
  os.precision(4);
  if (counts.angle_mismatch_median_deg > max_mismatch_deg) {
    os << who << ": the rotation angles of the two sides of the motions differ by " << counts.angle_mismatch_median_deg
       << " deg (median; max " << counts.angle_mismatch_max_deg << " deg) although A = X B X^-1 keeps the angle; noise "
       << "does not do that (limit " << max_mismatch_deg << " deg). " << hint;
  } else if (counts.screw_mismatch_median_mm > max_screw_mm) {
    os << who << ": the translations along the rotation axes of the two sides of the motions differ by "
       << counts.screw_mismatch_median_mm << " mm (median of |q_A.t_A - q_B.t_B|; max " << counts.screw_mismatch_max_mm
       << " mm) although A = X B X^-1 keeps them; noise does not do that (limit " << max_screw_mm << " mm). " << hint;
  } else {
    return;
  }
  throw std::invalid_argument(os.str());
}

void check_refine_options(const RefineOptions& refine) {
  if (!(refine.rotation_scale_mm > 0.0) || !std::isfinite(refine.rotation_scale_mm)) {
    throw std::invalid_argument("refine: rotation_scale_mm must be finite and > 0");
  }
  if (!(refine.loss_scale_mm > 0.0) || !std::isfinite(refine.loss_scale_mm)) {
    throw std::invalid_argument("refine: loss_scale_mm must be finite and > 0");
  }
  if (refine.max_iterations < 1) throw std::invalid_argument("refine: max_iterations must be >= 1");
  if (!(refine.outlier_threshold > 0.0) || !std::isfinite(refine.outlier_threshold)) {
    throw std::invalid_argument("refine: outlier_threshold must be finite and > 0 (sigma units)");
  }
  if (refine.noise_rounds < 1) throw std::invalid_argument("refine: noise_rounds must be >= 1");
}

void check_options(const AxxbOptions& options) {
  check_angles(options.min_rotation_deg, options.max_rotation_deg, options.min_axis_spread_deg,
               options.max_angle_mismatch_deg, options.max_screw_mismatch_mm, options.rigidity_tolerance);
  check_refine_options(options.refine);
}

void check_angles(double min_rotation_deg, double max_rotation_deg, double min_axis_spread_deg,
                  double max_mismatch_deg, double max_screw_mm, double rigidity_tolerance) {
  if (!(max_screw_mm > 0.0)) throw std::invalid_argument("max_screw_mismatch_mm must be > 0 (inf disables)");
  if (!(min_rotation_deg >= 0.0) || !(max_rotation_deg <= 180.0) || !(min_rotation_deg < max_rotation_deg)) {
    std::ostringstream os;
    os << "rotation limits must satisfy 0 <= min_rotation_deg < max_rotation_deg <= 180, got " << min_rotation_deg
       << " and " << max_rotation_deg;
    throw std::invalid_argument(os.str());
  }
  if (!(min_axis_spread_deg > 0.0 && min_axis_spread_deg < 90.0)) {
    throw std::invalid_argument("min_axis_spread_deg must be in (0, 90)");
  }
  if (!(max_mismatch_deg > 0.0)) throw std::invalid_argument("max_angle_mismatch_deg must be > 0 (inf disables)");
  if (!(rigidity_tolerance > 0.0)) throw std::invalid_argument("rigidity_tolerance must be > 0");
}

namespace {

// Solves the symmetric positive (semi)definite normal equations N x = r after Jacobi scaling;
// refuses a rank-deficient system.
template <int Size>
Eigen::Matrix<double, Size, 1> solve_normal(const Eigen::Matrix<double, Size, Size>& N,
                                            const Eigen::Matrix<double, Size, 1>& r, const char* who) {
  Eigen::Matrix<double, Size, 1> d = N.diagonal();
  if (!(d.minCoeff() > 0.0)) {
    throw DegenerateGeometryError(std::string(who) + ": the linear system has an unknown that no equation constrains");
  }
  d = d.cwiseSqrt().cwiseInverse();
  const Eigen::Matrix<double, Size, Size> Ns = d.asDiagonal() * N * d.asDiagonal();
  Eigen::LDLT<Eigen::Matrix<double, Size, Size>> ldlt(Ns);
  const auto D = ldlt.vectorD().cwiseAbs();
  if (ldlt.info() != Eigen::Success || !(D.minCoeff() > 1e-13 * D.maxCoeff())) {
    std::ostringstream os;
    os << who << ": the linear system is rank-deficient (pivot ratio " << D.minCoeff() / D.maxCoeff()
       << "); the motions do not determine the transform";
    throw DegenerateGeometryError(os.str());
  }
  return d.asDiagonal() * ldlt.solve(d.asDiagonal() * r);
}

// (R_a − I) t = R tb − ta over all motions, least squares (Tsai eq. 15; Park, Horaud).
Eigen::Vector3d translation_given_rotation(const MotionSource& motions, const Eigen::Matrix3d& R) {
  Eigen::Matrix3d N = Eigen::Matrix3d::Zero();
  Eigen::Vector3d r = Eigen::Vector3d::Zero();
  motions([&](const Motion& m) {
    const Eigen::Matrix3d C = m.Ra - Eigen::Matrix3d::Identity();
    N.noalias() += C.transpose() * C;
    r.noalias() += C.transpose() * (R * m.tb - m.ta);
  });
  return solve_normal<3>(N, r, "translation of X");
}

Eigen::Isometry3d make_isometry(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = t;
  return T;
}

// The solves of the normal equations, shared by the per-motion sums below and axxb_from_sums.
Eigen::Isometry3d andreff1999_solve(const Eigen::Matrix<double, 12, 12>& N, const Eigen::Matrix<double, 12, 1>& r);
Eigen::Isometry3d daniilidis1999_solve(const Eigen::Matrix<double, 8, 8>& N);

// Daniilidis 1999: one motion's 6 x 8 block of the dual-quaternion system, from the
// vector parts a, b of the rotation quaternions and ap, bp of the dual parts; shared by the
// per-motion sum and the all-pairs moments.
void daniilidis1999_rows(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& ap,
                         const Eigen::Vector3d& bp, Eigen::Matrix<double, 6, 8>& T) {
  T.block<3, 1>(0, 0) = a - b;
  T.block<3, 3>(0, 1) = skew(a + b);
  T.block<3, 1>(3, 0) = ap - bp;
  T.block<3, 3>(3, 1) = skew(ap + bp);
  T.block<3, 1>(3, 4) = a - b;
  T.block<3, 3>(3, 5) = skew(a + b);
}

Eigen::Matrix3d tsai1989_rotation(const Eigen::Matrix3d& N, const Eigen::Vector3d& r) {
  const Eigen::Vector3d p = solve_normal<3>(N, r, "tsai1989 rotation");
  return Eigen::Quaterniond(1.0, p.x(), p.y(), p.z()).normalized().toRotationMatrix();
}

// Tsai & Lenz 1989: with P = 2 sin(θ/2) n, skew(P_a + P_b) P' = P_b − P_a (eq. 12), then
// q_X ∝ (1, P') (eq. 14), and the translation from eq. 15.
Eigen::Isometry3d tsai1989(const MotionSource& motions) {
  Eigen::Matrix3d N = Eigen::Matrix3d::Zero();
  Eigen::Vector3d r = Eigen::Vector3d::Zero();
  motions([&](const Motion& m) {
    const Eigen::Vector3d pa = 2.0 * m.qa.vec(), pb = 2.0 * m.qb.vec();
    const Eigen::Vector3d s = pa + pb, d = pb - pa;
    N.noalias() += s.squaredNorm() * Eigen::Matrix3d::Identity() - s * s.transpose();  // skew(s)ᵀ skew(s)
    r.noalias() += d.cross(s);                                                        // skew(s)ᵀ d
  });
  const Eigen::Matrix3d R = tsai1989_rotation(N, r);
  return make_isometry(R, translation_given_rotation(motions, R));
}

// Park & Martin 1994: maximise Σ α_kᵀ R β_k; R = (MᵀM)^(-1/2) Mᵀ with M = Σ β αᵀ, computed as the
// nearest rotation to Mᵀ (identical when det M > 0, and still a rotation when M has rank 2).
Eigen::Isometry3d park1994(const MotionSource& motions) {
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  motions([&](const Motion& m) { M.noalias() += m.beta * m.alpha.transpose(); });
  const Eigen::Matrix3d R = nearest_rotation(M.transpose());
  return make_isometry(R, translation_given_rotation(motions, R));
}

Eigen::Matrix3d horaud1995_rotation(const Eigen::Matrix4d& S) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(S);
  const Eigen::Vector4d q = eig.eigenvectors().col(0);
  return Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix();
}

// Horaud & Dornaika 1995: min Σ ‖q_a q − q q_b‖² = qᵀ [Σ (Q(q_a) − W(q_b))ᵀ (Q(q_a) − W(q_b))] q over
// unit q: the eigenvector of the smallest eigenvalue. Quaternions (w, x, y, z), all with w >= 0.
Eigen::Isometry3d horaud1995(const MotionSource& motions) {
  Eigen::Matrix4d S = Eigen::Matrix4d::Zero();
  motions([&](const Motion& m) {
    const Eigen::Quaterniond& a = m.qa;
    const Eigen::Quaterniond& b = m.qb;
    Eigen::Matrix4d Q, W;
    Q << a.w(), -a.x(), -a.y(), -a.z(),  //
        a.x(), a.w(), -a.z(), a.y(),     //
        a.y(), a.z(), a.w(), -a.x(),     //
        a.z(), -a.y(), a.x(), a.w();
    W << b.w(), -b.x(), -b.y(), -b.z(),  //
        b.x(), b.w(), b.z(), -b.y(),     //
        b.y(), -b.z(), b.w(), b.x(),     //
        b.z(), b.y(), -b.x(), b.w();
    const Eigen::Matrix4d D = Q - W;
    S.noalias() += D.transpose() * D;
  });
  const Eigen::Matrix3d R = horaud1995_rotation(S);
  return make_isometry(R, translation_given_rotation(motions, R));
}

// Andreff, Horaud & Espiau 1999 (eq. 10): [I9 − R_a ⊗ R_b, 0; I3 ⊗ t_bᵀ, I3 − R_a] [vec(R); t] = [0; t_a]
// with vec row-major, solved jointly in least squares; R is then orthonormalised (eq. 15) and t kept
// from the joint solution (as OpenCV does). Accumulated as 12x12 normal equations.
Eigen::Isometry3d andreff1999(const MotionSource& motions) {
  using Mat12 = Eigen::Matrix<double, 12, 12>;
  using Vec12 = Eigen::Matrix<double, 12, 1>;
  Eigen::Matrix<double, 9, 9> K = Eigen::Matrix<double, 9, 9>::Zero();  // Σ R_a ⊗ R_b
  Eigen::Matrix<double, 9, 9> KK = Eigen::Matrix<double, 9, 9>::Zero();  // Σ (R_a ⊗ R_b)ᵀ(R_a ⊗ R_b)
  Eigen::Matrix3d TT = Eigen::Matrix3d::Zero();                          // Σ t_b t_bᵀ
  Eigen::Matrix<double, 9, 3> Nrt = Eigen::Matrix<double, 9, 3>::Zero();
  Eigen::Matrix3d Ntt = Eigen::Matrix3d::Zero();
  Eigen::Matrix<double, 9, 1> rr = Eigen::Matrix<double, 9, 1>::Zero();
  Eigen::Vector3d rt = Eigen::Vector3d::Zero();
  double n = 0.0;
  motions([&](const Motion& m) {
    n += 1.0;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) K.block<3, 3>(3 * i, 3 * j).noalias() += m.Ra(i, j) * m.Rb;
    TT.noalias() += m.tb * m.tb.transpose();
    // (R_a ⊗ R_b)ᵀ(R_a ⊗ R_b) = R_aᵀR_a ⊗ R_bᵀR_b: I for exact rotations, kept for inputs within the
    // rigidity tolerance so that the normal equations are those of the stated least squares.
    const Eigen::Matrix3d Ma = m.Ra.transpose() * m.Ra, Mb = m.Rb.transpose() * m.Rb;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) KK.block<3, 3>(3 * i, 3 * j).noalias() += Ma(i, j) * Mb;
    const Eigen::Matrix3d C = Eigen::Matrix3d::Identity() - m.Ra;
    for (int i = 0; i < 3; ++i) {
      Nrt.block<3, 3>(3 * i, 0).noalias() += m.tb * C.row(i);
      rr.segment<3>(3 * i).noalias() += m.ta[i] * m.tb;
    }
    Ntt.noalias() += C.transpose() * C;
    rt.noalias() += C.transpose() * m.ta;
  });
  Mat12 N = Mat12::Zero();
  N.topLeftCorner<9, 9>() = n * Eigen::Matrix<double, 9, 9>::Identity() - K - K.transpose() + KK;
  for (int i = 0; i < 3; ++i) N.block<3, 3>(3 * i, 3 * i) += TT;
  N.topRightCorner<9, 3>() = Nrt;
  N.bottomLeftCorner<3, 9>() = Nrt.transpose();
  N.bottomRightCorner<3, 3>() = Ntt;
  Vec12 r;
  r << rr, rt;
  return andreff1999_solve(N, r);
}

Eigen::Isometry3d andreff1999_solve(const Eigen::Matrix<double, 12, 12>& N, const Eigen::Matrix<double, 12, 1>& r) {
  const Eigen::Matrix<double, 12, 1> x = solve_normal<12>(N, r, "andreff1999");
  Eigen::Matrix3d Rraw;
  Rraw << x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8];
  return make_isometry(normalize_rotation(Rraw, "andreff1999"), x.segment<3>(9));
}

// Daniilidis 1999: with dual quaternions (q, q'), q' = ½ (0, t) q, every motion gives
// [a − b, [a + b]×, 0, 0; a' − b', [a' + b']×, a − b, [a + b]×] (q; q') = 0 (eq. 31); the solution lies in
// the 2-D null space spanned by the two smallest right singular vectors, fixed by |q| = 1, qᵀq' = 0
// (eqs. 34, 35). The singular vectors come from the 8x8 normal matrix.
Eigen::Isometry3d daniilidis1999(const MotionSource& motions) {
  using Mat8 = Eigen::Matrix<double, 8, 8>;
  Mat8 N = Mat8::Zero();
  Eigen::Matrix<double, 6, 8> T = Eigen::Matrix<double, 6, 8>::Zero();
  motions([&](const Motion& m) {
    const Eigen::Vector3d a = m.qa.vec(), b = m.qb.vec();
    const Eigen::Quaterniond ta(0.0, m.ta.x(), m.ta.y(), m.ta.z()), tb(0.0, m.tb.x(), m.tb.y(), m.tb.z());
    const Eigen::Vector3d ap = 0.5 * (ta * m.qa).vec(), bp = 0.5 * (tb * m.qb).vec();
    daniilidis1999_rows(a, b, ap, bp, T);
    N.noalias() += T.transpose() * T;
  });
  return daniilidis1999_solve(N);
}

Eigen::Isometry3d daniilidis1999_solve(const Eigen::Matrix<double, 8, 8>& N) {
  using Mat8 = Eigen::Matrix<double, 8, 8>;
  Eigen::SelfAdjointEigenSolver<Mat8> eig(N);
  const Eigen::Matrix<double, 8, 1> w1 = eig.eigenvectors().col(1), w2 = eig.eigenvectors().col(0);
  const Eigen::Vector4d u1 = w1.head<4>(), v1 = w1.tail<4>(), u2 = w2.head<4>(), v2 = w2.tail<4>();
  // qᵀq' = λᵀ M λ = 0 with M = [u1ᵀv1, (u1ᵀv2 + u2ᵀv1)/2; ·, u2ᵀv2] (eq. 34): the two null directions of
  // this indefinite 2x2 form, from its eigenvectors (stable even when a basis vector is nearly (0, q),
  // where the ratio form s = λ1/λ2 of eq. 35 divides by a rounding error). Of the two, the one with the
  // larger |q|/|λ| is the solution (the other has q ≈ 0); then |q| = 1 (eq. 35).
  Eigen::Matrix2d M;
  M << u1.dot(v1), 0.5 * (u1.dot(v2) + u2.dot(v1)), 0.5 * (u1.dot(v2) + u2.dot(v1)), u2.dot(v2);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> form(M);
  const double mu1 = std::min(form.eigenvalues()[0], 0.0), mu2 = std::max(form.eigenvalues()[1], 0.0);
  const Eigen::Vector2d e1 = form.eigenvectors().col(0), e2 = form.eigenvectors().col(1);
  const double x = std::sqrt(mu2), y = std::sqrt(-mu1);
  Eigen::Vector2d best = Eigen::Vector2d::Zero();
  double best_norm = -1.0;
  for (double sign : {1.0, -1.0}) {
    Eigen::Vector2d l = x * e1 + sign * y * e2;
    if (!(l.norm() > 0.0)) l = e1;  // M = 0: every direction satisfies the constraint
    l.normalize();
    const double qn = (l[0] * u1 + l[1] * u2).norm();
    if (qn > best_norm) {
      best_norm = qn;
      best = l;
    }
  }
  if (!(best_norm > 0.0)) throw DegenerateGeometryError("daniilidis1999: the null space does not determine X");
  const double lambda1 = best[0] / best_norm, lambda2 = best[1] / best_norm;
  const Eigen::Vector4d q = lambda1 * u1 + lambda2 * u2, qp = lambda1 * v1 + lambda2 * v2;
  const Eigen::Quaterniond qr(q[0], q[1], q[2], q[3]), qd(qp[0], qp[1], qp[2], qp[3]);
  const Eigen::Vector3d t = 2.0 * (qd * qr.conjugate()).vec();
  return make_isometry(qr.normalized().toRotationMatrix(), t);
}

}  // namespace

// The motion of parts computed elsewhere (quaternion products instead of matrix conversions).
Motion motion_from_parts(const Eigen::Matrix3d& Ra, const Eigen::Vector3d& ta, Eigen::Quaterniond qa,
                         const Eigen::Matrix3d& Rb, const Eigen::Vector3d& tb, Eigen::Quaterniond qb) {
  Motion m;
  m.Ra = Ra;
  m.ta = ta;
  m.Rb = Rb;
  m.tb = tb;
  auto parts = [](Eigen::Quaterniond& q, double& angle, Eigen::Vector3d& rotvec) {
    if (q.w() < 0.0) q.coeffs() = -q.coeffs();
    const double s = q.vec().norm();
    angle = 2.0 * std::atan2(s, q.w());
    rotvec = (s > 1e-300 ? angle / s : 2.0 / q.w()) * q.vec();
  };
  parts(qa, m.angle_a, m.alpha);
  parts(qb, m.angle_b, m.beta);
  m.qa = qa;
  m.qb = qb;
  return m;
}

PairStream::PairStream(const Poses& A, const Poses& Bp, bool consecutive, double min_rotation_deg,
                       double max_rotation_deg)
    : consecutive_(consecutive), lo_(rad(min_rotation_deg)), hi_(rad(max_rotation_deg)) {
  const std::size_t n = A.size();
  a_.resize(n);
  b_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    a_[i] = {A[i].linear(), A[i].translation(), Eigen::Quaterniond(A[i].linear()).normalized()};
    b_[i] = {Bp[i].linear(), Bp[i].translation(), Eigen::Quaterniond(Bp[i].linear()).normalized()};
  }
  const std::size_t total = consecutive ? n - 1 : n * (n - 1) / 2;
  // The mismatch medians come from every motion up to kMedianSample of them, else from a systematic
  // sample of about that many, so that memory stays O(N).
  constexpr std::size_t kMedianSample = std::size_t{1} << 20;
  const std::size_t stride = (total + kMedianSample - 1) / kMedianSample;
  std::vector<double> mismatch, screw;
  counts.total = static_cast<int>(std::min<std::size_t>(total, static_cast<std::size_t>(std::numeric_limits<int>::max())));
  std::size_t used = 0;
  visit_all([&](const Motion& m) {
    if (m.angle_a < lo_ || m.angle_b < lo_) {
      ++counts.skipped_small_rotation;
      return;
    }
    if (m.angle_a > hi_ || m.angle_b > hi_) {
      ++counts.skipped_near_180;
      return;
    }
    scatter.noalias() += m.alpha * m.alpha.transpose();
    if (used++ % stride == 0) {
      mismatch.push_back(std::abs(m.angle_a - m.angle_b));
      screw.push_back(std::abs(m.qa.vec().dot(m.ta) - m.qb.vec().dot(m.tb)));
    }
  });
  counts.used = static_cast<int>(std::min<std::size_t>(used, static_cast<std::size_t>(std::numeric_limits<int>::max())));
  if (!mismatch.empty()) {
    counts.angle_mismatch_max_deg = deg(*std::max_element(mismatch.begin(), mismatch.end()));
    counts.angle_mismatch_median_deg = deg(median_of(mismatch));
    counts.screw_mismatch_max_mm = *std::max_element(screw.begin(), screw.end());
    counts.screw_mismatch_median_mm = median_of(screw);
  }
}

void PairStream::visit_all(const MotionVisitor& visit) const {
  const std::size_t n = a_.size();
  // Pair (i, j): A = A_j⁻¹ A_i, B = B'_j B'_i⁻¹.
  auto pair = [&](std::size_t i, std::size_t j) {
    const Side &ai = a_[i], &aj = a_[j], &bi = b_[i], &bj = b_[j];
    const Eigen::Matrix3d Ra = aj.R.transpose() * ai.R;
    const Eigen::Vector3d ta = aj.R.transpose() * (ai.t - aj.t);
    const Eigen::Matrix3d Rb = bj.R * bi.R.transpose();
    const Eigen::Vector3d tb = bj.t - Rb * bi.t;
    visit(motion_from_parts(Ra, ta, aj.q.conjugate() * ai.q, Rb, tb, bj.q * bi.q.conjugate()));
  };
  if (consecutive_) {
    for (std::size_t i = 0; i + 1 < n; ++i) pair(i, i + 1);
  } else {
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t j = i + 1; j < n; ++j) pair(i, j);
  }
}

void PairStream::operator()(const MotionVisitor& visit) const {
  visit_all([&](const Motion& m) {
    if (m.angle_a < lo_ || m.angle_b < lo_ || m.angle_a > hi_ || m.angle_b > hi_) return;
    visit(m);
  });
}

Eigen::Isometry3d axxb_closed_form(AxxbMethod method, const std::vector<Motion>& motions) {
  return axxb_closed_form(method, MotionSource([&motions](const MotionVisitor& visit) {
                            for (const Motion& m : motions) visit(m);
                          }));
}

Eigen::Isometry3d axxb_closed_form(AxxbMethod method, const MotionSource& motions) {
  switch (method) {
    case AxxbMethod::Tsai1989: return tsai1989(motions);
    case AxxbMethod::Park1994: return park1994(motions);
    case AxxbMethod::Horaud1995: return horaud1995(motions);
    case AxxbMethod::Andreff1999: return andreff1999(motions);
    case AxxbMethod::Daniilidis1999: return daniilidis1999(motions);
  }
  throw std::invalid_argument("unknown AX = XB method");
}

namespace {

// Σ DᵀD and Σ Dᵀh over the motions for a design D(x) (Rows x Unknowns) and right side h(x) linear in a
// motion's terms x, from their second moments G = Σ x xᵀ: Σ_kl G_kl D(e_k)ᵀ D(e_l).
template <int Rows, int Unknowns, int Terms, typename Design>
void normal_from_gram(const Eigen::Matrix<double, Terms, Terms>& G, const Design& design,
                      Eigen::Matrix<double, Unknowns, Unknowns>& N, Eigen::Matrix<double, Unknowns, 1>& r) {
  std::vector<Eigen::Matrix<double, Rows, Unknowns>> D(Terms);
  std::vector<Eigen::Matrix<double, Rows, 1>> h(Terms);
  for (int k = 0; k < Terms; ++k) {
    D[static_cast<std::size_t>(k)].setZero();
    h[static_cast<std::size_t>(k)].setZero();
    design(Eigen::Matrix<double, Terms, 1>::Unit(k), D[static_cast<std::size_t>(k)], h[static_cast<std::size_t>(k)]);
  }
  N.setZero();
  r.setZero();
  for (int k = 0; k < Terms; ++k) {
    const auto& Dk = D[static_cast<std::size_t>(k)];
    if (Dk.isZero(0.0)) continue;
    for (int l = 0; l < Terms; ++l) {
      const double g = G(k, l);
      if (g == 0.0) continue;
      N.noalias() += g * Dk.transpose() * D[static_cast<std::size_t>(l)];
      r.noalias() += g * Dk.transpose() * h[static_cast<std::size_t>(l)];
    }
  }
}

using MotionTerms = Eigen::Matrix<double, kMotionTerms, 1>;
using QuaternionTerms = Eigen::Matrix<double, kQuaternionTerms, 1>;

// Terms of AllPairSums::motion_gram: R_a(a, b) = x[3a + b], t_a = x[9..11], t_b = x[21..23], 1 = x[24].
Eigen::Matrix3d Ra_of(const MotionTerms& x) { return Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(x.data()); }

// translation_given_rotation from the motion moments.
Eigen::Vector3d translation_from_gram(const AllPairSums& s, const Eigen::Matrix3d& R) {
  Eigen::Matrix3d N;
  Eigen::Vector3d r;
  normal_from_gram<3, 3, kMotionTerms>(s.motion_gram, [&](const MotionTerms& x, Eigen::Matrix3d& C, Eigen::Vector3d& h) {
    C = Ra_of(x) - x[24] * Eigen::Matrix3d::Identity();
    h = R * x.segment<3>(21) - x.segment<3>(9);
  }, N, r);
  return solve_normal<3>(N, r, "translation of X");
}

}  // namespace

Eigen::Isometry3d axxb_from_sums(AxxbMethod method, const AllPairSums& s) {
  switch (method) {
    case AxxbMethod::Tsai1989: {
      Eigen::Matrix3d N;
      Eigen::Vector3d r;
      normal_from_gram<3, 3, kQuaternionTerms>(s.quaternion_gram, [](const QuaternionTerms& y, Eigen::Matrix3d& D, Eigen::Vector3d& h) {
        const Eigen::Vector3d pa = 2.0 * y.segment<3>(1), pb = 2.0 * y.segment<3>(8);
        D = skew(pa + pb);
        h = pb - pa;
      }, N, r);
      const Eigen::Matrix3d R = tsai1989_rotation(N, r);
      return make_isometry(R, translation_from_gram(s, R));
    }
    case AxxbMethod::Park1994: {
      const Eigen::Matrix3d R = nearest_rotation(s.park.transpose());
      return make_isometry(R, translation_from_gram(s, R));
    }
    case AxxbMethod::Horaud1995: {
      Eigen::Matrix4d S;
      Eigen::Vector4d unused;
      normal_from_gram<4, 4, kQuaternionTerms>(s.quaternion_gram, [](const QuaternionTerms& y, Eigen::Matrix4d& D, Eigen::Vector4d&) {
        Eigen::Matrix4d Q, W;
        Q << y[0], -y[1], -y[2], -y[3],  //
            y[1], y[0], -y[3], y[2],     //
            y[2], y[3], y[0], -y[1],     //
            y[3], -y[2], y[1], y[0];
        W << y[7], -y[8], -y[9], -y[10],  //
            y[8], y[7], y[10], -y[9],     //
            y[9], -y[10], y[7], y[8],     //
            y[10], y[9], -y[8], y[7];
        D = Q - W;
      }, S, unused);
      const Eigen::Matrix3d R = horaud1995_rotation(S);
      return make_isometry(R, translation_from_gram(s, R));
    }
    case AxxbMethod::Andreff1999: {
      // J = [I9 − R_a ⊗ R_b, 0; I3 ⊗ t_bᵀ, I3 − R_a], h = [0; t_a] (andreff1999): the part of JᵀJ that is
      // linear in the moments, then −(K + Kᵀ) + KK for the quadratic R_a ⊗ R_b.
      using Mat12 = Eigen::Matrix<double, 12, 12>;
      using Vec12 = Eigen::Matrix<double, 12, 1>;
      Mat12 N;
      Vec12 r;
      normal_from_gram<12, 12, kMotionTerms>(s.motion_gram, [](const MotionTerms& x, Mat12& J, Vec12& h) {
        J.topLeftCorner<9, 9>() = x[24] * Eigen::Matrix<double, 9, 9>::Identity();
        for (int i = 0; i < 3; ++i) J.block<1, 3>(9 + i, 3 * i) = x.segment<3>(21).transpose();
        J.bottomRightCorner<3, 3>() = x[24] * Eigen::Matrix3d::Identity() - Ra_of(x);
        h.tail<3>() = x.segment<3>(9);
      }, N, r);
      Eigen::Matrix<double, 9, 9> K;
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b)
          for (int c = 0; c < 3; ++c)
            for (int d = 0; d < 3; ++d) K(3 * a + c, 3 * b + d) = s.motion_gram(3 * a + b, 12 + 3 * c + d);
      N.topLeftCorner<9, 9>() += s.andreff_kk - K - K.transpose();
      return andreff1999_solve(N, r);
    }
    case AxxbMethod::Daniilidis1999: {
      using Mat8 = Eigen::Matrix<double, 8, 8>;
      Mat8 N;
      Eigen::Matrix<double, 8, 1> unused;
      normal_from_gram<6, 8, kQuaternionTerms>(s.quaternion_gram, [](const QuaternionTerms& y, Eigen::Matrix<double, 6, 8>& T,
                                                                     Eigen::Matrix<double, 6, 1>&) {
        const Eigen::Vector3d a = y.segment<3>(1), ap = y.segment<3>(4), b = y.segment<3>(8), bp = y.segment<3>(11);
        daniilidis1999_rows(a, b, ap, bp, T);
      }, N, unused);
      return daniilidis1999_solve(N);
    }
  }
  throw std::invalid_argument("unknown AX = XB method");
}

void discrepancy(const Eigen::Isometry3d& P, const Eigen::Isometry3d& Q, double& angle_rad, double& distance_mm) {
  const Eigen::Matrix3d dR = Q.linear().transpose() * P.linear();
  Eigen::Quaterniond q;
  Eigen::Vector3d v;
  rotation_parts(dR, q, angle_rad, v);
  distance_mm = (P.translation() - Q.translation()).norm();
}

}  // namespace detail

AxxbResult solve_axxb(const std::vector<Eigen::Isometry3d>& A, const std::vector<Eigen::Isometry3d>& B,
                      const AxxbOptions& options) {
  const std::string who = "solve_axxb(" + to_string(options.method) + ")";
  detail::check_options(options);
  if (options.refine.enabled && options.refine.model == RefineModel::MaximumLikelihood) {
    throw std::invalid_argument(who + ": the maximum-likelihood refinement models pose noise and needs the poses; "
                                "use calibrate_hand_eye (gbec.handeye), or refine model fixed-scale on motions");
  }
  detail::check_counts(A, B, 2, who, "A", "B", "motions");
  detail::check_rigid(A, "A", options.rigidity_tolerance);
  detail::check_rigid(B, "B", options.rigidity_tolerance);

  std::vector<detail::Motion> all;
  all.reserve(A.size());
  for (std::size_t k = 0; k < A.size(); ++k) all.push_back(detail::make_motion(A[k], B[k]));
  detail::MotionSet set = detail::select_motions(std::move(all), options.min_rotation_deg, options.max_rotation_deg);

  AxxbResult result;
  result.method = options.method;
  result.pairs = set.counts;
  result.used_motions = set.index;
  result.rotation_system = detail::rotation_system(set.motions, options.min_axis_spread_deg);
  detail::require_determined(result.rotation_system, set.counts, options.min_rotation_deg, options.max_rotation_deg,
                             who, "frame of A");
  detail::require_consistent_angles(set.counts, options.max_angle_mismatch_deg, options.max_screw_mismatch_mm, who,
                                    "Check that A_k and B_k are the same motion seen from the two frames "
                                    "(A_k X = X B_k), in the same order.");

  Eigen::Isometry3d X = detail::axxb_closed_form(options.method, set.motions);
  if (options.refine.enabled) {
    detail::refine_motions(set.motions, X, options.refine);
    result.refined = true;
  }
  result.transform = X;
  const Eigen::Index n = static_cast<Eigen::Index>(set.motions.size());
  result.rotation_residuals_rad.resize(n);
  result.translation_residuals_mm.resize(n);
  for (Eigen::Index k = 0; k < n; ++k) {
    const detail::Motion& m = set.motions[static_cast<std::size_t>(k)];
    Eigen::Isometry3d Am = Eigen::Isometry3d::Identity(), Bm = Eigen::Isometry3d::Identity();
    Am.linear() = m.Ra;
    Am.translation() = m.ta;
    Bm.linear() = m.Rb;
    Bm.translation() = m.tb;
    detail::discrepancy(Am * X, X * Bm, result.rotation_residuals_rad[k], result.translation_residuals_mm[k]);
  }
  return result;
}

std::string to_string(AxxbMethod method) {
  switch (method) {
    case AxxbMethod::Tsai1989: return "tsai1989";
    case AxxbMethod::Park1994: return "park1994";
    case AxxbMethod::Horaud1995: return "horaud1995";
    case AxxbMethod::Andreff1999: return "andreff1999";
    case AxxbMethod::Daniilidis1999: return "daniilidis1999";
  }
  return "unknown";
}

AxxbMethod axxb_method_from_string(const std::string& name) {
  return detail::from_name(kAxxbMethods, name, "AX = XB method");
}

}  // namespace gbec
