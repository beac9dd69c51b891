"""Shared helpers of the text readers: reading a file, splitting CSV rows with line numbers,
and vectorised numeric conversion that still names the line and column of a bad field.

Two paths read a CSV file. The careful path (:func:`csv_rows` and the conversions below) reads
anything and names the file, line and problem of a bad input. The fast path reads the header the
careful way (:func:`head_rows`) and the rows after it in one pass in the C++ core
(:func:`scan_block`), which gives up on anything it cannot read exactly as the careful path does
(a quote, a byte beyond ASCII, a row of another width, a field that is not a plain number where
one is needed); a reader then reads the file the careful way (:func:`read_fast_or_careful`), so that every
error is the careful path's.
"""

from __future__ import annotations

import csv
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from gbec import _core
from gbec._textio import UTF8_BOM, binary_error, read_bytes, read_utf8
from gbec.errors import InputError, shown
from gbec.pose_stream import ProgressFn

__all__ = [
    "BAD_FLOAT", "Block", "Head", "csv_rows", "decode_text", "read_fast_or_careful", "head_rows", "in_range", "is_number",
    "numeric_columns", "plain", "read_data", "read_text", "read_utf8", "scan_block", "split_lines",
]

#: NDI's marker for "no value" in transform fields (NDI Track, Combined API).
BAD_FLOAT = -3.697314e28
#: Longest field accepted in a tracker or pose file. Fields are numbers (at most ~25 characters
#: written in full) and tool names, states and labels; a longer one is damage, and refusing it
#: keeps the readers' memory linear in the file's size (a fixed-width string array of N rows is
#: N times its longest field).
MAX_FIELD_CHARS = 256
#: Largest magnitude of a number the readers accept (beyond it: NDI's BAD_FLOAT, or damage).
MAX_MAGNITUDE = 1e27

_LINE_END = re.compile(r"\r\n|\r|\n")
_LINE_END_BYTES = re.compile(rb"\r\n|\r|\n")
_UTF16_BOMS = (b"\xff\xfe", b"\xfe\xff")


def is_number(s: str) -> bool:
    """Whether a field parses as a float (header and format sniffing)."""
    try:
        float(s)
    except ValueError:
        return False
    return True


def split_lines(text: str) -> list[str]:
    """Lines split at \\n, \\r\\n or \\r only (``str.splitlines`` also splits at \\x85, \\x0c, ...,
    which a Latin-1 file may hold inside a field, and would then misnumber every later line)."""
    lines = _LINE_END.split(text)
    if lines and lines[-1] == "":
        lines.pop()
    return lines


def read_data(path: str | os.PathLike, what: str = "tracker file") -> bytes:
    """The bytes of a text file, a UTF-8 byte order mark dropped (what :func:`decode_text` decodes)."""
    return read_bytes(path, what).removeprefix(UTF8_BOM)


def read_text(path: str | os.PathLike, what: str = "tracker file") -> str:
    return decode_text(path, read_data(path, what), what)


def decode_text(path: str | os.PathLike, data: bytes, what: str = "tracker file") -> str:
    """The text of :func:`read_data`'s bytes: UTF-8, else Latin-1; InputError for UTF-16, a NUL
    byte or nothing but whitespace."""
    if data.startswith(_UTF16_BOMS):
        raise InputError(path, f"the {what} is UTF-16 text; save it as UTF-8 (or ASCII) and try again", 1)
    err = binary_error(path, data, what)
    if err is not None:
        raise err
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    if not text.strip():
        raise InputError(path, f"the {what} is empty")
    return text


def csv_rows(
    text: str,
    progress: ProgressFn | None = None,
    skip_comments: bool = False,
    drop_trailing_empty: bool = False,
    path: str = "",
) -> tuple[list[list[str]], list[int]]:
    """Rows of stripped fields and their 1-based line numbers; blank lines are skipped.

    With ``drop_trailing_empty`` one trailing empty field (a line ending in a comma) is dropped.

    Raises
    ------
    gbec.InputError
        A quote left open at the end of a line (no tracker or pose file quotes a line break, so
        the csv module would otherwise swallow the following lines into one field), or a row the
        csv module cannot split.
    """
    nul = text.find("\0")
    if nul >= 0:  # the csv module would take it for part of a field
        line = text.count("\n", 0, nul) + 1
        raise InputError(path, "a NUL byte: the file holds binary data, not text", line)
    lines = split_lines(text)
    rows: list[list[str]] = []
    numbers: list[int] = []
    n = len(lines)
    step = max(n // 50, 20000)
    reader = csv.reader(lines, strict=True)
    last = 0
    i = 0
    while True:
        try:
            row = next(reader)
        except StopIteration:
            break
        except csv.Error as e:
            problem = "unterminated quote" if "end of data" in str(e) else f"malformed CSV row ({e})"
            raise InputError(path, problem, last + 1) from None
        start, last = last + 1, reader.line_num
        # csv skips nothing, so a row read from more than one line had a quoted line break
        if last > start:
            raise InputError(path, 'unterminated quote: a field opened with " runs past the end of the line', start)
        if progress is not None and i % step == 0:
            progress(i / max(n, 1))
        i += 1
        if not row or (len(row) == 1 and not row[0].strip()):
            continue
        if skip_comments and row[0].lstrip().startswith("#"):
            continue
        if drop_trailing_empty and len(row) > 1 and not row[-1].strip():
            row = row[:-1]
        longest = max(map(len, row))
        if longest > MAX_FIELD_CHARS:
            k = next(k for k, f in enumerate(row) if len(f) == longest)
            raise InputError(
                path, f"field {k + 1} is {longest} characters long (it starts {shown(row[k], 20)}); the fields of "
                f"a tracker or pose file are numbers and names of at most {MAX_FIELD_CHARS}: the file is damaged", start)
        rows.append([f.strip() for f in row])
        numbers.append(start)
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
                    problem = f"empty {names[c]} field" if v == "" else f"non-numeric {names[c]} field {shown(v)}"
                    raise InputError(path, problem, int(lines[r])) from None
        raise
    bad = np.abs(out) > MAX_MAGNITUDE  # NDI BAD_FLOAT (-3.697314e28), however it was rounded
    if np.any(bad):
        if not allow_bad_float:
            r, c = np.argwhere(bad)[0]
            v = out[r, c]
            what = (f"holds NDI's BAD_FLOAT ({BAD_FLOAT:g})" if abs(v / BAD_FLOAT - 1) < 1e-3
                    else f"{shown(cells[r, c], 30)} is beyond 1e27 (no position or rotation is)")
            raise InputError(path, f"{names[c]} {what} in a frame marked valid", int(lines[r]))
        out[bad] = np.nan
    nonfinite = ~np.isfinite(out)
    if np.any(nonfinite & ~bad):
        r, c = np.argwhere(nonfinite & ~bad)[0]
        raise InputError(path, f"non-finite {names[c]} field {shown(cells[r, c])}", int(lines[r]))
    return out


INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1


def int_column(cells: np.ndarray, name: str, lines: np.ndarray, path: str) -> np.ndarray:
    """(N,) object array of strings → int64; InputError at the first non-integer."""
    try:
        return np.array([int(v) for v in cells], dtype=np.int64)
    except (ValueError, OverflowError):
        for r, v in enumerate(cells):
            try:
                k = int(v)
            except ValueError:
                problem = f"empty {name} field" if v == "" else f"{name} must be an integer, got {shown(v)}"
                raise InputError(path, problem, int(lines[r])) from None
            if not INT64_MIN <= k <= INT64_MAX:
                raise InputError(path, f"{name} {v[:40]!r} is out of range (a 64-bit integer)", int(lines[r]))
        raise


# -- the fast path ---------------------------------------------------------------------------------

_T = TypeVar("_T")


def read_fast_or_careful(
    path: str | os.PathLike, text: str | None, progress: ProgressFn | None,
    fast: Callable[..., _T | None], careful: Callable[..., _T], *args: object,
) -> _T:
    """A reader's dispatch: ``fast(path, data, *args)`` on the file's bytes unless the caller gave
    its text; when that gives up or finds a problem (an InputError), ``careful(path, text, *args,
    progress)``, which says the problem as it always has."""
    spath = str(path)
    if text is None:
        data = read_data(path)
        try:
            result = fast(spath, data, *args)
        except InputError:
            result = None
        if result is not None:
            if progress is not None:
                progress(1.0)
            return result
        text = decode_text(path, data)
    return careful(spath, text, *args, progress)


@dataclass
class Head:
    """The first rows of a file as :func:`csv_rows` reads them, and where they are in its bytes."""

    rows: list[list[str]]
    lines: list[int]
    #: the text of the file up to the end of the last of these rows' lines
    text: str
    #: the byte offset of each row's line, and of the line after the last row
    starts: list[int]
    end: int


def head_rows(
    data: bytes, count: int, path: str, skip_comments: bool = False, drop_trailing_empty: bool = False,
    max_lines: int = 10000,
) -> Head | None:
    """The first ``count`` rows of :func:`read_data`'s bytes, read by :func:`csv_rows` (blank
    and comment lines before them skipped as it skips them), or None where the fast path does not
    apply: a file :func:`decode_text` refuses, fewer rows, more than ``max_lines`` lines before
    them, or lines csv_rows reads otherwise than a plain byte-level look says.

    The text is decoded as the whole file would be (UTF-8, else Latin-1) provided the rest of the
    file is ASCII, which :func:`scan_block` checks of what it reads.
    """
    if data.startswith(_UTF16_BOMS) or b"\0" in data:
        return None
    starts: list[int] = []
    lines: list[int] = []
    pos, line, end = 0, 0, 0
    ends = _LINE_END_BYTES.finditer(data)
    while len(starts) < count and pos < len(data) and line < max_lines:
        m = next(ends, None)
        stop, after = (m.start(), m.end()) if m is not None else (len(data), len(data))
        line += 1
        s = data[pos:stop].strip()
        if s and not (skip_comments and s.startswith(b"#")):
            starts.append(pos)
            lines.append(line)
            end = after
        pos = after
    if len(starts) < count:
        return None
    prefix = data[:end]
    try:
        text = prefix.decode("utf-8")
    except UnicodeDecodeError:
        text = prefix.decode("latin-1")
    rows, numbers = csv_rows(text, skip_comments=skip_comments, drop_trailing_empty=drop_trailing_empty, path=path)
    if numbers != lines:
        return None
    return Head(rows=rows, lines=numbers, text=text, starts=starts, end=end)


class Block:
    """The rows of a CSV block read by :func:`scan_block`: each row's line, and its columns by
    index (as in the header)."""

    def __init__(self, kinds: str, scanned: tuple) -> None:
        self.lines, self._floats, self._float_status, self._ints, self._int_status, self._texts = scanned
        self._slot: dict[int, int] = {}
        counts = {"f": 0, "i": 0, "s": 0}
        for k, c in enumerate(kinds):
            if c in counts:
                self._slot[k] = counts[c]
                counts[c] += 1
        self._kinds = kinds

    def __len__(self) -> int:
        return len(self.lines)

    def numbers(self, columns: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """(N, len(columns)) values and statuses (0 a number, 1 empty, 2 anything else; the value
        NaN or 0 then) of float or int columns, all of one kind."""
        kind = self._kinds[columns[0]]
        assert all(self._kinds[c] == kind for c in columns) and kind in "fi"
        slots = [self._slot[c] for c in columns]
        values, status = (self._floats, self._float_status) if kind == "f" else (self._ints, self._int_status)
        return values[:, slots], status[:, slots]

    def number(self, column: int) -> tuple[np.ndarray, np.ndarray]:
        """(N,) values and statuses of one float or int column."""
        values, status = self.numbers([column])
        return values[:, 0], status[:, 0]

    def text(self, column: int) -> tuple[list[str], np.ndarray]:
        """The distinct values of a text column (stripped, in order of first appearance) and (N,)
        codes into them."""
        assert self._kinds[column] == "s"
        return self._texts[self._slot[column]]


def scan_block(
    data: bytes, start: int, first_line: int, kinds: str, skip_comments: bool = False, drop_trailing_empty: bool = False
) -> Block | None:
    """The rows of ``data[start:]`` (its first line numbered ``first_line``) as :func:`csv_rows`
    reads them, each of ``len(kinds)`` columns, column k read as ``kinds[k]`` ('-' not read, 'f'
    a float, 'i' an int, 's' text); None where the block holds anything the fast path does not
    read exactly as the careful path: a quote, a byte beyond printable ASCII, a row of another
    width, a field longer than MAX_FIELD_CHARS. A number is as float() or int() reads it."""
    scanned = _core._scan_csv(data, start, first_line, kinds, skip_comments, drop_trailing_empty, MAX_FIELD_CHARS)
    if isinstance(scanned, str):  # why the fast path does not apply
        return None
    return Block(kinds, scanned)


def plain(status: np.ndarray) -> bool:
    """Whether every field of a status array is a number."""
    return not np.any(status)


def in_range(values: np.ndarray) -> bool:
    """Whether every value is at most MAX_MAGNITUDE in magnitude (numeric_columns refuses more
    unless it allows NDI's BAD_FLOAT)."""
    return not np.any(np.abs(values) > MAX_MAGNITUDE)
