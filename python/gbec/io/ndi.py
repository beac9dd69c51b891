"""NDI tracker exports: NDI Track CSV (current and old layouts) and the Combined API sample CSV.

NDI Track CSV
-------------
One header row, then one row per frame::

    Tools,Port 0x01: <name>  s/n:<serial>,Frame,Time [sec],Face,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error,Markers,State,Tx,Ty,Tz,...

The block from ``Port ...`` to the last marker's ``Tz`` repeats for every tool; each data row
starts with the tool count. ``Q0`` is the quaternion's scalar part, ``Tx..Tz`` are mm, ``Error``
is the RMS marker fit error (mm). A tool that is not tracked has a State such as ``Missing``,
``Too Few Markers`` or ``Partially Out of Volume`` and its transform fields set to NDI's
BAD_FLOAT ``-3.697314E28``. Older exports lack ``Time [sec]`` and label tools ``Port 1``.

Combined API sample CSV
-----------------------
One row per tool per frame::

    Frame#,ToolHandle,Face,TransformStatus,q0,qx,qy,qz,tx,ty,tz,error,#markers,...

a missing transform written as ``Missing`` with empty fields.
"""

from __future__ import annotations

import csv
import io as _io
import os
import re
from collections import Counter
from collections.abc import Collection, Sequence

import numpy as np

from gbec._atomic import atomic_write
from gbec.errors import InputError, shown
from gbec.io._poses import UNIT_SCALE, poses_from_quaternions
from gbec.io._text import (
    BAD_FLOAT,
    MAX_MAGNITUDE,
    csv_rows,
    read_fast_or_careful,
    head_rows,
    in_range,
    int_column,
    numeric_columns,
    plain,
    read_text,
    scan_block,
)
from gbec.pose_stream import PoseStream, ProgressFn
from gbec.rotations import matrix_to_quaternion

__all__ = ["read_ndi_capi", "read_ndi_track", "write_ndi_track"]

NDI_OK_STATES = ("OK",)
CAPI_OK_STATES = ("Enabled", "OK", "Valid")
_POSE_COLS = ["Q0", "Qx", "Qy", "Qz", "Tx", "Ty", "Tz"]
_LABEL = re.compile(r"^(Port\s*[^:]*?)\s*:\s*(.*?)\s*(?:s/n\s*:\s*(\S*))?\s*$", re.IGNORECASE)


def _parse_label(label: str) -> tuple[str, str, str]:
    """'Port 0x01: probe  s/n:123' → ('Port 0x01', 'probe', '123'); 'Port 1' → ('Port 1', 'Port 1', '')."""
    m = _LABEL.match(label)
    if not m:
        return label, label, ""
    port, name, serial = m.group(1), m.group(2), m.group(3) or ""
    return port, (name or port), serial


def _ndi_header(header: list[str], path: str, line: int) -> list[dict]:
    if not header or header[0].lower() != "tools":
        raise InputError(path, f"an NDI Track CSV starts with 'Tools', got {shown(header[0] if header else '')}", line)
    starts = [i for i, f in enumerate(header) if f.lower().startswith("port")]
    if not starts or starts[0] != 1:
        raise InputError(path, "NDI Track header: expected 'Port ...' as the second column", line)
    blocks = []
    for b, s in enumerate(starts):
        end = starts[b + 1] if b + 1 < len(starts) else len(header)
        cols = [f.lower() for f in header[s:end]]
        has_time = len(cols) > 2 and cols[2].startswith("time")
        expected = ["frame"] + (["time [sec]"] if has_time else []) + ["face", "state"]
        expected += [c.lower() for c in _POSE_COLS] + ["error", "markers"]
        got = cols[1 : 1 + len(expected)]
        if got != expected:
            raise InputError(
                path,
                f"NDI Track header: tool block {shown(header[s])} should continue with "
                f"{','.join(e.title() if e != 'time [sec]' else 'Time [sec]' for e in expected)}, "
                f"got {shown(','.join(header[s + 1 : s + 1 + len(expected)]), 120)}",
                line,
            )
        rest = cols[1 + len(expected) :]
        if len(rest) % 4 != 0 or any(rest[k : k + 4] != ["state", "tx", "ty", "tz"] for k in range(0, len(rest), 4)):
            raise InputError(
                path, f"NDI Track header: the marker columns of {shown(header[s])} must repeat State,Tx,Ty,Tz", line
            )
        o = s + 1
        blk = {"label": header[s], "start": s, "frame": o}
        o += 1
        blk["time"] = o if has_time else None
        o += 1 if has_time else 0
        blk["state"] = o + 1
        blk["pose"] = list(range(o + 2, o + 9))
        blk["error"] = o + 9
        blocks.append(blk)
    return blocks


def read_ndi_track(
    path: str | os.PathLike,
    units: str = "mm",
    accept_states: Collection[str] = NDI_OK_STATES,
    progress: ProgressFn | None = None,
    text: str | None = None,
) -> dict[str, PoseStream]:
    """Read an NDI Track CSV export (either layout).

    Parameters
    ----------
    path : path-like
    units : {"mm", "m"}
        Units of ``Tx..Tz`` and ``Error`` in the file (NDI Track writes mm).
    accept_states : collection of str
        States whose frames hold a usable pose (default ``("OK",)``; case-insensitive). A frame in
        any other state, or with BAD_FLOAT fields, is kept as missing with its state.

    Returns
    -------
    dict of str to PoseStream
        Keyed by tool name (the text between ``Port ...:`` and ``s/n:``, or ``Port 1`` in old files).
    """
    return read_fast_or_careful(path, text, progress, _read_ndi_track_fast, _read_ndi_track_careful, units, accept_states)


def _ndi_keys(blocks: list[dict]) -> list[tuple[str, str, str]]:
    """(key, port, serial) of each tool block: the tool's name, or its whole label where two
    tools have the same name."""
    names = [_parse_label(b["label"]) for b in blocks]
    plain_names = Counter(n for _, n, _ in names)
    return [(name if plain_names[name] == 1 else blk["label"], port, serial)
            for blk, (port, name, serial) in zip(blocks, names)]


def _ndi_track_stream(
    blk: dict, key: tuple[str, str, str], frame: np.ndarray, time: np.ndarray | None, status: np.ndarray,
    ok: np.ndarray, vals: np.ndarray, line_arr: np.ndarray, spath: str, units: str, scale: float,
) -> PoseStream:
    """The stream of one tool block from its columns (both paths): ``vals`` (N, 8) holds Q0..Tz
    and Error, NaN where the state is not accepted or the field is BAD_FLOAT."""
    name, port, serial = key
    valid = ok & np.all(np.isfinite(vals[:, :7]), axis=1)
    T = np.full((len(frame), 4, 4), np.nan)
    if np.any(valid):
        T[valid] = poses_from_quaternions(vals[valid, :4], vals[valid, 4:7] * scale, line_arr[valid], spath)
    error = np.where(valid, vals[:, 7] * scale, np.nan)
    return PoseStream(
        name=name, frame=frame, time=time, T=T, valid=valid, status=status, error=error,
        label=blk["label"], source=spath, format="ndi-track", units=units,
        meta={"port": port, "serial": serial, "layout": "current" if time is not None else "old"},
    )


def _read_ndi_track_careful(
    spath: str, text: str, units: str, accept_states: Collection[str], progress: ProgressFn | None
) -> dict[str, PoseStream]:
    """read_ndi_track's careful path: any text, every problem named by file and line."""
    rows, lines = csv_rows(text, progress, drop_trailing_empty=True, path=spath)
    if not rows:
        raise InputError(spath, "the tracker file is empty")
    header, hline = rows[0], lines[0]
    blocks = _ndi_header(header, spath, hline)
    rows, lines = rows[1:], lines[1:]
    if not rows:
        raise InputError(spath, "the NDI Track file has a header but no frames")
    ncol = len(header)
    lens = np.fromiter((len(r) for r in rows), dtype=np.int64, count=len(rows))
    bad = np.flatnonzero(lens != ncol)
    if len(bad):
        i = bad[0]
        raise InputError(spath, f"expected {ncol} columns (as in the header), got {lens[i]}", lines[i])
    cells = np.array(rows, dtype=object)
    line_arr = np.asarray(lines)
    counts = int_column(cells[:, 0], "Tools", line_arr, spath)
    wrong = np.flatnonzero(counts != len(blocks))
    if len(wrong):
        i = wrong[0]
        raise InputError(spath, f"the row says {counts[i]} tools, the header has {len(blocks)}", lines[i])
    accept = {s.lower() for s in accept_states}
    scale = UNIT_SCALE[units]
    out: dict[str, PoseStream] = {}
    for blk, key in zip(blocks, _ndi_keys(blocks)):
        frame = int_column(cells[:, blk["frame"]], "Frame", line_arr, spath)
        time = None
        if blk["time"] is not None:
            time = numeric_columns(cells[:, [blk["time"]]], ["Time [sec]"], line_arr, spath)[:, 0]
        states = cells[:, blk["state"]].tolist()
        ok = np.fromiter((st.lower() in accept for st in states), dtype=bool, count=len(states))
        status = np.array(states, dtype=str)
        vals = np.full((len(rows), 8), np.nan)
        if np.any(ok):
            vals[ok] = numeric_columns(
                cells[ok][:, blk["pose"] + [blk["error"]]], _POSE_COLS + ["Error"], line_arr[ok], spath, allow_bad_float=True
            )
        out[key[0]] = _ndi_track_stream(blk, key, frame, time, status, ok, vals, line_arr, spath, units, scale)
    return out


def _read_ndi_track_fast(
    spath: str, data: bytes, units: str, accept_states: Collection[str]
) -> dict[str, PoseStream] | None:
    """read_ndi_track's fast path (the header the careful way, the rows in one pass in the C++
    core); None, or an InputError, for anything else than a plain file: the careful path then
    reads it and says what is wrong. On the files it reads, the same streams, bit for bit."""
    head = head_rows(data, 1, spath, drop_trailing_empty=True)
    if head is None:
        return None
    header, hline = head.rows[0], head.lines[0]
    blocks = _ndi_header(header, spath, hline)
    kinds = ["-"] * len(header)
    kinds[0] = "i"
    for blk in blocks:
        kinds[blk["frame"]] = "i"
        if blk["time"] is not None:
            kinds[blk["time"]] = "f"
        kinds[blk["state"]] = "s"
        for c in blk["pose"] + [blk["error"]]:
            kinds[c] = "f"
    block = scan_block(data, head.end, hline + 1, "".join(kinds), drop_trailing_empty=True)
    if block is None or len(block) == 0:
        return None
    counts, st = block.number(0)
    if not plain(st) or np.any(counts != len(blocks)):
        return None
    accept = {s.lower() for s in accept_states}
    scale = UNIT_SCALE[units]
    out: dict[str, PoseStream] = {}
    for blk, key in zip(blocks, _ndi_keys(blocks)):
        frame, st = block.number(blk["frame"])
        if not plain(st):
            return None
        time = None
        if blk["time"] is not None:
            time, st = block.number(blk["time"])
            if not plain(st) or not in_range(time):
                return None
            time = time.copy()
        states, codes = block.text(blk["state"])
        ok = np.array([v.lower() in accept for v in states], dtype=bool)[codes]
        status = np.array(states, dtype=str)[codes]
        vals, st = block.numbers(blk["pose"] + [blk["error"]])  # a copy: NaN where not ok or BAD_FLOAT
        if not plain(st[ok]):
            return None
        vals[~ok] = np.nan
        vals[np.abs(vals) > MAX_MAGNITUDE] = np.nan
        out[key[0]] = _ndi_track_stream(blk, key, frame.copy(), time, status, ok, vals, block.lines, spath, units, scale)
    return out


def read_ndi_capi(
    path: str | os.PathLike,
    units: str = "mm",
    accept_states: Collection[str] = CAPI_OK_STATES,
    progress: ProgressFn | None = None,
    text: str | None = None,
) -> dict[str, PoseStream]:
    """Read a CSV written by NDI's Combined API sample (one row per tool per frame).

    Returns a stream per ``ToolHandle``, keyed by the handle as written (e.g. ``"0A"``).
    Frames whose TransformStatus is not in ``accept_states`` (default Enabled/OK/Valid) are
    missing; their fields may be empty.
    """
    spath = str(path)
    text = read_text(path) if text is None else text
    rows, lines = csv_rows(text, progress, path=spath)
    if not rows:
        raise InputError(spath, "the tracker file is empty")
    header = [h.lower() for h in rows[0]]
    expected = ["frame#", "toolhandle", "face", "transformstatus", "q0", "qx", "qy", "qz", "tx", "ty", "tz", "error", "#markers"]
    if header[: len(expected)] != expected:
        raise InputError(spath, f"expected the Combined API header {','.join(expected)},..., "
                                f"got {shown(','.join(rows[0][:13]), 160)}", lines[0])
    rows, lines = rows[1:], lines[1:]
    if not rows:
        raise InputError(spath, "the Combined API file has a header but no frames")
    accept = {s.lower() for s in accept_states}
    by_tool: dict[str, list[int]] = {}
    for i, r in enumerate(rows):
        if len(r) < 4:
            raise InputError(spath, f"expected at least 4 columns (Frame#,ToolHandle,Face,TransformStatus), got {len(r)}", lines[i])
        if r[3].lower() in accept and len(r) < 12:
            raise InputError(spath, f"a {r[3][:40]} transform needs 12 columns (through error), got {len(r)}", lines[i])
        by_tool.setdefault(r[1], []).append(i)
    scale = UNIT_SCALE[units]
    out: dict[str, PoseStream] = {}
    for handle, idx in by_tool.items():
        sub = [rows[i] for i in idx]
        lno = np.asarray([lines[i] for i in idx])
        frame = int_column(np.array([r[0] for r in sub], dtype=object), "Frame#", lno, spath)
        states = [r[3] for r in sub]
        # from the fields themselves: numpy's str arrays drop trailing NULs ("Enabled\0")
        ok = np.fromiter((st.lower() in accept for st in states), dtype=bool, count=len(states))
        status = np.array(states, dtype=str)
        vals = np.full((len(sub), 8), np.nan)
        if np.any(ok):
            cells = np.array([sub[k][4:12] for k in np.flatnonzero(ok)], dtype=object)
            vals[ok] = numeric_columns(
                cells, ["q0", "qx", "qy", "qz", "tx", "ty", "tz", "error"], lno[ok], spath, allow_bad_float=True
            )
        valid = ok & np.all(np.isfinite(vals[:, :7]), axis=1)
        T = np.full((len(sub), 4, 4), np.nan)
        if np.any(valid):
            T[valid] = poses_from_quaternions(vals[valid, :4], vals[valid, 4:7] * scale, lno[valid], spath)
        out[handle] = PoseStream(
            name=handle, frame=frame, time=None, T=T, valid=valid, status=status,
            error=np.where(valid, vals[:, 7] * scale, np.nan), label=f"ToolHandle {handle}",
            source=spath, format="ndi-capi", units=units,
        )
    return out


def write_ndi_track(
    path: str | os.PathLike,
    streams: Sequence[PoseStream],
    old_layout: bool = False,
    digits: int | None = 5,
    quaternions: Sequence[np.ndarray] | None = None,
) -> None:
    """Write streams of one recording (same frames) as an NDI Track CSV, mm (atomically).

    Valid frames get State ``OK``; missing frames their status (``Missing`` when it says OK) and
    BAD_FLOAT transform fields with Error 0, as NDI Track writes them. ``old_layout`` writes the
    older layout (no ``Time [sec]``, tools labelled ``Port 1``); a stream without times (a pose
    table without a time column, say) gets no ``Time [sec]`` column either, rather than invented
    times. Quaternions get 8 decimals and
    positions ``digits`` (5 by default: more than NDI Track prints, so that simulated data keeps
    its precision; ``None`` writes every number in full, so that the file reads back bit for
    bit, as the virtual lab writes it). ``quaternions`` (one (N, 4) array ``w, x, y, z`` per
    stream) writes these instead of converting each rotation (a caller that holds its poses as
    quaternions, so that the file holds exactly them). No per-marker columns are written (gbec
    reads only the tool transforms).
    """
    if not streams:
        raise ValueError("write_ndi_track: no streams")
    n = len(streams[0])
    for s in streams:
        if len(s) != n or not np.array_equal(s.frame, streams[0].frame):
            raise ValueError("write_ndi_track: every stream must have the same frames")
    head = ["Tools"]
    for k, s in enumerate(streams):
        label = f"Port {k + 1}" if old_layout else f"Port 0x{k + 1:02X}: {s.name}  s/n:{s.meta.get('serial', '') or f'{k + 1:08d}'}"
        timed = not old_layout and s.time is not None  # no times: no Time column, rather than invented ones
        head += [label, "Frame"] + (["Time [sec]"] if timed else []) + ["Face", "State"] + _POSE_COLS + ["Error", "Markers"]
    buf = _io.StringIO()
    out = csv.writer(buf, lineterminator="\n")  # quotes a name or state holding a comma, as read
    out.writerow(head)
    bad = f"{BAD_FLOAT:.6E}"
    if quaternions is not None and len(quaternions) != len(streams):
        raise ValueError("write_ndi_track: give one quaternion array per stream")
    quats = []
    for k, s in enumerate(streams):
        if quaternions is not None:
            q = np.asarray(quaternions[k], dtype=float)
            if q.shape != (n, 4):
                raise ValueError(f"write_ndi_track: quaternions[{k}] has shape {q.shape}, expected ({n}, 4)")
        else:
            q = np.zeros((n, 4))
            if np.any(s.valid):
                q[s.valid] = matrix_to_quaternion(s.T[s.valid, :3, :3])
        quats.append(q)
    # column by column (each a list of n strings), then joined row by row: the same text as a
    # csv.writer per row, several times faster on long recordings
    def quoted(v: str) -> str:
        return v if not any(c in v for c in ',"\r\n') else '"' + v.replace('"', '""') + '"'

    def numbers(values: np.ndarray, fmt: str | None) -> list[str]:
        vals = values.tolist()
        return list(map(repr, vals)) if fmt is None else [format(v, fmt) for v in vals]

    columns: list[list[str]] = [[str(len(streams))] * n]
    for k, s in enumerate(streams):
        valid = s.valid
        columns.append([f"0x{k + 1:02X}" if not old_layout else str(k + 1)] * n)
        columns.append([str(f) for f in s.frame.tolist()])
        if not old_layout and s.time is not None:
            columns.append(numbers(np.asarray(s.time, float), None if digits is None else ".4f"))
        columns.append(["1"] * n)
        states = [quoted(str(st)) if str(st).upper() != "OK" else "Missing" for st in s.status.tolist()]
        columns.append(["OK" if v else st for v, st in zip(valid.tolist(), states)])
        q = quats[k]
        t = s.T[:, :3, 3]
        err = np.where(np.isfinite(s.error), s.error, 0.0)
        qf = None if digits is None else f".{digits + 3}f"
        tf = None if digits is None else f".{digits}f"
        ef = None if digits is None else ".4f"
        pose = [numbers(q[:, j], qf) for j in range(4)] + [numbers(np.where(valid, t[:, j], 0.0), tf) for j in range(3)]
        for col in pose:
            columns.append([c if v else bad for c, v in zip(col, valid.tolist())])
        columns.append([c if v else "0.0000" for c, v in zip(numbers(err, ef), valid.tolist())])
        columns.append(["0"] * n)
    if n:
        buf.write("\n".join(map(",".join, zip(*columns))) + "\n")
    atomic_write(path, buf.getvalue())
