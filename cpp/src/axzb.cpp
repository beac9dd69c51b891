// AX = ZB (robot-world/hand-eye): Shah 2013, Li et al. 2010 and Ernst et al. 2012 (QR24).
#include <gbec/errors.hpp>
#include <gbec/handeye.hpp>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <cmath>
#include <sstream>

#include "handeye_detail.hpp"
#include "names.hpp"

namespace gbec {
namespace detail {

namespace {

template <int Size>
Eigen::Matrix<double, Size, 1> solve_normal_axzb(const Eigen::Matrix<double, Size, Size>& N,
                                                 const Eigen::Matrix<double, Size, 1>& r, const char* who) {
  Eigen::Matrix<double, Size, 1> d = N.diagonal();
  if (!(d.minCoeff() > 0.0)) {
    throw DegenerateGeometryError(std::string(who) + ": the linear system has an unknown that no equation constrains");
  }
  d = d.cwiseSqrt().cwiseInverse();
  Eigen::LDLT<Eigen::Matrix<double, Size, Size>> ldlt(d.asDiagonal() * N * d.asDiagonal());
  const auto D = ldlt.vectorD().cwiseAbs();
  if (ldlt.info() != Eigen::Success || !(D.minCoeff() > 1e-13 * D.maxCoeff())) {
    std::ostringstream os;
    os << who << ": the linear system is rank-deficient (pivot ratio " << D.minCoeff() / D.maxCoeff()
       << "); the poses do not determine X and Z";
    throw DegenerateGeometryError(os.str());
  }
  return d.asDiagonal() * ldlt.solve(d.asDiagonal() * r);
}

Eigen::Matrix<double, 3, 4> affine(const Eigen::Matrix3d& M, const Eigen::Vector3d& t) {
  Eigen::Matrix<double, 3, 4> out;
  out << M, t;
  return out;
}

// Shah 2013: R_A R_X = R_Z R_B gives (R_B ⊗ R_A) vec(R_X) = vec(R_Z) (column-major vec), so vec(R_X) and
// vec(R_Z) are the top right and left singular vectors of K = Σ R_Bi ⊗ R_Ai (σ1 = N); they are scaled
// and orthonormalised, then the translations solved in least squares.
AxzbEstimate shah2013(const Poses& A, const Poses& B) {
  using Mat9 = Eigen::Matrix<double, 9, 9>;
  Mat9 K = Mat9::Zero();
  for (std::size_t i = 0; i < A.size(); ++i) {
    const Eigen::Matrix3d Ra = A[i].linear(), Rb = B[i].linear();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) K.block<3, 3>(3 * r, 3 * c).noalias() += Rb(r, c) * Ra;
  }
  Eigen::JacobiSVD<Mat9> svd(K, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix<double, 9, 1> v = svd.matrixV().col(0);
  const Eigen::Matrix<double, 9, 1> u = svd.matrixU().col(0);
  const Eigen::Map<const Eigen::Matrix3d> Mx(v.data()), Mz(u.data());  // column-major reshape
  AxzbEstimate e;
  const Eigen::Matrix3d Rx = normalize_rotation(Mx, "shah2013"), Rz = normalize_rotation(Mz, "shah2013");
  Eigen::Vector3d tx, tz;
  solve_axzb_translations(A, B, Rz, tx, tz);
  e.X.linear() = Rx;
  e.X.translation() = tx;
  e.Z.linear() = Rz;
  e.Z.translation() = tz;
  const double dx = Mx.determinant(), dz = Mz.determinant();
  e.raw_x = affine(std::cbrt(1.0 / dx) * Mx, tx);
  e.raw_z = affine(std::cbrt(1.0 / dz) * Mz, tz);
  return e;
}

// Li, Wang & Wu 2010 (Kronecker form) = Ernst et al. 2012 (QR24): with vec row-major,
//   (R_A ⊗ I) vec(R_X) − (I ⊗ R_Bᵀ) vec(R_Z) = 0,   (I ⊗ t_Bᵀ) vec(R_Z) − R_A t_X + t_Z = t_A,
// 12 equations per pose in 24 unknowns [vec R_X, vec R_Z, t_X, t_Z], least squares via the 24x24
// normal equations (Jacobi-scaled LDLT).
// The 12 rows of pose i of the Li / QR24 system.
void rows24(const Eigen::Isometry3d& A, const Eigen::Isometry3d& B, Eigen::Matrix<double, 12, 24>& M,
            Eigen::Matrix<double, 12, 1>& b) {
  const Eigen::Matrix3d Ra = A.linear(), Rb = B.linear();
  const Eigen::Vector3d tb = B.translation();
  M.setZero();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      M.block<3, 3>(3 * r, 3 * c) = Ra(r, c) * Eigen::Matrix3d::Identity();  // R_A ⊗ I
      M(3 * r + c, 9 + 3 * r + 0) = -Rb(0, c);                                // −(I ⊗ R_Bᵀ)
      M(3 * r + c, 9 + 3 * r + 1) = -Rb(1, c);
      M(3 * r + c, 9 + 3 * r + 2) = -Rb(2, c);
    }
    M.block<1, 3>(9 + r, 9 + 3 * r) = tb.transpose();  // I ⊗ t_Bᵀ
  }
  M.block<3, 3>(9, 18) = -Ra;
  M.block<3, 3>(9, 21).setIdentity();
  b.setZero();
  b.tail<3>() = A.translation();
}

Eigen::Matrix<double, 24, 1> linear24(const Poses& A, const Poses& B, const char* who) {
  using Mat9 = Eigen::Matrix<double, 9, 9>;
  Mat9 Kxz = Mat9::Zero();  // Σ R_Aᵀ ⊗ R_Bᵀ
  Eigen::Matrix3d TT = Eigen::Matrix3d::Zero();
  Eigen::Matrix<double, 9, 3> Nz_tx = Eigen::Matrix<double, 9, 3>::Zero();
  Eigen::Matrix<double, 9, 3> Nz_tz = Eigen::Matrix<double, 9, 3>::Zero();
  Eigen::Matrix3d SRa = Eigen::Matrix3d::Zero(), SRaRa = Eigen::Matrix3d::Zero();
  Eigen::Matrix<double, 9, 1> rz = Eigen::Matrix<double, 9, 1>::Zero();
  Eigen::Vector3d rtx = Eigen::Vector3d::Zero(), rtz = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < A.size(); ++i) {
    const Eigen::Matrix3d Ra = A[i].linear(), Rb = B[i].linear();
    const Eigen::Vector3d ta = A[i].translation(), tb = B[i].translation();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) Kxz.block<3, 3>(3 * r, 3 * c).noalias() += Ra(c, r) * Rb.transpose();
    // The B side need not be orthonormal (QR24 models a non-orthogonal tracker): keep R_B R_Bᵀ.
    TT.noalias() += tb * tb.transpose() + Rb * Rb.transpose();
    SRaRa.noalias() += Ra.transpose() * Ra;
    for (int r = 0; r < 3; ++r) {
      Nz_tx.block<3, 3>(3 * r, 0).noalias() -= tb * Ra.row(r);
      Nz_tz.block<3, 1>(3 * r, r) += tb;
      rz.segment<3>(3 * r).noalias() += ta[r] * tb;
    }
    SRa += Ra;
    rtx.noalias() -= Ra.transpose() * ta;
    rtz += ta;
  }
  const double n = static_cast<double>(A.size());
  Eigen::Matrix<double, 24, 24> N = Eigen::Matrix<double, 24, 24>::Zero();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) N.block<3, 3>(3 * r, 3 * c) = SRaRa(r, c) * Eigen::Matrix3d::Identity();
  N.block<9, 9>(0, 9) = -Kxz;
  N.block<9, 9>(9, 0) = -Kxz.transpose();
  for (int r = 0; r < 3; ++r) N.block<3, 3>(9 + 3 * r, 9 + 3 * r) = TT;
  N.block<9, 3>(9, 18) = Nz_tx;
  N.block<3, 9>(18, 9) = Nz_tx.transpose();
  N.block<9, 3>(9, 21) = Nz_tz;
  N.block<3, 9>(21, 9) = Nz_tz.transpose();
  N.block<3, 3>(18, 18) = SRaRa;
  N.block<3, 3>(18, 21) = -SRa.transpose();
  N.block<3, 3>(21, 18) = -SRa;
  N.block<3, 3>(21, 21) = n * Eigen::Matrix3d::Identity();
  Eigen::Matrix<double, 24, 1> r = Eigen::Matrix<double, 24, 1>::Zero();
  r.segment<9>(9) = rz;
  r.segment<3>(18) = rtx;
  r.segment<3>(21) = rtz;
  Eigen::Matrix<double, 24, 1> x = solve_normal_axzb<24>(N, r, who);
  // One step of iterative refinement on the 12N x 24 system itself: the normal equations square its
  // condition number (translations in mm next to rotation entries), the correction restores the digits.
  Eigen::Matrix<double, 24, 1> g = Eigen::Matrix<double, 24, 1>::Zero();
  Eigen::Matrix<double, 12, 24> Ai;
  Eigen::Matrix<double, 12, 1> bi;
  for (std::size_t i = 0; i < A.size(); ++i) {
    rows24(A[i], B[i], Ai, bi);
    g.noalias() += Ai.transpose() * (bi - Ai * x);
  }
  x += solve_normal_axzb<24>(N, g, who);
  (void)n;
  return x;
}

Eigen::Matrix3d row_major(const Eigen::Matrix<double, 24, 1>& x, int offset) {
  Eigen::Matrix3d M;
  M << x[offset + 0], x[offset + 1], x[offset + 2], x[offset + 3], x[offset + 4], x[offset + 5], x[offset + 6],
      x[offset + 7], x[offset + 8];
  return M;
}

AxzbEstimate li2010(const Poses& A, const Poses& B, bool reestimate_translations) {
  const char* who = reestimate_translations ? "ernst2012" : "li2010";
  const Eigen::Matrix<double, 24, 1> x = linear24(A, B, who);
  AxzbEstimate e;
  const Eigen::Matrix3d Mx = row_major(x, 0), Mz = row_major(x, 9);
  e.raw_x = affine(Mx, x.segment<3>(18));
  e.raw_z = affine(Mz, x.segment<3>(21));
  e.X.linear() = normalize_rotation(Mx, who);
  e.Z.linear() = normalize_rotation(Mz, who);
  if (reestimate_translations) {
    Eigen::Vector3d tx, tz;
    solve_axzb_translations(A, B, e.Z.linear(), tx, tz);
    e.X.translation() = tx;
    e.Z.translation() = tz;
  } else {
    e.X.translation() = x.segment<3>(18);
    e.Z.translation() = x.segment<3>(21);
  }
  return e;
}

}  // namespace

void solve_axzb_translations(const Poses& A, const Poses& B, const Eigen::Matrix3d& Rz, Eigen::Vector3d& tx,
                             Eigen::Vector3d& tz) {
  // Rows [R_Ai, −I] [t_X; t_Z] = R_Z t_Bi − t_Ai.
  Eigen::Matrix3d SRa = Eigen::Matrix3d::Zero(), SRaRa = Eigen::Matrix3d::Zero();
  Eigen::Matrix<double, 6, 1> r = Eigen::Matrix<double, 6, 1>::Zero();
  for (std::size_t i = 0; i < A.size(); ++i) {
    const Eigen::Vector3d d = Rz * B[i].translation() - A[i].translation();
    SRa += A[i].linear();
    SRaRa.noalias() += A[i].linear().transpose() * A[i].linear();
    r.head<3>().noalias() += A[i].linear().transpose() * d;
    r.tail<3>() -= d;
  }
  const double n = static_cast<double>(A.size());
  Eigen::Matrix<double, 6, 6> N;
  N << SRaRa, -SRa.transpose(), -SRa, n * Eigen::Matrix3d::Identity();
  const Eigen::Matrix<double, 6, 1> y = solve_normal_axzb<6>(N, r, "translations of X and Z");
  tx = y.head<3>();
  tz = y.tail<3>();
}

AxzbEstimate axzb_closed_form(AxzbMethod method, const Poses& A, const Poses& B) {
  switch (method) {
    case AxzbMethod::Shah2013: return shah2013(A, B);
    case AxzbMethod::Li2010: return li2010(A, B, false);
    case AxzbMethod::Ernst2012: return li2010(A, B, true);
  }
  throw std::invalid_argument("unknown AX = ZB method");
}

std::vector<Motion> pose_pair_motions(const Poses& A, const Poses& Bp, bool consecutive) {
  const std::size_t n = A.size();
  std::vector<Eigen::Isometry3d> Ainv(n), Bpinv(n);
  for (std::size_t i = 0; i < n; ++i) {
    Ainv[i] = A[i].inverse(Eigen::Isometry);
    Bpinv[i] = Bp[i].inverse(Eigen::Isometry);
  }
  std::vector<Motion> motions;
  if (consecutive) {
    motions.reserve(n - 1);
    for (std::size_t i = 0; i + 1 < n; ++i) motions.push_back(make_motion(Ainv[i + 1] * A[i], Bp[i + 1] * Bpinv[i]));
  } else {
    motions.reserve(n * (n - 1) / 2);
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t j = i + 1; j < n; ++j) motions.push_back(make_motion(Ainv[j] * A[i], Bp[j] * Bpinv[i]));
  }
  return motions;
}

}  // namespace detail

AxzbResult solve_axzb(const std::vector<Eigen::Isometry3d>& A, const std::vector<Eigen::Isometry3d>& B,
                      const AxzbOptions& options) {
  const std::string who = "solve_axzb(" + to_string(options.method) + ")";
  detail::check_angles(0.0, 180.0, options.min_axis_spread_deg, options.max_angle_mismatch_deg,
                       options.max_screw_mismatch_mm, options.rigidity_tolerance);
  detail::check_refine_options(options.refine);
  detail::check_counts(A, B, 3, who, "A", "B", "poses");
  detail::check_rigid(A, "A", options.rigidity_tolerance);
  detail::check_rigid(B, "B", options.rigidity_tolerance);

  // Identifiability and consistency from the pose pairs (0, j): A_j⁻¹ A_0 = X (B_j⁻¹ B_0) X⁻¹.
  std::vector<detail::Motion> star;
  star.reserve(A.size() - 1);
  const Eigen::Isometry3d B0 = B[0];
  for (std::size_t j = 1; j < A.size(); ++j) {
    star.push_back(detail::make_motion(A[j].inverse(Eigen::Isometry) * A[0], B[j].inverse(Eigen::Isometry) * B0));
  }
  detail::MotionSet set = detail::select_motions(std::move(star), 0.0, 180.0);
  AxzbResult result;
  result.method = options.method;
  result.pairs = set.counts;
  result.rotation_system = detail::rotation_system(set.motions, options.min_axis_spread_deg);
  detail::require_determined(result.rotation_system, set.counts, 0.0, 180.0, who, "frame of X");
  detail::require_consistent_angles(set.counts, options.max_angle_mismatch_deg, options.max_screw_mismatch_mm, who,
                                    "Check that A_i X = Z B_i holds for every pose i: B_i must not be inverted "
                                    "and the poses must be in the same order.");

  detail::AxzbEstimate e = detail::axzb_closed_form(options.method, A, B);
  result.raw_x = e.raw_x;
  result.raw_z = e.raw_z;
  result.non_orthogonality_x = detail::non_orthogonality(e.raw_x.leftCols<3>());
  result.non_orthogonality_z = detail::non_orthogonality(e.raw_z.leftCols<3>());
  if (options.refine.enabled) {
    const detail::Poses identity(A.size(), Eigen::Isometry3d::Identity());
    if (options.refine.model == RefineModel::FixedScale) {
      detail::refine_pose_chain(A, identity, B, e.X, e.Z, options.refine);
    } else {
      const detail::MlRefinement ml = detail::refine_maximum_likelihood(A, identity, B, false, e.X, e.Z, options.refine);
      e.X = ml.X;
      e.Z = ml.Z;
      result.covariance_x = ml.covariance.topLeftCorner<6, 6>();
      result.covariance_z = ml.covariance.bottomRightCorner<6, 6>();
      result.noise = ml.noise;
      result.kept_start = ml.kept_start;
      result.robot_translation_scale = ml.robot_scale;
      result.robot_translation_scale_sigma = ml.robot_scale_sigma;
    }
    result.refined = true;
  }
  result.transform_x = e.X;
  result.transform_z = e.Z;
  const Eigen::Index n = static_cast<Eigen::Index>(A.size());
  result.rotation_residuals_rad.resize(n);
  result.translation_residuals_mm.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const std::size_t k = static_cast<std::size_t>(i);
    detail::discrepancy(A[k] * e.X, e.Z * B[k], result.rotation_residuals_rad[i], result.translation_residuals_mm[i]);
  }
  return result;
}

std::string to_string(AxzbMethod method) {
  switch (method) {
    case AxzbMethod::Shah2013: return "shah2013";
    case AxzbMethod::Li2010: return "li2010";
    case AxzbMethod::Ernst2012: return "ernst2012";
  }
  return "unknown";
}

AxzbMethod axzb_method_from_string(const std::string& name) {
  static_assert(kAxzbMethods.back() == AxzbMethod::Ernst2012, "the message's (QR24) follows ernst2012");
  return detail::from_name(kAxzbMethods, name, "AX = ZB method", " (QR24)");
}

}  // namespace gbec
