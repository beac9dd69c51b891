"""Total-least-squares 3D line fit (GBEC §III-B line regression)."""

from __future__ import annotations

from numpy.typing import ArrayLike

from gbec import _core
from gbec._arrays import as_float_array

LineFit = _core.LineFit

__all__ = ["LineFit", "fit_line"]


def fit_line(points: ArrayLike, weights: ArrayLike | None = None) -> LineFit:
    """Fit a 3D line to points by total least squares (SVD of the centred points).

    Parameters
    ----------
    points : (N, 3) array_like
        Points in any frame, mm; N >= 2, not all coincident.
    weights : (N,) array_like, optional
        Non-negative weights; equal when omitted.

    Returns
    -------
    LineFit
        ``.centroid`` (3,), ``.direction`` (3,) unit vector oriented so that the along-line
        coordinate grows with the point order, ``.distances`` (N,) perpendicular distances,
        ``.projections`` (N,) along-line coordinates, ``.rms``/``.mean``/``.max`` distance and
        ``.extent`` ``(t_min, t_max)``, all mm; ``.point_at(t)``.

    Raises
    ------
    ValueError
        Wrong shape, fewer than 2 points, non-finite values.
    gbec.DegenerateGeometryError
        All points coincide.
    """
    return _core.fit_line(
        as_float_array(points, "points"), None if weights is None else as_float_array(weights, "weights")
    )
