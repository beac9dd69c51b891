"""Regenerate the bundled example digitization of the TMS holder (seeded, reproducible).

Run with the installed package: ``.venv/bin/python scripts/make_example_data.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import gbec
from gbec.examples import example_tool
from gbec.sim import simulate_digitization

OUT = Path(__file__).resolve().parents[1] / "python" / "gbec" / "data" / "examples"


def main() -> None:
    rng = np.random.default_rng(20240531)
    # A marker mounted about 120 mm out from the flange, tilted 30 degrees.
    angle = np.deg2rad(30.0)
    T = np.eye(4)
    T[:3, :3] = [[1, 0, 0], [0, np.cos(angle), -np.sin(angle)], [0, np.sin(angle), np.cos(angle)]]
    T[:3, 3] = [15.0, -62.0, 118.0]
    dig, _ = simulate_digitization(example_tool("tms_holder"), T, rng, points_per_groove=52, sigma_mm=0.25)
    dig.to_csv(OUT / "tms_holder_digitization.csv")
    (OUT / "tms_holder_truth.json").write_text(
        json.dumps(
            {
                "T_eff_marker": T.tolist(),
                "note": "ground truth of the simulated digitization; maps marker to end-effector coordinates, mm",
                "made_by": f"scripts/make_example_data.py, gbec {gbec.__version__}, seed 20240531, sigma 0.25 mm",
            },
            indent=2,
        )
        + "\n"
    )


if __name__ == "__main__":
    main()
