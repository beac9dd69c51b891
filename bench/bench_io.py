"""bench_io: read speed of large tracker files, and end-to-end accuracy of the gbec command on
simulated recordings (pivot file + groove-tracing file -> gbec pivot -> gbec calibrate).

Run: .venv/bin/python bench/bench_io.py   (after `make build`)
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import gbec
from gbec.cli import main
from gbec.examples import example_tool, example_tool_path
from gbec.sim import random_rotation, random_transform, simulate_pivot_recording, simulate_tracker_recording


def synthetic_streams(n: int, rng: np.random.Generator, missing: float = 0.05):
    """Two tools over n frames with random poses and `missing` of the frames lost."""
    frames = 10_000 + np.arange(n)
    out = []
    for name in ("marker", "probe"):
        T = np.tile(np.eye(4), (n, 1, 1))
        base = random_rotation(rng)
        T[:, :3, :3] = base
        T[:, :3, 3] = rng.normal(scale=50.0, size=(n, 3)) + [0, 0, -1500]
        valid = rng.uniform(size=n) > missing
        out.append(gbec.io.PoseStream(name=name, frame=frames, time=frames / 60.0, T=T, valid=valid,
                                      status=np.where(valid, "OK", "Missing"), error=np.full(n, 0.1)))
    return out


def timed_pair(fa, fb, repeat=5):
    """Times of fa and fb, run in turn (a, b, a, b, ...) so that the load of a shared machine
    weighs on both alike; the results of the last runs."""
    ta, tb = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        ra = fa()
        ta.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        rb = fb()
        tb.append(time.perf_counter() - t0)
    return np.array(ta), np.array(tb), ra, rb


def bench_read(tmp: Path, repeat: int = 5) -> None:
    import pandas as pd  # a bench and test dependency only (requirements-dev.txt), not gbec's

    rng = np.random.default_rng(0)
    n = 100_000
    streams = synthetic_streams(n, rng)
    print(f"== read speed: {n} frames x 2 tools, 5% missing; gbec.io.read_tracker beside pandas.read_csv "
          f"(pandas {pd.__version__}) on the same file, run in turn, {repeat} runs each: best and median")
    print(f"{'format':<22}{'size MB':>8}{'gbec s':>8}{'gbec MB/s':>11}{'(median)':>9}"
          f"{'pandas MB/s':>13}{'(median)':>9}{'gbec/pandas':>13}")
    files = []
    p = tmp / "big_ndi.csv"
    gbec.io.write_ndi_track(p, streams)
    both = int(streams[0].valid.sum() + streams[1].valid.sum())
    files.append(("ndi-track", p, both, {}))
    p = tmp / "big_ndi_old.csv"
    gbec.io.write_ndi_track(p, streams, old_layout=True)
    files.append(("ndi-track (old)", p, both, {}))
    p = tmp / "big_ros.csv"
    gbec.io.write_ros_pose_csv(p, streams)
    files.append(("ros-pose", p, both, {"header": None}))  # no header line
    p = tmp / "big_table.csv"
    gbec.io.write_pose_table(p, streams[1])
    files.append(("pose-table (1 tool)", p, int(streams[1].valid.sum()), {}))
    for label, path, expected, pandas_args in files:
        tg, tp, res, frame = timed_pair(lambda: gbec.io.read_tracker(path), lambda: pd.read_csv(path, **pandas_args),
                                        repeat)
        size = os.path.getsize(path) / 1e6
        nval = sum(s.num_valid for s in res.values())
        assert nval == expected, (label, nval, expected)
        assert len(frame) == len(res[next(iter(res))]) * (2 if label == "ros-pose" else 1), (label, len(frame))
        print(f"{label:<22}{size:>8.1f}{tg.min():>8.2f}{size / tg.min():>11.1f}{size / np.median(tg):>9.1f}"
              f"{size / tp.min():>13.1f}{size / np.median(tp):>9.1f}{tp.min() / tg.min():>13.2f}")


def rot_deg(Ra, Rb):
    return float(np.degrees(np.arccos(np.clip((np.trace(Ra.T @ Rb) - 1) / 2, -1, 1))))


def bench_end_to_end(tmp: Path, runs: int = 20) -> None:
    tool = example_tool("tms_holder")
    P = np.array(list(tool.landmarks.values()))
    print(f"\n== end-to-end CLI accuracy: tms_holder, {runs} seeded recordings per noise level")
    print("   (gbec pivot on a 600-frame pivot recording, then gbec calibrate --tracker on one continuous")
    print("    recording of 8 grooves x 120 frames, 5% single-frame probe dropouts, probe lifted 30 frames")
    print("    between grooves; error = largest landmark displacement between estimated and true T_eff_marker)")
    print(f"{'probe sigma mm':>15}{'tip err mm':>12}{'rot med deg':>13}{'trans med mm':>14}{'pt err med':>12}{'pt err p95':>12}{'pt err max':>12}")
    for sigma in (0.05, 0.1, 0.25):
        tip_err, rot, trans, pt = [], [], [], []
        for seed in range(runs):
            rng = np.random.default_rng(1000 + seed)
            T = random_transform(rng)
            tip = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(120, 180)])
            rec = simulate_tracker_recording(tool, T, rng, tip_mm=tip, sigma_mm=sigma, marker_sigma_mm=sigma / 3,
                                             points_per_groove=120, margin_mm=0.0, dropout_fraction=0.05)
            piv = simulate_pivot_recording(rng, tip_mm=tip, sigma_mm=sigma, num_frames=600)
            trace_p, piv_p, out = tmp / "trace.csv", tmp / "pivot.csv", tmp / "r.json"
            gbec.io.write_ndi_track(trace_p, list(rec.values()))
            gbec.io.write_ndi_track(piv_p, list(piv.values()))
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                assert main(["pivot", str(piv_p), "--probe", "probe", "--json"]) == 0
            t_est = np.array(json.loads(buf.getvalue())["tip_mm"])
            with contextlib.redirect_stdout(io.StringIO()):
                code = main(["calibrate", "--tool", str(example_tool_path("tms_holder")), "--tracker", str(trace_p),
                             "--marker", "marker", "--probe", "probe", "--tip", ",".join(f"{v:.6f}" for v in t_est),
                             "-o", str(out)])
            assert code == 0
            Te = np.array(json.loads(out.read_text())["T_eff_marker"])
            tip_err.append(np.linalg.norm(t_est - tip))
            rot.append(rot_deg(Te[:3, :3], T[:3, :3]))
            trans.append(np.linalg.norm(Te[:3, 3] - T[:3, 3]))
            a = (P - T[:3, 3]) @ T[:3, :3]  # landmarks in the marker frame, truth
            b = (P - Te[:3, 3]) @ Te[:3, :3]
            pt.append(np.linalg.norm(a - b, axis=1).max())
        print(f"{sigma:>15.2f}{np.median(tip_err):>12.4f}{np.median(rot):>13.4f}{np.median(trans):>14.4f}"
              f"{np.median(pt):>12.4f}{np.percentile(pt, 95):>12.4f}{np.max(pt):>12.4f}")


if __name__ == "__main__":
    print(f"gbec {gbec.__version__}, numpy {np.__version__}, Python {sys.version.split()[0]}")
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        bench_read(Path(d))
        bench_end_to_end(Path(d))
        print(f"\ntotal {time.perf_counter() - t0:.0f} s")
