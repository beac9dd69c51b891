"""Pose streams: one tracked tool's poses over a recording, as every reader returns them."""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from gbec.errors import InputError

__all__ = [
    "BAD_FLOAT",
    "GbecWarning",
    "PoseStream",
    "UnitsWarning",
    "check_units",
    "matrix_to_quaternion",
    "quaternion_to_matrix",
    "select_tool",
]

#: NDI's marker for "no value" in transform fields (NDI Track, Combined API).
BAD_FLOAT = -3.697314e28

UNIT_SCALE = {"mm": 1.0, "m": 1000.0}


class GbecWarning(UserWarning):
    """Base class of gbec's warnings."""


class UnitsWarning(GbecWarning):
    """The magnitudes in a file look like the other unit (metres read as mm or vice versa)."""


@dataclass
class PoseStream:
    """The poses of one tracked tool over a recording, in millimetres.

    Attributes
    ----------
    name : str
        Tool name (the key of :func:`gbec.io.read_tracker`'s result).
    frame : (N,) int64 ndarray
        Frame numbers as the tracker wrote them (streams of one recording share them).
    time : (N,) float ndarray or None
        Time stamps, seconds, when the file has them.
    T : (N, 4, 4) float ndarray
        ``T_cam_tool``: maps tool-frame points to tracker (camera) coordinates, mm. All NaN
        in frames where the tool was not tracked; every rotation is orthonormal with det +1.
    valid : (N,) bool ndarray
        True where ``T`` holds a pose.
    status : (N,) str ndarray
        The tracker's state for the frame (``"OK"``, ``"Missing"``, ``"Too Few Markers"``, ...).
    error : (N,) float ndarray
        The tracker's fit error (RMS, mm) where it reports one, else NaN; NaN in missing frames.
    label : str
        The tool's full label in the file (e.g. ``"Port 0x01: probe  s/n:123"``).
    source : str
        The file read, and ``format`` / ``units`` how it was read (units of the file; the
        stream itself is always in mm).
    """

    name: str
    frame: np.ndarray
    time: np.ndarray | None
    T: np.ndarray
    valid: np.ndarray
    status: np.ndarray
    error: np.ndarray
    label: str = ""
    source: str = ""
    format: str = ""
    units: str = "mm"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.frame)
        self.frame = np.asarray(self.frame, dtype=np.int64)
        self.T = np.asarray(self.T, dtype=float).reshape(n, 4, 4)
        self.valid = np.asarray(self.valid, dtype=bool)
        self.status = np.asarray(self.status, dtype=str)
        self.error = np.asarray(self.error, dtype=float)
        if self.time is not None:
            self.time = np.asarray(self.time, dtype=float)
        for what, a in (("valid", self.valid), ("status", self.status), ("error", self.error)):
            if a.shape != (n,):
                raise ValueError(f"PoseStream {self.name!r}: {what} has shape {a.shape}, expected ({n},)")
        if self.time is not None and self.time.shape != (n,):
            raise ValueError(f"PoseStream {self.name!r}: time has shape {self.time.shape}, expected ({n},)")
        if not np.all(np.isfinite(self.T[self.valid])):
            raise ValueError(f"PoseStream {self.name!r}: a valid frame holds a non-finite pose")
        self.T[~self.valid] = np.nan

    def __len__(self) -> int:
        return len(self.frame)

    def __repr__(self) -> str:
        return (
            f"PoseStream(name={self.name!r}, frames={len(self)}, valid={self.num_valid}, "
            f"missing={self.num_missing})"
        )

    @property
    def num_valid(self) -> int:
        return int(np.count_nonzero(self.valid))

    @property
    def num_missing(self) -> int:
        """Frames without a pose (dropped by everything downstream, and counted here)."""
        return len(self) - self.num_valid

    @property
    def rate_hz(self) -> float | None:
        """Median frame rate from the time stamps, or None without times."""
        if self.time is None or len(self) < 2:
            return None
        dt = np.diff(self.time)
        df = np.diff(self.frame)
        ok = (dt > 0) & (df > 0)
        if not np.any(ok):
            return None
        return float(np.median(df[ok] / dt[ok]))

    def status_counts(self) -> dict[str, int]:
        """``{status: number of frames}``, most frequent first."""
        names, counts = np.unique(self.status, return_counts=True)
        order = np.argsort(-counts, kind="stable")
        return {str(names[i]): int(counts[i]) for i in order}

    def poses(self) -> np.ndarray:
        """The valid poses only, (M, 4, 4)."""
        return self.T[self.valid]

    def between(self, first: int | None = None, last: int | None = None) -> PoseStream:
        """The frames with ``first <= frame <= last`` (inclusive; None leaves that side open)."""
        keep = np.ones(len(self), dtype=bool)
        if first is not None:
            keep &= self.frame >= first
        if last is not None:
            keep &= self.frame <= last
        return self.subset(keep)

    def subset(self, keep: np.ndarray) -> PoseStream:
        """The frames selected by a boolean mask or index array."""
        return PoseStream(
            name=self.name,
            frame=self.frame[keep],
            time=None if self.time is None else self.time[keep],
            T=self.T[keep],
            valid=self.valid[keep],
            status=self.status[keep],
            error=self.error[keep],
            label=self.label,
            source=self.source,
            format=self.format,
            units=self.units,
            meta=dict(self.meta),
        )


# -- rotations ------------------------------------------------------------------------------

#: A quaternion in a file whose norm is off 1 by more than this is refused (files print
#: 4-6 decimals, so honest rounding stays far below it).
QUATERNION_NORM_TOLERANCE = 1e-2
#: A rotation matrix in a file off orthonormal (max |RᵀR − I|) by more than this is refused.
ROTATION_TOLERANCE = 1e-3


def quaternion_to_matrix(q_wxyz: np.ndarray) -> np.ndarray:
    """Unit quaternions (N, 4) as (w, x, y, z) → rotation matrices (N, 3, 3); normalises first."""
    q = np.asarray(q_wxyz, dtype=float).reshape(-1, 4)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    R = np.empty((len(q), 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - z * w)
    R[:, 0, 2] = 2 * (x * z + y * w)
    R[:, 1, 0] = 2 * (x * y + z * w)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - x * w)
    R[:, 2, 0] = 2 * (x * z - y * w)
    R[:, 2, 1] = 2 * (y * z + x * w)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) → unit quaternion (w, x, y, z) with w >= 0."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def nearest_rotation(R: np.ndarray) -> np.ndarray:
    """The proper rotation nearest (Frobenius) to each (…, 3, 3) matrix."""
    U, _, Vt = np.linalg.svd(R)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.zeros(R.shape)
    D[..., 0, 0] = 1.0
    D[..., 1, 1] = 1.0
    D[..., 2, 2] = d
    return U @ D @ Vt


def poses_from_quaternions(
    q_wxyz: np.ndarray, t: np.ndarray, lines: np.ndarray, path: str
) -> np.ndarray:
    """(N, 4, 4) poses from quaternions and translations; refuses non-unit quaternions.

    ``lines`` gives each row's line in ``path`` for the error message.
    """
    q = np.asarray(q_wxyz, dtype=float).reshape(-1, 4)
    norms = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(~(np.abs(norms - 1.0) <= QUATERNION_NORM_TOLERANCE))
    if len(bad):
        i = bad[0]
        raise InputError(
            path,
            f"quaternion {np.array2string(q[i], precision=6, separator=', ')} has norm {norms[i]:.6g}, "
            f"not 1 (tolerance {QUATERNION_NORM_TOLERANCE}); the file is damaged or its columns are misread",
            int(lines[i]),
        )
    T = np.zeros((len(q), 4, 4))
    T[:, :3, :3] = quaternion_to_matrix(q)
    T[:, :3, 3] = t
    T[:, 3, 3] = 1.0
    return T


def poses_from_matrices(M: np.ndarray, lines: np.ndarray, path: str) -> np.ndarray:
    """(N, 4, 4) rigid poses from (N, 4, 4) matrices read from a file; checks, then projects
    each rotation block onto the nearest proper rotation."""
    M = np.asarray(M, dtype=float).reshape(-1, 4, 4).copy()
    R = M[:, :3, :3]
    ortho = np.abs(np.transpose(R, (0, 2, 1)) @ R - np.eye(3)).max(axis=(1, 2)) if len(M) else np.zeros(0)
    det = np.linalg.det(R) if len(M) else np.zeros(0)
    bottom = np.abs(M[:, 3, :] - [0, 0, 0, 1]).max(axis=1) if len(M) else np.zeros(0)
    bad = np.flatnonzero(~((ortho <= ROTATION_TOLERANCE) & (det > 0) & (bottom <= 1e-9)))
    if len(bad):
        i = bad[0]
        if bottom[i] > 1e-9:
            problem = f"the bottom row of the matrix is {M[i, 3].tolist()}, not [0, 0, 0, 1]"
        else:
            problem = (
                f"the rotation block is not a proper rotation (off orthonormal by {ortho[i]:.3g}, "
                f"det {det[i]:.6g}; tolerance {ROTATION_TOLERANCE})"
            )
        raise InputError(path, problem, int(lines[i]))
    if len(M):
        M[:, :3, :3] = nearest_rotation(R)
    return M


# -- units ----------------------------------------------------------------------------------


def resolve_units(units: str | None, default: str, path: str) -> str:
    u = default if units is None else units
    if u not in UNIT_SCALE:
        raise InputError(path, f"units must be 'mm' or 'm', got {u!r}")
    return u


def check_units(streams: Iterable[PoseStream], units: str, path: str) -> None:
    """Warn (:class:`UnitsWarning`) when translations (already in mm) look like the other unit.

    Tracked tools sit 0.1–5 m from a tracker or robot base. A median distance below 10 mm
    read as millimetres is a file in metres; above 20 m read as metres is a file in mm.
    """
    norms = [np.linalg.norm(s.T[s.valid, :3, 3], axis=1) for s in streams]
    norms = [n for n in norms if len(n)]
    if not norms:
        return
    med = float(np.median(np.concatenate(norms)))
    if units == "mm" and med < 10.0:
        warnings.warn(
            f"{path}: read as millimetres, but the median position is {med:.3g} mm from the origin; "
            "if the file is in metres, pass units='m' (--units m)",
            UnitsWarning,
            stacklevel=3,
        )
    elif units == "m" and med > 20000.0:
        warnings.warn(
            f"{path}: read as metres, but the median position is {med / 1000:.3g} m from the origin; "
            "if the file is in millimetres, pass units='mm' (--units mm)",
            UnitsWarning,
            stacklevel=3,
        )


# -- tool selection -------------------------------------------------------------------------


def select_tool(streams: Mapping[str, PoseStream], name: str, path: str = "") -> PoseStream:
    """The stream named ``name``: an exact tool name, else a unique (case-insensitive) substring
    of a tool's name or label (e.g. ``"0x01"`` or ``"Port 1"``).

    Raises
    ------
    gbec.InputError
        No tool or several tools match; the message lists the tools in the file.
    """
    if name in streams:
        return streams[name]
    key = name.lower()
    hits = [s for k, s in streams.items() if key in k.lower() or key in s.label.lower()]
    listing = "; ".join(f"{k!r}" + (f" ({s.label})" if s.label and s.label != k else "") for k, s in streams.items())
    if len(hits) == 1:
        return hits[0]
    where = path or (next(iter(streams.values())).source if streams else "")
    if not hits:
        raise InputError(where, f"no tool {name!r} in the file; its tools are: {listing or '(none)'}")
    raise InputError(
        where, f"tool name {name!r} matches {len(hits)} tools ({', '.join(repr(h.name) for h in hits)}); "
        f"give one of: {listing}"
    )


ProgressFn = Callable[[float], None]
