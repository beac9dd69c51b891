"""Shared helpers of the text readers: reading a file, splitting CSV rows with line numbers,
and vectorised numeric conversion that still names the line and column of a bad field."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from gbec.errors import InputError
from gbec.io.pose_stream import BAD_FLOAT, ProgressFn

__all__ = ["csv_rows", "numeric_columns", "read_text"]


def read_text(path: str | os.PathLike, what: str = "tracker file") -> str:
    path = Path(path)
    try:
        data = path.read_bytes()
    except IsADirectoryError:
        raise InputError(path, f"cannot read {what}: it is a directory") from None
    except OSError as e:
        raise InputError(path, f"cannot read {what}: {e.strerror}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    if not text.strip():
        raise InputError(path, f"the {what} is empty")
    return text


def csv_rows(
    text: str, progress: ProgressFn | None = None, skip_comments: bool = False, drop_trailing_empty: bool = False
) -> tuple[list[list[str]], list[int]]:
    """Rows of stripped fields and their 1-based line numbers; blank lines are skipped.

    With ``drop_trailing_empty`` one trailing empty field (a line ending in a comma) is dropped.
    """
    lines = text.splitlines()
    rows: list[list[str]] = []
    numbers: list[int] = []
    n = len(lines)
    step = max(n // 50, 20000)
    for i, row in enumerate(csv.reader(lines)):
        if progress is not None and i % step == 0:
            progress(i / max(n, 1))
        if not row or (len(row) == 1 and not row[0].strip()):
            continue
        if skip_comments and row[0].lstrip().startswith("#"):
            continue
        if drop_trailing_empty and len(row) > 1 and not row[-1].strip():
            row = row[:-1]
        rows.append([f.strip() for f in row])
        numbers.append(i + 1)
    if progress is not None:
        progress(1.0)
    return rows, numbers


def numeric_columns(
    cells: np.ndarray, names: list[str], lines: np.ndarray, path: str, allow_bad_float: bool = False
) -> np.ndarray:
    """(N, K) object array of strings → float array; InputError at the first non-number.

    With ``allow_bad_float`` the NDI BAD_FLOAT value is returned as NaN; otherwise it is refused.
    """
    if cells.size == 0:
        return np.zeros(cells.shape, dtype=float)
    try:
        out = cells.astype(float)
    except ValueError:
        for r in range(cells.shape[0]):
            for c in range(cells.shape[1]):
                try:
                    float(cells[r, c])
                except ValueError:
                    v = cells[r, c]
                    problem = f"empty {names[c]} field" if v == "" else f"non-numeric {names[c]} field {v!r}"
                    raise InputError(path, problem, int(lines[r])) from None
        raise
    bad = np.abs(out) > 1e27  # NDI BAD_FLOAT (-3.697314e28), however it was rounded
    if np.any(bad):
        if not allow_bad_float:
            r, c = np.argwhere(bad)[0]
            raise InputError(path, f"{names[c]} holds NDI's BAD_FLOAT ({BAD_FLOAT:g}) in a frame marked valid", int(lines[r]))
        out[bad] = np.nan
    nonfinite = ~np.isfinite(out)
    if np.any(nonfinite & ~bad):
        r, c = np.argwhere(nonfinite & ~bad)[0]
        raise InputError(path, f"non-finite {names[c]} field {cells[r, c]!r}", int(lines[r]))
    return out


def int_column(cells: np.ndarray, name: str, lines: np.ndarray, path: str) -> np.ndarray:
    """(N,) object array of strings → int64; InputError at the first non-integer."""
    try:
        return np.array([int(v) for v in cells], dtype=np.int64)
    except ValueError:
        for r, v in enumerate(cells):
            try:
                int(v)
            except ValueError:
                problem = f"empty {name} field" if v == "" else f"{name} must be an integer, got {v!r}"
                raise InputError(path, problem, int(lines[r])) from None
        raise
