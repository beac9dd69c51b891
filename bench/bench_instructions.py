"""Instructions per calibrate call, counted by valgrind's callgrind (not a test, not a timing).

This VM's per-call times move by 1.5-2x from one minute to the next (bench_core.py gives medians
and minimums); an instruction count does not. Each case runs in a child Python under callgrind
twice, with 0 and with N calls, and the difference over N is the count per call (imports,
setup and the simulator cancel out):

  gbec.calibrate          gbec.calibrate(tool, grooves=..., report="transform"), the TMS holder's
                          8 grooves x 52 points: wrapper + binding + C++
  _core._calibrate_float64  what gbec.calibrate calls on a dict of float64 arrays: binding + C++
                          (on a build from before it, _core.calibrate, which it called then)
  C++ alone               _core._calibrate_stage_times(..., repeat=N): N back-to-back calls inside
                          the extension (plus ~10 clock reads per call for the stage times)

and the same for report="full" (whose loops allocate enough for Python's garbage collector to
run at different points in the two, so its wrapper/binding split is approximate; the totals are
not). Needs valgrind (Debian package `valgrind`; not in the setup).
Instruction counts are not time: a cache miss or a division costs more than an addition.

Run: make build && .venv/bin/python bench/bench_instructions.py   (N=1000 calls by default: ~5 min)
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import sys
import numpy as np
import gbec
from gbec import _core
from gbec.examples import example_tool
from gbec.sim import random_transform, simulate_digitization

case, report, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
rng = np.random.default_rng(1)
tool = example_tool("tms_holder")
dig, _ = simulate_digitization(tool, random_transform(rng, 150.0), rng, points_per_groove=52, sigma_mm=0.25)
g, m = dig.grooves, tool._model
options = ("grooves", 10, "digitization-order", False, "huber", 2.0, None, 3.0, None, None, None, 1e-8, 100, report)
# A build from before _calibrate_float64 (for a before/after: PYTHONPATH=<its python dir>) has
# gbec.calibrate call _core.calibrate.
core = getattr(_core, "_calibrate_float64", _core.calibrate)
assert core(m, g, {}, *options) is not None
if case == "api":
    for _ in range(n):
        gbec.calibrate(tool, grooves=g, report=report)
elif case == "float64":
    for _ in range(n):
        core(m, g, {}, *options)
else:
    _core._calibrate_stage_times(m, g, {}, "grooves", 10, report, max(n, 1))
"""


def instructions(script: Path, case: str, report: str, n: int) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "callgrind.out"
        # Two things would make the counts differ from run to run by thousands per call: callgrind
        # counts every thread, and numpy's BLAS worker threads spin for a while after a BLAS call
        # (the simulator's); and str hashes are randomised per process (dict layouts, set orders
        # in the imports). One BLAS thread and a fixed hash seed: repeated runs agree to ~1k
        # instructions in total.
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "PYTHONHASHSEED": "0"}
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable, str(script),
                        case, report, str(n)], check=True, capture_output=True, env=env)
        match = re.search(r"^summary:\s+(\d+)", out.read_text(), re.MULTILINE)
        if match is None:
            raise RuntimeError(f"no summary line in {out}")
        return int(match.group(1))


def main() -> int:
    if shutil.which("valgrind") is None:
        print("bench_instructions: valgrind is not installed (apt-get install valgrind); nothing measured")
        return 0
    n = int(os.environ.get("N", "1000"))
    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / "child.py"
        script.write_text(CHILD)
        print(f"instructions per call (callgrind, 8 grooves x 52 points; difference of 0 and {n} calls)")
        print(f"{'report':<11}{'gbec.calibrate':>16}{'_calibrate_float64':>20}{'C++ alone':>12}"
              f"{'wrapper':>10}{'binding':>10}")
        for report in ("transform", "full"):
            counts = {}
            for case in ("api", "float64", "cpp"):
                base = 1 if case == "cpp" else 0
                counts[case] = (instructions(script, case, report, n) - instructions(script, case, report, base)) / (
                    n - base)
            print(f"{report:<11}{counts['api']:16.0f}{counts['float64']:20.0f}{counts['cpp']:12.0f}"
                  f"{counts['api'] - counts['float64']:10.0f}{counts['float64'] - counts['cpp']:10.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
