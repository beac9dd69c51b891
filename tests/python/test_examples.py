"""The example scripts in examples/python run against the installed package and do what they say."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

import gbec

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "python"


def test_tracker_to_result_example(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / "tracker_to_result.py"), str(tmp_path)],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    last = proc.stdout.strip().splitlines()[-1]
    rot = float(last.split("rotation ")[1].split(" deg")[0])
    trans = float(last.split("translation ")[1].split(" mm")[0])
    assert rot < 0.2 and trans < 0.2
    d = json.loads((tmp_path / "result.json").read_text())
    T = np.array(d["T_eff_marker"])
    assert d["method"] == "refine"
    np.testing.assert_allclose(gbec.io.read_transform(tmp_path / "result.tfm"), T, atol=1e-9)
