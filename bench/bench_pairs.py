"""Time and peak memory of the AX = XB closed forms on all pose pairs vs the number of poses (not a test).

Runs build/py/bench_pairs (built with the C++ tests: make build) once per row, in a fresh
process: poses x method x path, where path "all" is gbec's pairs="all" (the pair sums in O(N)),
"stream" the per-pair streamed sums it replaced (closed form only; "diff" is the largest
difference of its 4x4 result from "all"), "consecutive" pairs="consecutive", and "ml" pairs="all"
then the maximum-likelihood refine. best/median over the repeats in that process; peak = the
process's maximum resident set, growth = its rise during the calls. Other load on the machine
makes the times noisy.

Run: make build-cpp && python3 bench/bench_pairs.py [--poses 50 1000 10000] [--repeats 3]
     [--stream-max 1000] [--paths all stream consecutive ml]
"""

from __future__ import annotations

import argparse
import pathlib
import subprocess
import sys

METHODS = ("tsai1989", "park1994", "horaud1995", "andreff1999", "daniilidis1999")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, nargs="+", default=[50, 1000, 10000])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--stream-max", type=int, default=1000, help="largest N for the slow per-pair path")
    ap.add_argument("--paths", nargs="+", default=["all", "stream", "consecutive", "ml"])
    ap.add_argument("--binary", default=str(pathlib.Path(__file__).resolve().parents[1] / "build/py/bench_pairs"))
    args = ap.parse_args()
    print(f"{'poses':>6s} {'method':15s} {'path':12s} {'best s':>9s} {'median s':>9s} {'peak MB':>8s} {'growth MB':>9s}"
          f" {'diff':>9s}")
    for n in args.poses:
        for path in args.paths:
            for method in METHODS:
                if path == "stream" and n > args.stream_max:
                    continue
                if path == "ml" and method != "park1994":
                    continue
                reps = 1 if path == "stream" and n > 1000 else args.repeats
                out = subprocess.run([args.binary, str(n), method, path, str(reps)], capture_output=True, text=True,
                                     check=True).stdout.split()
                _, m, p, best, med, peak, growth, diff = out
                shown = diff if p == "stream" else "-"
                print(f"{n:6d} {m:15s} {p:12s} {float(best):9.3f} {float(med):9.3f} {float(peak):8.1f}"
                      f" {float(growth):9.1f} {shown:>9s}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
