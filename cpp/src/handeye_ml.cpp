// The maximum-likelihood hand-eye refinement (RefineModel::MaximumLikelihood): a first-order pose-noise
// model of both sides, its variances estimated from the residuals (Fisher scoring), whitened and
// robust Ceres solves on SE(3) x SE(3), and the covariance of the result.
#include <gbec/errors.hpp>
#include <gbec/handeye.hpp>

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <sstream>

#include "ceres_solve.hpp"
#include "handeye_costs.hpp"
#include "handeye_detail.hpp"

namespace gbec {
namespace detail {

namespace {

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat12 = Eigen::Matrix<double, 12, 12>;

// χ²₆ at 99.9 %: poses beyond it are left out of the noise estimate.
// Residual degrees of freedom (6N − 12) per estimated variance component below which the model falls
// back to a coarser level: with fewer, variance components trade off against each other and
// collapse, and the reported covariance becomes over-confident (bench_handeye_refine, few-poses).
constexpr int kDofPerComponent = 20;
constexpr double kChi2_6_999 = 22.4577;
constexpr double kChi2_1_999 = 10.8276;  // χ²₁ at 99.9 %: the score test of a robot translation scale
// Smallest variances the estimate may return (rad², mm²), so that noise-free data keep Σ_i definite.
constexpr double kFloorVariance = 1e-20;

// Adjoint of T = (R, t) for twists ordered [φ; ρ]: T exp(ξ) T⁻¹ = exp(Ad ξ).
Mat6 adjoint(const Eigen::Isometry3d& T) {
  Mat6 ad = Mat6::Zero();
  const Eigen::Matrix3d R = T.linear();
  ad.topLeftCorner<3, 3>() = R;
  ad.bottomRightCorner<3, 3>() = R;
  ad.bottomLeftCorner<3, 3>() = skew(T.translation()) * R;
  return ad;
}

// From the reported perturbation [φ; ρ] (R → exp(φ×) R, t → t + ρ) to the left twist.
Mat6 twist_of_perturbation(const Eigen::Vector3d& t) {
  Mat6 m = Mat6::Identity();
  m.bottomLeftCorner<3, 3>() = skew(t);
  return m;
}

// [angle_axis(R_E); t_E] of E = (Z D)⁻¹ (A X C).
Vec6 chain_residual(const Eigen::Isometry3d& A, const Eigen::Isometry3d& C, const Eigen::Isometry3d& D,
                    const Eigen::Isometry3d& X, const Eigen::Isometry3d& Z) {
  const Eigen::Isometry3d E = (Z * D).inverse(Eigen::Isometry) * (A * X * C);
  Eigen::Quaterniond q;
  double angle = 0.0;
  Eigen::Vector3d rotvec;
  rotation_parts(E.linear(), q, angle, rotvec);
  Vec6 r;
  r << rotvec, E.translation();
  return r;
}

// The chain of calibrate_hand_eye / solve_axzb: P_i = A_i X C_i against Q_i = Z D_i; the tracker pose
// (whose camera axes carry the per-axis translation noise) is C_i or D_i.
struct Chain {
  const Poses& A;
  const Poses& C;
  const Poses& D;
  bool tracker_in_c;
  std::size_t size() const { return A.size(); }
  const Eigen::Isometry3d& tracker(std::size_t i) const { return tracker_in_c ? C[i] : D[i]; }
};

// The Jacobian J_i (6 x 12) of pose i's residual over [δX; δZ] (the reported perturbations, see
// HandEyeResult::covariance_eff_sensor), as a twist of E_i = (Z D_i)⁻¹ (A_i X C_i).
struct PoseJacobian {
  PoseJacobian(const Eigen::Isometry3d& X, const Eigen::Isometry3d& Z)
      : X(X), Z(Z), Mx(twist_of_perturbation(X.translation())), Mz(twist_of_perturbation(Z.translation())) {}
  Eigen::Matrix<double, 6, 12> operator()(const Chain& ch, std::size_t i) const {
    Eigen::Matrix<double, 6, 12> J;
    J.leftCols<6>() = adjoint((X * ch.C[i]).inverse(Eigen::Isometry)) * Mx;
    J.rightCols<6>() = -adjoint((Z * ch.D[i]).inverse(Eigen::Isometry)) * Mz;
    return J;
  }
  Eigen::Isometry3d X, Z;
  Mat6 Mx, Mz;
};

// The variance components θ and the matrices G_k with Σ_i = Σ_k θ_k G_ik, at three levels of detail
// (the richest the residual degrees of freedom support, see kDofPerComponent):
//   2: [σ_rr², σ_rt², σ_tr², σ_tx², σ_ty², σ_tz²]  robot rotation and translation, tracker rotation,
//                                                 tracker translation per camera axis
//   1: [σ_rr², σ_rt², σ_tr², σ_t²]                 one tracker translation variance
//   0: [σ_r², σ_t²]                                one rotation and one translation variance per pose
//                                                 (reported as the tracker's)
struct NoiseModel {
  int level = 2;
  Eigen::VectorXd theta;
  /// Smallest value of each component: 1e-4 of the residuals' own variance of its kind (rotation,
  /// translation) and never below kFloorVariance, so that a noise source the data do not show keeps
  /// Σ_i definite without making the information matrix ill-conditioned.
  Eigen::VectorXd floor;
  int size() const { return level == 2 ? 6 : level == 1 ? 4 : 2; }
  bool is_rotation(int k) const { return level == 0 ? k == 0 : (k == 0 || k == 2); }

  void components(const Chain& ch, std::size_t i, const Eigen::Isometry3d& X, std::array<Mat6, 6>& G) const {
    Mat6 rot = Mat6::Zero(), tra = Mat6::Zero();
    rot.topLeftCorner<3, 3>().setIdentity();
    tra.bottomRightCorner<3, 3>().setIdentity();
    if (level == 0) {
      G[0] = rot;
      G[1] = tra;
      return;
    }
    const Mat6 Ja = adjoint((X * ch.C[i]).inverse(Eigen::Isometry));
    G[0] = Ja.leftCols<3>() * Ja.leftCols<3>().transpose();
    G[1] = Ja.rightCols<3>() * Ja.rightCols<3>().transpose();
    G[2] = rot;
    if (level == 2) {
      const Eigen::Matrix3d R = ch.tracker(i).linear();
      for (int k = 0; k < 3; ++k) {
        const Eigen::Vector3d u = R.row(k).transpose();  // R_Tᵀ e_k: camera axis k in the tracker pose's frame
        G[static_cast<std::size_t>(3 + k)].setZero();
        G[static_cast<std::size_t>(3 + k)].bottomRightCorner<3, 3>() = u * u.transpose();
      }
    } else {
      G[3] = tra;
    }
  }

  Mat6 covariance(const Chain& ch, std::size_t i, const Eigen::Isometry3d& X) const {
    std::array<Mat6, 6> G;
    components(ch, i, X, G);
    Mat6 S = Mat6::Zero();
    for (int k = 0; k < size(); ++k) S += theta[k] * G[static_cast<std::size_t>(k)];
    return S;
  }

  HandEyeNoise sigmas() const {
    HandEyeNoise n;
    if (level == 0) {
      n.tracker_rotation_rad = std::sqrt(theta[0]);
      n.tracker_translation_mm = Eigen::Vector3d::Constant(std::sqrt(theta[1]));
      return n;
    }
    n.robot_rotation_rad = std::sqrt(theta[0]);
    n.robot_translation_mm = std::sqrt(theta[1]);
    n.tracker_rotation_rad = std::sqrt(theta[2]);
    if (level == 2) {
      n.tracker_translation_mm = theta.segment<3>(3).cwiseSqrt();
    } else {
      n.tracker_translation_mm = Eigen::Vector3d::Constant(std::sqrt(theta[3]));
    }
    return n;
  }
};

// U with UᵀU = Σ⁻¹ (the whitening of a residual of covariance Σ).
Mat6 whitening(const Mat6& S) {
  const Eigen::LLT<Mat6> llt(S);
  // Σ = L Lᵀ → Σ⁻¹ = L⁻ᵀ L⁻¹, so U = L⁻¹.
  return llt.matrixL().solve(Mat6::Identity());
}

// Non-negative (>= floor) solution of F θ = q, with F possibly singular (components the data do not
// separate): active set on the components that would go below the floor, minimum-norm solve.
Eigen::VectorXd solve_variances(const Eigen::MatrixXd& F, const Eigen::VectorXd& q, const Eigen::VectorXd& floor) {
  const Eigen::Index m = q.size();
  std::vector<bool> fixed(static_cast<std::size_t>(m), false);
  Eigen::VectorXd theta = floor;
  for (Eigen::Index pass = 0; pass <= m; ++pass) {
    std::vector<Eigen::Index> free;
    for (Eigen::Index k = 0; k < m; ++k)
      if (!fixed[static_cast<std::size_t>(k)]) free.push_back(k);
    if (free.empty()) break;
    const Eigen::Index nf = static_cast<Eigen::Index>(free.size());
    Eigen::MatrixXd Ff(nf, nf);
    Eigen::VectorXd qf(nf);
    for (Eigen::Index a = 0; a < nf; ++a) {
      qf[a] = q[free[a]];
      for (Eigen::Index k = 0; k < m; ++k)
        if (fixed[static_cast<std::size_t>(k)]) qf[a] -= F(free[a], k) * floor[k];
      for (Eigen::Index b = 0; b < nf; ++b) Ff(a, b) = F(free[a], free[b]);
    }
    // Jacobi-scaled first: rotation and translation variances differ by many orders of magnitude, so
    // F's entries do too, and a relative SVD threshold on the raw F would drop the small ones.
    Eigen::VectorXd d = Ff.diagonal();
    for (Eigen::Index a = 0; a < nf; ++a) d[a] = d[a] > 0.0 ? 1.0 / std::sqrt(d[a]) : 0.0;
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(d.asDiagonal() * Ff * d.asDiagonal(), Eigen::ComputeThinU | Eigen::ComputeThinV);
    svd.setThreshold(1e-9);
    const Eigen::VectorXd x = d.asDiagonal() * svd.solve(d.asDiagonal() * qf);
    Eigen::Index worst = -1;
    for (Eigen::Index a = 0; a < nf; ++a)
      if (x[a] < floor[free[a]] && (worst < 0 || x[a] - floor[free[a]] < x[worst] - floor[free[worst]])) worst = a;
    for (Eigen::Index a = 0; a < nf; ++a) theta[free[a]] = std::max(x[a], floor[free[a]]);
    if (worst < 0) break;
    fixed[static_cast<std::size_t>(free[worst])] = true;
    theta[free[worst]] = floor[free[worst]];
  }
  return theta;
}

// The Fisher information F (m x m) of the variance components and the score-like vector q of the
// Gaussian likelihood of the residuals r_i of the poses flagged in `use`, at model.theta:
// F_kl = ½ Σ_i tr(W_i G_ik W_i G_il), q_k = ½ Σ_i r_iᵀ W_i G_ik W_i r_i (W_i = Σ_i⁻¹), so that
// F θ = q is the Fisher-scoring step of the likelihood (estimate_variances adds the REML term).
void variance_system(const Chain& ch, const std::vector<Vec6>& r, const std::vector<bool>& use,
                     const Eigen::Isometry3d& X, const NoiseModel& model, Eigen::MatrixXd& F,
                     Eigen::VectorXd& q) {
  const int m = model.size();
  F = Eigen::MatrixXd::Zero(m, m);
  q = Eigen::VectorXd::Zero(m);
  std::array<Mat6, 6> G, WG;
  for (std::size_t i = 0; i < ch.size(); ++i) {
    if (!use[i]) continue;
    model.components(ch, i, X, G);
    Mat6 S = Mat6::Zero();
    for (int k = 0; k < m; ++k) S += model.theta[k] * G[static_cast<std::size_t>(k)];
    const Eigen::LDLT<Mat6> ldlt(S);
    const Vec6 Wr = ldlt.solve(r[i]);
    for (int k = 0; k < m; ++k) {
      const auto ku = static_cast<std::size_t>(k);
      WG[ku] = ldlt.solve(G[ku]);
      q[k] += 0.5 * Wr.dot(G[ku] * Wr);
    }
    for (int k = 0; k < m; ++k)
      for (int l = k; l < m; ++l) {
        // tr(W G_k W G_l) = Σ (W G_k) ∘ (W G_l)ᵀ
        const double t = 0.5 * (WG[static_cast<std::size_t>(k)].array() *
                                WG[static_cast<std::size_t>(l)].transpose().array()).sum();
        F(k, l) += t;
        if (l != k) F(l, k) += t;
      }
  }
}

// How many variance components the data separate: the numerical rank of the Jacobi-scaled F (e.g.
// marker in hand, the robot translation variance acts exactly as the sum of the tracker's per-axis
// ones, so they count once).
int identifiable_components(const Eigen::MatrixXd& F) {
  Eigen::VectorXd d = F.diagonal();
  for (Eigen::Index a = 0; a < d.size(); ++a) d[a] = d[a] > 0.0 ? 1.0 / std::sqrt(d[a]) : 0.0;
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(d.asDiagonal() * F * d.asDiagonal());
  svd.setThreshold(1e-9);
  return static_cast<int>(svd.rank());
}

// Σ_i w_i J_iᵀ Σ_i⁻¹ J_i over [δX; δZ] (defined below).
Mat12 information(const Chain& ch, const NoiseModel& model, const Eigen::Isometry3d& X, const Eigen::Isometry3d& Z,
                  const std::vector<double>& weight);

// What fitting the 12 transform parameters takes from each variance component's residuals (REML):
// E[r_iᵀ W_i G_ik W_i r_i] summed over the poses in `use` is Σ_i tr(W_i G_ik) − λ_k with
// λ_k = Σ_i tr(W_i J_i Φ J_iᵀ W_i G_ik), Φ = (Σ_i J_iᵀ W_i J_i)⁻¹ (a pseudo-inverse: directions the
// poses leave free take nothing), and Σ_k θ_k λ_k = rank Φ = 12 for a determined fit. A pose that
// pins the transforms (few poses, one far from the others) leaves residuals smaller than its noise;
// λ says by how much, per component.
Eigen::VectorXd fitted_share(const Chain& ch, const std::vector<bool>& use, const Eigen::Isometry3d& X,
                             const Eigen::Isometry3d& Z, const NoiseModel& model) {
  const int m = model.size();
  std::vector<double> unit(ch.size());
  for (std::size_t i = 0; i < ch.size(); ++i) unit[i] = use[i] ? 1.0 : 0.0;
  const Mat12 H = information(ch, model, X, Z, unit);
  // Jacobi-scaled pseudo-inverse (rotation and translation entries differ by orders of magnitude).
  Eigen::Matrix<double, 12, 1> d = H.diagonal();
  for (int a = 0; a < 12; ++a) d[a] = d[a] > 0.0 ? 1.0 / std::sqrt(d[a]) : 0.0;
  const Eigen::SelfAdjointEigenSolver<Mat12> eig(d.asDiagonal() * H * d.asDiagonal());
  Eigen::Matrix<double, 12, 1> inv = Eigen::Matrix<double, 12, 1>::Zero();
  const double largest = eig.eigenvalues()[11];
  for (int a = 0; a < 12; ++a) {
    if (eig.eigenvalues()[a] > 1e-12 * largest) inv[a] = 1.0 / eig.eigenvalues()[a];
  }
  const Mat12 Phi = d.asDiagonal() * eig.eigenvectors() * inv.asDiagonal() * eig.eigenvectors().transpose() * d.asDiagonal();

  Eigen::VectorXd lambda = Eigen::VectorXd::Zero(m);
  const PoseJacobian jacobian(X, Z);
  std::array<Mat6, 6> G;
  for (std::size_t i = 0; i < ch.size(); ++i) {
    if (!use[i]) continue;
    const Eigen::Matrix<double, 6, 12> J = jacobian(ch, i);
    model.components(ch, i, X, G);
    const Eigen::Matrix<double, 6, 12> B = model.covariance(ch, i, X).ldlt().solve(J);  // W_i J_i
    const Mat6 K = B * Phi * B.transpose();
    for (int k = 0; k < m; ++k) lambda[k] += (K.array() * G[static_cast<std::size_t>(k)].array()).sum();  // tr(K G), both symmetric
  }
  return lambda;
}

// The variance components of the Gaussian likelihood of the residuals r_i (the poses flagged in
// `use`), a few steps from model.theta, by the restricted (REML) estimating equations
// Σ_i r_iᵀ W_i G_ik W_i r_i = Σ_i tr(W_i G_ik) − λ_k (fitted_share): the Fisher-scoring matrix F of
// variance_system with q_k + ½ λ_k on the right, whose fixed point they are (F θ = ½ Σ_i tr(W_i G_ik)).
// The residuals are smaller than the noise by what the fit of the transforms took; a uniform
// 6N / (6N − 12) on every component (used before) left the components the fit takes most from short,
// and the reported 1-σ with 6 poses 16 % small (bench_handeye_refine, few-poses).
void estimate_variances(const Chain& ch, const std::vector<Vec6>& r, const std::vector<bool>& use,
                        const Eigen::Isometry3d& X, const Eigen::Isometry3d& Z, NoiseModel& model) {
  std::size_t n_used = 0;
  for (bool u : use) n_used += u ? 1 : 0;
  if (n_used * 6 <= 12) return;
  Eigen::MatrixXd F;
  Eigen::VectorXd q;
  for (int step = 0; step < 4; ++step) {
    variance_system(ch, r, use, X, model, F, q);
    q += 0.5 * fitted_share(ch, use, X, Z, model);
    const Eigen::VectorXd next = solve_variances(F, q, model.floor);
    const double change = ((next - model.theta).array().abs() / next.array()).maxCoeff();
    model.theta = next;
    if (change < 1e-4) break;
  }
}

double median_of_copy(std::vector<double> v) {
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  return v[mid];
}

// A robust first guess: per-component variances from the medians of ‖r_rot‖² and ‖r_t‖² (χ²₃ median
// 2.366), split evenly between the two sides.
NoiseModel initial_model(const std::vector<Vec6>& r, int level) {
  std::vector<double> rot, tra;
  for (const Vec6& ri : r) {
    rot.push_back(ri.head<3>().squaredNorm());
    tra.push_back(ri.tail<3>().squaredNorm());
  }
  const double vr = std::max(median_of_copy(rot) / 2.366, 2.0 * kFloorVariance);
  const double vt = std::max(median_of_copy(tra) / 2.366, 2.0 * kFloorVariance);
  NoiseModel model;
  model.level = level;
  model.theta.resize(model.size());
  model.floor.resize(model.size());
  const double share = level == 0 ? 1.0 : 0.5;
  for (int k = 0; k < model.size(); ++k) {
    model.theta[k] = share * (model.is_rotation(k) ? vr : vt);
    model.floor[k] = std::max(kFloorVariance, 1e-4 * (model.is_rotation(k) ? vr : vt));
  }
  return model;
}

// ρ(s_i), s_i = r_iᵀ Σ_i⁻¹ r_i, summed with ½ (Ceres' cost).
double model_cost(const Chain& ch, const NoiseModel& model, const Eigen::Isometry3d& X, const Eigen::Isometry3d& Z,
                  RobustLoss loss, double k) {
  double cost = 0.0;
  for (std::size_t i = 0; i < ch.size(); ++i) {
    const Vec6 r = chain_residual(ch.A[i], ch.C[i], ch.D[i], X, Z);
    const double s = r.dot(model.covariance(ch, i, X).ldlt().solve(r));
    cost += 0.5 * evaluate_loss(loss, k, s)[0];
  }
  return cost;
}

// Whitened residual of one pose: U · [angle_axis(R_E); t_E].
struct WhitenedChainCost {
  WhitenedChainCost(const Eigen::Isometry3d& A, const Eigen::Isometry3d& C, const Eigen::Isometry3d& D,
                    const Mat6& U)
      : chain(A, C, D, 1.0), U(U) {}

  template <typename T>
  bool operator()(const T* x, const T* z, T* residual) const {
    T r[6];
    chain(x, z, r);
    for (int a = 0; a < 6; ++a) {
      residual[a] = T(0.0);
      for (int b = 0; b < 6; ++b) residual[a] += T(U(a, b)) * r[b];
    }
    return true;
  }

  PoseChainCost chain;
  Mat6 U;
};

// Σ_i w_i J_iᵀ Σ_i⁻¹ J_i over [δX; δZ] (see HandEyeResult::covariance_eff_sensor).
Mat12 information(const Chain& ch, const NoiseModel& model, const Eigen::Isometry3d& X, const Eigen::Isometry3d& Z,
                  const std::vector<double>& weight) {
  Mat12 H = Mat12::Zero();
  const PoseJacobian jacobian(X, Z);
  for (std::size_t i = 0; i < ch.size(); ++i) {
    const Eigen::Matrix<double, 6, 12> J = jacobian(ch, i);
    const Eigen::Matrix<double, 6, 12> WJ = model.covariance(ch, i, X).ldlt().solve(J);
    H.noalias() += weight[i] * J.transpose() * WJ;
  }
  return H;
}

Mat12 invert_information(const Mat12& H, const std::string& who) {
  const Eigen::Matrix<double, 12, 1> d = H.diagonal();
  if (!(d.minCoeff() > 0.0)) {
    throw DegenerateGeometryError(who + ": the poses leave a direction of the transforms unconstrained");
  }
  const Eigen::Matrix<double, 12, 1> s = d.cwiseSqrt().cwiseInverse();
  const Mat12 Hs = s.asDiagonal() * H * s.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Mat12> eig(Hs);
  if (!(eig.eigenvalues()[0] > 1e-12 * eig.eigenvalues()[11])) {
    std::ostringstream os;
    os << who << ": the information matrix of the transforms is singular (eigenvalue ratio "
       << eig.eigenvalues()[0] / eig.eigenvalues()[11] << "); the poses do not determine them";
    throw DegenerateGeometryError(os.str());
  }
  const Mat12 inv = eig.eigenvectors() * eig.eigenvalues().cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
  return s.asDiagonal() * inv * s.asDiagonal();
}

// What the estimated variance components add to the covariance of the transforms (Kenward & Roger
// 1997, eq. 2 and 4; Kackar & Harville 1984): H⁻¹ alone treats θ̂ as the truth, but θ̂ was fitted to
// the same residuals, and with 30 poses that made the reported 1-σ 10-20 % small
// (bench_handeye_refine). With Φ = H⁻¹, V = F⁻¹ the covariance of θ̂ (pseudo-inverse: components the
// data do not separate drop out),
//   P_k = −Σ_i w_i J_iᵀ W_i G_ik W_i J_i,   Q_kl = Σ_i w_i J_iᵀ W_i G_ik W_i G_il W_i J_i,
//   Φ_A = Φ + 2 Φ [Σ_kl V_kl (Q_kl − P_k Φ P_l)] Φ   (Σ_i is linear in θ, so KR's R_kl vanish).
Mat12 variance_component_correction(const Chain& ch, const NoiseModel& model, const Eigen::Isometry3d& X,
                                    const Eigen::Isometry3d& Z, const std::vector<Vec6>& r,
                                    const std::vector<bool>& use, const std::vector<double>& weight,
                                    const Mat12& Phi) {
  const int m = model.size();
  Eigen::MatrixXd F;
  Eigen::VectorXd q;
  variance_system(ch, r, use, X, model, F, q);
  Eigen::VectorXd d = F.diagonal();
  for (Eigen::Index a = 0; a < m; ++a) d[a] = d[a] > 0.0 ? 1.0 / std::sqrt(d[a]) : 0.0;
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(d.asDiagonal() * F * d.asDiagonal(), Eigen::ComputeFullU | Eigen::ComputeFullV);
  svd.setThreshold(1e-9);
  Eigen::VectorXd sv = svd.singularValues();
  for (Eigen::Index a = 0; a < sv.size(); ++a) sv[a] = a < svd.rank() ? 1.0 / sv[a] : 0.0;
  const Eigen::MatrixXd V = d.asDiagonal() * svd.matrixV() * sv.asDiagonal() * svd.matrixU().transpose() * d.asDiagonal();

  std::array<Mat12, 6> P;
  std::array<std::array<Mat12, 6>, 6> Q;
  for (int k = 0; k < m; ++k) {
    P[static_cast<std::size_t>(k)].setZero();
    for (int l = 0; l < m; ++l) Q[static_cast<std::size_t>(k)][static_cast<std::size_t>(l)].setZero();
  }
  const PoseJacobian jacobian(X, Z);
  std::array<Mat6, 6> G;
  std::array<Eigen::Matrix<double, 6, 12>, 6> GWJ;
  for (std::size_t i = 0; i < ch.size(); ++i) {
    const Eigen::Matrix<double, 6, 12> J = jacobian(ch, i);
    model.components(ch, i, X, G);
    Mat6 S = Mat6::Zero();
    for (int k = 0; k < m; ++k) S += model.theta[k] * G[static_cast<std::size_t>(k)];
    const Eigen::LDLT<Mat6> ldlt(S);
    const Eigen::Matrix<double, 6, 12> WJ = ldlt.solve(J);
    for (int k = 0; k < m; ++k) GWJ[static_cast<std::size_t>(k)] = G[static_cast<std::size_t>(k)] * WJ;
    const double w = weight[i];
    for (int k = 0; k < m; ++k) {
      const auto ku = static_cast<std::size_t>(k);
      P[ku].noalias() -= w * WJ.transpose() * GWJ[ku];
      const Eigen::Matrix<double, 6, 12> WGWJ = ldlt.solve(GWJ[ku]);
      for (int l = 0; l < m; ++l) Q[static_cast<std::size_t>(l)][ku].noalias() += w * GWJ[static_cast<std::size_t>(l)].transpose() * WGWJ;
    }
  }
  Mat12 inner = Mat12::Zero();
  for (int k = 0; k < m; ++k)
    for (int l = 0; l < m; ++l) {
      const auto ku = static_cast<std::size_t>(k), lu = static_cast<std::size_t>(l);
      inner += V(k, l) * (Q[ku][lu] - P[ku] * Phi * P[lu]);
    }
  const Mat12 corr = 2.0 * Phi * inner * Phi;
  return 0.5 * (corr + corr.transpose());
}

NoiseModel model_of(const HandEyeNoise& n) {
  NoiseModel model;
  model.level = 2;
  model.theta.resize(6);
  model.theta << n.robot_rotation_rad * n.robot_rotation_rad, n.robot_translation_mm * n.robot_translation_mm,
      n.tracker_rotation_rad * n.tracker_rotation_rad, n.tracker_translation_mm.cwiseAbs2();
  model.theta = model.theta.cwiseMax(kFloorVariance);
  model.floor = Eigen::VectorXd::Constant(6, kFloorVariance);
  return model;
}

// One noise model's maximum-likelihood fit: solve, re-estimate the variances, resolve.
struct LevelFit {
  Block x{}, z{};
  NoiseModel model;
  /// −2 log L of the robust per-pose likelihood, Σ_i log det Σ_i + ρ(r_iᵀ Σ_i⁻¹ r_i), at the fit.
  double neg2_log_likelihood = 0.0;
  int components = 0;  ///< identifiable variance components (see identifiable_components)
};

LevelFit fit_level(const Chain& ch, const Eigen::Isometry3d& X0, const Eigen::Isometry3d& Z0, int level,
                   const RefineOptions& options) {
  const std::size_t n = ch.size();
  const double k = options.outlier_threshold;
  std::vector<Vec6> r(n);
  for (std::size_t i = 0; i < n; ++i) r[i] = chain_residual(ch.A[i], ch.C[i], ch.D[i], X0, Z0);
  LevelFit fit;
  fit.model = initial_model(r, level);
  NoiseModel& model = fit.model;
  std::vector<bool> use(n);
  auto flag_inliers = [&](const Eigen::Isometry3d& X) {
    for (std::size_t i = 0; i < n; ++i) use[i] = r[i].dot(model.covariance(ch, i, X).ldlt().solve(r[i])) <= kChi2_6_999;
  };
  flag_inliers(X0);
  estimate_variances(ch, r, use, X0, Z0, model);

  fit.x = to_block(X0);
  fit.z = to_block(Z0);
  const std::unique_ptr<ceres::LossFunction> loss = make_loss(options.outlier_loss, k);
  SolveSettings settings;
  settings.max_iterations = options.max_iterations;
  settings.function_tolerance = 1e-15;
  settings.gradient_tolerance = 1e-15;
  settings.parameter_tolerance = 1e-15;
  // Round 0 solves on every pose under the robust loss; later rounds leave out the poses beyond the
  // χ²₆ 99.9 % point of the current model (as the noise estimate does): the Huber loss bounds an
  // outlier's pull at k σ but does not remove it (bench_handeye_refine, 10 % outlier poses: 1.36x
  // the inliers' bound with Huber alone; leaving them out 1.05x in the Python port).
  for (int round = 0; round < options.noise_rounds; ++round) {
    const Eigen::Isometry3d Xc = from_block(fit.x);
    const auto kept = static_cast<std::size_t>(std::count(use.begin(), use.end(), true));
    const bool reject = round > 0 && kept < n && 2 * kept >= n && kept >= 3;
    ceres::Problem problem(problem_options());
    SE3Manifold manifold;
    problem.AddParameterBlock(fit.x.data(), 7, &manifold);
    problem.AddParameterBlock(fit.z.data(), 7, &manifold);
    for (std::size_t i = 0; i < n; ++i) {
      if (reject && !use[i]) continue;
      auto* cost = new ceres::AutoDiffCostFunction<WhitenedChainCost, 6, 7, 7>(
          new WhitenedChainCost(ch.A[i], ch.C[i], ch.D[i], whitening(model.covariance(ch, i, Xc))));
      problem.AddResidualBlock(cost, loss.get(), fit.x.data(), fit.z.data());
    }
    solve(problem, settings, "refine (maximum likelihood)", "");
    const Eigen::Isometry3d X = from_block(fit.x), Z = from_block(fit.z);
    for (std::size_t i = 0; i < n; ++i) r[i] = chain_residual(ch.A[i], ch.C[i], ch.D[i], X, Z);
    const Eigen::VectorXd before = model.theta;
    flag_inliers(X);
    estimate_variances(ch, r, use, X, Z, model);
    const double change = ((model.theta - before).array().abs() / model.theta.array()).maxCoeff();
    const bool outliers_left_in = !reject && std::count(use.begin(), use.end(), false) > 0;
    if (change < 1e-3 && !outliers_left_in) break;
  }
  const Eigen::Isometry3d X = from_block(fit.x);
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::LDLT<Mat6> ldlt(model.covariance(ch, i, X));
    fit.neg2_log_likelihood += ldlt.vectorD().array().log().sum() + evaluate_loss(options.outlier_loss, k, r[i].dot(ldlt.solve(r[i])))[0];
  }
  Eigen::MatrixXd F;
  Eigen::VectorXd q;
  variance_system(ch, r, use, X, model, F, q);
  fit.components = identifiable_components(F);
  return fit;
}

// The fit of the noise model chosen by BIC (see refine_maximum_likelihood).
LevelFit fit_levels(const Chain& ch, const Eigen::Isometry3d& X0, const Eigen::Isometry3d& Z0,
                    const RefineOptions& options) {
  const std::size_t n = ch.size();
  // The noise model: the richest the residual degrees of freedom allow (kDofPerComponent), and among
  // those up to it the one of least BIC, −2 log L + p log N (p identifiable variance components, N
  // poses). A richer model is taken only where the data say so: under isotropic noise the per-axis
  // and per-side variances fitted to 30 poses track the realised residuals, which costs accuracy
  // and makes the covariance over-confident (bench_handeye_refine: robot noise, level 2 alone gave
  // 0.116 mm and a reported 1-σ 15 % small; chosen by BIC 0.110 mm and 8 %).
  const int dof = 6 * static_cast<int>(n) - 12;
  const int richest = options.anisotropic_tracker && dof >= 6 * kDofPerComponent ? 2 : dof >= 4 * kDofPerComponent ? 1 : 0;
  LevelFit best;
  double best_score = std::numeric_limits<double>::infinity();
  for (int level = 0; level <= richest; ++level) {
    LevelFit fit = fit_level(ch, X0, Z0, level, options);
    const double score = fit.neg2_log_likelihood + fit.components * std::log(static_cast<double>(n));
    if (score < best_score) {
      best_score = score;
      best = std::move(fit);
    }
  }
  return best;
}

// Per pose at (X, Z): the residual, whether it is within the χ²₆ 99.9 % point, and its weight in the
// information (the robust loss's, 0 for a pose the last solve left out); the poses beyond k σ.
struct PoseWeights {
  std::vector<Vec6> r;
  std::vector<bool> use;
  std::vector<double> weight;
  std::vector<int> outliers;
};

PoseWeights pose_weights(const Chain& ch, const NoiseModel& model, const Eigen::Isometry3d& X,
                         const Eigen::Isometry3d& Z, const RefineOptions& options) {
  const std::size_t n = ch.size();
  const double k = options.outlier_threshold;
  PoseWeights pw;
  pw.r.resize(n);
  pw.use.resize(n);
  pw.weight.resize(n);
  std::vector<double> s(n);
  std::size_t far = 0;
  for (std::size_t i = 0; i < n; ++i) {
    pw.r[i] = chain_residual(ch.A[i], ch.C[i], ch.D[i], X, Z);
    s[i] = pw.r[i].dot(model.covariance(ch, i, X).ldlt().solve(pw.r[i]));
    far += s[i] > kChi2_6_999 ? 1 : 0;
  }
  const bool left_out = far > 0 && 2 * far <= n && n - far >= 3;  // as fit_level's `reject`
  for (std::size_t i = 0; i < n; ++i) {
    // Poses the last solve left out (beyond the χ²₆ 99.9 % point) carry no information.
    pw.weight[i] = left_out && s[i] > kChi2_6_999 ? 0.0 : robust_weight(options.outlier_loss, k, s[i]);
    if (s[i] > k * k) pw.outliers.push_back(static_cast<int>(i));
    pw.use[i] = s[i] <= kChi2_6_999;
  }
  return pw;
}

// The robot's translation scale as a nuisance parameter: A_i = (R_i, s t_i). ∂r_i/∂s = [0; R_QDᵀ t_i]
// with Q D = Z D_i (exactly: the rotation part of E does not depend on s). At a fit of X and Z for
// fixed s, in one pass over the poses: the information of [δX; δZ] (information()'s, bit for bit),
// the score of s, its information and its cross-information with [δX; δZ].
struct ScaleScore {
  Mat12 information = Mat12::Zero();  ///< Σ w_i J_iᵀ W_i J_i
  double gradient = 0.0;              ///< Σ w_i j_iᵀ W_i r_i
  double info = 0.0;                  ///< Σ w_i j_iᵀ W_i j_i
  Eigen::Matrix<double, 12, 1> cross = Eigen::Matrix<double, 12, 1>::Zero();     ///< Σ w_i J_iᵀ W_i j_i
  Eigen::Matrix<double, 12, 1> gradient_xz = Eigen::Matrix<double, 12, 1>::Zero();  ///< Σ w_i J_iᵀ W_i r_i

  /// The information of s with [δX; δZ] profiled out (Schur complement), Φ = information⁻¹.
  double profiled_info(const Mat12& Phi) const { return info - cross.dot(Phi * cross); }
  /// The score of s with [δX; δZ] profiled out.
  double profiled_gradient(const Mat12& Phi) const { return gradient - cross.dot(Phi * gradient_xz); }
};

ScaleScore scale_score(const Chain& ch, const NoiseModel& model, const Eigen::Isometry3d& X,
                       const Eigen::Isometry3d& Z, const PoseWeights& pw) {
  ScaleScore sc;
  const PoseJacobian jacobian(X, Z);
  for (std::size_t i = 0; i < ch.size(); ++i) {
    if (pw.weight[i] == 0.0) continue;
    const Eigen::Matrix<double, 6, 12> J = jacobian(ch, i);
    Vec6 j = Vec6::Zero();
    j.tail<3>() = (Z * ch.D[i]).linear().transpose() * ch.A[i].translation();
    const Eigen::LDLT<Mat6> ldlt(model.covariance(ch, i, X));
    const Vec6 Wj = ldlt.solve(j);
    const double w = pw.weight[i];
    sc.information.noalias() += w * J.transpose() * ldlt.solve(J);
    sc.gradient += w * Wj.dot(pw.r[i]);
    sc.info += w * j.dot(Wj);
    sc.cross.noalias() += w * J.transpose() * Wj;
    sc.gradient_xz.noalias() += w * J.transpose() * ldlt.solve(pw.r[i]);
  }
  return sc;
}

Poses scaled_translations(const Poses& A, double scale) {
  Poses out(A);
  for (auto& T : out) T.translation() *= scale;
  return out;
}

}  // namespace

MlRefinement refine_maximum_likelihood(const Poses& A, const Poses& C, const Poses& D, bool tracker_in_c,
                                       const Eigen::Isometry3d& X0, const Eigen::Isometry3d& Z0,
                                       const RefineOptions& options) {
  const Chain ch0{A, C, D, tracker_in_c};
  const std::size_t n = ch0.size();
  const double k = options.outlier_threshold;
  const std::string who = "refine (maximum likelihood)";
  LevelFit best = fit_levels(ch0, X0, Z0, options);

  // A scale between the robot's translations and the tracker's (an uncalibrated robot's link lengths,
  // a tracker's volumetric scale) is a systematic error no noise model absorbs: rigid fits leak it
  // into T_eff_sensor (bench_handeye_refine, kinematic-scale-bias: 0.114 mm from a 0.1 % scale). It
  // is estimated where the data show it: where the score test of s = 1 exceeds both the BIC penalty of
  // one parameter, log N, and χ²₁'s 99.9 % point (at log N alone, 3-12 % of noise-only sequences took a
  // scale, and a model choice that flips with one pose moves the result), and the poses are enough for
  // the richest noise model (as for the levels).
  double scale = 1.0;
  Poses scaled;
  const int dof = 6 * static_cast<int>(n) - 12;
  if (dof >= 6 * kDofPerComponent) {
    for (int step = 0; step < 4; ++step) {
      const Chain ch{step == 0 ? A : scaled, C, D, tracker_in_c};
      const Eigen::Isometry3d X = from_block(best.x), Z = from_block(best.z);
      const PoseWeights pw = pose_weights(ch, best.model, X, Z, options);
      const ScaleScore sc = scale_score(ch, best.model, X, Z, pw);
      const Mat12 Phi = invert_information(sc.information, who);
      const double info = sc.profiled_info(Phi);
      const double g = sc.profiled_gradient(Phi);
      if (!(info > 0.0)) break;
      if (step == 0 && g * g / info <= std::max(std::log(static_cast<double>(n)), kChi2_1_999)) break;
      const double ds = -g / info;  // on the current scale: A_i(s) = (R_i, (1 + ds) t_i)
      if (!std::isfinite(ds) || std::abs(ds) > 0.05) break;  // not a scale error: 5 % is a wrong setup
      scale *= 1.0 + ds;
      scaled = scaled_translations(A, scale);
      best = fit_levels(Chain{scaled, C, D, tracker_in_c}, X, Z, options);
      if (std::abs(ds) < 1e-9) break;
    }
  }
  const Chain ch{scale == 1.0 ? A : scaled, C, D, tracker_in_c};
  const NoiseModel& model = best.model;

  MlRefinement out;
  out.X = from_block(best.x);
  out.Z = from_block(best.z);
  out.robot_scale = scale;
  // The start is the rigid closed form (s = 1), costed under the fitted noise model.
  out.start_cost = model_cost(ch0, model, X0, Z0, options.outlier_loss, k);
  out.final_cost = model_cost(ch, model, out.X, out.Z, options.outlier_loss, k);
  if (out.start_cost < out.final_cost) {
    out.X = X0;
    out.Z = Z0;
    out.kept_start = true;
    out.robot_scale = 1.0;
  }
  const Chain& used = out.robot_scale == 1.0 ? ch0 : ch;
  out.noise = model.sigmas();
  const PoseWeights pw = pose_weights(used, model, out.X, out.Z, options);
  out.outliers = pw.outliers;
  const ScaleScore sc = scale_score(used, model, out.X, out.Z, pw);
  const Mat12 Phi = invert_information(sc.information, who);
  out.covariance = Phi + variance_component_correction(used, model, out.X, out.Z, pw.r, pw.use, pw.weight, Phi);
  if (out.robot_scale != 1.0) {
    // The estimated scale's share, by the Schur complement of the 13-parameter information.
    const double info = sc.profiled_info(Phi);
    const Eigen::Matrix<double, 12, 1> v = Phi * sc.cross;
    out.covariance += v * v.transpose() / info;
    out.robot_scale_sigma = 1.0 / std::sqrt(info) * out.robot_scale;
  }
  return out;
}

}  // namespace detail

Eigen::Matrix<double, 12, 12> hand_eye_covariance(const std::vector<Eigen::Isometry3d>& T_base_eff,
                                                  const std::vector<Eigen::Isometry3d>& T_cam_marker,
                                                  const Eigen::Isometry3d& T_eff_sensor,
                                                  const Eigen::Isometry3d& T_base_world, const HandEyeNoise& noise,
                                                  HandEyeSetup setup) {
  const std::string who = "hand_eye_covariance";
  detail::check_counts(T_base_eff, T_cam_marker, 3, who, "T_base_eff", "T_cam_marker", "poses");
  const double values[] = {noise.robot_rotation_rad, noise.robot_translation_mm, noise.tracker_rotation_rad,
                           noise.tracker_translation_mm[0], noise.tracker_translation_mm[1],
                           noise.tracker_translation_mm[2]};
  for (double v : values) {
    if (!(v >= 0.0) || !std::isfinite(v)) throw std::invalid_argument(who + ": every noise sigma must be finite and >= 0");
  }
  const bool marker_in_hand = setup == HandEyeSetup::MarkerInHand;
  const detail::Poses identity(T_base_eff.size(), Eigen::Isometry3d::Identity());
  const detail::Poses& C = marker_in_hand ? identity : T_cam_marker;
  const detail::Poses& D = marker_in_hand ? T_cam_marker : identity;
  const detail::Chain ch{T_base_eff, C, D, !marker_in_hand};
  const detail::NoiseModel model = detail::model_of(noise);
  const std::vector<double> weight(T_base_eff.size(), 1.0);
  return detail::invert_information(detail::information(ch, model, T_eff_sensor, T_base_world, weight), who);
}

}  // namespace gbec
