"""The GBEC core through the bindings: registration, line fit, tool model, calibration."""

from __future__ import annotations

import dataclasses
import importlib
import importlib.metadata
import json
import threading
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import gbec
from gbec.examples import example_digitization, example_tool
from gbec.sim import random_transform, simulate_digitization


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def apply(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ T[:3, :3].T + T[:3, 3]


# -- version -----------------------------------------------------------------------------------
def test_version_has_one_source():
    assert gbec.__version__ == importlib.metadata.version("gbec")
    assert gbec.__version__.count(".") == 2


# -- names -------------------------------------------------------------------------------------
def test_option_names_come_from_the_cpp_tables():
    # The modules (gbec.handeye and gbec.calibration are also names of functions in gbec).
    calibration, handeye, line_fit, pivot = (
        importlib.import_module(f"gbec.{m}") for m in ("calibration", "handeye", "line_fit", "pivot")
    )
    assert calibration.METHODS == ("grooves", "landmarks", "combined", "refine") == gbec._core.CALIBRATION_METHODS
    assert calibration.ORIENTATIONS == ("digitization-order", "best-fit") == gbec._core.GROOVE_ORIENTATIONS
    assert calibration.LOSSES == line_fit.LOSSES == handeye.LOSSES == ("huber", "cauchy", "none")
    assert handeye.AXXB_METHODS == ("tsai1989", "park1994", "horaud1995", "andreff1999", "daniilidis1999")
    assert handeye.AXZB_METHODS == ("shah2013", "li2010", "ernst2012")
    assert handeye.METHODS == handeye.AXXB_METHODS + handeye.AXZB_METHODS == gbec._core.HANDEYE_METHODS
    assert handeye.SETUPS == ("marker-in-hand", "camera-in-hand") == gbec._core.HANDEYE_SETUPS
    assert handeye.PAIRS == ("all", "consecutive") == gbec._core.PAIR_SELECTIONS
    assert pivot.PIVOT_METHODS == gbec._core.PIVOT_METHODS == ("algebraic", "sphere")
    # Every listed name is accepted by the C++ parser, and the C++ message lists the same names.
    tool = example_tool("tms_holder")
    dig, _ = simulate_digitization(tool, np.eye(4), np.random.default_rng(1), sigma_mm=0.0, points_per_groove=5)
    for o in calibration.ORIENTATIONS:
        assert gbec.calibrate(tool, grooves=dig.grooves, orientation=o).fre_mm < 1e-9
    with pytest.raises(ValueError, match="choose one of: digitization-order, best-fit"):
        gbec._core.calibrate(tool._model, dig.grooves, {}, orientation="random")


# -- keyword options -----------------------------------------------------------------------------
def noisy_handeye_poses(rng, n=12, sigma_mm=0.3):
    X, Z = random_transform(rng, 80.0), random_transform(rng, 1000.0)
    A = np.array([random_transform(rng, 500.0) for _ in range(n)])
    B = np.array([np.linalg.inv(Z) @ a @ X for a in A])
    B[:, :3, 3] += rng.normal(scale=sigma_mm, size=(n, 3))
    return A, B


def test_core_keyword_defaults_are_the_python_defaults(rng):
    # _core takes its defaults from the C++ option structs; the wrappers state theirs. Calling
    # both with no options must give the same result (noisy data: every setting matters).
    A, B = noisy_handeye_poses(rng)
    for refine in (False, True):
        ours, core = gbec.handeye(A, B, refine=refine), gbec._core.handeye(A, B, refine=refine)
        assert np.array_equal(ours.T_eff_marker, core.T_eff_marker) and np.array_equal(ours.T_base_cam, core.T_base_cam)
        motions_a = np.array([np.linalg.inv(A[j]) @ A[i] for i in range(4) for j in range(i + 1, 12)])
        motions_b = np.array([B[j] @ np.linalg.inv(B[i]) for i in range(4) for j in range(i + 1, 12)])
        assert np.array_equal(
            gbec.solve_axxb(motions_a, motions_b, refine=refine).transform,
            gbec._core.solve_axxb(motions_a, motions_b, refine=refine).transform,
        )
        zb = np.linalg.inv(B)
        assert np.array_equal(
            gbec.solve_axzb(A, zb, refine=refine).transform_x, gbec._core.solve_axzb(A, zb, refine=refine).transform_x
        )
    tool = example_tool("tms_holder")
    dig, _ = simulate_digitization(tool, random_transform(rng), rng, sigma_mm=0.2)
    for method in gbec.calibration.METHODS:
        ours = gbec.calibrate(tool, dig.grooves, dig.landmarks, method=method)
        core = gbec._core.calibrate(tool._model, dig.grooves, dig.landmarks, method=method)
        assert np.array_equal(ours.T_eff_marker, core.T_eff_marker), method
    # gbec.calibrate passes its options to _core.calibrate positionally (a recalibration loop pays
    # for every keyword matched): each option must land on the core option of its name.
    # (One groove traced end to start, so that orientation="best-fit" differs from the default.)
    grooves = {**dig.grooves, "G3": dig.grooves["G3"][::-1].copy()}
    T0 = gbec.calibrate(tool, grooves, dig.landmarks).T_eff_marker
    options = {
        "method": "combined", "samples_per_groove": 7, "orientation": "best-fit", "robust": True,
        "loss": "cauchy", "loss_scale": 1.5, "sigma_mm": 0.3, "outlier_threshold": 1.5,
        "landmark_sigma_mm": 0.7, "endpoint_sigma_mm": 4.0, "initial_T_eff_marker": T0,
        "observability_tolerance": 0.9, "max_iterations": 2, "report": "transform",
    }
    refine_only = {"landmark_sigma_mm", "endpoint_sigma_mm", "initial_T_eff_marker", "max_iterations"}
    for name, value in options.items():
        kw = {name: value, "method": "refine"} if name in refine_only else {name: value}
        if name in ("loss", "loss_scale", "sigma_mm", "outlier_threshold"):
            kw["robust"] = True
        ours = gbec.calibrate(tool, grooves, dig.landmarks, **kw)
        core = gbec._core.calibrate(tool._model, grooves, dig.landmarks, **kw)
        default = gbec.calibrate(tool, grooves, dig.landmarks, **{k: v for k, v in kw.items() if k != name})
        assert np.array_equal(ours.T_eff_marker, core.T_eff_marker), name
        assert ours.report == core.report
        if ours.report == "full":
            flagged = {k: list(v) for k, v in ours.outliers.items()}
            assert flagged == {k: list(v) for k, v in core.outliers.items()}, name
            assert ours.observability.rank == core.observability.rank, name
            assert (ours.refinement is None) == (core.refinement is None), name
            if ours.refinement is not None:
                assert ours.refinement.iterations == core.refinement.iterations, name
        # ...and it is an option that does something here (else the check above proves nothing).
        changed = not np.array_equal(ours.T_eff_marker, default.T_eff_marker) or ours.report != default.report
        if ours.report == "full" and not changed:
            changed = (
                {k: list(v) for k, v in ours.outliers.items()} != {k: list(v) for k, v in default.outliers.items()}
                or ours.observability.free_directions != default.observability.free_directions
                or (ours.refinement is not None and ours.refinement.iterations != default.refinement.iterations)
            )
        assert changed, name


def test_rotation_scale_mm_and_its_deprecated_alias(rng):
    A, B = noisy_handeye_poses(rng)
    default = gbec.handeye(A, B)
    scaled = gbec.handeye(A, B, rotation_scale_mm=30.0)
    assert not np.allclose(scaled.T_base_cam, default.T_base_cam, rtol=0, atol=1e-9)  # the world-side fit uses it
    np.testing.assert_array_equal(gbec.handeye(A, B, rotation_scale=30.0).T_base_cam, scaled.T_base_cam)
    np.testing.assert_array_equal(gbec.handeye(A, B, rotation_scale_mm=100.0).T_base_cam, default.T_base_cam)
    with pytest.raises(TypeError, match="rotation_scale is its deprecated alias"):
        gbec.handeye(A, B, rotation_scale_mm=30.0, rotation_scale=30.0)
    with pytest.raises(ValueError, match="rotation_scale_mm must be a number"):
        gbec.solve_axzb(A, np.linalg.inv(B), rotation_scale_mm="x")
    refined = gbec.solve_axzb(A, np.linalg.inv(B), refine=True, rotation_scale_mm=10.0)
    np.testing.assert_array_equal(
        gbec.solve_axzb(A, np.linalg.inv(B), refine=True, rotation_scale=10.0).transform_x, refined.transform_x
    )


# -- unit-named results and their deprecated aliases ---------------------------------------------
def _old(obj, name):
    """An attribute under its deprecated name: it must warn, naming the new one, and is returned."""
    with pytest.warns(DeprecationWarning, match=rf"\.{name} is deprecated .*; use {name}_mm|\.transform is deprecated"):
        return getattr(obj, name)


def test_results_name_their_units_and_keep_the_old_names_as_aliases(rng):
    src = rng.uniform(-50, 50, size=(10, 3))
    T = random_transform(rng)
    dst = apply(T, src) + rng.normal(scale=0.1, size=src.shape)
    reg = gbec.register_points(src, dst)
    np.testing.assert_allclose(apply(reg.T_target_source, src), dst, atol=1.0)  # maps source into target
    assert np.array_equal(_old(reg, "transform"), reg.T_target_source) and _old(reg, "fre") == reg.fre_mm > 0

    pts = np.outer(np.linspace(0, 40, 30), [1.0, 2.0, 2.0]) / 3 + rng.normal(scale=0.1, size=(30, 3))
    for f in (gbec.fit_line(pts), gbec.fit_line_robust(pts)):
        assert (_old(f, "rms"), _old(f, "mean"), _old(f, "max"), _old(f, "sigma")) == (f.rms_mm, f.mean_mm, f.max_mm, f.sigma_mm)
        assert 0 < f.mean_mm < f.rms_mm < f.max_mm

    tool = example_tool("tms_holder")
    dig, _ = simulate_digitization(tool, random_transform(rng), rng, sigma_mm=0.2)
    for method in ("grooves", "refine"):
        r = gbec.calibrate(tool, dig.grooves, dig.landmarks, method=method)
        assert (_old(r, "fre"), _old(r, "fle_before"), _old(r, "fle_after"), _old(r, "sigma"), _old(r, "landmark_sigma")) == (
            r.fre_mm, r.fle_before_mm, r.fle_after_mm, r.sigma_mm, r.landmark_sigma_mm
        )
        assert r.fre_mm > 0 and r.sigma_mm > 0 and r.landmark_sigma_mm > 0
        for g in r.grooves:
            assert (_old(g, "residual"), _old(g, "fle_before"), _old(g, "fle_after")) == (g.residual_mm, g.fle_before_mm, g.fle_after_mm)
            assert g.line.rms_mm == _old(g.line, "rms")
        for lm in r.landmarks:
            assert _old(lm, "residual") == lm.residual_mm == pytest.approx(
                np.linalg.norm(apply(r.T_eff_marker, dig.landmarks[lm.name][None])[0] - tool.landmarks[lm.name])
            )

    poses = []
    for _ in range(30):
        P = np.eye(4)
        P[:3, :3] = Rotation.from_rotvec(rng.normal(scale=0.4, size=3)).as_matrix()
        P[:3, 3] = np.array([10.0, -5.0, 300.0]) - P[:3, :3] @ [0.0, 0.0, 120.0] + rng.normal(scale=0.1, size=3)
        poses.append(P)
    core = gbec._core.pivot_calibration(np.array(poses))
    assert (_old(core, "rms"), _old(core, "max")) == (core.rms_mm, core.max_mm)
    piv = gbec.pivot_calibration(np.array(poses))
    assert (_old(piv, "rms"), _old(piv, "max")) == (piv.rms_mm, piv.max_mm) == (core.rms_mm, core.max_mm)
    assert 0 < piv.rms_mm < piv.max_mm
    fields = {f.name for f in dataclasses.fields(piv)}
    assert "rms_mm" in fields and "max" not in fields


# -- registration ------------------------------------------------------------------------------
def test_register_points_recovers_random_transforms_exactly(rng):
    for n in (3, 4, 16, 80):
        for _ in range(20):
            T = random_transform(rng, 200.0)
            src = rng.uniform(-50, 50, size=(n, 3))
            r = gbec.register_points(src, apply(T, src))
            assert np.max(np.abs(r.T_target_source - T)) < 1e-9
            assert r.fre_mm < 1e-9
            assert r.residuals.shape == (n,)
            assert r.T_target_source.shape == (4, 4)


def test_register_points_matches_scipy_kabsch_on_noisy_data(rng):
    # Independent implementation: scipy's align_vectors solves the same weighted Wahba problem
    # on the centred points; the translation follows from the centroids.
    for _ in range(50):
        n = int(rng.integers(4, 40))
        T = random_transform(rng)
        src = rng.uniform(-60, 60, size=(n, 3))
        dst = apply(T, src) + rng.normal(scale=0.5, size=(n, 3))
        w = rng.uniform(0.1, 2.0, size=n)
        ours = gbec.register_points(src, dst, weights=w)
        cs, cd = (w @ src) / w.sum(), (w @ dst) / w.sum()
        rot, _ = Rotation.align_vectors(dst - cd, src - cs, weights=w)
        R = rot.as_matrix()
        assert np.max(np.abs(ours.T_target_source[:3, :3] - R)) < 1e-9
        assert np.max(np.abs(ours.T_target_source[:3, 3] - (cd - R @ cs))) < 1e-9
        resid = np.linalg.norm(apply(ours.T_target_source, src) - dst, axis=1)
        assert np.allclose(ours.residuals, resid, atol=1e-12)
        assert ours.fre_mm == pytest.approx(np.sqrt(w @ resid**2 / w.sum()), rel=1e-12)


def test_register_points_never_returns_a_reflection(rng):
    src = rng.uniform(-50, 50, size=(8, 3))
    src[:, 2] = 0.0  # planar
    T = random_transform(rng)
    r = gbec.register_points(src, apply(T, src))
    assert np.linalg.det(r.T_target_source[:3, :3]) == pytest.approx(1.0, abs=1e-12)
    assert np.max(np.abs(r.T_target_source - T)) < 1e-9
    mirrored = src.copy()
    mirrored[:, 0] *= -1
    mirrored[:, 2] = rng.normal(size=8)
    r = gbec.register_points(src + rng.normal(scale=1.0, size=src.shape), mirrored)
    R = r.T_target_source[:3, :3]
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)


def test_register_points_fre_statistics_follow_fitzpatrick(rng):
    sigma, n, trials = 0.25, 16, 3000
    fre2 = []
    for _ in range(trials):
        src = rng.uniform(-50, 50, size=(n, 3))
        dst = apply(random_transform(rng), src) + rng.normal(scale=sigma, size=(n, 3))
        fre2.append(gbec.register_points(src, dst).fre_mm ** 2)
    predicted = (1 - 2 / n) * 3 * sigma**2
    assert np.mean(fre2) / predicted == pytest.approx(1.0, abs=0.04)


@pytest.mark.parametrize(
    "source,target,weights,fragment",
    [
        (np.zeros((2, 3)), np.zeros((2, 3)), None, "at least 3 point pairs"),
        (np.zeros((4, 3)), np.zeros((5, 3)), None, "source has 4 points but target has 5"),
        (np.zeros((4, 2)), np.zeros((4, 2)), None, "must have shape (N, 3), got (4, 2)"),
        (np.zeros(12), np.zeros(12), None, "must have shape (N, 3), got (12,)"),
        (np.eye(3), np.eye(3), [1, -1, 1], "weight 1 is -1"),
        (np.eye(3), np.eye(3), [0, 0, 0], "all weights are zero"),
        (np.eye(3), np.eye(3), [1, 1], "got 2 weights for 3 points"),
        (np.array([[0, 0, 0], [1, np.nan, 0], [0, 1, 0]]), np.eye(3), None, "non-finite"),
        ([["a", "b", "c"]] * 3, np.eye(3), None, "numeric"),
    ],
)
def test_register_points_rejects_bad_input(source, target, weights, fragment):
    with pytest.raises(ValueError) as e:
        gbec.register_points(source, target, weights)
    assert fragment in str(e.value)


def test_register_points_rejects_collinear_points_naming_the_singular_values():
    line = np.outer(np.arange(5.0), [1.0, 2.0, 3.0])
    with pytest.raises(gbec.DegenerateGeometryError, match=r"collinear \(singular values") as e:
        gbec.register_points(line, line)
    assert isinstance(e.value, gbec.GbecError)
    with pytest.raises(gbec.DegenerateGeometryError, match="coincident"):
        gbec.register_points(np.ones((4, 3)), np.ones((4, 3)))


def test_register_points_gives_the_same_results_from_several_threads(rng):
    # Thread safety: four threads calling at once all get the exact answer.
    src = rng.uniform(-50, 50, size=(80, 3))
    T = random_transform(rng)
    dst = apply(T, src)
    errors = []

    def work():
        for _ in range(200):
            errors.append(np.max(np.abs(gbec.register_points(src, dst).T_target_source - T)))

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(errors) == 800 and max(errors) < 1e-9


# -- the GIL -----------------------------------------------------------------------------------
def _python_progress_during(call) -> tuple[int, float]:
    """Runs ``call()`` while another thread counts in a Python loop. Returns the count that thread
    reached in the middle half of the call, and the call's duration (s)."""
    stamps: list[float] = []
    stop = []

    def count():
        n = 0
        while not stop:
            n += 1
            if n % 256 == 0:
                stamps.append(time.perf_counter())

    counter = threading.Thread(target=count)
    counter.start()
    try:
        while not stamps:  # the counter is running
            time.sleep(1e-3)
        t0 = time.perf_counter()
        call()
        t1 = time.perf_counter()
    finally:
        stop.append(True)
        counter.join()
    quarter = (t1 - t0) / 4
    return 256 * sum(1 for t in stamps if t0 + quarter < t < t1 - quarter), t1 - t0


def _long_calls():
    """One long call (0.2-0.4 s on the development machine) through each releasing binding, on
    inputs built in advance; _core directly, so that the call is the C++ work."""
    rng = np.random.default_rng(7)
    src = rng.uniform(-50, 50, size=(800_000, 3))
    dst = apply(random_transform(rng), src)
    line = np.outer(np.linspace(0, 100, 200_000), [1.0, 2.0, 2.0]) / 3 + rng.normal(scale=0.1, size=(200_000, 3))
    tool = example_tool("tms_holder")
    dig, _ = simulate_digitization(tool, random_transform(rng), rng, points_per_groove=4000)
    A, B = noisy_handeye_poses(rng, n=700)
    M = rng.normal(size=(250_000, 3, 3))
    return {
        "register_points": lambda: gbec._core.register_points(src, dst),
        "fit_line_robust": lambda: gbec._core.fit_line_robust(line),
        "calibrate": lambda: gbec._core.calibrate(tool._model, dig.grooves, {}, method="refine"),
        "handeye": lambda: gbec._core.handeye(A, B, refine=True),
        "nearest_rotation": lambda: gbec._core.nearest_rotation(M),
    }


@pytest.fixture(scope="module")
def long_calls():
    return _long_calls()


@pytest.mark.parametrize("name", ["register_points", "fit_line_robust", "calibrate", "handeye", "nearest_rotation"])
def test_long_calls_release_the_gil(long_calls, name):
    # While a call holds the GIL no other Python thread runs, so a thread counting in a Python loop
    # stands still from the moment the C++ work starts until it ends: in the middle half of the
    # call its count does not move at all. With the GIL released it counts on, on a core of its own
    # or time-sliced with the call (tens of milliseconds at worst on a loaded machine, against a
    # middle half of 0.1-0.2 s). The count is compared with zero, not with a speed.
    progress, duration = _python_progress_during(long_calls[name])
    assert progress >= 1000, (
        f"{name}: a Python thread counted {progress} in the middle half of a {duration:.3f} s call; "
        "the call holds the GIL"
    )


# -- nearest rotation --------------------------------------------------------------------------
def test_nearest_rotation_matches_numpy_svd(rng):
    # Independent implementation: numpy's SVD with the sign fix diag(1, 1, det(U V^T)). Gaussian
    # matrices have distinct singular values, so the nearest rotation is unique.
    M = rng.normal(size=(300, 3, 3)) * rng.uniform(0.1, 100.0, size=(300, 1, 1))
    U, _, Vt = np.linalg.svd(M)
    D = np.tile(np.eye(3), (len(M), 1, 1))
    D[:, 2, 2] = np.sign(np.linalg.det(U @ Vt))
    expected = U @ D @ Vt
    R = gbec._core.nearest_rotation(M)
    assert R.shape == (300, 3, 3) and R.dtype == np.float64
    np.testing.assert_allclose(R, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, rtol=0, atol=1e-12)
    assert np.count_nonzero(np.linalg.det(M) < 0) > 100  # reflections were corrected, not kept
    one = gbec._core.nearest_rotation(M[7].tolist())
    assert one.shape == (3, 3)
    np.testing.assert_allclose(one, R[7], rtol=0, atol=1e-12)
    Q = Rotation.random(5, random_state=3).as_matrix()
    np.testing.assert_allclose(gbec._core.nearest_rotation(Q), Q, rtol=0, atol=1e-12)
    assert gbec._core.nearest_rotation(np.zeros((0, 3, 3))).shape == (0, 3, 3)


@pytest.mark.parametrize(
    "M,fragment",
    [
        (np.eye(4), "M must have shape (3, 3) or (N, 3, 3), got (4, 4)"),
        (np.zeros((2, 3, 4)), "got (2, 3, 4)"),
        (np.zeros(9), "got (9,)"),
        (np.array([np.eye(3), np.full((3, 3), np.nan)]), "M[1] contains a non-finite value"),
        (np.full((3, 3), np.inf), "M contains a non-finite value"),
        (np.eye(3, dtype=bool), "M must be a real numeric array, got booleans"),
    ],
)
def test_nearest_rotation_rejects_bad_input(M, fragment):
    with pytest.raises(ValueError) as e:
        gbec._core.nearest_rotation(M)
    assert fragment in str(e.value)


# -- line fit ----------------------------------------------------------------------------------
def test_fit_line_recovers_a_known_line():
    d = np.array([2.0, -1.0, 2.0]) / 3.0
    pts = np.array([10.0, 5.0, -3.0]) + np.outer(np.linspace(-20, 20, 41), d)
    f = gbec.fit_line(pts)
    assert np.allclose(f.direction, d, atol=1e-12)  # oriented along the point order
    assert f.rms_mm < 1e-9 and f.max_mm < 1e-9
    assert f.extent == pytest.approx((-20.0, 20.0), abs=1e-9)
    assert np.allclose(f.point_at(f.extent[0]), pts[0], atol=1e-9)
    flipped = gbec.fit_line(pts[::-1])
    assert np.allclose(flipped.direction, -d, atol=1e-12)


def test_fit_line_matches_numpy_svd(rng):
    pts = rng.normal(size=(200, 3)) * [30.0, 0.5, 0.3] + [1.0, 2.0, 3.0]
    f = gbec.fit_line(pts)
    c = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - c)
    assert abs(abs(f.direction @ vt[0]) - 1.0) < 1e-12
    perp = (pts - c) - np.outer((pts - c) @ f.direction, f.direction)
    assert np.allclose(f.distances, np.linalg.norm(perp, axis=1), atol=1e-12)
    assert f.rms_mm == pytest.approx(np.sqrt(np.mean(f.distances**2)), rel=1e-12)


def test_fit_line_rejects_bad_input():
    with pytest.raises(ValueError, match="at least 2 points"):
        gbec.fit_line(np.zeros((1, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        gbec.fit_line([[0, 0, 0], [1, np.inf, 0]])
    with pytest.raises(gbec.DegenerateGeometryError, match="coincide"):
        gbec.fit_line(np.ones((5, 3)))


# -- tool model --------------------------------------------------------------------------------
def test_circular_flange_follows_equation_one():
    thetas = [0.0, 100.0, 230.0]
    tool = gbec.Tool.circular_flange(radius=42.0, thetas_deg=thetas, heights=[1.0, 2.0, 3.0])
    for i, (name, p) in enumerate(tool.landmarks.items()):
        th = np.radians(thetas[i])
        assert name == f"L{i + 1}"
        assert np.allclose(p, [42.0 * np.cos(th), 42.0 * np.sin(th), i + 1.0], atol=1e-12)


def test_tool_grooves_may_name_landmarks_and_keep_their_order():
    tool = gbec.Tool(
        landmarks={"a": [0, 0, 0], "b": [10, 0, 0], "c": [0, 10, 0]},
        grooves={"z": ("a", "b"), "y": ([0, 0, 5], "c")},
    )
    assert list(tool.grooves) == ["z", "y"]
    assert np.allclose(tool.grooves["z"][1], [10, 0, 0])
    assert np.allclose(tool.grooves["y"][0], [0, 0, 5])


@pytest.mark.parametrize(
    "kwargs,fragment",
    [
        ({"landmarks": {"a": [0, 0, 0], "b": [1, 0, 0]}}, "at least 3"),
        ({"landmarks": {"a": [0, 0, 0], "b": [1, 0, 0], "c": [2, 0, 0]}}, "collinear"),
        ({"landmarks": {"a": [0, 0, 0], "b": [1, 0], "c": [2, 1, 0]}}, "landmark 'b' must be 3 numbers"),
        ({"landmarks": {"a": [0, 0, np.nan], "b": [1, 0, 0], "c": [0, 1, 0]}}, "non-finite"),
        ({"landmarks": {"a": [0, 0, 0], "b": [1, 0, 0], "c": [0, 1, 0]}, "grooves": {"a": ("a", "b")}}, "used twice"),
        ({"landmarks": {"a": [0, 0, 0], "b": [1, 0, 0], "c": [0, 1, 0]}, "grooves": {"g": ("a", "q")}},
         "names landmark 'q'"),
        ({"landmarks": {"a": [0, 0, 0], "b": [1, 0, 0], "c": [0, 1, 0]}, "grooves": {"g": ("a", "a")}},
         "coincident start and end"),
    ],
)
def test_tool_validation_names_the_problem(kwargs, fragment):
    with pytest.raises(ValueError) as e:
        gbec.Tool(**kwargs)
    assert fragment in str(e.value)


def test_bundled_tools():
    holder = example_tool("tms_holder")
    assert len(holder.grooves) == 8 and len(holder.landmarks) == 16
    start, end = holder.grooves["G1"]
    assert np.allclose(start, holder.landmarks["L1"]) and np.allclose(end, holder.landmarks["L2"])
    guide = example_tool("drill_guide")
    assert list(guide.landmarks) == ["D1", "D2", "D3", "D4"] and not guide.grooves
    points = list(guide.landmarks.values())
    d = [np.linalg.norm(a - b) for i, a in enumerate(points) for b in points[i + 1 :]]
    assert min(abs(x - y) for i, x in enumerate(d) for y in d[i + 1 :]) > 1.0  # asymmetric


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_tool_file_round_trip(tmp_path, suffix):
    holder = example_tool("tms_holder")
    path = tmp_path / f"holder{suffix}"
    holder.to_file(path)
    again = gbec.Tool.from_file(path)
    assert again.name == "tms_holder"
    for name, p in holder.landmarks.items():
        assert np.array_equal(again.landmarks[name], p)
    for name, (a, b) in holder.grooves.items():
        assert np.array_equal(again.grooves[name][0], a) and np.array_equal(again.grooves[name][1], b)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temp file left behind


def test_tool_file_units_in_metres(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text('units = "m"\n[landmarks]\na = [0, 0, 0]\nb = [0.1, 0, 0]\nc = [0, 0.05, 0]\n')
    assert np.allclose(gbec.Tool.from_file(path).landmarks["b"], [100.0, 0, 0])


@pytest.mark.parametrize(
    "text,fragment,line",
    [
        ('units = "mm"\n[landmarks]\na = [0, 0, 0\n', "invalid TOML", 3),
        ('name = "x"\nunits = "inch"\n', "units must be 'mm' or 'm'", 2),
        ('colour = "red"\n', "unknown key(s) colour", 1),
        ("[grooves]\ng = { start = [0, 0, 0] }\n", "grooves.g must be", 2),
        ("[flange]\nradius = 10\nangles_deg = [0, 90]\n", "[flange] must have exactly", 1),
        ("[landmarks]\na = [0, 0, 0]\nb = [1, 0]\nc = [0, 1, 0]\n", "landmarks.b must be 3 numbers", 3),
        ("[landmarks]\na = [0, 0, 0]\nb = [1, 0, 0]\nc = [0, 1, 0]\n[grooves]\nb = { start = \"a\", end = \"c\" }\n",
         "the name 'b' is used twice", 6),
        ("[landmarks]\na = [0, 0, 0]\nb = [1, 0, 0]\nc = [0, 1, 0]\n[grooves]\ng = { start = \"a\", end = \"q\" }\n",
         "names landmark 'q'", 6),
        ("[landmarks]\na = [0, 0, 0]\nb = [1, 0, 0]\nc = [2, 0, 0]\n", "collinear", None),
    ],
)
def test_tool_file_errors_name_path_and_line(tmp_path, text, fragment, line):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(gbec.InputError) as e:
        gbec.Tool.from_file(path)
    assert fragment in str(e.value)
    assert str(path) in str(e.value)
    assert e.value.line == line


def test_tool_file_missing(tmp_path):
    with pytest.raises(gbec.InputError, match="cannot read tool file"):
        gbec.Tool.from_file(tmp_path / "nope.toml")


# -- calibration -------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["grooves", "landmarks", "combined"])
def test_calibrate_recovers_known_transform_without_noise(rng, method):
    tool = example_tool("tms_holder")
    for _ in range(5):
        T = random_transform(rng, 200.0)
        dig, _ = simulate_digitization(tool, T, rng, sigma_mm=0.0)
        r = gbec.calibrate(tool, grooves=dig.grooves, landmarks=dig.landmarks, method=method)
        assert np.max(np.abs(r.T_eff_marker - T)) < 1e-9
        assert r.method == method
        assert np.linalg.det(r.T_eff_marker[:3, :3]) == pytest.approx(1.0, abs=1e-12)


def test_calibrate_grooves_matches_a_plain_numpy_implementation(rng):
    # The paper's method written independently in numpy: SVD line fit, extreme projections,
    # n samples paired with n CAD points, Kabsch via scipy.
    tool = example_tool("tms_holder")
    T = random_transform(rng, 150.0)
    dig, _ = simulate_digitization(tool, T, rng, sigma_mm=0.25, landmarks=False)
    n = 10
    src, dst = [], []
    for name, pts in dig.grooves.items():
        c = pts.mean(axis=0)
        d = np.linalg.svd(pts - c)[2][0]
        t = (pts - c) @ d
        if np.cov(np.arange(len(t)), t)[0, 1] < 0:
            d, t = -d, -t
        f = np.linspace(0.0, 1.0, n)
        src.append(c + np.outer(t.min() + f * (t.max() - t.min()), d))
        a, b = tool.grooves[name]
        dst.append(a + np.outer(f, b - a))
    src, dst = np.vstack(src), np.vstack(dst)
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    R = Rotation.align_vectors(dst - cd, src - cs)[0].as_matrix()
    r = gbec.calibrate(tool, grooves=dig.grooves, samples_per_groove=n)
    assert np.max(np.abs(r.T_eff_marker[:3, :3] - R)) < 1e-9
    assert np.max(np.abs(r.T_eff_marker[:3, 3] - (cd - R @ cs))) < 1e-9
    assert r.num_pairs == 8 * n


def test_calibrate_reports_line_errors_residuals_and_fle(rng):
    tool = example_tool("tms_holder")
    T = random_transform(rng, 150.0)
    sigma = 0.25
    dig, _ = simulate_digitization(tool, T, rng, sigma_mm=sigma)
    r = gbec.calibrate(tool, grooves=dig.grooves, landmarks=dig.landmarks)
    assert list(r.groove_residuals) == [f"G{i}" for i in range(1, 9)]  # tool order
    assert list(r.landmark_residuals) == [f"L{i}" for i in range(1, 17)]
    for name, pts in dig.grooves.items():
        f = gbec.fit_line(pts)
        assert r.line_errors[name] == pytest.approx(f.rms_mm, rel=1e-12)
        assert r.lines[name].rms_mm == pytest.approx(f.rms_mm, rel=1e-12)
    # FLE before line correction ≈ σ√2 (2-D perpendicular scatter); the fitted lines sit closer.
    assert r.fle_before_mm == pytest.approx(sigma * np.sqrt(2.0), rel=0.1)
    assert r.fle_after_mm < 0.5 * r.fle_before_mm
    # Landmark residuals computed from the returned transform.
    for name, q in dig.landmarks.items():
        expected = np.linalg.norm(apply(r.T_eff_marker, q[None])[0] - tool.landmarks[name])
        assert r.landmark_residuals[name] == pytest.approx(expected, rel=1e-9)
    lm_only = gbec.calibrate(tool, landmarks=dig.landmarks, method="landmarks")
    assert lm_only.fle_before_mm is None and lm_only.fle_after_mm is None and lm_only.grooves == []


def test_calibrate_noisy_accuracy_on_the_bundled_example():
    tool = example_tool("tms_holder")
    dig, truth = example_digitization()
    r = gbec.calibrate(tool, grooves=dig.grooves)
    assert rotation_angle_deg(r.T_eff_marker[:3, :3], truth[:3, :3]) < 0.5
    assert np.linalg.norm(r.T_eff_marker[:3, 3] - truth[:3, 3]) < 0.5


def test_calibrate_best_fit_orientation_fixes_a_reversed_trace(rng):
    tool = example_tool("tms_holder")
    T = random_transform(rng)
    dig, _ = simulate_digitization(tool, T, rng, sigma_mm=0.0, landmarks=False)
    dig.grooves["G5"] = dig.grooves["G5"][::-1]
    assert gbec.calibrate(tool, grooves=dig.grooves).fre_mm > 1.0
    r = gbec.calibrate(tool, grooves=dig.grooves, orientation="best-fit")
    assert np.max(np.abs(r.T_eff_marker - T)) < 1e-9
    assert [g.reversed for g in r.grooves] == [g.name == "G5" for g in r.grooves]


def test_calibrate_errors(rng):
    tool = example_tool("tms_holder")
    dig, _ = simulate_digitization(tool, np.eye(4), rng, sigma_mm=0.0, points_per_groove=10)
    with pytest.raises(ValueError, match="no groove 'G9'; its grooves are: G1, G2"):
        gbec.calibrate(tool, grooves={**dig.grooves, "G9": dig.grooves["G1"]})
    with pytest.raises(ValueError, match="no landmark 'X'"):
        gbec.calibrate(tool, grooves=dig.grooves, landmarks={"X": [0, 0, 0]})
    with pytest.raises(ValueError, match="unknown method 'icp'"):
        gbec.calibrate(tool, grooves=dig.grooves, method="icp")
    with pytest.raises(ValueError, match="orientation"):
        gbec.calibrate(tool, grooves=dig.grooves, orientation="random")
    with pytest.raises(ValueError, match="at least 3 digitized landmarks"):
        gbec.calibrate(tool, landmarks={"L1": dig.landmarks["L1"]}, method="landmarks")
    with pytest.raises(ValueError, match="no groove was digitized"):
        gbec.calibrate(tool, landmarks=dig.landmarks)
    with pytest.raises(ValueError, match=r"groove 'G2' points must have shape \(N, 3\)"):
        gbec.calibrate(tool, grooves={"G2": np.zeros((4, 2))})
    with pytest.raises(gbec.DegenerateGeometryError, match="do not fix the transform"):
        gbec.calibrate(tool, grooves={"G1": dig.grooves["G1"]})
    with pytest.raises(TypeError, match="gbec.Tool"):
        gbec.calibrate("tms_holder", grooves=dig.grooves)


# -- digitization file and demo ----------------------------------------------------------------
def test_digitization_csv_round_trip(tmp_path, rng):
    tool = example_tool("tms_holder")
    dig, _ = simulate_digitization(tool, random_transform(rng), rng, points_per_groove=7)
    path = tmp_path / "d.csv"
    dig.to_csv(path)
    again = gbec.Digitization.from_csv(path)
    assert list(again.grooves) == list(dig.grooves)
    for k in dig.grooves:
        assert np.allclose(again.grooves[k], dig.grooves[k], atol=1e-6)
    for k in dig.landmarks:
        assert np.allclose(again.landmarks[k], dig.landmarks[k], atol=1e-6)


@pytest.mark.parametrize(
    "text,fragment,line",
    [
        ("", "empty digitization file", None),
        ("feature,kind,x,y,z\n", "expected the header", 1),
        ("feature,kind,x_mm,y_mm,z_mm\nG1,groove,1,2\n", "expected 5 columns", 2),
        ("feature,kind,x_mm,y_mm,z_mm\nG1,groove,1,2,3\nG1,groove,1,b,3\n", "non-numeric", 3),
        ("feature,kind,x_mm,y_mm,z_mm\nG1,trace,1,2,3\n", "kind must be", 2),
        ("feature,kind,x_mm,y_mm,z_mm\nL1,landmark,1,2,3\nL1,landmark,1,2,3\n", "listed twice", 3),
        ("feature,kind,x_mm,y_mm,z_mm\nG1,groove,1,nan,3\n", "non-finite", 2),
    ],
)
def test_digitization_csv_errors(tmp_path, text, fragment, line):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(gbec.InputError) as e:
        gbec.Digitization.from_csv(path)
    assert fragment in str(e.value) and e.value.line == line


def test_demo_prints_the_transform_and_its_error(capsys, tmp_path):
    from gbec.cli import main

    # the ideal lab: the session's files hold the exact digitization, so every method recovers the truth
    assert main(["demo", "--out", str(tmp_path / "demo"), "--no-report", "--error-model", "ideal"]) == 0
    out = capsys.readouterr().out
    assert "T_eff_marker (maps marker coordinates to end-effector coordinates, mm):" in out
    assert "FLE over all groove points" in out
    last = next(x for x in out.splitlines() if x.startswith("error against the simulation's ground truth"))
    rot = float(last.split("rotation ")[1].split(" deg")[0])
    trans = float(last.split("translation ")[1].split(" mm")[0])
    assert rot < 1e-3 and trans < 1e-3


def test_example_truth_file_is_a_rigid_transform():
    _, truth = example_digitization()
    assert np.allclose(truth[:3, :3].T @ truth[:3, :3], np.eye(3), atol=1e-12)
    assert np.allclose(truth[3], [0, 0, 0, 1])
    json.dumps(truth.tolist())


def test_fit_line_robust_ignores_a_probe_slip(rng):
    d = np.array([1.0, 2.0, 2.0]) / 3.0
    t = np.linspace(0.0, 30.0, 52)
    clean = np.array([5.0, -3.0, 2.0]) + np.outer(t, d) + rng.normal(scale=0.05, size=(52, 3))
    pts = clean.copy()
    pts[20] += [0.0, 3.0, -1.5]  # slip 3.35 mm off the line
    pts[51] += 4.0 * d + [0.0, 2.0, -2.0]  # slip past the end: must not stretch the extent
    plain = gbec.fit_line(pts)
    robust = gbec.fit_line_robust(pts)
    assert list(robust.outliers) == [20, 51]
    # Against the fit of the same points without the slips (noise alone tilts it ~0.1 deg):
    reference = gbec.fit_line(clean).direction
    angle = lambda u: np.degrees(np.arccos(min(1.0, abs(u @ reference))))  # noqa: E731
    assert angle(robust.direction) < 0.03
    assert angle(plain.direction) > 0.3
    assert robust.length == pytest.approx(30.0 * (50 / 51), abs=0.3)
    assert robust.sigma_mm == pytest.approx(0.05, rel=0.35)
    assert robust.weights[20] < 0.2 and np.median(robust.weights) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="loss"):
        gbec.fit_line_robust(pts, loss="tukey")


def test_demo_refine_reports_uncertainty_and_observability(capsys, tmp_path):
    from gbec.cli import main

    assert main(["demo", "--out", str(tmp_path / "demo"), "--no-report", "--method", "refine"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("1-sigma about/along end-effector x, y, z"))
    rot = [float(v) for v in line.split("rotation ")[1].split(" deg")[0].split(", ")]
    assert len(rot) == 3 and all(0.0 < v < 0.2 for v in rot)
    assert "observability: rank 6/6" in out


def test_tool_file_encodings(tmp_path):
    body = '[landmarks]\na = [0, 0, 0]\nb = [10, 0, 0]\nc = [0, 10, 0]\n'
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + body.encode())
    assert np.allclose(gbec.Tool.from_file(bom).landmarks["b"], [10, 0, 0])
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b'name = "caf\xe9"\n' + body.encode())
    with pytest.raises(gbec.InputError, match=r"latin.toml:1: the tool file is not UTF-8 text \(byte 0xe9\)") as e:
        gbec.Tool.from_file(latin)
    assert e.value.line == 1


def test_cli_output_into_a_closed_pipe_is_not_an_error(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    gbec_cmd = Path(sys.executable).with_name("gbec")
    r, w = os.pipe()
    os.close(r)  # like `gbec demo | head -0`: the reader is gone before we write
    try:
        proc = subprocess.run([str(gbec_cmd), "demo", "--out", str(tmp_path / "demo"), "--no-report"], stdout=w, stderr=subprocess.PIPE, text=True, timeout=60)
    finally:
        os.close(w)
    assert proc.returncode == 0 and proc.stderr == ""


# -- the conversion fast path ------------------------------------------------------------------
def _unaligned_copy(a):
    """A C-contiguous float64 copy of `a` at an address that is not a multiple of 8."""
    out = np.frombuffer(bytearray(a.nbytes + 1), dtype=np.float64, count=a.size, offset=1).reshape(a.shape)
    out[...] = a
    return out


def test_every_layout_of_the_points_gives_the_result_of_the_fast_path():
    # gbec.calibrate's core reads aligned float64 C-contiguous (N, 3) arrays where they lie; every
    # other layout (strided, Fortran order, byte-swapped, unaligned, float32, int, lists) takes the
    # careful conversion (a copy) and must give the same bits.
    tool = example_tool("tms_holder")
    dig, _ = simulate_digitization(tool, random_transform(np.random.default_rng(4), 150.0), np.random.default_rng(5),
                                   points_per_groove=30, sigma_mm=0.2)
    base = {k: np.ascontiguousarray(v, dtype=np.float64) for k, v in dig.grooves.items()}
    ref = gbec.calibrate(tool, grooves=base)
    layouts = {
        "strided": lambda a: np.repeat(a, 2, axis=0)[::2],
        "fortran": np.asfortranarray,
        "byteswapped": lambda a: a.astype(a.dtype.newbyteorder(">")),
        "float32-exact": lambda a: a.astype(np.float32).astype(np.float64),
        "list": lambda a: a.tolist(),
        "transposed-copy": lambda a: np.ascontiguousarray(a.T).T,
        "readonly": lambda a: np.frombuffer(a.tobytes(), dtype=np.float64).reshape(a.shape),
        "unaligned": _unaligned_copy,
    }
    assert not _unaligned_copy(next(iter(base.values()))).flags.aligned
    for name, layout in layouts.items():
        grooves = {k: layout(v) for k, v in base.items()}
        expected = ref if name != "float32-exact" else gbec.calibrate(
            tool, grooves={k: np.ascontiguousarray(v) for k, v in grooves.items()})
        for report in ("full", "transform"):
            got = gbec.calibrate(tool, grooves=grooves, report=report)
            np.testing.assert_array_equal(got.T_eff_marker, expected.T_eff_marker, err_msg=name)
            assert got.fre_mm == expected.fre_mm, name
            core = gbec._core.calibrate(tool._model, grooves, {}, report=report)
            np.testing.assert_array_equal(core.T_eff_marker, expected.T_eff_marker, err_msg=name)
    # The result keeps nothing of the arrays: changing them afterwards does not change it.
    grooves = {k: v.copy() for k, v in base.items()}
    r = gbec.calibrate(tool, grooves=grooves)
    T = r.T_eff_marker.copy()
    for v in grooves.values():
        v += 100.0
    np.testing.assert_array_equal(r.T_eff_marker, T)


def test_the_float64_entry_answers_only_the_fast_path_and_as_the_core_does():
    # gbec.calibrate first offers its mappings to _core._calibrate_float64, which answers only when
    # every entry is a float64 array of the fast path under a str name, and otherwise returns None
    # before any work (gbec.calibrate then converts them and calls _core.calibrate).
    tool = example_tool("tms_holder")
    dig, _ = simulate_digitization(tool, random_transform(np.random.default_rng(6), 150.0), np.random.default_rng(7),
                                   points_per_groove=20, sigma_mm=0.2, landmarks=True)
    g = {k: np.ascontiguousarray(v) for k, v in dig.grooves.items()}
    lm = {k: np.asarray(v, dtype=np.float64) for k, v in dig.landmarks.items()}
    for method in ("grooves", "landmarks", "combined", "refine"):
        for report in ("full", "transform") if method != "refine" else ("full",):
            fast = gbec._core._calibrate_float64(tool._model, g, lm, method, report=report)
            core = gbec._core.calibrate(tool._model, g, lm, method, report=report)
            assert fast is not None, method
            np.testing.assert_array_equal(fast.T_eff_marker, core.T_eff_marker, err_msg=method)
            assert fast.fre_mm == core.fre_mm and fast.num_pairs == core.num_pairs and fast.report == report
    first = next(iter(g))
    not_fast = {
        "an int name": ({1: g[first]}, {}),
        "a list": ({**g, first: g[first].tolist()}, {}),
        "float32": ({**g, first: g[first].astype(np.float32)}, {}),
        "Fortran order": ({**g, first: np.asfortranarray(g[first])}, {}),
        "a strided view": ({**g, first: np.repeat(g[first], 2, axis=0)[::2]}, {}),
        "byte-swapped": ({**g, first: g[first].astype(">f8")}, {}),
        "unaligned": ({**g, first: _unaligned_copy(g[first])}, {}),
        "shape (N, 4)": ({**g, first: np.zeros((20, 4))}, {}),
        "a landmark list": (g, {"L1": [1.0, 2.0, 3.0]}),
        "a landmark of shape (1, 3)": (g, {"L1": np.zeros((1, 3))}),
        "an int landmark name": (g, {0: np.zeros(3)}),
    }
    for label, (grooves, landmarks) in not_fast.items():
        assert gbec._core._calibrate_float64(tool._model, grooves, landmarks, "combined") is None, label
    # What it declines, gbec.calibrate still calibrates (converted) or refuses with its message.
    r = gbec.calibrate(tool, grooves={**g, first: g[first].tolist()}, landmarks=lm, method="combined")
    np.testing.assert_array_equal(r.T_eff_marker, gbec._core.calibrate(tool._model, g, lm, "combined").T_eff_marker)
    with pytest.raises(ValueError, match=r"landmark 'L1' must have shape \(3,\), got \(1, 3\)"):
        gbec.calibrate(tool, grooves=g, landmarks={"L1": np.zeros((1, 3))}, method="combined")


def test_both_paths_name_the_same_unknown_feature():
    # The fast path looks at the dict in its own order; of several names the tool lacks it names
    # the first in sorted order, as the careful path (a sorted map) does.
    tool = example_tool("tms_holder")
    a = np.random.default_rng(0).normal(size=(10, 3))
    for grooves in ({"ZZ": a, "AA": a, "G1": a}, {"ZZ": a.tolist(), "AA": a, "G1": a}):
        with pytest.raises(ValueError, match="the tool has no groove 'AA'; its grooves are: G1, G2"):
            gbec.calibrate(tool, grooves=grooves)
    for landmarks in ({"Q9": a[0], "Q1": a[1]}, {"Q9": a[0].tolist(), "Q1": a[1]}):
        with pytest.raises(ValueError, match="the tool has no landmark 'Q1'"):
            gbec.calibrate(tool, grooves={"G1": a}, landmarks=landmarks, method="combined")


def test_the_fast_path_still_names_a_bad_groove():
    tool = example_tool("tms_holder")
    dig, _ = simulate_digitization(tool, np.eye(4), np.random.default_rng(1), points_per_groove=10)
    g = dict(dig.grooves)
    for bad, message in (
        (np.zeros((10, 4)), r"groove 'G2' points must have shape \(N, 3\), got \(10, 4\)"),
        (np.zeros(30), r"groove 'G2' points must have shape \(N, 3\), got \(30,\)"),
        (np.array([[1.0, np.nan, 0.0]] * 10), r"groove 'G2'.*non-finite value \(nan\) at point 0"),
        (np.full((10, 3), True), r"groove 'G2' points must be a real numeric array, got booleans"),
    ):
        g["G2"] = bad
        for call in (lambda: gbec.calibrate(tool, grooves=g), lambda: gbec._core.calibrate(tool._model, g, {})):
            with pytest.raises(ValueError, match=message):
                call()
    with pytest.raises(TypeError, match="groove names must be str, got int"):
        gbec._core.calibrate(tool._model, {1: dig.grooves["G1"]}, {})
    # The wrapper turns names into str (as before), and positional and keyword calls agree.
    r = gbec.calibrate(tool, {k: v for k, v in dig.grooves.items()}, None, "grooves", 10.0)
    assert r.num_pairs == 80
    with pytest.raises(ValueError, match="samples_per_groove must be >= 2 and <= "):
        gbec.calibrate(tool, dig.grooves, samples_per_groove=1)
    with pytest.raises(ValueError, match="loss_scale must be a number, got 'x'"):
        gbec.calibrate(tool, dig.grooves, loss_scale="x")
    with pytest.raises(TypeError, match="grooves must be a mapping"):
        gbec.calibrate(tool, [1, 2])
