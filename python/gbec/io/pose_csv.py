"""Pose CSVs: the ROS-style labelled pose log, and the plain pose table (e.g. robot poses).

ROS-style pose CSV
------------------
One pose per line, ``label,x,y,z,qx,qy,qz,qw`` (metres by default, scalar-last quaternion);
several labels per sample, a sample ending where a label repeats. A pose of all zeros means the
tool was not seen. An optional header line (``label,x,y,z,qx,qy,qz,qw``) and ``#`` comments are
allowed. The frame number of a pose is its sample's index (0, 1, ...).

Plain pose table
----------------
A header row naming the columns, then one pose per row::

    frame,time,x,y,z,qw,qx,qy,qz           (quaternion, scalar part qw; any column order)
    frame,m00,m01,m02,m03,m10,...,m23      (row-major matrix entries, m30..m33 optional)

``frame`` and ``time`` are optional (frames default to the row index 0, 1, ...). Positions are
mm unless the units say otherwise (``x_m``/``x_mm`` column names, a ``# units: m`` comment line
before the header, as a matrix table in metres is written, or ``units=``). A row whose
pose fields are all empty or ``nan`` is a missing pose. The stream is named after the file stem.
"""

from __future__ import annotations

import csv
import io as _io
import os
import re
from pathlib import Path

import numpy as np

from gbec._atomic import atomic_write
from gbec.errors import InputError, shown
from gbec.io._poses import UNIT_SCALE, poses_from_matrices, poses_from_quaternions
from gbec.io._text import (
    csv_rows,
    read_fast_or_careful,
    head_rows,
    in_range,
    int_column,
    numeric_columns,
    plain,
    scan_block,
    split_lines,
)
from gbec.pose_stream import PoseStream, ProgressFn
from gbec.rotations import matrix_to_quaternion

__all__ = ["read_pose_table", "read_ros_pose_csv", "write_pose_table", "write_ros_pose_csv"]

ROS_COLUMNS = ["label", "x", "y", "z", "qx", "qy", "qz", "qw"]
_MAT = re.compile(r"^[mt]([0-3])([0-3])$")
_POS = re.compile(r"^([xyz])(?:_(mm|m))?$")
#: The comment line a pose table in metres without x_m, y_m, z_m columns (a matrix table)
#: starts with, as :func:`write_pose_table` writes it; read_pose_table reads its units from it.
_UNITS_COMMENT = re.compile(r"^#\s*(?:gbec pose table[^;]*;\s*)?units\s*[:=]\s*(mm|m)\b", re.IGNORECASE)
_KNOWN = ("frame", "frame#", "index", "time", "timestamp", "time [sec]", "t_sec", "time_s", "qw", "qx", "qy", "qz")



def read_ros_pose_csv(
    path: str | os.PathLike, units: str = "m", progress: ProgressFn | None = None, text: str | None = None
) -> dict[str, PoseStream]:
    """Read a ROS-style ``label,x,y,z,qx,qy,qz,qw`` pose log; see the module docstring."""
    return read_fast_or_careful(path, text, progress, _read_ros_pose_fast, _read_ros_pose_careful, units)


def _read_ros_pose_careful(spath: str, text: str, units: str, progress: ProgressFn | None) -> dict[str, PoseStream]:
    """read_ros_pose_csv's careful path: any text, every problem named by file and line."""
    rows, lines = csv_rows(text, progress, skip_comments=True, path=spath)
    if rows and [c.lower() for c in rows[0]] == ROS_COLUMNS:
        rows, lines = rows[1:], lines[1:]
    if not rows:
        raise InputError(spath, "the pose CSV holds no poses")
    for r, ln in zip(rows, lines):
        if len(r) != 8:
            raise InputError(spath, f"expected 8 columns ({','.join(ROS_COLUMNS)}), got {len(r)}", ln)
        if not r[0]:
            raise InputError(spath, "empty label", ln)
    cells = np.array(rows, dtype=object)
    line_arr = np.asarray(lines)
    vals = numeric_columns(cells[:, 1:], ROS_COLUMNS[1:], line_arr, spath)
    codes: dict[str, int] = {}
    label_codes = np.fromiter((codes.setdefault(lab, len(codes)) for lab in cells[:, 0].tolist()), dtype=np.int64,
                              count=len(rows))
    return _ros_pose_streams(list(codes), label_codes, vals, line_arr, spath, units)


def _read_ros_pose_fast(spath: str, data: bytes, units: str) -> dict[str, PoseStream] | None:
    """read_ros_pose_csv's fast path (see _read_ndi_track_fast in gbec.io.ndi): None, or an
    InputError, for anything but a plain file; the same streams, bit for bit, on those it reads."""
    head = head_rows(data, 1, spath, skip_comments=True)
    if head is None:
        return None
    if [c.lower() for c in head.rows[0]] == ROS_COLUMNS:
        start, line = head.end, head.lines[0] + 1
    else:
        start, line = head.starts[0], head.lines[0]
    block = scan_block(data, start, line, "sfffffff", skip_comments=True)
    if block is None or len(block) == 0:
        return None
    labels, codes = block.text(0)
    vals, st = block.numbers(list(range(1, 8)))
    if "" in labels or not plain(st) or not in_range(vals):
        return None
    return _ros_pose_streams(labels, codes, vals, block.lines, spath, units)


def _ros_pose_streams(
    labels: list[str], codes: np.ndarray, vals: np.ndarray, line_arr: np.ndarray, spath: str, units: str
) -> dict[str, PoseStream]:
    """The streams of a ROS-style pose CSV (both paths) from its labels (distinct, in order of
    first appearance), each row's label code and the (N, 7) x..qw values."""
    n = len(codes)
    if np.array_equal(codes, np.arange(n) % len(labels)):  # every sample holds every label, in order
        sample = np.arange(n, dtype=np.int64) // len(labels)
    else:
        sample = np.empty(n, dtype=np.int64)
        seen: set[int] = set()
        k = 0
        for i, c in enumerate(codes.tolist()):
            if c in seen:  # a sample ends where a label repeats
                k += 1
                seen = set()
            seen.add(c)
            sample[i] = k
    scale = UNIT_SCALE[units]
    out: dict[str, PoseStream] = {}
    for c, lab in enumerate(labels):
        sel = np.flatnonzero(codes == c)
        v = vals[sel]
        valid = ~np.all(v == 0.0, axis=1)
        T = np.full((len(sel), 4, 4), np.nan)
        if np.any(valid):
            q_wxyz = v[valid][:, [6, 3, 4, 5]]
            T[valid] = poses_from_quaternions(q_wxyz, v[valid, :3] * scale, line_arr[sel][valid], spath)
        out[lab] = PoseStream(
            name=lab, frame=sample[sel], time=None, T=T, valid=valid,
            status=np.where(valid, "OK", "Missing"), error=np.full(len(sel), np.nan),
            label=lab, source=spath, format="ros-pose", units=units,
        )
    return out


def _table_layout(header: list[str], path: str, line: int) -> dict:
    cols = [h.strip().lower() for h in header]
    layout: dict = {"frame": None, "time": None, "units": None}
    pos: dict[str, int] = {}
    mat: dict[tuple[int, int], int] = {}
    first: dict[str, int] = {}  # the first column of each name (a dict: linear in the header's width)
    for i, c in enumerate(cols):
        j = first.setdefault(c, i)
        if j != i and (c in _KNOWN or _MAT.match(c) or _POS.match(c)):
            raise InputError(path, f"the column {shown(header[i])} appears twice (columns {j + 1} and {i + 1})", line)
        if c in ("frame", "frame#", "index"):
            layout["frame"] = i
        elif c in ("time", "timestamp", "time [sec]", "t_sec", "time_s"):
            layout["time"] = i
        elif c in ("qw", "qx", "qy", "qz"):
            pos[c] = i
        elif (m := _POS.match(c)) is not None:
            pos[m.group(1)] = i
            if m.group(2):
                if layout["units"] not in (None, m.group(2)):
                    raise InputError(path, "the x, y, z columns name different units", line)
                layout["units"] = m.group(2)
        elif (m := _MAT.match(c)) is not None:
            mat[(int(m.group(1)), int(m.group(2)))] = i
    quat = ["x", "y", "z", "qw", "qx", "qy", "qz"]
    if all(k in pos for k in quat) and not mat:
        layout["kind"] = "quaternion"
        layout["cols"] = [pos[k] for k in quat]
        layout["names"] = [header[pos[k]] for k in quat]
    elif mat and all((r, c) in mat for r in range(3) for c in range(4)):
        layout["kind"] = "matrix"
        entries = [(r, c) for r in range(4) for c in range(4) if (r, c) in mat]
        layout["entries"] = entries
        layout["cols"] = [mat[e] for e in entries]
        layout["names"] = [header[mat[e]] for e in entries]
    else:
        raise InputError(
            path,
            "the pose table header must name x,y,z,qw,qx,qy,qz or the matrix entries m00..m23 "
            f"(m30..m33 optional); got {shown(','.join(header[:30]), 200)}",
            line,
        )
    return layout


def read_pose_table(
    path: str | os.PathLike, units: str | None = None, progress: ProgressFn | None = None, text: str | None = None
) -> dict[str, PoseStream]:
    """Read a plain pose table with a header; see the module docstring."""
    return read_fast_or_careful(path, text, progress, _read_pose_table_fast, _read_pose_table_careful, units)


def _table_units(layout: dict, header: list[str], text: str, line: int, units: str | None, path: str) -> str:
    """The units of a pose table (both paths): from ``units``, else from the header's column
    names or a ``# units: m`` comment line before it (``text`` holds the lines through the
    header's, on ``line``); InputError where these contradict each other."""
    for k, comment in enumerate(split_lines(text)[: line - 1], start=1):  # a "# units: m" line before the header
        m = _UNITS_COMMENT.match(comment.strip().lstrip("\ufeff"))
        if m:
            said = m.group(1).lower()
            if layout["units"] not in (None, said):
                raise InputError(path, f"the comment says units {said}, the header's columns x_{layout['units']}", k)
            layout["units"] = said
    if units is None:
        return layout["units"] or "mm"
    if layout["units"] not in (None, units):
        said = f"x_{layout['units']} columns" if any(_POS.match(h.strip().lower()) and "_" in h for h in header) \
            else f"'# units: {layout['units']}' line"
        raise InputError(path, f"units={units!r} contradicts the header's {said}", line)
    return units


def _read_pose_table_careful(
    spath: str, text: str, units: str | None, progress: ProgressFn | None
) -> dict[str, PoseStream]:
    """read_pose_table's careful path: any text, every problem named by file and line."""
    rows, lines = csv_rows(text, progress, skip_comments=True, path=spath)
    if not rows:
        raise InputError(spath, "the pose table holds no header and no poses")
    layout = _table_layout(rows[0], spath, lines[0])
    units = _table_units(layout, rows[0], text, lines[0], units, spath)
    ncol = len(rows[0])
    rows, lines = rows[1:], lines[1:]
    if not rows:
        raise InputError(spath, "the pose table has a header but no poses")
    for r, ln in zip(rows, lines):
        if len(r) != ncol:
            raise InputError(spath, f"expected {ncol} columns (as in the header), got {len(r)}", ln)
    cells = np.array(rows, dtype=object)
    line_arr = np.asarray(lines)
    pose_cells = cells[:, layout["cols"]]
    # field by field, not through a fixed-width string copy of the table (rows x longest field)
    empty = np.fromiter((all(v == "" or v.lower() == "nan" for v in row) for row in pose_cells.tolist()),
                        dtype=bool, count=len(pose_cells))
    valid = ~empty
    n = len(rows)
    frame = (
        int_column(cells[:, layout["frame"]], "frame", line_arr, spath)
        if layout["frame"] is not None
        else np.arange(n, dtype=np.int64)
    )
    time = None
    if layout["time"] is not None:
        time = numeric_columns(cells[:, [layout["time"]]], ["time"], line_arr, spath)[:, 0]
    vals = np.full((n, len(layout["cols"])), np.nan)
    if np.any(valid):
        vals[valid] = numeric_columns(pose_cells[valid], layout["names"], line_arr[valid], spath)
    return _pose_table_streams(layout, frame, time, valid, vals, line_arr, spath, units)


def _read_pose_table_fast(spath: str, data: bytes, units: str | None) -> dict[str, PoseStream] | None:
    """read_pose_table's fast path (see _read_ndi_track_fast in gbec.io.ndi): None, or an
    InputError, for anything but a plain file; the same streams, bit for bit, on those it reads.
    A row of a pose field that is ``nan`` (a missing pose as some write it) is left to the
    careful path."""
    head = head_rows(data, 1, spath, skip_comments=True)
    if head is None:
        return None
    header, hline = head.rows[0], head.lines[0]
    layout = _table_layout(header, spath, hline)
    units = _table_units(layout, header, head.text, hline, units, spath)
    kinds = ["-"] * len(header)
    if layout["frame"] is not None:
        kinds[layout["frame"]] = "i"
    if layout["time"] is not None:
        kinds[layout["time"]] = "f"
    for c in layout["cols"]:
        kinds[c] = "f"
    block = scan_block(data, head.end, hline + 1, "".join(kinds), skip_comments=True)
    if block is None or len(block) == 0:
        return None
    n = len(block)
    frame = np.arange(n, dtype=np.int64)
    if layout["frame"] is not None:
        frame, st = block.number(layout["frame"])
        if not plain(st):
            return None
    time = None
    if layout["time"] is not None:
        time, st = block.number(layout["time"])
        if not plain(st) or not in_range(time):
            return None
    values, st = block.numbers(layout["cols"])
    valid = np.all(st == 0, axis=1)
    if not np.all(valid | np.all(st == 1, axis=1)):  # a row neither all numbers nor all empty
        return None
    vals = np.full(values.shape, np.nan)
    vals[valid] = values[valid]
    if not in_range(vals[valid]):
        return None
    return _pose_table_streams(layout, frame.copy(), None if time is None else time.copy(), valid, vals, block.lines,
                               spath, units)


def _pose_table_streams(
    layout: dict, frame: np.ndarray, time: np.ndarray | None, valid: np.ndarray, vals: np.ndarray,
    line_arr: np.ndarray, spath: str, units: str,
) -> dict[str, PoseStream]:
    """The stream of a pose table (both paths) from its columns: ``vals`` holds the pose columns
    of the layout, NaN in the rows that are not ``valid``."""
    n = len(frame)
    scale = UNIT_SCALE[units]
    T = np.full((n, 4, 4), np.nan)
    if np.any(valid):
        v = vals[valid]
        if layout["kind"] == "quaternion":
            T[valid] = poses_from_quaternions(v[:, 3:7], v[:, :3] * scale, line_arr[valid], spath)
        else:
            M = np.zeros((len(v), 4, 4))
            M[:, 3, 3] = 1.0
            for k, (r, c) in enumerate(layout["entries"]):
                M[:, r, c] = v[:, k]
            M = poses_from_matrices(M, line_arr[valid], spath)
            M[:, :3, 3] *= scale
            T[valid] = M
    name = Path(spath).name.split(".")[0] or "poses"
    return {
        name: PoseStream(
            name=name, frame=frame, time=time, T=T, valid=valid, status=np.where(valid, "OK", "Missing"),
            error=np.full(n, np.nan), label=name, source=spath, format="pose-table", units=units,
            meta={"columns": layout["kind"]},
        )
    }


def write_pose_table(
    path: str | os.PathLike, stream: PoseStream, units: str = "mm", matrix: bool = False,
    quaternions: np.ndarray | None = None,
) -> None:
    """Write one stream as a plain pose table (``frame[,time],x,y,z,qw,qx,qy,qz`` or the 16
    matrix entries ``m00..m33``), positions in ``units``; missing poses as empty fields.
    ``quaternions`` ((N, 4), ``w, x, y, z``) are written instead of converting each rotation."""
    if units not in UNIT_SCALE:
        raise ValueError(f"units must be 'mm' or 'm', got {units!r}")
    scale = UNIT_SCALE[units]
    suffix = "_m" if units == "m" else ""
    cols = ["frame"] + (["time"] if stream.time is not None else [])
    cols += [f"m{r}{c}" for r in range(4) for c in range(4)] if matrix else [f"x{suffix}", f"y{suffix}", f"z{suffix}", "qw", "qx", "qy", "qz"]
    buf = _io.StringIO()
    if matrix and units == "m":  # the m03, m13, m23 names do not say the units: a comment line does
        buf.write("# gbec pose table; units: m\n")
    buf.write(",".join(cols) + "\n")
    npose = 16 if matrix else 7
    if quaternions is not None:
        quaternions = np.asarray(quaternions, dtype=float)
        if quaternions.shape != (len(stream), 4):
            raise ValueError(f"write_pose_table: quaternions have shape {quaternions.shape}, expected ({len(stream)}, 4)")
    elif not matrix and np.any(stream.valid):
        quaternions = np.zeros((len(stream), 4))
        quaternions[stream.valid] = matrix_to_quaternion(stream.T[stream.valid, :3, :3])
    for i in range(len(stream)):
        f = [str(int(stream.frame[i]))] + ([f"{stream.time[i]:.6f}"] if stream.time is not None else [])
        if stream.valid[i]:
            T = stream.T[i].copy()
            T[:3, 3] /= scale
            if matrix:
                f += [repr(float(v)) for v in T.reshape(-1)]
            else:
                f += [repr(float(v)) for v in T[:3, 3]] + [repr(float(v)) for v in quaternions[i]]
        else:
            f += [""] * npose
        buf.write(",".join(f) + "\n")
    atomic_write(path, buf.getvalue())


def write_ros_pose_csv(path: str | os.PathLike, streams: list[PoseStream], units: str = "m") -> None:
    """Write streams of one recording (same frames) as a ROS-style pose CSV, missing as zeros."""
    scale = UNIT_SCALE[units]
    buf = _io.StringIO()
    out = csv.writer(buf, lineterminator="\n")  # quotes a label holding a comma, as read
    n = len(streams[0])
    for i in range(n):
        for s in streams:
            if s.valid[i]:
                q = matrix_to_quaternion(s.T[i, :3, :3])
                t = s.T[i, :3, 3] / scale
                vals = list(t) + [q[1], q[2], q[3], q[0]]
                out.writerow([s.name] + [f"{v:.9f}" for v in vals])
            else:
                out.writerow([s.name] + ["0"] * 7)
    atomic_write(path, buf.getvalue())
