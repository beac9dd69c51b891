"""calibrate(report="transform"): the transform alone, bit-identical to report="full"."""

from __future__ import annotations

import numpy as np
import pytest

import gbec
from gbec.calibration import REPORTS
from gbec.examples import example_tool
from gbec.sim import random_transform, simulate_digitization

CLOSED_FORM = ("grooves", "landmarks", "combined")
DIAGNOSTICS = (
    "grooves", "landmarks", "groove_residuals", "landmark_residuals", "line_errors", "lines",
    "fle_before_mm", "fle_after_mm", "covariance", "std_rotation_deg", "std_translation_mm",
    "outliers", "weights", "observability", "sigma_mm", "landmark_sigma_mm", "refinement",
)


def random_tool(rng: np.random.Generator) -> gbec.Tool:
    """3-8 grooves 20-80 mm long and 4-6 landmarks within +-60 mm."""
    grooves = {}
    for i in range(int(rng.integers(3, 9))):
        start = rng.uniform(-60, 60, 3)
        d = rng.normal(size=3)
        grooves[f"G{i + 1}"] = (start, start + rng.uniform(20, 80) * d / np.linalg.norm(d))
    landmarks = {f"L{i + 1}": rng.uniform(-60, 60, 3) for i in range(int(rng.integers(4, 7)))}
    return gbec.Tool(landmarks=landmarks, grooves=grooves)


def both(tool, dig, **kw):
    full = gbec.calibrate(tool, grooves=dig.grooves, landmarks=dig.landmarks, **kw)
    lean = gbec.calibrate(tool, grooves=dig.grooves, landmarks=dig.landmarks, report="transform", **kw)
    return full, lean


def test_report_names_come_from_the_cpp_table():
    assert REPORTS == ("full", "transform") == gbec._core.CALIBRATION_REPORTS


@pytest.mark.parametrize("seed", range(12))
def test_transform_equals_full_bit_for_bit_on_random_tools(seed):
    rng = np.random.default_rng(seed)
    tool = random_tool(rng)
    T = random_transform(rng, 200.0)
    dig, _ = simulate_digitization(tool, T, rng, points_per_groove=int(rng.integers(5, 80)),
                                   sigma_mm=0.0 if seed % 4 == 0 else 0.3, landmark_sigma_mm=0.2)
    if seed % 3 == 1:  # one trace end -> start
        dig.grooves["G1"] = dig.grooves["G1"][::-1].copy()
    for method in CLOSED_FORM:
        for orientation in gbec.calibration.ORIENTATIONS:
            for robust in (False, True):
                kw = dict(method=method, orientation=orientation, robust=robust,
                          samples_per_groove=int(rng.integers(2, 25)))
                full, lean = both(tool, dig, **kw)
                assert full.report == "full" and lean.report == "transform"
                # Exact equality on purpose: array_equal, ==, not allclose.
                assert np.array_equal(full.T_eff_marker, lean.T_eff_marker), kw
                assert full.fre_mm == lean.fre_mm, kw
                assert full.num_pairs == lean.num_pairs, kw
                assert full.method == lean.method == method
                R = lean.T_eff_marker[:3, :3]
                assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
                assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


def test_transform_recovers_the_truth_without_noise():
    rng = np.random.default_rng(40)
    tool = example_tool("tms_holder")
    T = random_transform(rng, 150.0)
    dig, _ = simulate_digitization(tool, T, rng, sigma_mm=0.0)
    for method in CLOSED_FORM:
        r = gbec.calibrate(tool, grooves=dig.grooves, landmarks=dig.landmarks, method=method, report="transform")
        assert np.abs(r.T_eff_marker - T).max() < 1e-9
        assert r.fre_mm < 1e-9


@pytest.mark.parametrize("name", DIAGNOSTICS)
def test_diagnostics_of_a_transform_result_raise(name):
    tool = example_tool("tms_holder")
    rng = np.random.default_rng(41)
    dig, _ = simulate_digitization(tool, random_transform(rng), rng)
    full, lean = both(tool, dig, method="landmarks")
    getattr(full, name)  # present on the full result
    with pytest.raises(gbec.GbecError, match=rf"{name}.*report='transform'.*report='full'"):
        getattr(lean, name)


def test_diagnostic_methods_and_aliases_of_a_transform_result_raise():
    tool = example_tool("tms_holder")
    rng = np.random.default_rng(42)
    dig, _ = simulate_digitization(tool, random_transform(rng), rng)
    _, lean = both(tool, dig, method="landmarks")
    for call in (lean.predicted_tre, lean.target_covariance, lean.fitzpatrick1998_tre):
        with pytest.raises(gbec.GbecError, match="report='full'"):
            call([0.0, 0.0, 0.0])
    for alias in ("fle_before", "fle_after", "sigma", "landmark_sigma"):
        with pytest.raises(gbec.GbecError, match="report='full'"):
            getattr(lean, alias)
    assert lean.fre_mm >= 0.0 and lean.num_pairs == 16


def test_invalid_report_values_are_refused():
    tool = example_tool("tms_holder")
    rng = np.random.default_rng(43)
    dig, _ = simulate_digitization(tool, random_transform(rng), rng, points_per_groove=10)
    with pytest.raises(ValueError, match="unknown report 'lean'; choose one of: full, transform"):
        gbec.calibrate(tool, grooves=dig.grooves, report="lean")
    with pytest.raises(ValueError, match="choose one of: full, transform"):
        gbec._core.calibrate(tool._model, dig.grooves, {}, report="Transform")
    with pytest.raises(ValueError, match="closed-form methods"):
        gbec.calibrate(tool, grooves=dig.grooves, method="refine", report="transform")
    with pytest.raises(ValueError, match="closed-form methods"):
        gbec._core.calibrate(tool._model, dig.grooves, {}, method="refine", report="transform")
    # Degenerate data fails as with the full report.
    with pytest.raises(gbec.DegenerateGeometryError):
        gbec.calibrate(tool, grooves={"G1": dig.grooves["G1"]}, report="transform")
