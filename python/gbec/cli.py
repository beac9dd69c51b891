"""The ``gbec`` command line.

Exit codes: 0 success; 2 bad input (a one-line message naming the file, line and problem, and
no output file written); 1 an unexpected internal error (with its traceback).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

import gbec
from gbec.errors import GbecError

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT = 0, 1, 2


def _format_matrix(T: np.ndarray) -> str:
    return "\n".join("  [" + "  ".join(f"{v:11.5f}" for v in row) + "]" for row in T)


def print_calibration(result: gbec.CalibrationResult, out=sys.stdout) -> None:
    """Human-readable report of a calibration: transform, residuals, line errors, FLE (mm)."""
    p = lambda *a: print(*a, file=out)  # noqa: E731
    p(f"method: {result.method}   pairs: {result.num_pairs}   FRE: {result.fre:.4f} mm")
    p("T_eff_marker (maps marker coordinates to end-effector coordinates, mm):")
    p(_format_matrix(result.T_eff_marker))
    if result.grooves:
        p("")
        p(f"{'groove':<10}{'points':>7}{'line RMS':>10}{'line max':>10}{'residual':>10}{'FLE before':>12}{'FLE after':>11}")
        for g in result.grooves:
            p(
                f"{g.name:<10}{g.num_points:>7}{g.line.rms:>10.4f}{g.line.max:>10.4f}{g.residual:>10.4f}"
                f"{g.fle_before:>12.4f}{g.fle_after:>11.4f}"
            )
        p(f"FLE over all groove points: {result.fle_before:.4f} mm before, {result.fle_after:.4f} mm after line correction")
    if result.landmark_residuals:
        p("")
        p("landmark residuals (mm): " + ", ".join(f"{k} {v:.3f}" for k, v in result.landmark_residuals.items()))


def _cmd_demo(args: argparse.Namespace) -> int:
    from gbec.examples import example_digitization, example_tool

    tool = example_tool("tms_holder")
    dig, truth = example_digitization()
    result = gbec.calibrate(
        tool, grooves=dig.grooves, landmarks=dig.landmarks, method=args.method,
        samples_per_groove=args.samples_per_groove,
    )
    print(f"gbec {gbec.__version__} demo: bundled simulated digitization of the example TMS coil holder")
    print(f"({len(dig.grooves)} grooves x {len(next(iter(dig.grooves.values())))} points, "
          f"{len(dig.landmarks)} landmarks, FLE sigma 0.25 mm)\n")
    print_calibration(result)
    dR = truth[:3, :3].T @ result.T_eff_marker[:3, :3]
    angle = np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1)))
    dt = np.linalg.norm(result.T_eff_marker[:3, 3] - truth[:3, 3])
    print(f"\nerror against the simulation's ground truth: rotation {angle:.4f} deg, translation {dt:.4f} mm")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gbec",
        description="Geometry-based hand-eye calibration of robot-mounted tools (lengths in mm).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  gbec demo\n  gbec demo --method combined",
    )
    parser.add_argument("--version", action="version", version=f"gbec {gbec.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    demo = sub.add_parser("demo", help="calibrate the bundled example digitization and print the result")
    demo.add_argument("--method", choices=gbec.calibration.METHODS, default="grooves")
    demo.add_argument("--samples-per-groove", type=int, default=10, metavar="N")
    demo.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (ValueError, GbecError, OSError) as e:  # user error: one line, no traceback
        print(f"gbec {args.command}: error: {e}", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":
    sys.exit(main())
