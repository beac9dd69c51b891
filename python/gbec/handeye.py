"""Classic robot-pose hand-eye calibration: the AX = XB and AX = ZB baselines (Liu et al. §IV-C).

Conventions
-----------
Every transform ``T_a_b`` is a (4, 4) homogeneous matrix that maps coordinates in frame ``b`` into
frame ``a``: ``p_a = T_a_b @ p_b``. Translations are in mm; every rotation returned is orthonormal
with det +1.

``T_base_eff[i]``
    The end effector (flange) in the robot base, from the robot's forward kinematics.
``T_cam_marker[i]``
    The marker in the camera (tracker) frame, as the tracker reports it.

Setups
------
``"marker-in-hand"`` (the GBEC setting: tracker fixed, marker on the tool)
    ``T_base_eff[i] @ T_eff_marker = T_base_cam @ T_cam_marker[i]``; unknowns ``T_eff_marker``
    and ``T_base_cam``.
``"camera-in-hand"`` (camera on the end effector, marker fixed)
    ``T_base_eff[i] @ T_eff_camera @ T_cam_marker[i] = T_base_marker``; unknowns ``T_eff_camera``
    and ``T_base_marker``.

AX = XB methods work on motion pairs ``A = T_base_eff[j]^-1 @ T_base_eff[i]`` and
``B = B'[j] @ B'[i]^-1`` with ``B' = T_cam_marker^-1`` (marker in hand) or ``T_cam_marker`` (camera
in hand), exactly the pairs OpenCV's ``calibrateHandEye`` forms; the world-side transform is then
fitted. AX = ZB methods solve ``T_base_eff[i] @ X = Z @ B[i]`` on the poses directly.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from gbec import _core
from gbec._arrays import as_float, as_float_array, as_int

HandEyeResult = _core.HandEyeResult
AxxbResult = _core.AxxbResult
AxzbResult = _core.AxzbResult

# The accepted names, from the C++ tables of handeye.hpp and robust.hpp through the extension.
AXXB_METHODS: tuple[str, ...] = _core.AXXB_METHODS
AXZB_METHODS: tuple[str, ...] = _core.AXZB_METHODS
METHODS: tuple[str, ...] = _core.HANDEYE_METHODS  # AXXB_METHODS + AXZB_METHODS
SETUPS: tuple[str, ...] = _core.HANDEYE_SETUPS
PAIRS: tuple[str, ...] = _core.PAIR_SELECTIONS
LOSSES: tuple[str, ...] = _core.ROBUST_LOSSES
REFINE_MODELS: tuple[str, ...] = _core.REFINE_MODELS  # "ml" (the default), "fixed-scale"

#: The ml refinement's default outlier threshold, sigma units of the whitened per-pose residual
#: (sqrt of the chi-square(6) 99 % point: 99 % of inlier poses keep full weight).
ML_OUTLIER_THRESHOLD = 4.1

__all__ = [
    "AXXB_METHODS",
    "AXZB_METHODS",
    "LOSSES",
    "METHODS",
    "ML_OUTLIER_THRESHOLD",
    "PAIRS",
    "REFINE_MODELS",
    "SETUPS",
    "AxxbResult",
    "AxzbResult",
    "HandEyeResult",
    "handeye",
    "handeye_covariance",
    "solve_axxb",
    "solve_axzb",
]


def _choice(value: str, allowed: tuple[str, ...], what: str) -> str:
    if value not in allowed:
        raise ValueError(f"unknown {what} {value!r}; choose one of: {', '.join(allowed)}")
    return value


def _poses(value: ArrayLike, what: str) -> np.ndarray:
    return np.ascontiguousarray(as_float_array(value, what))


def _loss(loss: str | None) -> str:
    return _choice("none" if loss is None else loss, LOSSES, "loss")


# The default of rotation_scale_mm. The keyword's default is this very object, so that an explicit
# rotation_scale_mm (even of the same value) can be told from none when the deprecated alias
# rotation_scale is given too.
_ROTATION_SCALE_MM = 100.0


def _rotation_scale_mm(rotation_scale_mm: float, rotation_scale: float | None) -> float:
    """``rotation_scale_mm``, or its deprecated alias ``rotation_scale`` (kept for one release)."""
    if rotation_scale is None:
        return as_float(rotation_scale_mm, "rotation_scale_mm")
    if rotation_scale_mm is not _ROTATION_SCALE_MM:
        raise TypeError("give rotation_scale_mm only: rotation_scale is its deprecated alias")
    return as_float(rotation_scale, "rotation_scale")


def _refine_keywords(
    refine: bool, loss: str | None, loss_scale: float | None, rotation_scale_mm: float, rotation_scale: float | None,
    max_iterations: int, refine_model: str = "fixed-scale",
) -> dict[str, object]:
    """The binding's refinement keywords. ``loss``/``loss_scale`` belong to the model chosen: for
    ``"fixed-scale"`` the loss on mm residuals (default none, scale 1 mm), for ``"ml"`` the outlier
    loss on the whitened residuals (default huber, threshold ML_OUTLIER_THRESHOLD in sigma units)."""
    model = _choice(refine_model, REFINE_MODELS, "refine_model")
    out: dict[str, object] = {
        "refine": bool(refine),
        "rotation_scale_mm": _rotation_scale_mm(rotation_scale_mm, rotation_scale),
        "max_iterations": as_int(max_iterations, "max_iterations", 1),
    }
    if model == "ml":
        out["outlier_loss"] = "huber" if loss is None else _loss(loss)
        out["outlier_threshold"] = ML_OUTLIER_THRESHOLD if loss_scale is None else as_float(loss_scale, "loss_scale")
    else:
        out["loss"] = _loss(loss)
        out["loss_scale_mm"] = 1.0 if loss_scale is None else as_float(loss_scale, "loss_scale")
    return out


def handeye(
    T_base_eff: ArrayLike,
    T_cam_marker: ArrayLike,
    setup: str = "marker-in-hand",
    method: str = "park1994",
    pairs: str = "all",
    refine: bool = False,
    *,
    refine_model: str = "ml",
    loss: str | None = None,
    loss_scale: float | None = None,
    noise_rounds: int = 5,
    anisotropic_tracker: bool = True,
    rotation_scale_mm: float = _ROTATION_SCALE_MM,
    rotation_scale: float | None = None,
    max_iterations: int = 100,
    min_rotation_deg: float = 1.0,
    max_rotation_deg: float = 179.0,
    min_axis_spread_deg: float = 1.0,
    max_angle_mismatch_deg: float = 5.0,
    max_screw_mismatch_mm: float = 10.0,
    diagnose_residual_mm: float = 5.0,
    rigidity_tolerance: float = 1e-6,
) -> HandEyeResult:
    """Hand-eye calibration from robot poses and tracker measurements.

    Parameters
    ----------
    T_base_eff : (N, 4, 4) array_like
        End-effector poses in the robot base (``p_base = T_base_eff[i] @ p_eff``), mm. N >= 3.
    T_cam_marker : (N, 4, 4) array_like
        Marker poses in the camera frame (``p_cam = T_cam_marker[i] @ p_marker``), mm, in the same
        order as ``T_base_eff``.
    setup : {"marker-in-hand", "camera-in-hand"}
        Marker on the end effector and camera fixed (GBEC's setting), or the reverse. See the
        module docstring for the equations.
    method : str
        AX = XB on motion pairs: ``"tsai1989"`` (Tsai & Lenz), ``"park1994"`` (Park & Martin;
        the default: log-map least squares, no small-angle linearisation), ``"horaud1995"``
        (Horaud & Dornaika, quaternions), ``"andreff1999"`` (Andreff et al., Kronecker),
        ``"daniilidis1999"`` (dual quaternions). AX = ZB on the poses: ``"shah2013"``,
        ``"li2010"``, ``"ernst2012"`` (QR24: the raw non-orthogonal 24-unknown solution is in
        ``.raw_eff_sensor`` / ``.raw_base_world``).
    pairs : {"all", "consecutive"}
        AX = XB motion pairs: every i < j (N(N-1)/2, as OpenCV) or (i, i+1) only. Rule (from
        ``bench/bench_handeye_refine.py``): ``"all"`` was more accurate for every method in every
        scenario with independent pose errors (e.g. park1994 under tracker noise 0.18 vs 0.26 mm);
        ``"consecutive"`` was twice as accurate when the errors drift slowly along the recording
        order, since each consecutive motion cancels the drift. All pairs take O(N) memory; their
        normal equations are summed in O(N) from per-pose moments, except the rotation vectors
        (log maps) of the motions, which every method's rotation system and ``"park1994"`` need
        pair by pair (vectorised, on all cores; ``bench/bench_pairs.py`` has the times). The
        ``"ml"`` refinement works on the poses, so ``pairs`` only chooses its start.
    refine : bool
        Refine both transforms jointly with Ceres on SE(3) x SE(3) from the closed form, on the
        per-pose residuals below (each pose used once: no pair selection), as ``refine_model``
        says.
    refine_model : {"ml", "fixed-scale"}
        ``"ml"`` (default): maximum likelihood under a pose-noise model of both sides: robot
        rotation (eff frame) and translation noise, tracker rotation noise and translation noise
        per camera axis (one sigma if ``anisotropic_tracker`` is False). Each pose residual is
        whitened by its first-order covariance; the sigmas are estimated from the residuals
        (restricted maximum likelihood, REML: allowing for what fitting the two transforms takes
        from each noise component's residuals; poses beyond the chi-square(6) 99.9 % point left
        out, of the estimate and of the solves after the first) and the solve repeated, ``noise_rounds`` times at most; a
        robust loss down-weights outlier poses. Of the noise models the data support (all six
        sigmas, one tracker translation sigma, one rotation and one translation sigma) the one of
        least BIC is kept. The covariance includes the uncertainty of the estimated sigmas
        (Kenward & Roger 1997), so it exceeds ``handeye_covariance`` at ``.noise``. If the
        refined result has a higher cost than its start under the final noise model, the start is
        kept (``.kept_start``). The result carries ``.noise``, ``.covariance_eff_sensor``,
        ``.covariance_base_world``, ``.sigma_eff_sensor``, ``.sigma_base_world`` (1-sigma per axis:
        rotation rad, translation mm) and ``.outlier_poses``. A scale between the robot's and the
        tracker's translations (link lengths, a tracker's volume scale), which a rigid fit leaks into
        ``T_eff_marker``, is estimated where the data show it (a score test beyond chi-square(1)'s
        99.9 % point and log N, 22 poses or more): the fitted model is then
        ``T_base_eff = (R, s t)``, reported as ``.robot_translation_scale`` (exactly 1 otherwise)
        with its 1-sigma ``.robot_translation_scale_sigma``; the covariances include it.
        ``"fixed-scale"``: earlier releases' refinement, minimising rotation (rad) times
        ``rotation_scale_mm`` and translation (mm) residuals with ``loss`` at ``loss_scale`` mm.
    loss : {None, "none", "huber", "cauchy"}
        Robust loss of the refinement. ``"ml"``: on the whitened per-pose residual, default
        ``"huber"`` with ``loss_scale`` in sigma units, default ``ML_OUTLIER_THRESHOLD`` (4.1).
        ``"fixed-scale"``: on the mm residuals, default none, ``loss_scale`` default 1 mm.
    noise_rounds : int
        ``"ml"``: solve / re-estimate rounds (>= 1).
    anisotropic_tracker : bool
        ``"ml"``: estimate the tracker translation noise per camera axis (x, y, z).
    rotation_scale_mm : float
        mm that one radian of rotation residual counts as (the ``"fixed-scale"`` refinement, and
        the world-side fit of AX = XB methods); default 100.
    rotation_scale : float, optional
        Deprecated alias of ``rotation_scale_mm``, kept for one release; giving both is a
        TypeError.
    min_rotation_deg, max_rotation_deg : float
        Motions rotating less (no rotation information) or more (quaternion sign ambiguous near
        180 deg) on either side are skipped and counted.
    min_axis_spread_deg : float
        Rotation axes closer together than this count as parallel (rank 1: refused).
    max_angle_mismatch_deg, max_screw_mismatch_mm : float
        Refuse motions whose two sides disagree in rotation angle or screw translation (median):
        a conjugation ``A = X B X^-1`` keeps both, so a mismatch means the poses do not belong
        together. ``math.inf`` disables.
    diagnose_residual_mm : float
        If the median per-pose residual exceeds this, the other readings of the input (either
        list inverted) are tried; when one fits ten times better the call fails and names it.
    rigidity_tolerance : float
        Refuse poses whose rotation block is off orthonormal by more (max ``|R^T R - I|``).

    Returns
    -------
    HandEyeResult
        ``.T_eff_marker`` and ``.T_base_cam`` (marker in hand) or ``.T_eff_camera`` and
        ``.T_base_marker`` (camera in hand), (4, 4), mm. ``.rotation_residuals`` (N,) rad and
        ``.translation_residuals`` (N,) mm: per pose, the marker pose in the base by the robot
        chain against the camera chain (angle between them, distance between the marker
        origins). ``.pairs_used``, ``.pairs_skipped`` (``_small_rotation``, ``_near_180``),
        ``.pairs_total``; ``.rotation_rank``, ``.rotation_condition``,
        ``.rotation_singular_values``, ``.axis_spread_deg``; ``.refined``.

    Raises
    ------
    ValueError
        Wrong shapes, fewer than 3 poses, different counts, non-finite or non-rigid poses (the
        message gives the index and by how much), unknown names, inconsistent or mis-conventioned
        input.
    gbec.DegenerateGeometryError
        Too few usable motions or all rotation axes parallel: the message gives the rank of the
        rotation system and the motion to add.

    Notes
    -----
    OpenCV equivalents (``cv2.calibrateHandEye`` forms the same i < j motions)::

        # marker in hand: OpenCV's "gripper2base" = T_base_eff, "target2cam" = inv(T_cam_marker)
        R, t = cv2.calibrateHandEye(T_base_eff[:, :3, :3], T_base_eff[:, :3, 3],
                                    inv(T_cam_marker)[:, :3, :3], inv(T_cam_marker)[:, :3, 3], method=...)
        # -> (R, t) = T_eff_marker ("cam2gripper").
        # camera in hand: "target2cam" = T_cam_marker itself -> T_eff_camera.

    OpenCV keeps every pair for Park, Horaud, Andreff and Daniilidis (gbec agrees to ~1e-12 with
    ``min_rotation_deg=0, max_rotation_deg=180``); for Tsai, OpenCV >= 4.10 keeps only motions of
    17.25 to 116.42 deg (``|2 sin(theta/2)|`` in [0.3, 1.7]) — pass those limits to reproduce it.
    OpenCV's documented eye-to-hand recipe (inverted robot poses, output ``T_base_cam``) solves a
    different least-squares problem: equal without noise, not with it.
    """
    _choice(setup, SETUPS, "setup")
    _choice(method, METHODS, "method")
    _choice(pairs, PAIRS, "pairs")
    return _core.handeye(
        _poses(T_base_eff, "T_base_eff"),
        _poses(T_cam_marker, "T_cam_marker"),
        setup=setup,
        method=method,
        pairs=pairs,
        **_refine_keywords(refine, loss, loss_scale, rotation_scale_mm, rotation_scale, max_iterations, refine_model),
        refine_model=refine_model,
        noise_rounds=as_int(noise_rounds, "noise_rounds", 1),
        anisotropic_tracker=bool(anisotropic_tracker),
        min_rotation_deg=as_float(min_rotation_deg, "min_rotation_deg"),
        max_rotation_deg=as_float(max_rotation_deg, "max_rotation_deg"),
        min_axis_spread_deg=as_float(min_axis_spread_deg, "min_axis_spread_deg"),
        max_angle_mismatch_deg=as_float(max_angle_mismatch_deg, "max_angle_mismatch_deg"),
        max_screw_mismatch_mm=as_float(max_screw_mismatch_mm, "max_screw_mismatch_mm"),
        diagnose_residual_mm=as_float(diagnose_residual_mm, "diagnose_residual_mm"),
        rigidity_tolerance=as_float(rigidity_tolerance, "rigidity_tolerance"),
    )


def handeye_covariance(
    T_base_eff: ArrayLike,
    T_cam_marker: ArrayLike,
    T_eff_sensor: ArrayLike,
    T_base_world: ArrayLike,
    noise: dict[str, object],
    setup: str = "marker-in-hand",
) -> np.ndarray:
    """The (12, 12) covariance of ``[delta T_eff_sensor; delta T_base_world]`` that the ``"ml"``
    refinement reports, for given transforms and pose noise, without estimating anything.

    With the true transforms and noise it is the Cramer-Rao bound of the first-order pose-noise
    model; with planned poses it predicts the repeatability of a calibration before recording.

    Parameters
    ----------
    T_base_eff, T_cam_marker : (N, 4, 4) array_like
        The poses, as :func:`handeye` takes them (mm).
    T_eff_sensor, T_base_world : (4, 4) array_like
        The hand-eye and world transforms (marker in hand: ``T_eff_marker``, ``T_base_cam``).
    noise : dict
        1-sigma per component, keys as :attr:`HandEyeResult.noise`: ``robot_rotation_rad``,
        ``robot_translation_mm``, ``tracker_rotation_rad``, ``tracker_translation_mm`` (a number
        or 3 numbers along the camera x, y, z axes); missing keys are 0.
    setup : {"marker-in-hand", "camera-in-hand"}

    Returns
    -------
    (12, 12) ndarray
        Perturbations ``R -> exp([phi]x) R, t -> t + rho`` of each transform, ordered
        ``[phi_X (rad, eff frame), rho_X (mm), phi_Z (rad, base frame), rho_Z (mm)]``.

    Raises
    ------
    ValueError
        Shapes, counts, fewer than 3 poses, negative or unknown noise entries.
    gbec.DegenerateGeometryError
        The poses leave a direction unconstrained (e.g. all rotation axes parallel).
    """
    _choice(setup, SETUPS, "setup")
    if not isinstance(noise, dict):
        raise ValueError("noise must be a dict (keys robot_rotation_rad, robot_translation_mm, ...)")
    return _core.handeye_covariance(
        _poses(T_base_eff, "T_base_eff"),
        _poses(T_cam_marker, "T_cam_marker"),
        np.ascontiguousarray(as_float_array(T_eff_sensor, "T_eff_sensor")),
        np.ascontiguousarray(as_float_array(T_base_world, "T_base_world")),
        noise,
        setup=setup,
    )


def solve_axxb(
    A: ArrayLike,
    B: ArrayLike,
    method: str = "park1994",
    refine: bool = False,
    *,
    loss: str | None = None,
    loss_scale: float | None = None,
    rotation_scale_mm: float = _ROTATION_SCALE_MM,
    rotation_scale: float | None = None,
    max_iterations: int = 100,
    min_rotation_deg: float = 1.0,
    max_rotation_deg: float = 179.0,
    min_axis_spread_deg: float = 1.0,
    max_angle_mismatch_deg: float = 5.0,
    max_screw_mismatch_mm: float = 10.0,
    rigidity_tolerance: float = 1e-6,
) -> AxxbResult:
    """Solve ``A[k] @ X = X @ B[k]`` for X over K >= 2 given motions.

    Parameters
    ----------
    A, B : (K, 4, 4) array_like
        The motions on the two sides (mm), e.g. robot motions ``T_base_eff[j]^-1 @ T_base_eff[i]``
        and the matching sensor motions. Motions rotating less than ``min_rotation_deg`` or more
        than ``max_rotation_deg`` are skipped and counted.
    method : {"tsai1989", "park1994", "horaud1995", "andreff1999", "daniilidis1999"}
    refine : bool
        Ceres refinement of X on SE(3) over the residuals ``(X B_k)^-1 (A_k X)`` with the
        ``"fixed-scale"`` weighting (motions carry no poses to model the noise of; the ``"ml"``
        refinement is :func:`handeye`'s).

    Other keywords as in :func:`handeye`.

    Returns
    -------
    AxxbResult
        ``.transform`` (4, 4) X; ``.rotation_residuals`` (rad) / ``.translation_residuals`` (mm)
        of ``(X B_k)^-1 (A_k X)`` per used motion; ``.used_motions``; the pair counts and the
        rotation system as in :func:`handeye`.

    Notes
    -----
    ``cv2.calibrateHandEye`` takes poses, not motions: with ``Hg = T_base_gripper`` and
    ``Hc = T_cam_target`` it forms ``A = Hg[j]^-1 Hg[i]``, ``B = Hc[j] Hc[i]^-1`` for all i < j.
    """
    _choice(method, AXXB_METHODS, "AX = XB method")
    return _core.solve_axxb(
        _poses(A, "A"),
        _poses(B, "B"),
        method=method,
        **_refine_keywords(refine, loss, loss_scale, rotation_scale_mm, rotation_scale, max_iterations),
        min_rotation_deg=as_float(min_rotation_deg, "min_rotation_deg"),
        max_rotation_deg=as_float(max_rotation_deg, "max_rotation_deg"),
        min_axis_spread_deg=as_float(min_axis_spread_deg, "min_axis_spread_deg"),
        max_angle_mismatch_deg=as_float(max_angle_mismatch_deg, "max_angle_mismatch_deg"),
        max_screw_mismatch_mm=as_float(max_screw_mismatch_mm, "max_screw_mismatch_mm"),
        rigidity_tolerance=as_float(rigidity_tolerance, "rigidity_tolerance"),
    )


def solve_axzb(
    A: ArrayLike,
    B: ArrayLike,
    method: str = "shah2013",
    refine: bool = False,
    *,
    refine_model: str = "ml",
    loss: str | None = None,
    loss_scale: float | None = None,
    noise_rounds: int = 5,
    anisotropic_tracker: bool = True,
    rotation_scale_mm: float = _ROTATION_SCALE_MM,
    rotation_scale: float | None = None,
    max_iterations: int = 100,
    min_axis_spread_deg: float = 1.0,
    max_angle_mismatch_deg: float = 5.0,
    max_screw_mismatch_mm: float = 10.0,
    rigidity_tolerance: float = 1e-6,
) -> AxzbResult:
    """Solve ``A[i] @ X = Z @ B[i]`` for X and Z over N >= 3 poses (robot-world/hand-eye).

    Parameters
    ----------
    A, B : (N, 4, 4) array_like
        Poses (mm). For QR24 with a non-orthogonal tracker raise ``rigidity_tolerance`` so
        that ``B`` is accepted.
    refine, refine_model, loss, loss_scale, noise_rounds, anisotropic_tracker
        As in :func:`handeye`, with ``B`` in the tracker's place (its translation noise per axis of
        ``B``'s left frame); ``"ml"`` fills ``.covariance_x``, ``.covariance_z`` and ``.noise``.
    method : {"shah2013", "li2010", "ernst2012"}
        ``"li2010"`` and ``"ernst2012"`` (QR24) solve the same 24-unknown linear system; Li keeps its
        translations and orthonormalises the rotations (as OpenCV), QR24 orthonormalises and
        re-solves the translations, and returns the raw solution in ``.raw_x`` / ``.raw_z``.

    Other keywords as in :func:`handeye`.

    Returns
    -------
    AxzbResult
        ``.transform_x``, ``.transform_z`` (4, 4); ``.raw_x``, ``.raw_z`` (4, 4) before
        orthonormalisation with ``.non_orthogonality_x`` / ``_z`` (max ``|sigma_i - 1|``);
        per-pose residuals of ``(Z B_i)^-1 (A_i X)``; the rotation system of the pose pairs (0, j).

    Notes
    -----
    ``cv2.calibrateRobotWorldHandEye(R_world2cam=A, R_base2gripper=B)`` returns
    ``R_base2world = X`` and ``R_gripper2cam = Z`` for the same A, B (methods SHAH, LI).
    """
    _choice(method, AXZB_METHODS, "AX = ZB method")
    return _core.solve_axzb(
        _poses(A, "A"),
        _poses(B, "B"),
        method=method,
        **_refine_keywords(refine, loss, loss_scale, rotation_scale_mm, rotation_scale, max_iterations, refine_model),
        refine_model=refine_model,
        noise_rounds=as_int(noise_rounds, "noise_rounds", 1),
        anisotropic_tracker=bool(anisotropic_tracker),
        min_axis_spread_deg=as_float(min_axis_spread_deg, "min_axis_spread_deg"),
        max_angle_mismatch_deg=as_float(max_angle_mismatch_deg, "max_angle_mismatch_deg"),
        max_screw_mismatch_mm=as_float(max_screw_mismatch_mm, "max_screw_mismatch_mm"),
        rigidity_tolerance=as_float(rigidity_tolerance, "rigidity_tolerance"),
    )

