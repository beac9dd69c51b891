#pragma once
// Internal pieces shared by axxb.cpp, axzb.cpp and handeye.cpp; not installed.

#include <gbec/handeye.hpp>
#include <gbec/registration.hpp>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <functional>
#include <string>
#include <vector>

#include "geometry.hpp"

namespace gbec::detail {

using Poses = std::vector<Eigen::Isometry3d>;

/// One motion pair A X = X B with what every solver needs, computed once.
struct Motion {
  Eigen::Matrix3d Ra, Rb;
  Eigen::Vector3d ta, tb;
  Eigen::Quaterniond qa, qb;      ///< unit, w >= 0 (one hemisphere)
  double angle_a = 0.0, angle_b = 0.0;  ///< rad, in [0, π]
  Eigen::Vector3d alpha, beta;    ///< rotation vectors θ·n (rad)
};

/// Quaternion of R on the w >= 0 hemisphere, its angle in [0, π] and rotation vector.
void rotation_parts(const Eigen::Matrix3d& R, Eigen::Quaterniond& q, double& angle, Eigen::Vector3d& rotvec);
Motion make_motion(const Eigen::Isometry3d& A, const Eigen::Isometry3d& B);

/// Throws std::invalid_argument naming `what[i]` for non-finite or non-rigid transforms.
void check_rigid(const Poses& poses, const std::string& what, double tolerance);
void check_counts(const Poses& A, const Poses& B, std::size_t minimum, const std::string& who,
                  const std::string& a_name, const std::string& b_name, const std::string& unit);

/// OpenCV-style normalisation of a linear estimate known up to a scale of either sign: flip the sign
/// so that det > 0, then the nearest rotation. @throws DegenerateGeometryError if det ≈ 0.
Eigen::Matrix3d normalize_rotation(const Eigen::Matrix3d& M, const std::string& who);
/// max_i |σ_i − 1| of M's singular values.
double non_orthogonality(const Eigen::Matrix3d& M);

/// A sequence of motions visited one by one (so that all N(N−1)/2 pose pairs need not be stored).
using MotionVisitor = std::function<void(const Motion&)>;
using MotionSource = std::function<void(const MotionVisitor&)>;

/// The motions of the pose pairs of A and B' (as pose_pair_motions), generated on the fly: O(N) memory
/// for all pairs. Construction makes one pass for the counts (as select_motions; the mismatch medians
/// over at most 2^20 of the used motions, a systematic sample beyond) and the rotation scatter Σ αₖαₖᵀ;
/// calling it visits the used motions (angles within the limits).
class PairStream {
 public:
  PairStream(const Poses& A, const Poses& B_inverse_side, bool consecutive, double min_rotation_deg,
             double max_rotation_deg);
  void operator()(const MotionVisitor& visit) const;
  PairCounts counts;
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();

 private:
  struct Side {
    Eigen::Matrix3d R;
    Eigen::Vector3d t;
    Eigen::Quaterniond q;
  };
  void visit_all(const MotionVisitor& visit) const;
  std::vector<Side> a_, b_;
  bool consecutive_;
  double lo_, hi_;
};

/// The motion of parts computed elsewhere (rotation angles and vectors from the quaternions, put on
/// the w >= 0 hemisphere).
Motion motion_from_parts(const Eigen::Matrix3d& Ra, const Eigen::Vector3d& ta, Eigen::Quaterniond qa,
                         const Eigen::Matrix3d& Rb, const Eigen::Vector3d& tb, Eigen::Quaterniond qb);

/// Sizes of the motion terms of AllPairSums.
inline constexpr int kMotionTerms = 25;
inline constexpr int kQuaternionTerms = 14;

/// What the closed forms need from the used motions of all pose pairs i < j (as PairStream forms
/// them; see axxb_pairs.cpp for how they are summed in O(N)):
///  - counts as PairStream's (mismatch statistics from the same sample) and the rotation scatter
///    Σ α αᵀ (rad²);
///  - park: Park & Martin's M = Σ β αᵀ (Park1994 only);
///  - motion_gram: Σ x xᵀ of x = [R_a row-major, t_a (mm), R_b row-major, t_b (mm), 1] (all but
///    Daniilidis1999);
///  - quaternion_gram: Σ y yᵀ of y = [q_a (w, x, y, z), ½ ((0, t_a) q_a).vec, q_b, ½ ((0, t_b) q_b).vec],
///    quaternions on the w >= 0 hemisphere (Tsai1989, Horaud1995, Daniilidis1999);
///  - andreff_kk: Σ R_aᵀR_a ⊗ R_bᵀR_b (Andreff1999).
/// Sums a method does not need are zero.
struct AllPairSums {
  PairCounts counts;
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d park = Eigen::Matrix3d::Zero();
  Eigen::Matrix<double, kMotionTerms, kMotionTerms> motion_gram = decltype(motion_gram)::Zero();
  Eigen::Matrix<double, kQuaternionTerms, kQuaternionTerms> quaternion_gram = decltype(quaternion_gram)::Zero();
  Eigen::Matrix<double, 9, 9> andreff_kk = Eigen::Matrix<double, 9, 9>::Zero();
};

/// The sums of `method` over the pairs of A and B' within the angle limits (degrees), O(N) memory;
/// the rotation vectors pair by pair, vectorised and on all cores, everything else in O(N).
AllPairSums all_pair_sums(const Poses& A, const Poses& B_inverse_side, AxxbMethod method, double min_rotation_deg,
                          double max_rotation_deg);
/// The same sums accumulated motion by motion (a reference for all_pair_sums; counts: total = used).
AllPairSums direct_pair_sums(const std::vector<Motion>& motions, AxxbMethod method);
/// The closed form of `method` from the sums: the same normal equations as axxb_closed_form.
Eigen::Isometry3d axxb_from_sums(AxxbMethod method, const AllPairSums& sums);

/// Filters motions by angle; fills counts (total, used, skipped) and the mismatch statistics.
struct MotionSet {
  std::vector<Motion> motions;
  std::vector<int> index;
  PairCounts counts;
};
MotionSet select_motions(std::vector<Motion> all, double min_rotation_deg, double max_rotation_deg);

/// Rotation system of the motions of A (see RotationSystem).
RotationSystem rotation_system(const std::vector<Motion>& motions, double min_axis_spread_deg);
/// The same from the scatter S = Σ αₖαₖᵀ.
RotationSystem rotation_system_of_scatter(const Eigen::Matrix3d& S, double min_axis_spread_deg);

/// @throws DegenerateGeometryError when rank < 2, with the counts, rank and motion to add.
void require_determined(const RotationSystem& rs, const PairCounts& counts, double min_rotation_deg,
                        double max_rotation_deg, const std::string& who, const std::string& frame);
/// @throws std::invalid_argument when the median angle mismatch exceeds the limit.
void require_consistent_angles(const PairCounts& counts, double max_mismatch_deg, double max_screw_mm,
                               const std::string& who, const std::string& hint);
void check_refine_options(const RefineOptions& refine);
/// check_angles and check_refine_options of the settings solve_axxb and calibrate_hand_eye share.
void check_options(const AxxbOptions& options);
void check_angles(double min_rotation_deg, double max_rotation_deg, double min_axis_spread_deg,
                  double max_mismatch_deg, double max_screw_mm, double rigidity_tolerance);

/// The closed-form AX = XB solvers on prepared motions (at least 2, rank >= 2).
Eigen::Isometry3d axxb_closed_form(AxxbMethod method, const std::vector<Motion>& motions);
Eigen::Isometry3d axxb_closed_form(AxxbMethod method, const MotionSource& motions);

struct AxzbEstimate {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d Z = Eigen::Isometry3d::Identity();
  Eigen::Matrix<double, 3, 4> raw_x = Eigen::Matrix<double, 3, 4>::Zero();
  Eigen::Matrix<double, 3, 4> raw_z = Eigen::Matrix<double, 3, 4>::Zero();
};
/// The closed-form AX = ZB solvers on poses (N >= 3).
AxzbEstimate axzb_closed_form(AxzbMethod method, const Poses& A, const Poses& B);
/// Translations of X and Z minimising Σ ‖R_Ai t_X + t_Ai − R_Z t_Bi − t_Z‖² for a fixed R_Z (R_X does
/// not enter the translation rows).
void solve_axzb_translations(const Poses& A, const Poses& B, const Eigen::Matrix3d& Rz, Eigen::Vector3d& tx,
                             Eigen::Vector3d& tz);

/// Motions of all pose pairs i < j: A_j⁻¹ A_i and B'_j B'_i⁻¹ (as OpenCV), or consecutive ones.
std::vector<Motion> pose_pair_motions(const Poses& A, const Poses& B_inverse_side, bool consecutive);

/// Given X, the Z minimising Σ ‖t(P_i) − t(Z C_i)‖² + (s²/2)‖R(P_i) − R(Z C_i)‖²_F (P_i fixed).
Eigen::Isometry3d fit_left_side(const Poses& P, const Poses& C, double rotation_scale_mm);

/// Ceres refinements (handeye.cpp). Pose chains: P_i = A_i X C_i against Q_i = Z D_i.
void refine_pose_chain(const Poses& A, const Poses& C, const Poses& D, Eigen::Isometry3d& X, Eigen::Isometry3d& Z,
                       const RefineOptions& options);
/// Motions: A_k X against X B_k.
void refine_motions(const std::vector<Motion>& motions, Eigen::Isometry3d& X, const RefineOptions& options);

/// The maximum-likelihood refinement (handeye_ml.cpp, see RefineModel::MaximumLikelihood) of the chain
/// A_i X C_i against Z D_i from (X0, Z0); the tracker pose is C_i (tracker_in_c) or D_i.
struct MlRefinement {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity(), Z = Eigen::Isometry3d::Identity();
  Eigen::Matrix<double, 12, 12> covariance = Eigen::Matrix<double, 12, 12>::Zero();  ///< [δX; δZ]
  HandEyeNoise noise;
  std::vector<int> outliers;
  bool kept_start = false;
  double start_cost = 0.0, final_cost = 0.0;
  double robot_scale = 1.0, robot_scale_sigma = 0.0;  ///< see HandEyeResult::robot_translation_scale
};
MlRefinement refine_maximum_likelihood(const Poses& A, const Poses& C, const Poses& D, bool tracker_in_c,
                                       const Eigen::Isometry3d& X0, const Eigen::Isometry3d& Z0,
                                       const RefineOptions& options);

/// Angle (rad) and translation norm (mm) of Q⁻¹ P.
void discrepancy(const Eigen::Isometry3d& P, const Eigen::Isometry3d& Q, double& angle_rad, double& distance_mm);

}  // namespace gbec::detail
