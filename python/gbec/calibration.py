"""Geometry-based hand-eye calibration (GBEC, Liu et al.), from digitized features to T_eff_marker."""

from __future__ import annotations

from collections.abc import Mapping

from numpy.typing import ArrayLike

from gbec import _core
from gbec._arrays import as_float_array
from gbec.tool import Tool

CalibrationResult = _core.CalibrationResult
GrooveReport = _core.GrooveReport

METHODS = ("grooves", "landmarks", "combined")
ORIENTATIONS = ("digitization-order", "best-fit")

__all__ = ["METHODS", "ORIENTATIONS", "CalibrationResult", "GrooveReport", "calibrate"]


def calibrate(
    tool: Tool,
    grooves: Mapping[str, ArrayLike] | None = None,
    landmarks: Mapping[str, ArrayLike] | None = None,
    method: str = "grooves",
    samples_per_groove: int = 10,
    orientation: str = "digitization-order",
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

    Parameters
    ----------
    tool : Tool
        CAD of the attachment, end-effector frame, mm.
    grooves : mapping of str to (N, 3) array_like, optional
        Groove name -> probe-tip points in tracing order (N >= 2), marker frame, mm.
    landmarks : mapping of str to (3,) array_like, optional
        Landmark name -> touched point, marker frame, mm.
    method : {"grooves", "landmarks", "combined"}
    samples_per_groove : int
        n >= 2 points per groove (paper: 10).
    orientation : {"digitization-order", "best-fit"}
        How a trace is paired with its CAD groove: the first points near the CAD start
        (default), or the per-groove directions that minimise the FRE.

    Returns
    -------
    CalibrationResult
        ``.T_eff_marker`` (4, 4): maps marker-frame points into the end-effector frame,
        ``p_eff = T_eff_marker @ p_marker``, rotation orthonormal with det +1. Also ``.fre``,
        ``.groove_residuals`` (Fig. 8), ``.landmark_residuals``, ``.line_errors`` (Fig. 6),
        ``.fle_before`` / ``.fle_after`` (§IV-A; None without grooves), ``.grooves`` reports,
        all in mm.

    Raises
    ------
    ValueError
        Unknown feature names (the message lists the tool's), wrong shapes, non-finite values,
        too few points or features for the method.
    gbec.DegenerateGeometryError
        The digitized features leave the transform undetermined (e.g. one groove alone).
    """
    if not isinstance(tool, Tool):
        raise TypeError(f"tool must be a gbec.Tool, got {type(tool).__name__}")
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of: {', '.join(METHODS)}")
    if orientation not in ORIENTATIONS:
        raise ValueError(f"unknown orientation {orientation!r}; choose one of: {', '.join(ORIENTATIONS)}")
    g = {str(k): as_float_array(v, f"groove '{k}' points") for k, v in (grooves or {}).items()}
    lm = {str(k): as_float_array(v, f"landmark '{k}'") for k, v in (landmarks or {}).items()}
    return _core.calibrate(tool._model, g, lm, method, int(samples_per_groove), orientation)
