"""The fast path of the CSV readers (the header read the careful way, the rows in one pass in the
C++ core: gbec.io._text.head_rows and scan_block) against the careful path (csv_rows and the
conversions that name the line of a bad field): bit-identical streams on valid files, and on
every invalid one the careful path's error, the same file, line and problem."""

from __future__ import annotations

import random
import struct
from pathlib import Path

import numpy as np
import pytest

import gbec
from gbec import _core
from gbec.errors import InputError
from gbec.io import ndi, pose_csv
from gbec.io._text import MAX_FIELD_CHARS, csv_rows, read_data, read_text, scan_block
from gbec.sim import random_rotation

FIX = Path(__file__).parent / "fixtures"
CORPUS = Path(__file__).resolve().parents[1] / "fuzz" / "corpus"

READERS = {
    "ndi-track": gbec.io.read_ndi_track,
    "ros-pose": gbec.io.read_ros_pose_csv,
    "pose-table": gbec.io.read_pose_table,
}
FAST = {
    "ndi-track": lambda path, data: ndi._read_ndi_track_fast(str(path), data, "mm", ndi.NDI_OK_STATES),
    "ros-pose": lambda path, data: pose_csv._read_ros_pose_fast(str(path), data, "m"),
    "pose-table": lambda path, data: pose_csv._read_pose_table_fast(str(path), data, None),
}


def outcome(read, *args, **kwargs):
    """What a read gives: its streams, or the InputError it raised."""
    try:
        return read(*args, **kwargs)
    except InputError as e:
        return e


def careful(fmt: str, path: Path):
    """The careful path's streams (a reader given the file's text), or its InputError."""
    try:
        text = read_text(path)
    except InputError as e:
        return e
    return outcome(READERS[fmt], path, text=text)


def bits(a: np.ndarray) -> np.ndarray:
    return a.view(np.uint64) if a.dtype == np.float64 else a


def assert_same(got, want) -> None:
    """Bit-identical streams, or InputErrors with the same message (file, line, problem)."""
    if isinstance(want, InputError):
        assert isinstance(got, InputError), f"the careful path says {want}, the reader returned streams"
        assert type(got) is type(want) and str(got) == str(want) and got.line == want.line
        return
    assert not isinstance(got, InputError), f"the careful path reads the file, the reader says {got}"
    assert list(got) == list(want)
    for key in want:
        a, b = got[key], want[key]
        for attr in ("name", "label", "source", "format", "units", "meta"):
            assert getattr(a, attr) == getattr(b, attr), (key, attr)
        for attr in ("frame", "time", "T", "valid", "status", "error"):
            x, y = getattr(a, attr), getattr(b, attr)
            if y is None:
                assert x is None, (key, attr)
                continue
            assert x.dtype == y.dtype and x.shape == y.shape, (key, attr, x.dtype, y.dtype, x.shape, y.shape)
            assert np.array_equal(bits(x), bits(y)), (key, attr)  # bit for bit, NaNs too


# -- the numbers: as float() and int() read them, or left to the careful path ---------------------

NUMBER_CASES = [
    "0", "-0", "-0.0", "+1.5", "1.", "5.e3", ".5", "-.5", "1e5", "1E+05", "1e-400", "1e400", "5e-324",
    "2.2250738585072014e-308", "1_0", "inf", "nan", "-inf", "Infinity", "0x10", "1e", "e5", ".", "-", "+", "1.2.3",
    "9007199254740993", "9007199254740992.0", "123456789012345678901234567890", "0.1", "0.30000000000000004",
    "1e22", "1e23", "1.7976931348623157e308", "1.7976931348623159e308", "4.9406564584124654e-324",
    "1e0000000000000000000005", "00000000000000000000000001.5", "0.000000000000000000000000000001", "123.456e-10",
    "-3.697314E+28", "3.697314E28", "1e-22", "9999999999999999e-22", "1.5e+0", "1.5e-0", "1 2", "0e400",
]


def random_number_strings(rng: random.Random, n: int) -> list[str]:
    out = []
    for _ in range(n):
        k = rng.random()
        if k < 0.3:
            s = repr(rng.uniform(-1e3, 1e3))
        elif k < 0.5:
            s = f"{rng.uniform(-1e3, 1e3):.{rng.randint(0, 20)}f}"
        elif k < 0.7:
            s = f"{rng.uniform(-1, 1) * 10 ** rng.randint(-30, 30):.{rng.randint(0, 25)}e}"
        elif k < 0.8:  # any double, subnormals included
            s = repr(struct.unpack("<d", struct.pack("<Q", rng.getrandbits(64)))[0])
        else:
            s = "".join(rng.choice("0123456789.eE+- ") for _ in range(rng.randint(1, 12)))
        out.append(s)
    return out


def python_float(s: str) -> tuple[int, float]:
    s = s.strip()
    if not s:
        return 1, np.nan
    try:
        return 0, float(s)
    except ValueError:
        return 2, np.nan


def test_scanned_floats_are_what_float_reads_bit_for_bit():
    rng = random.Random(12)
    cases = [c for c in NUMBER_CASES + random_number_strings(rng, 50000) if c.strip() and c.isascii()]
    data = ("\n".join(cases) + "\n").encode()
    block = scan_block(data, 0, 1, "f")
    assert block is not None
    values, status = block.number(0)
    assert block.lines.tolist() == list(range(1, len(cases) + 1))
    read = 0
    for s, v, st in zip(cases, values.tolist(), status.tolist()):
        want_status, want = python_float(s)
        if st == 0:  # read: the same double as float()
            assert want_status == 0 and struct.pack("<d", v) == struct.pack("<d", want), s
            read += 1
        elif st == 1:
            assert want_status == 1, s
        else:  # left to the careful path: not a number, or one beyond the range of normal doubles
            assert want_status == 2 or "_" in s or not np.isfinite(want) or abs(want) < 2.2250738585072014e-308, s
    assert read > 0.8 * len(cases)


def test_scanned_ints_are_what_int_reads():
    cases = ["0", "-0", "007", "+5", "1_000", "-", "12", "-123456789012345678", "1234567890123456789", "1.0", "1e3",
             "  42 ", "9" * 18, "x"]
    data = ("\n".join(cases) + "\n").encode()
    block = scan_block(data, 0, 1, "i")
    values, status = block.number(0)
    for s, v, st in zip(cases, values.tolist(), status.tolist()):
        if st == 0:
            assert v == int(s), s
        else:  # '+', underscores, 19 digits and more, not an int: left to the careful path
            assert st == 2 and s.strip() in ("+5", "1_000", "-", "1234567890123456789", "1.0", "1e3", "x"), s


# -- the rows: as csv_rows splits them ------------------------------------------------------------


def random_csv(rng: random.Random, ncol: int) -> str:
    lines = []
    for _ in range(rng.randint(0, 25)):
        k = rng.random()
        if k < 0.1:
            line = " " * rng.randint(0, 3)  # blank
        elif k < 0.2:
            line = " " * rng.randint(0, 2) + "# a comment, with, commas"
        else:
            width = ncol if rng.random() < 0.98 else rng.randint(1, ncol + 2)
            line = ",".join(rng.choice(["", " ", "a", " b c ", "1.5", "-2", "x y", "#"]) for _ in range(width))
            if rng.random() < 0.05:
                line += "," + " " * rng.randint(0, 2)  # a trailing empty field
        lines.append(line)
    ends = [rng.choice(["\n", "\r\n", "\r"]) for _ in lines]
    last = rng.choice(["", " ", ",".join(["a"] * ncol)])  # a last line without a line end
    return "".join(line + end for line, end in zip(lines, ends)) + (last if lines else "")


def test_scanned_rows_are_those_csv_rows_reads():
    rng = random.Random(5)
    gave_up = 0
    for _ in range(400):
        ncol = rng.randint(1, 4)
        text = random_csv(rng, ncol)
        for skip_comments in (False, True):
            for drop in (False, True):
                rows, numbers = csv_rows(text, skip_comments=skip_comments, drop_trailing_empty=drop)
                block = scan_block(text.encode(), 0, 1, "s" * ncol, skip_comments=skip_comments, drop_trailing_empty=drop)
                if block is None:  # only for a row of another width
                    assert any(len(r) != ncol for r in rows), text
                    gave_up += 1
                    continue
                assert all(len(r) == ncol for r in rows)
                assert block.lines.tolist() == numbers
                for k in range(ncol):
                    values, codes = block.text(k)
                    assert [values[c] for c in codes.tolist()] == [r[k] for r in rows]
    assert gave_up > 0 and 1600 - gave_up > 400  # both cases, many times (comment lines have 3 fields)


@pytest.mark.parametrize("text, why", [
    ('a,"b"\n', "a quote"), ("a,b\x1b\n", "a control character"), ("a,\xe9\n", "a byte beyond ASCII"),
    ("a,b\tc\n", "a control character"), ("a,b,c,d\n", "more fields than columns"), ("a\n", "another width"),
    ("a," + "x" * (MAX_FIELD_CHARS + 1) + "\n", "beyond the length limit"),
])
def test_the_scan_gives_up_on_what_only_the_careful_path_reads(text, why):
    data = text.encode("latin-1")
    assert scan_block(data, 0, 1, "ss") is None
    said = _core._scan_csv(data, 0, 1, "ss", False, False, MAX_FIELD_CHARS)
    assert isinstance(said, str) and why in said and said.endswith("line 1")


def test_the_scan_refuses_unknown_column_kinds_and_starts_outside_the_data():
    with pytest.raises(ValueError, match="kind 'x'"):
        _core._scan_csv(b"1\n", 0, 1, "x", False, False, 256)
    with pytest.raises(ValueError, match="start"):
        _core._scan_csv(b"1\n", 3, 1, "f", False, False, 256)


# -- whole files: the fast path gives the careful path's streams ---------------------------------


def synthetic_streams(n: int, rng: np.random.Generator, missing: float = 0.05, names=("marker", "probe")):
    frames = 5000 + np.arange(n)
    out = []
    for name in names:
        T = np.tile(np.eye(4), (n, 1, 1))
        T[:, :3, :3] = [random_rotation(rng) for _ in range(n)]
        T[:, :3, 3] = rng.normal(scale=50.0, size=(n, 3)) + [0, 0, -1500]
        valid = rng.uniform(size=n) > missing
        status = np.where(valid, "OK", rng.choice(["Missing", "Too Few Markers", "Partially Out of Volume"], size=n))
        out.append(gbec.io.PoseStream(name=name, frame=frames, time=frames / 60.0, T=T, valid=valid, status=status,
                                      error=rng.uniform(0.05, 0.3, size=n)))
    return out


@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> list[tuple[str, Path]]:
    """Files as gbec's writers write them, in every layout: each read by the fast path."""
    d = tmp_path_factory.mktemp("fast")
    rng = np.random.default_rng(2024)
    s = synthetic_streams(400, rng)
    files = []

    def add(fmt, name, write):
        p = d / name
        write(p)
        files.append((fmt, p))

    add("ndi-track", "ndi.csv", lambda p: gbec.io.write_ndi_track(p, s))
    add("ndi-track", "ndi_full.csv", lambda p: gbec.io.write_ndi_track(p, s, digits=None))
    add("ndi-track", "ndi_old.csv", lambda p: gbec.io.write_ndi_track(p, s, old_layout=True))
    add("ndi-track", "ndi_three.csv", lambda p: gbec.io.write_ndi_track(p, synthetic_streams(50, rng, 0.3, ("a", "b", "c"))))
    add("ros-pose", "ros.csv", lambda p: gbec.io.write_ros_pose_csv(p, s))
    add("ros-pose", "ros_mm.csv", lambda p: gbec.io.write_ros_pose_csv(p, s, units="mm"))
    add("pose-table", "table.csv", lambda p: gbec.io.write_pose_table(p, s[1]))
    add("pose-table", "table_m.csv", lambda p: gbec.io.write_pose_table(p, s[1], units="m"))
    add("pose-table", "table_matrix.csv", lambda p: gbec.io.write_pose_table(p, s[0], matrix=True))
    add("pose-table", "table_matrix_m.csv", lambda p: gbec.io.write_pose_table(p, s[0], units="m", matrix=True))
    no_time = gbec.io.PoseStream(name="robot", frame=s[0].frame, time=None, T=s[0].T, valid=s[0].valid,
                                 status=s[0].status, error=s[0].error)
    add("pose-table", "table_no_time.csv", lambda p: gbec.io.write_pose_table(p, no_time))
    # what people's files hold beyond the writers': a header line and comments, CRLF line ends,
    # a byte order mark, spaces around fields, blank lines, a Latin-1 tool name
    ros = (d / "ros.csv").read_text()
    add("ros-pose", "ros_header.csv", lambda p: p.write_text("# poses\n\nlabel,x,y,z,qx,qy,qz,qw\n" + ros))
    add("ros-pose", "ros_crlf.csv", lambda p: p.write_bytes(ros.replace("\n", "\r\n").encode()))
    ndi_text = (d / "ndi.csv").read_text()
    add("ndi-track", "ndi_bom_spaces.csv",
        lambda p: p.write_bytes(b"\xef\xbb\xbf" + ndi_text.replace(",", " , ").replace("\n", "\n\n", 3).encode()))
    add("ndi-track", "ndi_latin1_name.csv", lambda p: p.write_bytes(ndi_text.replace("probe", "Sonde-\xe4", 1).encode("latin-1")))
    add("ndi-track", "ndi_utf8_name.csv", lambda p: p.write_bytes(ndi_text.replace("probe", "Sonde-\xe4", 1).encode("utf-8")))
    table = (d / "table.csv").read_text()
    add("pose-table", "table_comments.csv", lambda p: p.write_text("# robot poses\n# units: mm\n" + table + "# end\n"))
    return files


def test_the_fast_path_reads_the_generated_files_bit_for_bit_as_the_careful_path(generated):
    for fmt, path in generated:
        fast = FAST[fmt](path, read_data(path))
        assert fast is not None, f"{path.name}: the fast path gave up"
        want = careful(fmt, path)
        assert_same(fast, want)
        assert_same(READERS[fmt](path), want)


BUNDLED = [("ndi-track", FIX / "ndi_track.csv"), ("ndi-track", FIX / "ndi_track_old.csv"),
           ("ros-pose", FIX / "ros_pose.csv"), ("pose-table", FIX / "robot_matrix.csv"),
           ("pose-table", FIX / "robot_quat.csv")]
BUNDLED += [(fmt, p) for fmt in READERS for p in sorted((CORPUS / fmt).glob("*")) if p.is_file()]


@pytest.mark.parametrize("fmt, path", BUNDLED, ids=[f"{f}/{p.name}" for f, p in BUNDLED])
def test_the_bundled_files_read_as_the_careful_path_reads_them(fmt, path):
    assert_same(READERS[fmt](path), careful(fmt, path))


# -- invalid files: the careful path's error ------------------------------------------------------

ODD_FIELDS = ["", " ", "abc", "nan", "NaN", "inf", "-inf", "1e400", "1e-400", "1_0", "+1", " 2 ", '"x"', '"a,b"',
              '"', "1e30", "-3.697314E+28", "0x10", "\x1b[31m", "\xe9", "\x00", "9" * 300, "2", "0", "-0", "1.5",
              "Missing", "OK", "ok", "#", "\r", "\n", "1234567890123456789", "٣"]


def mutate(text: str, rng: random.Random) -> str:
    lines = text.split("\n")
    i = rng.randrange(len(lines))
    fields = lines[i].split(",")
    op = rng.randrange(8)
    if op == 0:  # one field replaced
        fields[rng.randrange(len(fields))] = rng.choice(ODD_FIELDS)
    elif op == 1:  # a field dropped
        del fields[rng.randrange(len(fields))]
    elif op == 2:  # a field added
        fields.insert(rng.randrange(len(fields) + 1), rng.choice(ODD_FIELDS))
    elif op == 3:  # two lines merged
        if i + 1 < len(lines):
            lines[i] += lines.pop(i + 1)
        fields = lines[i].split(",")
    elif op == 4:  # a line dropped or repeated
        if rng.random() < 0.5:
            lines.pop(i)
        else:
            lines.insert(i, lines[i])
        return "\n".join(lines)
    elif op == 5:  # the file cut short
        return text[: rng.randrange(len(text))]
    elif op == 6:  # a byte anywhere
        k = rng.randrange(len(text))
        return text[:k] + rng.choice(ODD_FIELDS) + text[k:]
    else:  # a quaternion off unit norm, or a number off range
        k = rng.randrange(len(fields))
        fields[k] = rng.choice(["0.9", "1.2", "2", "-1e28", "1e27", "1.0000001e27"])
    lines[i] = ",".join(fields)
    return "\n".join(lines)


@pytest.mark.parametrize("fmt", list(READERS))
def test_every_damaged_file_gets_the_careful_paths_error_or_streams(fmt, generated, tmp_path):
    rng = random.Random(list(READERS).index(fmt) + 1)
    sources = [p for f, p in generated if f == fmt]
    refused = 0
    for k in range(250):
        text = sources[k % len(sources)].read_bytes().decode("utf-8", "surrogateescape")
        lines = text.split("\n")
        small = "\n".join(lines[: rng.randint(2, 12)]) + "\n"  # small files: many cases, quickly
        for _ in range(rng.randint(1, 3)):
            small = mutate(small, rng)
        path = tmp_path / f"damaged.{k}.csv"
        path.write_bytes(small.encode("utf-8", "surrogateescape"))
        want = careful(fmt, path)
        assert_same(outcome(READERS[fmt], path), want)
        refused += isinstance(want, InputError)
    assert refused > 50  # most damage is refused, and then with the careful path's message


def test_the_fuzz_regressions_get_the_careful_paths_errors():
    regressions = Path(__file__).resolve().parents[1] / "fuzz" / "regressions"
    for fmt in READERS:
        for path in sorted((regressions / fmt).glob("*")):
            assert_same(outcome(READERS[fmt], path), careful(fmt, path))
