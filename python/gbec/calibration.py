"""Geometry-based hand-eye calibration (GBEC, Liu et al.), from digitized features to T_eff_marker."""

from __future__ import annotations

import itertools
from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from gbec import _core
from gbec._arrays import as_float, as_float_array, as_int, as_mapping
from gbec.tool import Tool

CalibrationResult = _core.CalibrationResult
GrooveReport = _core.GrooveReport
LandmarkReport = _core.LandmarkReport
Observability = _core.Observability
RefinementSummary = _core.RefinementSummary

# The accepted names, from the C++ tables (kCalibrationMethods, kGrooveOrientations,
# kRobustLosses) through the extension: the default first.
METHODS: tuple[str, ...] = _core.CALIBRATION_METHODS
ORIENTATIONS: tuple[str, ...] = _core.GROOVE_ORIENTATIONS
LOSSES: tuple[str, ...] = _core.ROBUST_LOSSES
REPORTS: tuple[str, ...] = _core.CALIBRATION_REPORTS

__all__ = [
    "LOSSES",
    "METHODS",
    "ORIENTATIONS",
    "REPORTS",
    "CalibrationResult",
    "GrooveReport",
    "LandmarkReport",
    "Observability",
    "RefinementSummary",
    "analyse_observability",
    "calibrate",
]


_FLOAT64 = np.dtype(np.float64)
_NAME_COMBINATIONS = frozenset(itertools.product(METHODS, ORIENTATIONS, LOSSES, REPORTS))


def _float_arrays(features: Mapping[str, ArrayLike] | None, name: str, what: str) -> dict[str, np.ndarray]:
    """``{str(k): as_float_array(points, what.format(k))}`` of a mapping (``{}`` for None), checked
    by as_mapping (``name`` in its message). A float64 ndarray is passed on as it is (as_float_array
    would return that same object) without formatting its message."""
    if features is None:
        return {}
    out = {}
    for k, v in as_mapping(features, name).items():
        if type(k) is not str:
            k = str(k)
        out[k] = v if type(v) is np.ndarray and v.dtype is _FLOAT64 else as_float_array(v, what.format(k))
    return out


def calibrate(
    tool: Tool,
    grooves: Mapping[str, ArrayLike] | None = None,
    landmarks: Mapping[str, ArrayLike] | None = None,
    method: str = "grooves",
    samples_per_groove: int = 10,
    orientation: str = "digitization-order",
    *,
    robust: bool = False,
    loss: str = "huber",
    loss_scale: float = 2.0,
    sigma_mm: float | None = None,
    outlier_threshold: float = 3.0,
    landmark_sigma_mm: float | None = None,
    endpoint_sigma_mm: float | None = None,
    initial_T_eff_marker: ArrayLike | None = None,
    observability_tolerance: float = 1e-8,
    max_iterations: int = 100,
    report: str = "full",
) -> CalibrationResult:
    """Calibrate ``T_eff_marker`` from a probe digitization of the tool's grooves and landmarks.

    Every digitized point is the probe tip expressed in the tool **marker** frame, in mm.

    Methods
    -------
    ``"grooves"`` (the paper's, §III-B)
        Fit each groove's points with a total-least-squares line; sample ``samples_per_groove``
        points evenly between the projections of the extreme digitized points; pair them with as
        many points spread evenly from the CAD groove's start to its end; register all pairs.
    ``"landmarks"``
        Paired-point registration of digitized landmarks to the CAD landmarks (>= 3).
    ``"combined"``
        Landmarks and groove samples in one registration.
    ``"refine"``
        Starting from the closed-form result (combined, grooves or landmarks, whatever was
        digitized; robust line fits), minimise with Ceres over ``T_eff_marker`` (rotation on
        SO(3) as a unit quaternion)::

            sum_grooves sum_points rho(d_perp(T p, CAD line)^2 / sigma^2)
              + sum_landmarks rho(|T q - CAD landmark|^2 / sigma_l^2)

        so every point counts for what it measures (its distance to the groove line): a trace
        that stops short of a groove end does not shift the result, and probe slips are
        down-weighted by the robust loss ``rho``. Refuses (``gbec.DegenerateGeometryError``)
        geometries whose features leave a pose direction free, naming it, unless
        ``endpoint_sigma_mm`` fixes it.

    Parameters
    ----------
    tool : Tool
        CAD of the attachment, end-effector frame, mm.
    grooves : mapping of str to (N, 3) array_like, optional
        Groove name -> probe-tip points in tracing order (N >= 2), marker frame, mm. A dict of
        C-contiguous float64 arrays is read where it lies, without a copy, while other Python
        threads run: do not write to those arrays from another thread during the call.
    landmarks : mapping of str to (3,) array_like, optional
        Landmark name -> touched point, marker frame, mm.
    method : {"grooves", "landmarks", "combined", "refine"}
    samples_per_groove : int
        Points sampled per groove, 2 <= n <= 10000 (paper: 10; more add nothing, since they lie
        on one fitted line).
    orientation : {"digitization-order", "best-fit"}
        How a trace is paired with its CAD groove: the first points near the CAD start
        (default), or the per-groove directions that minimise the FRE.
    robust : bool
        Closed-form methods: fit the grooves by IRLS with ``loss`` instead of plain TLS, so a
        slip neither tilts a line nor stretches its extent (refine always does).
    loss : {"huber", "cauchy", "none"}
        Robust loss of the refinement and the robust line fits; "none" is plain least squares.
    loss_scale : float
        The loss turns robust beyond ``loss_scale * sigma`` (default 2: 98 % efficiency on
        Gaussian noise).
    sigma_mm : float, optional
        Per-axis noise of the digitized points, mm. Default: a robust MAD estimate from the
        residual components of the starting fit.
    outlier_threshold : float
        Points farther than this many robust sigmas from their CAD line (landmarks: from their
        CAD point) are listed in ``.outliers`` (default 3).
    landmark_sigma_mm : float, optional
        Per-axis noise of landmark touches (refine); default: the groove points' sigma.
    endpoint_sigma_mm : float, optional
        Refine: add weak constraints (this sigma, mm) tying each groove's two extreme points'
        along-groove coordinates to the CAD start and end. Needed only when the grooves alone
        leave a direction free (all parallel); they are biased by traces that stop short, so
        keep them weak (several mm). Default: off.
    initial_T_eff_marker : (4, 4) array_like, optional
        Refine: start here instead of at the closed-form result.
    observability_tolerance : float
        A pose direction whose information eigenvalue is below this fraction of the largest
        counts as unconstrained.
    max_iterations : int
        Refine: Levenberg-Marquardt iteration limit.
    report : {"full", "transform"}
        ``"full"`` (default): every diagnostic below. ``"transform"``: only ``.T_eff_marker``,
        ``.method``, ``.fre_mm`` and ``.num_pairs`` (bit-identical to ``"full"``'s), computed
        without the per-point reports, for a loop that recalibrates and needs the transform
        alone; ``.report`` is then ``"transform"`` and every other field raises
        ``gbec.GbecError``. Closed-form methods only (``"refine"`` refuses it).

    Returns
    -------
    CalibrationResult
        ``.T_eff_marker`` (4, 4): maps marker-frame points into the end-effector frame,
        ``p_eff = T_eff_marker @ p_marker``, rotation orthonormal with det +1. Also ``.fre_mm``,
        ``.groove_residuals`` (Fig. 8), ``.landmark_residuals``, ``.line_errors`` (Fig. 6),
        ``.fle_before_mm`` / ``.fle_after_mm`` (§IV-A; None without grooves), ``.grooves`` and
        ``.landmarks`` reports (``.residual_mm``, ``.fle_before_mm``, ...), all in mm, and:

        ``.covariance``
            (6, 6) covariance of ``T_eff_marker``, parameter order
            ``[rx, ry, rz (rad), tx, ty, tz (mm)]`` with ``R = Exp([r]x) @ R_hat`` (a left
            perturbation: rotations about the **end-effector** axes) and ``t = t_hat + dt``
            (end-effector frame). Refine: robust sandwich estimate at the solution; landmarks:
            ``s^2 (J^T J)^-1`` of the paired points (exact to first order for the least-squares
            registration); grooves / combined: ``None`` (their sampled pairs are not
            independent measurements, so no honest covariance exists; use refine).
        ``.std_rotation_deg``, ``.std_translation_mm``
            (3,) 1-sigma about / along the end-effector x, y, z axes (None without covariance).
        ``.predicted_tre(point)``
            RMS target registration error (mm) at a point of the end-effector frame (e.g. the
            coil centre), first-order; raises ``gbec.GbecError`` without covariance.
            ``.target_covariance(point)`` gives the (3, 3) covariance, and for the landmarks
            method ``.fitzpatrick1998_tre(point)`` the Fitzpatrick-West-Maurer formula.
        ``.outliers``, ``.weights``
            ``{feature: (K,) flagged point indices}`` and ``{feature: (N,) robust weights}``
            (refine: the loss weights at the solution; closed form: the line-fit weights,
            ones unless ``robust``); a landmark is one point, index 0. Flags use the robust
            sigma of the result's residuals (``.sigma_mm``, ``.landmark_sigma_mm``).
        ``.observability``
            :class:`Observability` of the features the method used: rank, eigenvalues, free
            directions in words.
        ``.refinement``
            :class:`RefinementSummary` (refine only, else None).

        Deprecated aliases, kept for one release: ``.fre``, ``.fle_before``, ``.fle_after``,
        ``.sigma``, ``.landmark_sigma`` (and ``.residual``, ``.fle_before``, ``.fle_after`` of
        the reports) for the ``_mm`` names above.

    Raises
    ------
    ValueError
        Unknown feature names (the message lists the tool's), wrong shapes, non-finite values,
        too few points or features for the method, invalid options.
    gbec.DegenerateGeometryError
        The digitized features leave the transform undetermined (e.g. one groove alone; for
        refine also all grooves parallel without ``endpoint_sigma_mm``); the message names the
        free direction and what to add.
    gbec.GbecError
        The refinement's solver failed.
    """
    if not isinstance(tool, Tool):
        raise TypeError(f"tool must be a gbec.Tool, got {type(tool).__name__}")
    try:
        names_ok = (method, orientation, loss, report) in _NAME_COMBINATIONS  # one test for the four below
    except TypeError:  # an unhashable option: the tests below name it
        names_ok = False
    if not names_ok:
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}; choose one of: {', '.join(METHODS)}")
        if orientation not in ORIENTATIONS:
            raise ValueError(f"unknown orientation {orientation!r}; choose one of: {', '.join(ORIENTATIONS)}")
        if loss not in LOSSES:
            raise ValueError(f"unknown loss {loss!r}; choose one of: {', '.join(LOSSES)}")
        if report not in REPORTS:
            raise ValueError(f"unknown report {report!r}; choose one of: {', '.join(REPORTS)}")
    if report != "full" and method == "refine":
        raise ValueError(
            f"report={report!r} is for the closed-form methods (grooves, landmarks, combined); "
            "method 'refine' computes its diagnostics as part of the solve, so use report='full'"
        )
    # The options in _core.calibrate's order, passed positionally (cheaper than 17 keywords in a
    # recalibration loop); None is tested here rather than in a call, for the same reason.
    options = (
        method,
        as_int(samples_per_groove, "samples_per_groove", 2, _core.MAX_SAMPLES_PER_GROOVE),
        orientation,
        bool(robust),
        loss,
        as_float(loss_scale, "loss_scale"),
        None if sigma_mm is None else as_float(sigma_mm, "sigma_mm"),
        as_float(outlier_threshold, "outlier_threshold"),
        None if landmark_sigma_mm is None else as_float(landmark_sigma_mm, "landmark_sigma_mm"),
        None if endpoint_sigma_mm is None else as_float(endpoint_sigma_mm, "endpoint_sigma_mm"),
        None if initial_T_eff_marker is None else as_float_array(initial_T_eff_marker, "initial_T_eff_marker"),
        as_float(observability_tolerance, "observability_tolerance"),
        as_int(max_iterations, "max_iterations", 1),
        report,
    )
    # Dicts of float64 arrays under str names (a recalibration loop's) go to the core as they are
    # (it reads the arrays in place); it returns None, before any work, at the first entry that is
    # not one, and then the mappings are converted here, with messages that name the feature.
    g = {} if grooves is None else grooves
    lm = {} if landmarks is None else landmarks
    if type(g) is dict and type(lm) is dict:
        result = _core._calibrate_float64(tool._model, g, lm, *options)
        if result is not None:
            return result
    g = _float_arrays(grooves, "grooves", "groove '{}' points")
    lm = _float_arrays(landmarks, "landmarks", "landmark '{}'")
    return _core.calibrate(tool._model, g, lm, *options)


def analyse_observability(
    tool: Tool,
    T_eff_marker: ArrayLike,
    grooves: Mapping[str, ArrayLike] | None = None,
    landmarks: Mapping[str, ArrayLike] | None = None,
    tolerance: float = 1e-8,
) -> Observability:
    """Which pose directions a digitization constrains, as ``method="refine"`` checks it.

    From the information matrix ``J^T J`` of every groove point's distance to its CAD line and
    every landmark's distance to its CAD point at ``T_eff_marker`` (unit weights).

    Parameters
    ----------
    tool : Tool
    T_eff_marker : (4, 4) array_like
        Pose at which to linearise (e.g. a calibration result), marker -> end-effector.
    grooves, landmarks : mappings as for :func:`calibrate`, marker frame, mm.
    tolerance : float
        Relative eigenvalue below which a direction counts as free.

    Returns
    -------
    Observability
        ``.rank`` (6 = fully observable), ``.eigenvalues`` (6,) ascending (effective numbers of
        point measurements per direction, rotation scaled by ``.length_scale`` mm about
        ``.centre``), ``.free_directions`` in words (end-effector frame), ``.free_twists``.
    """
    if not isinstance(tool, Tool):
        raise TypeError(f"tool must be a gbec.Tool, got {type(tool).__name__}")
    g = _float_arrays(grooves, "grooves", "groove '{}' points")
    lm = _float_arrays(landmarks, "landmarks", "landmark '{}'")
    return _core.analyse_observability(
        tool._model, g, lm, as_float_array(T_eff_marker, "T_eff_marker"), as_float(tolerance, "tolerance")
    )
