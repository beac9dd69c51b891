#pragma once
/// @file handeye.hpp
/// The classic robot-pose hand-eye calibrations, as baselines for GBEC (Liu et al. §IV-C):
///  - AX = XB on motion pairs: Tsai & Lenz 1989, Park & Martin 1994, Horaud & Dornaika 1995,
///    Andreff et al. 1999, Daniilidis 1999;
///  - AX = ZB on poses (robot-world/hand-eye): Shah 2013, Li et al. 2010, Ernst et al. 2012 (QR24);
///  - calibrate_hand_eye(), which speaks in robot and tracker poses and picks the right one.
///
/// Conventions. Every transform maps coordinates of its right frame into its left frame:
/// p_base = T_base_eff · p_eff. Translations are in mm, rotations orthonormal with det +1.
/// AX = XB: A_k · X = X · B_k for every motion k. AX = ZB: A_i · X = Z · B_i for every pose i.

#include <gbec/robust.hpp>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <string>
#include <vector>

namespace gbec {

/// Closed-form AX = XB solvers. Names follow the first author and year of the paper.
enum class AxxbMethod {
  Tsai1989,        ///< Tsai & Lenz: modified Rodrigues vectors, rotation then translation
  Park1994,        ///< Park & Martin: log-map least squares (orthogonal Procrustes), then translation
  Horaud1995,      ///< Horaud & Dornaika: unit-quaternion eigenproblem, then translation
  Andreff1999,     ///< Andreff, Horaud & Espiau: Kronecker-product linear system (12 unknowns)
  Daniilidis1999,  ///< Daniilidis: dual quaternions, rotation and translation at once (SVD)
};

/// Closed-form AX = ZB solvers.
enum class AxzbMethod {
  Shah2013,   ///< Shah: Kronecker product, rotations from the top singular pair, then translations
  Li2010,     ///< Li, Wang & Wu: Kronecker linear system in 24 unknowns, rotations orthonormalised
  Ernst2012,  ///< Ernst et al. QR24: the same 24 unknowns kept non-orthogonal (raw_x, raw_z)
};

/// Deprecated alias (kept for one release): the refinement's loss is gbec's RobustLoss.
using RefineLoss [[deprecated("use gbec::RobustLoss")]] = RobustLoss;

/// What the refinement minimises.
enum class RefineModel {
  /// Maximum likelihood under a pose-noise model of both sides (calibrate_hand_eye and solve_axzb):
  /// per pose i the discrepancy r_i = [angle_axis(R_Ei); t_Ei] of E_i = (Z D_i)⁻¹ (A_i X C_i) has,
  /// to first order, the covariance Σ_i = J_a,i Σ_robot J_a,iᵀ + Σ_tracker,i with
  ///  - robot pose noise A_i → A_i·exp(δ), δ = [φ (rad, eff frame); ρ (mm)], Σ_robot =
  ///    diag(σ_rr² I, σ_rt² I), J_a,i = Ad((X C_i)⁻¹);
  ///  - tracker noise R_cm → exp(φ×) R_cm, t_cm → t_cm + ρ in the camera frame, σ_tr² I for φ and
  ///    diag(σ_tx², σ_ty², σ_tz²) for ρ (camera axes; one σ when anisotropic_tracker is false).
  /// It minimises ½ Σ_i ρ(r_iᵀ Σ_i⁻¹ r_i) (ρ: outlier_loss at outlier_threshold), re-estimating the σ
  /// from the residuals between solves (restricted maximum likelihood, REML, of the Gaussian
  /// residuals: what fitting X and Z takes from each component's residuals is allowed for; poses
  /// beyond the χ²₆ 99.9 % point left out) for noise_rounds rounds. The model is as rich as the
  /// data support, with >= 20 residual degrees of freedom (6N − 12) per variance: all six from
  /// N >= 22 poses, one tracker translation σ from N >= 16, else one rotation and one translation σ
  /// per pose (reported as the tracker's). solve_axxb, which has no poses, refuses it.
  MaximumLikelihood,
  /// The fixed weighting of earlier releases: r_i = [s · angle_axis(R_Ei); t_Ei] (mm), s =
  /// rotation_scale_mm, minimising ½ Σ_i ρ(‖r_i‖²) with ρ = loss at loss_scale_mm.
  FixedScale,
};

/// Estimated pose noise of the maximum-likelihood refinement: 1-σ per component (see RefineModel).
/// Robot and tracker translation noise enter the residuals alike when both are isotropic, so only
/// their sum of squares is determined then; the split reported is the minimum-norm one.
struct HandEyeNoise {
  double robot_rotation_rad = 0.0;     ///< σ of each component of the eff-frame rotation error
  double robot_translation_mm = 0.0;   ///< σ of each component of the robot's translation error
  double tracker_rotation_rad = 0.0;   ///< σ of each component of the tracker's rotation error
  Eigen::Vector3d tracker_translation_mm = Eigen::Vector3d::Zero();  ///< σ along the camera x, y, z axes
};

/// Optional Ceres refinement on SE(3) x SE(3) (EigenQuaternionManifold x R^3 per transform) from the
/// closed-form start; see RefineModel for what it minimises.
struct RefineOptions {
  bool enabled = false;
  RefineModel model = RefineModel::MaximumLikelihood;
  /// How many mm one radian of rotation residual counts as (the lever arm at which rotation and
  /// translation errors weigh the same). Must be > 0.
  double rotation_scale_mm = 100.0;
  RobustLoss loss = RobustLoss::None;
  /// Scale of the robust loss in residual units (mm); residuals beyond it are down-weighted.
  double loss_scale_mm = 1.0;
  int max_iterations = 100;
  /// MaximumLikelihood: the loss on the whitened squared norm r_iᵀ Σ_i⁻¹ r_i (χ²₆ for inliers) and
  /// its threshold k in σ units (√(χ²₆ at 99 %) = 4.1 keeps 99 % of inlier poses unweighted).
  RobustLoss outlier_loss = RobustLoss::Huber;
  double outlier_threshold = 4.1;
  /// MaximumLikelihood: solve / re-estimate the noise rounds (>= 1).
  int noise_rounds = 5;
  /// MaximumLikelihood: estimate the tracker translation σ per camera axis (else one σ).
  bool anisotropic_tracker = true;
};

/// How well the motions determine the rotation: the 3x3 scatter Σ_k α_k α_kᵀ of the rotation
/// vectors α_k = θ_k n_k (rad) of the motions of A used (the matrix whose singular values are those of
/// Park & Martin's M = Σ β_k α_kᵀ). The rotation is determined when two axes are not parallel: rank >= 2.
struct RotationSystem {
  int rank = 0;                                        ///< 0 .. 3, see AxxbOptions::min_axis_spread_deg
  Eigen::Vector3d singular_values = Eigen::Vector3d::Zero();  ///< descending, rad²
  double condition = 0.0;      ///< σ1/σ2: large when the axes are nearly parallel (inf when σ2 = 0)
  double axis_spread_deg = 0.0;  ///< 2·atan(sqrt(σ2/σ1)): the angle between the axes for two motions
  Eigen::Vector3d dominant_axis = Eigen::Vector3d::UnitZ();  ///< unit, in A's frame
};

/// Motion pair bookkeeping.
struct PairCounts {
  int total = 0;                   ///< motions formed (or given)
  int used = 0;                    ///< motions that entered the solve
  int skipped_small_rotation = 0;  ///< rotation of A or B below min_rotation_deg
  int skipped_near_180 = 0;        ///< rotation of A or B above max_rotation_deg
  /// Median and max of |θ(A_k) − θ(B_k)| over the used motions, degrees. The rotation angle is
  /// invariant under A_k = X B_k X⁻¹, so a large value means A and B do not belong together
  /// (an inverted transform or a different pose order), not noise.
  double angle_mismatch_median_deg = 0.0;
  double angle_mismatch_max_deg = 0.0;
  /// Median and max of |q_A·t_A − q_B·t_B| (mm) over the same motions, with q the vector part of the
  /// rotation quaternion: sin(θ/2) times the translation along the screw axis, which A_k = X B_k X⁻¹
  /// also keeps (the scalar part of the dual quaternion). Catches inverted inputs even where the
  /// angles agree to second order (small rotations).
  double screw_mismatch_median_mm = 0.0;
  double screw_mismatch_max_mm = 0.0;
};

struct AxxbOptions {
  AxxbMethod method = AxxbMethod::Park1994;
  /// Motions whose rotation (of A or of B) is below this carry no rotation information and are
  /// skipped and counted. Degrees, >= 0.
  double min_rotation_deg = 1.0;
  /// Motions rotating more than this are skipped and counted: near 180° the sign of the
  /// quaternion (and the direction of the rotation vector) is ambiguous. Degrees, <= 180.
  double max_rotation_deg = 179.0;
  /// The rotation system counts as rank 1 (all axes parallel) below this axis spread. Degrees.
  double min_axis_spread_deg = 1.0;
  /// Refuse the data when the median angle mismatch (PairCounts) exceeds this. Degrees; +inf disables.
  double max_angle_mismatch_deg = 5.0;
  /// Refuse the data when the median screw mismatch (PairCounts) exceeds this. mm; +inf disables.
  double max_screw_mismatch_mm = 10.0;
  /// Inputs whose rotation block is off orthonormal by more than this (max |RᵀR − I|) are refused.
  double rigidity_tolerance = 1e-6;
  /// Motions carry no poses, so solve_axxb refines with RefineModel::FixedScale (its default here) and
  /// refuses MaximumLikelihood; calibrate_hand_eye (HandEyeOptions) defaults to MaximumLikelihood.
  RefineOptions refine = fixed_scale_refine();

  static RefineOptions fixed_scale_refine() {
    RefineOptions r;
    r.model = RefineModel::FixedScale;
    return r;
  }
};

struct AxxbResult {
  /// The X of A_k · X = X · B_k. Rotation orthonormal, det +1.
  Eigen::Isometry3d transform = Eigen::Isometry3d::Identity();
  AxxbMethod method = AxxbMethod::Park1994;
  PairCounts pairs;
  RotationSystem rotation_system;
  /// Per used motion k, of E_k = (X B_k)⁻¹ (A_k X): rotation angle (rad) and ‖translation‖ (mm).
  Eigen::VectorXd rotation_residuals_rad;
  Eigen::VectorXd translation_residuals_mm;
  std::vector<int> used_motions;  ///< indices (into A, B) of the used motions
  bool refined = false;
};

/// Solve A_k X = X B_k for X over the given motions (k = 0 .. K-1, K >= 2).
/// @throws std::invalid_argument fewer than 2 motions, different counts, non-finite or non-rigid
///         input (the message names the motion and by how much), bad options, or A and B whose
///         rotation angles disagree (see AxxbOptions::max_angle_mismatch_deg).
/// @throws DegenerateGeometryError fewer than 2 usable motions or all rotation axes parallel; the
///         message gives the rank of the rotation system and the motion to add.
AxxbResult solve_axxb(const std::vector<Eigen::Isometry3d>& A, const std::vector<Eigen::Isometry3d>& B,
                      const AxxbOptions& options = {});

struct AxzbOptions {
  AxzbMethod method = AxzbMethod::Shah2013;
  double min_axis_spread_deg = 1.0;      ///< as AxxbOptions, over the pose pairs A_j⁻¹ A_i
  double max_angle_mismatch_deg = 5.0;   ///< as AxxbOptions, over the pose pairs
  double max_screw_mismatch_mm = 10.0;   ///< as AxxbOptions, over the pose pairs
  double rigidity_tolerance = 1e-6;
  /// MaximumLikelihood by default, with B in the tracker's place (its translation noise per axis of
  /// B's left frame).
  RefineOptions refine;
};

struct AxzbResult {
  /// X and Z of A_i · X = Z · B_i. Rotations orthonormal, det +1.
  Eigen::Isometry3d transform_x = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d transform_z = Eigen::Isometry3d::Identity();
  AxzbMethod method = AxzbMethod::Shah2013;
  /// The linear estimates [M | t] before orthonormalisation: for Ernst2012 and Li2010 the raw
  /// 24-unknown least-squares solution; for Shah2013 the rotation from the singular vectors scaled to
  /// |det| = 1 with the translations solved against it.
  Eigen::Matrix<double, 3, 4> raw_x = Eigen::Matrix<double, 3, 4>::Zero();
  Eigen::Matrix<double, 3, 4> raw_z = Eigen::Matrix<double, 3, 4>::Zero();
  /// How far the raw 3x3 blocks are from a rotation: max_i |σ_i − 1| of their singular values.
  double non_orthogonality_x = 0.0;
  double non_orthogonality_z = 0.0;
  RotationSystem rotation_system;  ///< over the pose pairs A_j⁻¹ A_i, i < j
  PairCounts pairs;                ///< pose pairs examined for the mismatch check (none skipped)
  /// Per pose i, of E_i = (Z B_i)⁻¹ (A_i X): rotation angle (rad) and ‖translation‖ (mm).
  Eigen::VectorXd rotation_residuals_rad;
  Eigen::VectorXd translation_residuals_mm;
  bool refined = false;
  /// MaximumLikelihood refinement only, as in HandEyeResult (X in the place of T_eff_sensor, Z of
  /// T_base_world).
  Eigen::Matrix<double, 6, 6> covariance_x = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 6> covariance_z = Eigen::Matrix<double, 6, 6>::Zero();
  HandEyeNoise noise;
  bool kept_start = false;
  double robot_translation_scale = 1.0, robot_translation_scale_sigma = 0.0;  ///< as in HandEyeResult (A's)
};

/// Solve A_i X = Z B_i for X and Z over N >= 3 poses.
/// @throws std::invalid_argument as solve_axxb (fewer than 3 poses).
/// @throws DegenerateGeometryError all relative rotations about parallel axes.
AxzbResult solve_axzb(const std::vector<Eigen::Isometry3d>& A, const std::vector<Eigen::Isometry3d>& B,
                      const AxzbOptions& options = {});

// ---------------------------------------------------------------------------------------------
// Hand-eye calibration in the user's terms.

enum class HandEyeSetup {
  /// The tracker (camera) stands still, the marker rides on the end effector. Unknowns:
  /// T_eff_marker and T_base_cam, with T_base_eff_i · T_eff_marker = T_base_cam · T_cam_marker_i.
  MarkerInHand,
  /// The camera rides on the end effector, the marker stands still. Unknowns: T_eff_camera and
  /// T_base_marker, with T_base_eff_i · T_eff_camera · T_cam_marker_i = T_base_marker.
  CameraInHand,
};

enum class PairSelection {
  All,          ///< every pose pair i < j (as OpenCV's calibrateHandEye): N(N−1)/2 motions
  Consecutive,  ///< pose pairs (i, i+1): N−1 motions
};

enum class HandEyeMethod {
  Tsai1989, Park1994, Horaud1995, Andreff1999, Daniilidis1999,  ///< AX = XB on motion pairs
  Shah2013, Li2010, Ernst2012,                                  ///< AX = ZB on the poses
};

/// Settings of calibrate_hand_eye(). The AxxbOptions it holds (as its base, so that the fields read
/// as before) are the ones solve_axxb takes: the motion filters min/max_rotation_deg (AX = XB methods
/// only), the checks min_axis_spread_deg, max_angle_mismatch_deg and max_screw_mismatch_mm (every
/// method, over the pose pairs), rigidity_tolerance, and `refine`, which here refines both transforms
/// jointly on the per-pose residuals of HandEyeResult. `method` below chooses the solver and hides
/// AxxbOptions::method, which calibrate_hand_eye does not read.
struct HandEyeOptions : AxxbOptions {
  HandEyeSetup setup = HandEyeSetup::MarkerInHand;
  HandEyeMethod method = HandEyeMethod::Park1994;
  PairSelection pairs = PairSelection::All;  ///< AX = XB methods only
  /// When the median per-pose translation residual exceeds this (mm), the other readings of the input
  /// (either pose list inverted, the other setup) are tried, and if one fits ten times better the call
  /// fails naming it: an inverted input keeps every motion's angle and pitch, so only this can tell.
  /// +inf disables.
  double diagnose_residual_mm = 5.0;

  HandEyeOptions() { refine.model = RefineModel::MaximumLikelihood; }
};

struct HandEyeResult {
  /// MarkerInHand: T_eff_marker; CameraInHand: T_eff_camera (p_eff = T · p_sensor).
  Eigen::Isometry3d T_eff_sensor = Eigen::Isometry3d::Identity();
  /// MarkerInHand: T_base_cam; CameraInHand: T_base_marker (p_base = T · p_world). For AX = XB
  /// methods it is fitted after T_eff_sensor, minimising the per-pose residuals below (with
  /// rotation weighted by refine.rotation_scale_mm); AX = ZB methods solve it jointly.
  Eigen::Isometry3d T_base_world = Eigen::Isometry3d::Identity();
  HandEyeSetup setup = HandEyeSetup::MarkerInHand;
  HandEyeMethod method = HandEyeMethod::Park1994;
  PairCounts pairs;
  RotationSystem rotation_system;  ///< of the robot motions, in the end-effector frame
  /// Per pose i: the marker pose in the base frame by the robot chain against the camera chain
  /// (MarkerInHand: T_base_eff_i·T_eff_marker vs T_base_cam·T_cam_marker_i; CameraInHand:
  /// T_base_eff_i·T_eff_camera·T_cam_marker_i vs T_base_marker): the angle between them (rad) and
  /// the distance between the marker origins (mm).
  Eigen::VectorXd rotation_residuals_rad;
  Eigen::VectorXd translation_residuals_mm;
  /// AX = ZB methods: the raw linear estimates (see AxzbResult); zero for AX = XB methods.
  Eigen::Matrix<double, 3, 4> raw_eff_sensor = Eigen::Matrix<double, 3, 4>::Zero();
  Eigen::Matrix<double, 3, 4> raw_base_world = Eigen::Matrix<double, 3, 4>::Zero();
  double non_orthogonality_eff_sensor = 0.0;
  double non_orthogonality_base_world = 0.0;
  bool refined = false;
  RefineModel refine_model = RefineModel::MaximumLikelihood;  ///< the model used when refined
  /// MaximumLikelihood only (zero otherwise):
  /// the 6x6 covariances of T_eff_sensor and T_base_world for a perturbation T → (exp(φ×) R, t + ρ),
  /// [φ (rad, in the left frame: eff resp. base); ρ (mm)], from the Gauss–Newton information of the
  /// whitened residuals at the solution with the estimated noise, and their 1-σ (square roots of the
  /// diagonals); cross_covariance is cov(δ_eff_sensor, δ_base_world).
  Eigen::Matrix<double, 6, 6> covariance_eff_sensor = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 6> covariance_base_world = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 6> cross_covariance = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> sigma_eff_sensor = Eigen::Matrix<double, 6, 1>::Zero();
  Eigen::Matrix<double, 6, 1> sigma_base_world = Eigen::Matrix<double, 6, 1>::Zero();
  HandEyeNoise noise;                ///< estimated from the residuals
  std::vector<int> outlier_poses;    ///< poses whose whitened residual exceeds outlier_threshold
  /// True when the refined solution had a higher final-model cost than its closed-form start, which
  /// was then kept (transforms and residuals are the start's; the covariance is evaluated there).
  bool kept_start = false;
  double start_cost = 0.0, final_cost = 0.0;  ///< ½ Σ ρ(r_iᵀ Σ_i⁻¹ r_i) under the final noise model
  /// MaximumLikelihood: the factor s of the robot's translations in the fitted model
  /// T_base_eff_i = (R_i, s t_i), estimated only where the data show a scale between the robot and
  /// the tracker (a score test of s = 1 beyond both the BIC penalty log N and χ²₁'s 99.9 % point,
  /// with poses enough for the richest noise model: 22 or more); else exactly 1. Its 1-σ (0 when not estimated); the covariances include
  /// its uncertainty. A scale ≠ 1 says the robot's kinematics (link lengths) or the tracker's
  /// volume scale are off by s − 1.
  double robot_translation_scale = 1.0, robot_translation_scale_sigma = 0.0;
};

/// Calibrate from N >= 3 robot poses T_base_eff_i (end effector in the robot base) and the
/// matching tracker measurements T_cam_marker_i (marker in the camera frame).
/// @throws std::invalid_argument fewer than 3 poses, different counts, non-finite or non-rigid
///         poses (index and amount), inconsistent motions, or residuals that another reading of the
///         input explains (see HandEyeOptions::diagnose_residual_mm).
/// @throws DegenerateGeometryError too few usable motions or all rotation axes parallel.
HandEyeResult calibrate_hand_eye(const std::vector<Eigen::Isometry3d>& T_base_eff,
                                 const std::vector<Eigen::Isometry3d>& T_cam_marker,
                                 const HandEyeOptions& options = {});

/// The covariance the maximum-likelihood refinement reports (see HandEyeResult::covariance_eff_sensor),
/// for given transforms and a given noise model, without noise estimation: for planning poses, or the
/// Cramér–Rao bound of the pose-noise model when the true transforms and noise are given.
/// Returns the 12x12 covariance of [δ_eff_sensor; δ_base_world].
/// @throws std::invalid_argument counts differ, fewer than 3 poses, negative σ.
/// @throws DegenerateGeometryError the information matrix is singular (the poses do not determine it).
Eigen::Matrix<double, 12, 12> hand_eye_covariance(const std::vector<Eigen::Isometry3d>& T_base_eff,
                                                  const std::vector<Eigen::Isometry3d>& T_cam_marker,
                                                  const Eigen::Isometry3d& T_eff_sensor,
                                                  const Eigen::Isometry3d& T_base_world, const HandEyeNoise& noise,
                                                  HandEyeSetup setup = HandEyeSetup::MarkerInHand);

/// Every value of each enum, in the order the names are listed (the Python API's AXXB_METHODS,
/// AXZB_METHODS, METHODS, SETUPS and PAIRS are these tables).
inline constexpr std::array<AxxbMethod, 5> kAxxbMethods = {AxxbMethod::Tsai1989, AxxbMethod::Park1994,
                                                           AxxbMethod::Horaud1995, AxxbMethod::Andreff1999,
                                                           AxxbMethod::Daniilidis1999};
inline constexpr std::array<AxzbMethod, 3> kAxzbMethods = {AxzbMethod::Shah2013, AxzbMethod::Li2010,
                                                           AxzbMethod::Ernst2012};
inline constexpr std::array<HandEyeMethod, 8> kHandEyeMethods = {
    HandEyeMethod::Tsai1989, HandEyeMethod::Park1994, HandEyeMethod::Horaud1995, HandEyeMethod::Andreff1999,
    HandEyeMethod::Daniilidis1999, HandEyeMethod::Shah2013, HandEyeMethod::Li2010, HandEyeMethod::Ernst2012};
inline constexpr std::array<HandEyeSetup, 2> kHandEyeSetups = {HandEyeSetup::MarkerInHand, HandEyeSetup::CameraInHand};
inline constexpr std::array<PairSelection, 2> kPairSelections = {PairSelection::All, PairSelection::Consecutive};
inline constexpr std::array<RefineModel, 2> kRefineModels = {RefineModel::MaximumLikelihood, RefineModel::FixedScale};

/// Names used by the Python API: "tsai1989", …, "marker-in-hand", "all".
std::string to_string(AxxbMethod method);
std::string to_string(AxzbMethod method);
std::string to_string(HandEyeMethod method);
std::string to_string(HandEyeSetup setup);
std::string to_string(PairSelection pairs);
std::string to_string(RefineModel model);  ///< "ml", "fixed-scale"
RefineModel refine_model_from_string(const std::string& name);
/// Inverses; @throws std::invalid_argument listing the valid names.
AxxbMethod axxb_method_from_string(const std::string& name);
AxzbMethod axzb_method_from_string(const std::string& name);
HandEyeMethod hand_eye_method_from_string(const std::string& name);
HandEyeSetup hand_eye_setup_from_string(const std::string& name);
PairSelection pair_selection_from_string(const std::string& name);
/// Deprecated (kept for one release): robust_loss_from_string (robust.hpp).
[[deprecated("use gbec::robust_loss_from_string")]] RobustLoss refine_loss_from_string(const std::string& name);

}  // namespace gbec
