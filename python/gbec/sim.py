"""Simulated digitizations of a tool with known ground truth, for tests, benchmarks and demos.

The operator traces each groove from its start to its end with a tracked probe; every sample
is the probe tip in the tool marker frame, ``p_marker = inv(T_eff_marker) @ p_eff``, plus
isotropic Gaussian fiducial localization error (FLE) of ``sigma_mm`` per axis.
"""

from __future__ import annotations

import numpy as np

from gbec.digitization import Digitization
from gbec.tool import Tool

__all__ = ["random_rotation", "random_transform", "simulate_digitization"]


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly distributed rotation matrix (3, 3), det +1."""
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def random_transform(rng: np.random.Generator, translation_mm: float = 100.0) -> np.ndarray:
    """A random rigid transform (4, 4): uniform rotation, translation uniform in ±translation_mm."""
    T = np.eye(4)
    T[:3, :3] = random_rotation(rng)
    T[:3, 3] = rng.uniform(-translation_mm, translation_mm, size=3)
    return T


def simulate_digitization(
    tool: Tool,
    T_eff_marker: np.ndarray,
    rng: np.random.Generator,
    points_per_groove: int = 52,
    sigma_mm: float = 0.25,
    landmark_sigma_mm: float | None = None,
    margin_mm: float = 0.0,
    outlier_fraction: float = 0.0,
    outlier_range_mm: tuple[float, float] = (2.0, 5.0),
    grooves: bool = True,
    landmarks: bool = True,
) -> tuple[Digitization, dict[str, np.ndarray]]:
    """Simulate a probe digitization of ``tool`` mounted at ``T_eff_marker``.

    Parameters
    ----------
    tool : Tool
    T_eff_marker : (4, 4) ndarray
        Ground truth; maps marker-frame points to end-effector-frame points (mm).
    rng : numpy.random.Generator
        Source of randomness (seed it for reproducible data).
    points_per_groove : int
        Evenly spaced samples along each groove.
    sigma_mm : float
        Per-axis standard deviation of the groove-point FLE, mm.
    landmark_sigma_mm : float, optional
        Per-axis FLE of landmark touches (default: ``sigma_mm``).
    margin_mm : float
        The operator starts and stops this far inside each groove end, mm.
    outlier_fraction : float
        Fraction of groove points replaced by gross errors (probe slips).
    outlier_range_mm : (float, float)
        Distance range of those gross errors from the true point, in a random direction, mm.
    grooves, landmarks : bool
        Which features to digitize.

    Returns
    -------
    (Digitization, dict of str to ndarray)
        The digitization, and for each groove the indices of its injected outliers.
    """
    T_marker_eff = np.linalg.inv(np.asarray(T_eff_marker, dtype=float))
    lsig = sigma_mm if landmark_sigma_mm is None else landmark_sigma_mm
    dig = Digitization()
    outliers: dict[str, np.ndarray] = {}
    if grooves:
        for name, (a, b) in tool.grooves.items():
            length = float(np.linalg.norm(b - a))
            if 2 * margin_mm >= length:
                raise ValueError(f"margin {margin_mm} mm leaves nothing of groove '{name}' ({length:.1f} mm)")
            s = (margin_mm + (length - 2 * margin_mm) * np.linspace(0.0, 1.0, points_per_groove)) / length
            p_eff = a[None, :] + s[:, None] * (b - a)[None, :]
            p = p_eff @ T_marker_eff[:3, :3].T + T_marker_eff[:3, 3]
            p = p + rng.normal(scale=sigma_mm, size=p.shape) if sigma_mm > 0 else p
            n_out = int(round(outlier_fraction * points_per_groove))
            idx = np.sort(rng.choice(points_per_groove, size=n_out, replace=False)) if n_out else np.array([], int)
            for i in idx:
                d = rng.normal(size=3)
                p[i] += d / np.linalg.norm(d) * rng.uniform(*outlier_range_mm)
            dig.grooves[name] = p
            outliers[name] = idx
    if landmarks:
        for name, q in tool.landmarks.items():
            p = T_marker_eff[:3, :3] @ q + T_marker_eff[:3, 3]
            dig.landmarks[name] = p + (rng.normal(scale=lsig, size=3) if lsig > 0 else 0.0)
    return dig, outliers
