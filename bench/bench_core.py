"""Benchmark of the GBEC core (not a test): median time per call, and where it goes.

1. register_points with 16 and 80 points and calibrate (grooves method, the TMS holder's
   8 grooves x 52 points), from Python through the bindings, in C++ (bench/bench_core.cpp, built
   by `make build` as build/py/bench_core), and as a plain numpy implementation of the same
   method; all three must agree on the result.
2. Every calibrate method from Python, split into the Python wrapper (gbec.calibrate's argument
   checks), the binding (_core._calibrate_float64, what gbec.calibrate calls on dicts of float64
   arrays: numpy -> Eigen copy, options, the result object)
   and the C++ stages (fit features / pair / register / refine / report, timed inside the
   extension by _core._calibrate_stage_times on the same data).
3. The C++ figures of bench_core: each method with its stage breakdown and minimum, the 3x3
   decompositions, and calibrate (grooves, refine) against the number of points per groove
   (10 ... 10,000). The landmarks method is timed in C++ both on the landmarks alone (as from
   Python) and with the 8 grooves digitized too: calibrate reports every digitized groove
   whatever the method, so the second does the grooves' line fits and report as well.
4. Before and after: these figures against bench/bench_core_baseline.txt (recorded before the
   speed work on this machine), with the targets of issue 12.

The machine is shared: figures are medians over many calls (C++: minimums too); expect 10-30 %
run-to-run noise under load.

Run: make build && .venv/bin/python bench/bench_core.py   (BUILD=<dir> if not build/)
"""

from __future__ import annotations

import inspect
import os
import platform
import subprocess
import sys
import time
import timeit
from pathlib import Path

import numpy as np

import gbec
from gbec import _core
from gbec.examples import example_tool
from gbec.sim import random_transform, simulate_digitization

STAGES = ("fit_features", "pair", "register", "refine", "report")


def numpy_register(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    H = (src - cs).T @ (dst - cd)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, cd - R @ cs
    return T


def numpy_calibrate(tool_grooves: dict, traces: dict, n: int = 10) -> np.ndarray:
    src, dst = [], []
    f = np.linspace(0.0, 1.0, n)
    for name, pts in traces.items():
        c = pts.mean(axis=0)
        d = np.linalg.svd(pts - c, full_matrices=False)[2][0]
        t = (pts - c) @ d
        if np.dot(np.arange(len(t)) - (len(t) - 1) / 2, t) < 0:
            d, t = -d, -t
        src.append(c + np.outer(t.min() + f * (t.max() - t.min()), d))
        a, b = tool_grooves[name]
        dst.append(a + np.outer(f, b - a))
    return numpy_register(np.vstack(src), np.vstack(dst))


def median_us(fn, number: int, repeat: int = 15) -> float:
    return float(np.median(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6)


def read_figures(path: Path) -> dict[str, float]:
    """``key value`` lines (``#`` comments skipped)."""
    if not path.exists():
        return {}
    lines = (line.split() for line in path.read_text().splitlines() if line.strip() and not line.startswith("#"))
    return {k: float(v) for k, v in lines}


def cpp_timings() -> dict[str, float]:
    build = Path(os.environ.get("BUILD", "build"))
    exe = build / "py" / "bench_core"
    if not exe.exists():
        print(f"(C++ timings skipped: {exe} not built; run `make build`)")
        return {}
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    return {k: float(v) for k, v in (line.split() for line in out.splitlines())}


def stage_medians(tool: gbec.Tool, grooves: dict, landmarks: dict, method: str, reps: int,
                  report: str = "full") -> dict[str, float]:
    """Median of each C++ stage (and of their total) over `reps` calls, inside the extension."""
    runs = [_core._calibrate_stage_times(tool._model, grooves, landmarks, method=method, report=report)
            for _ in range(reps)]
    return {k: float(np.median([r[k] for r in runs])) for k in ("total", *STAGES)}


def per_call_us(fns: list, calls: int) -> list[np.ndarray]:
    """Each call of each function timed alone (perf_counter around it), the functions taking
    turns call by call so that all see the same machine; one array of microseconds per function."""
    clock = time.perf_counter
    times = [np.empty(calls) for _ in fns]
    for i in range(calls):
        for f, t in zip(fns, times, strict=True):
            a = clock()
            f()
            t[i] = clock() - a
    return [t * 1e6 for t in times]


def python_breakdown(tool: gbec.Tool, dig, method: str, calls: int,
                     report: str = "full") -> tuple[np.ndarray, np.ndarray, dict[str, float], float]:
    """(gbec.calibrate per call, _core.calibrate per call on the same arguments (both us), the C++
    stage medians, the C++ median of back-to-back calls inside the extension)."""
    grooves = {} if method == "landmarks" else dig.grooves
    landmarks = {} if method == "grooves" else dig.landmarks
    kw = {"grooves": grooves, "landmarks": landmarks} if method != "grooves" else {"grooves": grooves}
    model = tool._model
    # The core called as gbec.calibrate calls it on float64 dicts: _core._calibrate_float64 with every
    # option positionally (pybind11 matches keywords by name, which would be charged to the
    # binding), the wrapper's defaults otherwise.
    params = inspect.signature(gbec.calibrate).parameters
    options = [{"method": method, "report": report}.get(n, p.default) for n, p in params.items()
               if n not in ("tool", "grooves", "landmarks")]
    assert _core._calibrate_float64(model, grooves, landmarks, *options) is not None  # the fast path applies
    t_api, t_core = per_call_us([lambda: gbec.calibrate(tool, method=method, report=report, **kw),
                                 lambda: _core._calibrate_float64(model, grooves, landmarks, *options)],
                                calls)
    stages = stage_medians(tool, grooves, landmarks, method, max(calls // 2, 51), report)
    back_to_back = _core._calibrate_stage_times(model, grooves, landmarks, method=method, report=report,
                                                repeat=max(calls // 2, 51))["total"]
    return t_api, t_core, stages, back_to_back


def main() -> int:
    rng = np.random.default_rng(1)
    T = random_transform(rng, 150.0)
    rows = []
    for n in (16, 80):
        src = rng.uniform(-50, 50, size=(n, 3))
        dst = src @ T[:3, :3].T + T[:3, 3] + rng.normal(scale=0.25, size=(n, 3))
        assert np.allclose(gbec.register_points(src, dst).T_target_source, numpy_register(src, dst), atol=1e-9)
        rows.append((f"register_points, {n} points", f"register_points_{n}",
                     median_us(lambda: gbec.register_points(src, dst), 2000),
                     median_us(lambda: numpy_register(src, dst), 2000)))
    tool = example_tool("tms_holder")
    dig, _ = simulate_digitization(tool, T, rng, points_per_groove=52, sigma_mm=0.25, landmarks=True)
    grooves = tool.grooves
    ours = gbec.calibrate(tool, grooves=dig.grooves).T_eff_marker
    assert np.allclose(ours, numpy_calibrate(grooves, dig.grooves), atol=1e-9)
    rows.append(("calibrate grooves, 8 x 52 points", "calibrate_grooves_8x52",
                 median_us(lambda: gbec.calibrate(tool, grooves=dig.grooves), 300),
                 median_us(lambda: numpy_calibrate(grooves, dig.grooves), 300)))
    cpp = cpp_timings()

    print(f"gbec {gbec.__version__}, Python {platform.python_version()}, numpy {np.__version__}, "
          f"{platform.machine()}, {os.cpu_count()} cores; median time per call in microseconds")
    print(f"{'operation':<34}{'C++':>10}{'Python':>10}{'numpy':>10}{'numpy/Python':>14}")
    for label, key, py_us, np_us in rows:
        c = f"{cpp[key]:10.2f}" if key in cpp else f"{'-':>10}"
        print(f"{label:<34}{c}{py_us:10.2f}{np_us:10.2f}{np_us / py_us:13.1f}x")
    print("(all three implementations agree on the transform to 1e-9)")

    print("\nFrom Python, where the time goes (8 grooves x 52 points, 16 landmarks; us per call):")
    print(f"{'method':<11}{'gbec.calibrate':>15}{'(min)':>8}{'wrapper':>9}{'binding':>9}{'C++':>8}{'C++ b2b':>9}   "
          + "  ".join(f"{s:>12}" for s in STAGES))
    py: dict[str, float] = {}
    for method, report, calls in (("grooves", "full", 4000), ("grooves", "transform", 10000),
                                  ("combined", "full", 4000), ("combined", "transform", 10000),
                                  ("landmarks", "full", 4000), ("refine", "full", 400)):
        t_api, t_core, st, b2b = python_breakdown(tool, dig, method, calls, report)
        label = method if report == "full" else f"{method}/tf"
        api, core = float(np.median(t_api)), float(np.median(t_core))
        key = f"py.{method}" if report == "full" else f"py.{method}_transform"
        py[key], py[key + ".min"] = api, float(t_api.min())
        print(f"{label:<11}{api:15.2f}{t_api.min():8.2f}{api - core:9.2f}{core - st['total']:9.2f}{st['total']:8.2f}"
              f"{b2b:9.2f}   " + "  ".join(f"{st[s]:12.2f}" for s in STAGES))
    print("(medians of single calls; gbec.calibrate and _core._calibrate_float64 take turns call by call. "
          "wrapper = gbec.calibrate - _core._calibrate_float64 on the same arguments; binding = "
          "_core._calibrate_float64 - the C++ time "
          "measured inside the extension, one call per Python call; C++ b2b = the same over back-to-back calls "
          "inside the extension; stage columns are medians; /tf = report=\"transform\". This machine's "
          "per-call jitter is large: the median can be 1.5-2x the minimum)")

    if cpp:
        print("\nC++ (bench_core), median us, with the median of each stage:")
        keys = [k for k in cpp if "." not in k and (k.startswith("calibrate_"))]
        print(f"{'case':<42}{'total':>10}{'min':>10}   " + "  ".join(f"{s:>12}" for s in STAGES))
        for k in keys:
            print(f"{k:<42}{cpp[k]:10.2f}{cpp.get(k + '.min', float('nan')):10.2f}   "
                  + "  ".join(f"{cpp.get(k + '.' + s, float('nan')):12.2f}" for s in STAGES))
        if "jacobi_svd3_x1000" in cpp:
            print(f"3x3 decomposition of a scatter matrix: Eigen JacobiSVD {cpp['jacobi_svd3_x1000'] / 1000:.3f} us, "
                  f"symmetric QL eigen {cpp['symmetric_eigen3_x1000'] / 1000:.3f} us, "
                  f"eigenvalues only {cpp.get('symmetric_eigenvalues3_x1000', float('nan')) / 1000:.3f} us, "
                  f"dominant eigenvector by power iteration (the line fit's) "
                  f"{cpp.get('dominant_eigen3_x1000', float('nan')) / 1000:.3f} us")
        print("\nTime against size (8 grooves, N points each; C++, median us):")
        print(f"{'N':>7}{'grooves':>12}{'us/point':>10}{'refine':>12}{'us/point':>10}   refine stages: "
              + "  ".join(STAGES))
        for n in (10, 100, 1000, 10000):
            g, r = cpp.get(f"size_grooves_8x{n}"), cpp.get(f"size_refine_8x{n}")
            if g is None or r is None:
                continue
            stages = "  ".join(f"{cpp[f'size_refine_8x{n}.{s}']:.1f}" for s in STAGES)
            print(f"{n:>7}{g:12.2f}{g / (8 * n):10.4f}{r:12.2f}{r / (8 * n):10.4f}   {stages}")

    before = read_figures(Path(__file__).with_name("bench_core_baseline.txt"))
    if before:
        now = {**cpp, **py}
        print("\nBefore (bench_core_baseline.txt) and now, median us (and the minimum now); targets of issue 12"
              " (met/missed by the median):")
        print(f"{'case':<42}{'before':>10}{'now':>10}{'(min)':>9}{'now/before':>12}{'target':>9}")
        # The issue-12 targets are for the transform a recalibration loop asks for (report="transform");
        # the before figures are the only report there was then (the full one).
        before = {**before, "calibrate_grooves_transform_8x52": before.get("calibrate_grooves_8x52"),
                  "py.grooves_transform": before.get("py.grooves"),
                  "calibrate_combined_transform_8x52": before.get("calibrate_combined_8x52"),
                  "py.combined_transform": before.get("py.combined")}
        before = {k: v for k, v in before.items() if v is not None}
        cases = [("calibrate_grooves_8x52", None), ("calibrate_grooves_transform_8x52", 20.0),
                 ("py.grooves", None), ("py.grooves_transform", 30.0),
                 ("calibrate_combined_8x52", None), ("calibrate_combined_transform_8x52", None),
                 ("py.combined", None), ("py.combined_transform", None), ("calibrate_landmarks_16_with_8x52_grooves", None), ("py.landmarks", None),
                 ("calibrate_refine_8x52", 1000.0), ("py.refine", 1000.0)]
        for key, target in cases:
            if key not in before or key not in now:
                continue
            met = "" if target is None else f"{'<=' if now[key] <= target else '> '}{target:g}"
            low = now.get(key + ".min", float("nan"))
            print(f"{key:<42}{before[key]:10.2f}{now[key]:10.2f}{low:9.2f}{now[key] / before[key]:11.2f}x{met:>9}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
