"""gbec.handeye / solve_axxb / solve_axzb: noise-free recovery, cross-checks against OpenCV and numpy,
pair bookkeeping, refinement, and the errors a user can make."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import gbec

AXXB = ("tsai1989", "park1994", "horaud1995", "andreff1999", "daniilidis1999")
AXZB = ("shah2013", "li2010", "ernst2012")
CV_AXXB = {
    "tsai1989": cv2.CALIB_HAND_EYE_TSAI,
    "park1994": cv2.CALIB_HAND_EYE_PARK,
    "horaud1995": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff1999": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis1999": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
CV_AXZB = {"shah2013": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH, "li2010": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI}


# --- seeded synthetic poses (numpy, scipy) ------------------------------------------------------


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(w, x, y, z), any norm -> rotation matrix, by scipy (independent of gbec.rotations)."""
    return Rotation.from_quat(np.roll(q, -1)).as_matrix()


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    return Rotation.from_rotvec(angle * axis / np.linalg.norm(axis)).as_matrix()


def transform(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def random_transform(rng: np.random.Generator, scale: float) -> np.ndarray:
    return transform(quat_to_matrix(rng.normal(size=4)), rng.uniform(-scale, scale, 3))


def rotation_angle(R: np.ndarray) -> float:
    # atan2 of sin and cos keeps full precision near 0 (acos of the trace would not).
    s = np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    return math.atan2(s, (np.trace(R) - 1.0) / 2.0)


def inv(T: np.ndarray) -> np.ndarray:
    return np.linalg.inv(T)


def marker_in_hand(rng: np.random.Generator, n: int, tilt_deg: float = 55.0):
    """Poses within tilt_deg of a nominal orientation: every pair rotates < 2 tilt_deg (< 120 deg)."""
    T_eff_marker = random_transform(rng, 80.0)
    T_base_cam = random_transform(rng, 1500.0)
    nominal = quat_to_matrix(rng.normal(size=4))
    T_base_eff = np.array(
        [
            transform(
                axis_angle(rng.normal(size=3), rng.uniform(0, math.radians(tilt_deg))) @ nominal,
                np.array([500.0, 0.0, 400.0]) + rng.uniform(-300, 300, 3),
            )
            for _ in range(n)
        ]
    )
    T_cam_marker = np.array([inv(T_base_cam) @ T @ T_eff_marker for T in T_base_eff])
    return T_eff_marker, T_base_cam, T_base_eff, T_cam_marker


def add_noise(rng: np.random.Generator, poses: np.ndarray, rot_rad: float, trans_mm: float) -> np.ndarray:
    out = poses.copy()
    for T in out:
        T[:3, :3] = T[:3, :3] @ axis_angle(rng.normal(size=3), rot_rad * abs(rng.normal()))
        T[:3, 3] += rng.normal(scale=trans_mm, size=3)
    return out


def rot_err(Ra: np.ndarray, Rb: np.ndarray) -> float:
    return rotation_angle(Ra.T @ Rb)


def assert_rigid_close(got: np.ndarray, want: np.ndarray, rad: float, mm: float) -> None:
    assert got.shape == (4, 4)
    assert rot_err(got[:3, :3], want[:3, :3]) < rad
    assert np.linalg.norm(got[:3, 3] - want[:3, 3]) < mm
    np.testing.assert_allclose(got[:3, :3].T @ got[:3, :3], np.eye(3), atol=1e-12)
    assert np.linalg.det(got[:3, :3]) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_array_equal(got[3], [0, 0, 0, 1])


def cv_hand_eye(T_base_eff: np.ndarray, target2cam: np.ndarray, method: str) -> np.ndarray:
    R, t = cv2.calibrateHandEye(
        list(T_base_eff[:, :3, :3]), list(T_base_eff[:, :3, 3]), list(target2cam[:, :3, :3]),
        list(target2cam[:, :3, 3]), method=CV_AXXB[method],
    )
    return transform(R, t.ravel())


# --- noise-free recovery --------------------------------------------------------------------


@pytest.mark.parametrize("method", AXXB + AXZB)
@pytest.mark.parametrize("pairs", ["all", "consecutive"])
def test_noise_free_recovery_marker_in_hand(method: str, pairs: str) -> None:
    rng = np.random.default_rng(100)
    X, Y, T_base_eff, T_cam_marker = marker_in_hand(rng, 15, tilt_deg=80.0)
    r = gbec.handeye(T_base_eff, T_cam_marker, setup="marker-in-hand", method=method, pairs=pairs)
    assert_rigid_close(r.T_eff_marker, X, 1e-9, 1e-9)
    assert_rigid_close(r.T_base_cam, Y, 1e-9, 1e-9)
    assert r.translation_residuals.shape == (15,)
    assert r.translation_residuals.max() < 1e-9
    assert r.rotation_residuals.max() < 1e-9
    assert r.setup == "marker-in-hand" and r.method == method
    assert r.rotation_rank == 3
    with pytest.raises(AttributeError, match="marker-in-hand result: it has no T_eff_camera; use T_eff_marker"):
        _ = r.T_eff_camera


@pytest.mark.parametrize("method", AXXB + AXZB)
def test_noise_free_recovery_camera_in_hand(method: str) -> None:
    rng = np.random.default_rng(101)
    T_eff_camera = random_transform(rng, 80.0)
    T_base_marker = random_transform(rng, 800.0)
    _, _, T_base_eff, _ = marker_in_hand(rng, 12, tilt_deg=80.0)
    T_cam_marker = np.array([inv(T_eff_camera) @ inv(T) @ T_base_marker for T in T_base_eff])
    r = gbec.handeye(T_base_eff, T_cam_marker, setup="camera-in-hand", method=method)
    assert_rigid_close(r.T_eff_camera, T_eff_camera, 1e-9, 1e-9)
    assert_rigid_close(r.T_base_marker, T_base_marker, 1e-9, 1e-9)
    assert r.translation_residuals.max() < 1e-9
    with pytest.raises(AttributeError, match="use T_eff_camera"):
        _ = r.T_eff_marker


# --- against OpenCV on the same pairs -------------------------------------------------------


@pytest.mark.parametrize("noise", [0.0, 1.0])
@pytest.mark.parametrize("method", ["park1994", "horaud1995", "andreff1999", "daniilidis1999"])
@pytest.mark.parametrize("setup", ["marker-in-hand", "camera-in-hand"])
def test_axxb_methods_equal_opencv(method: str, setup: str, noise: float) -> None:
    rng = np.random.default_rng(200)
    _, _, T_base_eff, T_cam_marker = marker_in_hand(rng, 20)
    if setup == "camera-in-hand":
        T_eff_camera, T_base_marker = random_transform(rng, 80.0), random_transform(rng, 800.0)
        T_cam_marker = np.array([inv(T_eff_camera) @ inv(T) @ T_base_marker for T in T_base_eff])
    T_cam_marker = add_noise(rng, T_cam_marker, 1e-3 * noise, 0.2 * noise)
    # OpenCV forms every i < j pair and skips none: include them all here too (none is near 180 deg).
    r = gbec.handeye(T_base_eff, T_cam_marker, setup=setup, method=method, min_rotation_deg=0.0,
                     max_rotation_deg=180.0)
    assert r.pairs_used == 190 and r.pairs_skipped == 0
    # Marker in hand is OpenCV's eye-in-hand call with target2cam = T_marker_cam.
    target2cam = inv(T_cam_marker) if setup == "marker-in-hand" else T_cam_marker
    expected = cv_hand_eye(T_base_eff, target2cam, method)
    assert_rigid_close(r.T_eff_sensor, expected, 1e-6, 1e-6)


def tsai_system(T_base_eff: np.ndarray, target2cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tsai & Lenz eq. 12 over all i < j, built independently with numpy."""

    def p_of(R: np.ndarray) -> np.ndarray:
        # 2 sin(theta/2) n from the w >= 0 quaternion.
        w = math.sqrt(max(0.0, 1.0 + np.trace(R))) / 2.0
        v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (4.0 * w)
        return 2.0 * v

    def skew(v: np.ndarray) -> np.ndarray:
        return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])

    rows, rhs = [], []
    n = len(T_base_eff)
    for i in range(n):
        for j in range(i + 1, n):
            pg = p_of((inv(T_base_eff[j]) @ T_base_eff[i])[:3, :3])
            pc = p_of((target2cam[j] @ inv(target2cam[i]))[:3, :3])
            rows.append(skew(pg + pc))
            rhs.append(pc - pg)
    return np.vstack(rows), np.concatenate(rhs)


def tsai_parameter(R: np.ndarray) -> np.ndarray:
    w = math.sqrt(1.0 + np.trace(R)) / 2.0
    return np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (4.0 * w * w)


# OpenCV >= 4.10 (PR #24897) drops Tsai motions with |2 sin(theta/2)| < 0.3 or > 1.7 on either side,
# i.e. rotations outside [17.25, 116.42] deg; its other methods keep every pair.
CV_TSAI_MIN_DEG = math.degrees(2 * math.asin(0.15))
CV_TSAI_MAX_DEG = math.degrees(2 * math.asin(0.85))


@pytest.mark.parametrize("noise", [0.0, 1.0])
@pytest.mark.parametrize("setup", ["marker-in-hand", "camera-in-hand"])
def test_tsai_equals_opencv_on_its_pair_selection_and_numpy_lstsq(setup: str, noise: float) -> None:
    rng = np.random.default_rng(201)
    _, _, T_base_eff, T_cam_marker = marker_in_hand(rng, 20, tilt_deg=70.0)
    if setup == "camera-in-hand":
        T_eff_camera, T_base_marker = random_transform(rng, 80.0), random_transform(rng, 800.0)
        T_cam_marker = np.array([inv(T_eff_camera) @ inv(T) @ T_base_marker for T in T_base_eff])
    T_cam_marker = add_noise(rng, T_cam_marker, 1e-3 * noise, 0.2 * noise)
    target2cam = inv(T_cam_marker) if setup == "marker-in-hand" else T_cam_marker
    r = gbec.handeye(T_base_eff, T_cam_marker, setup=setup, method="tsai1989", min_rotation_deg=CV_TSAI_MIN_DEG,
                     max_rotation_deg=CV_TSAI_MAX_DEG)
    assert r.pairs_skipped_small_rotation > 0 and r.pairs_skipped_near_180 > 0  # both limits are exercised
    assert_rigid_close(r.T_eff_sensor, cv_hand_eye(T_base_eff, target2cam, "tsai1989"), 1e-6, 1e-6)

    # Independently: numpy's lstsq of Tsai & Lenz eq. 12 over all pairs (no filter at all).
    r_all = gbec.handeye(T_base_eff, T_cam_marker, setup=setup, method="tsai1989", min_rotation_deg=0.0,
                         max_rotation_deg=180.0)
    M, b = tsai_system(T_base_eff, target2cam)
    np.testing.assert_allclose(tsai_parameter(r_all.T_eff_sensor[:3, :3]), np.linalg.lstsq(M, b, rcond=None)[0],
                               atol=1e-9)


@pytest.mark.parametrize("noise", [0.0, 1.0])
@pytest.mark.parametrize("method", ["shah2013", "li2010"])
def test_axzb_methods_equal_opencv(method: str, noise: float) -> None:
    rng = np.random.default_rng(300)
    _, _, A, B = marker_in_hand(rng, 20)
    B = add_noise(rng, B, 1e-3 * noise, 0.2 * noise)
    r = gbec.solve_axzb(A, B, method=method)
    Rx, tx, Rz, tz = cv2.calibrateRobotWorldHandEye(
        list(A[:, :3, :3]), list(A[:, :3, 3, None]), list(B[:, :3, :3]), list(B[:, :3, 3, None]),
        method=CV_AXZB[method],
    )
    assert_rigid_close(r.transform_x, transform(Rx, tx.ravel()), 1e-6, 1e-6)
    assert_rigid_close(r.transform_z, transform(Rz, tz.ravel()), 1e-6, 1e-6)
    # The same data through handeye (marker in hand: A = T_base_eff, B = T_cam_marker).
    h = gbec.handeye(A, B, method=method)
    np.testing.assert_allclose(h.T_eff_marker, r.transform_x, atol=1e-12)


# --- pairs ------------------------------------------------------------------------------------


@pytest.mark.parametrize("pairs", ["all", "consecutive"])
def test_handeye_pairs_equal_solve_axxb_on_explicit_motions(pairs: str) -> None:
    rng = np.random.default_rng(400)
    _, _, T_base_eff, T_cam_marker = marker_in_hand(rng, 12)
    T_cam_marker = add_noise(rng, T_cam_marker, 1e-3, 0.2)
    Bp = inv(T_cam_marker)
    n = len(T_base_eff)
    ij = [(i, j) for i in range(n) for j in range(i + 1, n)] if pairs == "all" else [(i, i + 1) for i in range(n - 1)]
    A = np.array([inv(T_base_eff[j]) @ T_base_eff[i] for i, j in ij])
    B = np.array([Bp[j] @ inv(Bp[i]) for i, j in ij])
    for method in AXXB:
        h = gbec.handeye(T_base_eff, T_cam_marker, method=method, pairs=pairs)
        s = gbec.solve_axxb(A, B, method=method)
        assert h.pairs_total == len(ij) == s.pairs_total
        np.testing.assert_allclose(h.T_eff_marker, s.transform, atol=1e-10)


def test_small_and_near_180_rotations_are_skipped_and_counted() -> None:
    rng = np.random.default_rng(401)
    X = random_transform(rng, 100.0)
    A = [transform(axis_angle(rng.normal(size=3), math.radians(a)), rng.uniform(-50, 50, 3))
         for a in (30, 60, 90, 120, 0.5, 179.6)]
    B = np.array([inv(X) @ a @ X for a in A])
    r = gbec.solve_axxb(np.array(A), B, method="daniilidis1999")
    assert (r.pairs_total, r.pairs_used, r.pairs_skipped_small_rotation, r.pairs_skipped_near_180) == (6, 4, 1, 1)
    assert r.pairs_skipped == 2
    assert r.used_motions == [0, 1, 2, 3]
    assert_rigid_close(r.transform, X, 1e-9, 1e-9)
    assert r.rotation_residuals.shape == (4,)


# --- refinement -----------------------------------------------------------------------------


def per_pose_cost(r, scale: float = 100.0) -> float:
    return float(scale**2 * np.sum(r.rotation_residuals**2) + np.sum(r.translation_residuals**2))


@pytest.mark.parametrize("method", AXXB + AXZB)
def test_refinement_lowers_the_per_pose_cost_and_keeps_exact_data_exact(method: str) -> None:
    rng = np.random.default_rng(500)
    X, Y, T_base_eff, T_cam_marker = marker_in_hand(rng, 20)
    # The per-pose cost of the fixed-scale model (the ml model's is tested below).
    exact = gbec.handeye(T_base_eff, T_cam_marker, method=method, refine=True, refine_model="fixed-scale")
    assert exact.refined
    assert_rigid_close(exact.T_eff_marker, X, 1e-9, 1e-9)
    noisy = add_noise(rng, T_cam_marker, 1e-3, 0.2)
    closed = gbec.handeye(T_base_eff, noisy, method=method)
    refined = gbec.handeye(T_base_eff, noisy, method=method, refine=True, refine_model="fixed-scale")
    assert per_pose_cost(refined) <= per_pose_cost(closed) * (1 + 1e-12)
    assert not closed.refined


def test_robust_loss_resists_a_blunder() -> None:
    rng = np.random.default_rng(501)
    X, _, T_base_eff, T_cam_marker = marker_in_hand(rng, 20)
    T_cam_marker[5, :3, 3] += [25.0, -10.0, 5.0]
    # The fixed-scale model's loss on mm residuals (the ml model is robust by default, tested below).
    plain = gbec.handeye(T_base_eff, T_cam_marker, refine=True, refine_model="fixed-scale")
    robust = gbec.handeye(T_base_eff, T_cam_marker, refine=True, refine_model="fixed-scale", loss="cauchy", loss_scale=0.5)
    err_plain = np.linalg.norm(plain.T_eff_marker[:3, 3] - X[:3, 3])
    err_robust = np.linalg.norm(robust.T_eff_marker[:3, 3] - X[:3, 3])
    assert err_plain > 0.1
    assert err_robust < err_plain / 50
    assert robust.translation_residuals[5] > 20.0


# --- QR24 -----------------------------------------------------------------------------------


def test_qr24_returns_the_raw_non_orthogonal_solution() -> None:
    rng = np.random.default_rng(600)
    X, Y, A, _ = marker_in_hand(rng, 15)
    D = np.array([[1.002, 0.001, 0.0], [0.0, 0.999, 0.0015], [0.0005, 0.0, 1.001]])
    Y_aff = Y.copy()
    Y_aff[:3, :3] = Y[:3, :3] @ D
    B = np.array([inv(Y_aff) @ a @ X for a in A])  # a sheared tracker: B is not rigid
    with pytest.raises(ValueError, match=r"B\[0\] is not a rigid transform: its rotation block is off orthonormal by"):
        gbec.solve_axzb(A, B, method="ernst2012")
    r = gbec.solve_axzb(A, B, method="ernst2012", rigidity_tolerance=1e-2)
    np.testing.assert_allclose(r.raw_z, Y_aff, atol=1e-9)
    np.testing.assert_allclose(r.raw_x, X, atol=1e-9)
    sv = np.linalg.svd(D, compute_uv=False)
    assert r.non_orthogonality_z == pytest.approx(np.abs(sv - 1).max(), abs=1e-9)
    assert r.non_orthogonality_x < 1e-9
    assert np.linalg.det(r.transform_z[:3, :3]) == pytest.approx(1.0, abs=1e-12)


# --- errors -----------------------------------------------------------------------------------


def test_input_errors() -> None:
    rng = np.random.default_rng(700)
    _, _, T_base_eff, T_cam_marker = marker_in_hand(rng, 6)
    with pytest.raises(ValueError, match="needs at least 3 poses, got 2"):
        gbec.handeye(T_base_eff[:2], T_cam_marker[:2])
    with pytest.raises(ValueError, match="T_base_eff has 6 poses but T_cam_marker has 5"):
        gbec.handeye(T_base_eff, T_cam_marker[:5])
    with pytest.raises(ValueError, match=r"T_cam_marker must have shape \(N, 4, 4\), got \(6, 3, 4\)"):
        gbec.handeye(T_base_eff, T_cam_marker[:, :3, :])
    bad = T_cam_marker.copy()
    bad[2, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"T_cam_marker\[2\] contains a non-finite value"):
        gbec.handeye(T_base_eff, bad)
    bad = T_base_eff.copy()
    bad[4, :3, :3] *= 1.001
    with pytest.raises(ValueError, match=r"T_base_eff\[4\] is not a rigid transform: its rotation block is off "
                                         r"orthonormal by 0\.002"):
        gbec.handeye(bad, T_cam_marker)
    bad = T_base_eff.copy()
    bad[1, 3, 0] = 0.5
    with pytest.raises(ValueError, match=r"T_base_eff\[1\] is not a rigid transform: its bottom row"):
        gbec.handeye(bad, T_cam_marker)
    with pytest.raises(ValueError, match="unknown method 'tsai'"):
        gbec.handeye(T_base_eff, T_cam_marker, method="tsai")
    with pytest.raises(ValueError, match="unknown setup 'eye-in-hand'"):
        gbec.handeye(T_base_eff, T_cam_marker, setup="eye-in-hand")
    with pytest.raises(ValueError, match="unknown pairs 'random'"):
        gbec.handeye(T_base_eff, T_cam_marker, pairs="random")
    with pytest.raises(ValueError, match="unknown loss 'l1'"):
        gbec.handeye(T_base_eff, T_cam_marker, refine=True, loss="l1")
    with pytest.raises(ValueError, match="unknown AX = XB method 'shah2013'"):
        gbec.solve_axxb(T_base_eff, T_cam_marker, method="shah2013")
    with pytest.raises(ValueError, match="needs at least 2 motions, got 1"):
        gbec.solve_axxb(T_base_eff[:1], T_cam_marker[:1])


@pytest.mark.parametrize("method", AXXB + AXZB)
def test_rotations_about_one_axis_are_degenerate(method: str) -> None:
    rng = np.random.default_rng(701)
    X = random_transform(rng, 80.0)
    Y = random_transform(rng, 1500.0)
    T_base_eff = np.array(
        [transform(axis_angle(np.array([0.0, 1.0, 0.0]), math.radians(15 * i)), [100 + 10 * i, 5 * i, 300])
         for i in range(8)]
    )
    T_cam_marker = np.array([inv(Y) @ T @ X for T in T_base_eff])
    with pytest.raises(gbec.DegenerateGeometryError,
                       match=r"parallel to \[0, 1, 0\] \(end-effector frame\).*rank 1 of 3.*perpendicular"):
        gbec.handeye(T_base_eff, T_cam_marker, method=method)


def test_too_few_usable_pairs_is_degenerate() -> None:
    rng = np.random.default_rng(702)
    _, _, T_base_eff, T_cam_marker = marker_in_hand(rng, 1)
    T_base_eff = np.repeat(T_base_eff, 4, axis=0)
    T_cam_marker = np.repeat(T_cam_marker, 4, axis=0)
    with pytest.raises(gbec.DegenerateGeometryError, match=r"only 0 of 6 motions are usable \(6 rotate less than 1 deg"):
        gbec.handeye(T_base_eff, T_cam_marker)


@pytest.mark.parametrize("method", ["park1994", "daniilidis1999", "shah2013"])
def test_inverted_tracker_poses_are_diagnosed(method: str) -> None:
    rng = np.random.default_rng(703)
    _, _, T_base_eff, T_cam_marker = marker_in_hand(rng, 10)
    with pytest.raises(ValueError, match=r"with T_cam_marker inverted \(equivalently, setup 'camera-in-hand'\) they would be"):
        gbec.handeye(T_base_eff, inv(T_cam_marker), method=method)
    with pytest.raises(ValueError, match=r"with T_base_eff inverted \(the base.s pose in the end-effector frame was given\) they would be"):
        gbec.handeye(inv(T_base_eff), T_cam_marker, method=method)
    accepted = gbec.handeye(T_base_eff, inv(T_cam_marker), method=method, diagnose_residual_mm=math.inf)
    assert np.median(accepted.translation_residuals) > 50.0


def test_motions_out_of_order_are_refused() -> None:
    rng = np.random.default_rng(704)
    X = random_transform(rng, 100.0)
    A = np.array([transform(axis_angle(rng.normal(size=3), math.radians(a)), rng.uniform(-50, 50, 3))
                  for a in (20, 40, 60, 80, 100, 120)])
    B = np.array([inv(X) @ a @ X for a in A])
    with pytest.raises(ValueError, match="rotation angles of the two sides of the motions differ by"):
        gbec.solve_axxb(A, np.roll(B, 1, axis=0))


def test_rotation_system_report() -> None:
    phi = math.radians(30.0)
    A = np.array([transform(axis_angle(np.array([0.0, 0.0, 1.0]), 0.5), [0, 0, 0]),
                  transform(axis_angle(np.array([math.sin(phi), 0.0, math.cos(phi)]), 0.5), [1, 0, 0])])
    r = gbec.solve_axxb(A, A)
    assert r.rotation_rank == 2
    assert r.axis_spread_deg == pytest.approx(30.0, abs=1e-9)
    assert r.rotation_condition == pytest.approx(1.0 / math.tan(math.radians(15.0)) ** 2, rel=1e-9)
    assert r.rotation_singular_values.shape == (3,)
    assert_rigid_close(r.transform, np.eye(4), 1e-12, 1e-12)


# --- the maximum-likelihood refinement (refine_model="ml", the default) ----------------------


def pose_noise(rng, T_base_eff, T_cam_marker, robot=(0.0, 0.0), tracker_rot=0.0, tracker_t=(0.0, 0.0, 0.0)):
    """The ml model's noise, drawn with scipy: robot R exp([phi]x) and t + rho; tracker
    exp([phi]x) R and t + rho along the camera axes."""
    A, B = T_base_eff.copy(), T_cam_marker.copy()
    for T in A:
        T[:3, :3] = T[:3, :3] @ Rotation.from_rotvec(rng.normal(scale=robot[0], size=3)).as_matrix()
        T[:3, 3] += rng.normal(scale=robot[1], size=3)
    for T in B:
        T[:3, :3] = Rotation.from_rotvec(rng.normal(scale=tracker_rot, size=3)).as_matrix() @ T[:3, :3]
        T[:3, 3] += rng.normal(size=3) * np.asarray(tracker_t)
    return A, B


def perturbation(T: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """[phi; rho] with T = (exp([phi]x) R_ref, t_ref + rho)."""
    phi = Rotation.from_matrix(T[:3, :3] @ ref[:3, :3].T).as_rotvec()
    return np.concatenate([phi, T[:3, 3] - ref[:3, 3]])


@pytest.mark.parametrize("method", AXXB + AXZB)
def test_ml_refinement_keeps_exact_data_exact(method: str) -> None:
    rng = np.random.default_rng(600)
    X, Y, T_base_eff, T_cam_marker = marker_in_hand(rng, 15)
    r = gbec.handeye(T_base_eff, T_cam_marker, method=method, refine=True)
    assert r.refined and r.refine_model == "ml"
    assert_rigid_close(r.T_eff_marker, X, 1e-9, 1e-9)
    assert_rigid_close(r.T_base_cam, Y, 1e-9, 1e-9)
    assert r.covariance_eff_sensor.shape == (6, 6) and np.all(r.sigma_eff_sensor < 1e-6)


def test_ml_refinement_beats_every_closed_form_on_the_median_over_seeds() -> None:
    # Anisotropic tracker noise (depth axis 10x) plus robot noise: the closed forms weight every
    # direction alike, the ml refinement learns the noise. Median over 20 seeds of |t - t_true|.
    errs: dict[str, list[float]] = {m: [] for m in AXXB + AXZB + ("ml",)}
    for seed in range(20):
        rng = np.random.default_rng(700 + seed)
        X, _, T_base_eff, T_cam_marker = marker_in_hand(rng, 25)
        A, B = pose_noise(rng, T_base_eff, T_cam_marker, robot=(2e-4, 0.03), tracker_rot=5e-4, tracker_t=(0.05, 0.05, 0.5))
        for m in AXXB + AXZB:
            errs[m].append(np.linalg.norm(gbec.handeye(A, B, method=m).T_eff_marker[:3, 3] - X[:3, 3]))
        ml = gbec.handeye(A, B, refine=True)
        errs["ml"].append(np.linalg.norm(ml.T_eff_marker[:3, 3] - X[:3, 3]))
    best = min(float(np.median(errs[m])) for m in AXXB + AXZB)
    assert float(np.median(errs["ml"])) < 0.8 * best


def test_ml_covariance_matches_monte_carlo_and_the_bound() -> None:
    # Fixed poses, 150 noise draws: the mean reported 1-sigma per axis against the spread of the
    # estimates, and handeye_covariance at the truth (the Cramer-Rao bound) likewise, within 20 %.
    rng = np.random.default_rng(800)
    X, Y, T_base_eff, T_cam_marker = marker_in_hand(rng, 30)
    noise = dict(robot_rotation_rad=3e-4, robot_translation_mm=0.05, tracker_rotation_rad=8e-4,
                 tracker_translation_mm=[0.05, 0.08, 0.4])
    d, sig = [], []
    for _ in range(150):
        A, B = pose_noise(rng, T_base_eff, T_cam_marker, robot=(3e-4, 0.05), tracker_rot=8e-4, tracker_t=(0.05, 0.08, 0.4))
        r = gbec.handeye(A, B, refine=True)
        d.append(perturbation(r.T_eff_marker, X))
        sig.append(r.sigma_eff_sensor)
    empirical = np.sqrt(np.mean(np.square(d), axis=0))
    reported = np.sqrt(np.mean(np.square(sig), axis=0))
    bound = np.sqrt(np.diag(gbec.handeye_covariance(T_base_eff, T_cam_marker, X, Y, noise)[:6, :6]))
    np.testing.assert_allclose(reported / empirical, 1.0, atol=0.2)
    np.testing.assert_allclose(bound / empirical, 1.0, atol=0.2)


def test_ml_noise_estimate_allows_for_what_the_fit_takes_with_few_poses() -> None:
    # 6 poses: the 12 transform parameters take a third of the 36 residual components, and not
    # evenly from rotation and translation. Restricted maximum likelihood allows for that per
    # component, so the estimated variances are unbiased and the reported 1-sigma matches the spread
    # of the estimates over 300 noise draws (a uniform 36/24 on every component left the
    # translation 1-sigma 16 % small in bench_handeye_refine's few-poses scenario).
    rng = np.random.default_rng(840)
    X, _, T_base_eff, T_cam_marker = marker_in_hand(rng, 6)
    d, sig, var_r, var_t = [], [], [], []
    for _ in range(300):
        A, B = pose_noise(rng, T_base_eff, T_cam_marker, tracker_rot=1e-3, tracker_t=(0.2, 0.2, 0.2))
        r = gbec.handeye(A, B, refine=True)
        d.append(perturbation(r.T_eff_marker, X))
        sig.append(r.sigma_eff_sensor)
        var_r.append(r.noise["tracker_rotation_rad"] ** 2)
        var_t.append(np.mean(np.square(r.noise["tracker_translation_mm"])))
    assert abs(np.mean(var_r) / 1e-3**2 - 1.0) < 0.1
    assert abs(np.mean(var_t) / 0.2**2 - 1.0) < 0.1
    empirical = np.sqrt(np.mean(np.square(d), axis=0))
    reported = np.sqrt(np.mean(np.square(sig), axis=0))
    np.testing.assert_allclose(reported / empirical, 1.0, atol=0.15)


def scaled_robot(T_base_eff: np.ndarray, scale: float) -> np.ndarray:
    out = T_base_eff.copy()
    out[:, :3, 3] *= scale
    return out


def test_ml_estimates_a_robot_translation_scale_the_data_show() -> None:
    # The robot reports translations 0.2 % long (link lengths): a rigid fit leaks that into
    # T_eff_marker; the ml refine estimates the scale (the fitted model is T_base_eff = (R, s t)),
    # which then agrees with 1 / 1.002 within its 1-sigma, and T_eff_marker is the true one to the
    # tracker noise's share. Over 40 noise draws the reported 1-sigma of the scale and of the
    # translation match the spread (the covariance includes the scale's uncertainty).
    rng = np.random.default_rng(850)
    X, _, T_base_eff, T_cam_marker = marker_in_hand(rng, 30)
    z_s, d, sig, rigid, ml = [], [], [], [], []
    for _ in range(40):
        A, B = pose_noise(rng, scaled_robot(T_base_eff, 1.002), T_cam_marker, robot=(2e-5, 0.005),
                          tracker_rot=3e-4, tracker_t=(0.05, 0.05, 0.05))
        r = gbec.handeye(A, B, refine=True, diagnose_residual_mm=math.inf)
        assert r.robot_translation_scale != 1.0 and r.robot_translation_scale_sigma > 0.0
        z_s.append((r.robot_translation_scale - 1.0 / 1.002) / r.robot_translation_scale_sigma)
        d.append(perturbation(r.T_eff_marker, X)[3:])
        sig.append(r.sigma_eff_sensor[3:])
        ml.append(np.linalg.norm(d[-1]))
        closed = gbec.handeye(A, B, method="ernst2012", diagnose_residual_mm=math.inf)
        rigid.append(np.linalg.norm(closed.T_eff_marker[:3, 3] - X[:3, 3]))
        R = r.T_eff_marker[:3, :3]
        assert np.abs(R.T @ R - np.eye(3)).max() < 1e-12 and np.linalg.det(R) > 0
    assert 0.7 < np.std(z_s) < 1.4 and abs(np.mean(z_s)) < 0.6
    ratio = np.sqrt(np.mean(np.square(d)) / np.mean(np.square(sig)))
    assert 0.8 < ratio < 1.25
    assert np.median(ml) < 0.5 * np.median(rigid)


def test_ml_estimates_the_scale_camera_in_hand_too() -> None:
    rng = np.random.default_rng(851)
    T_eff_camera = random_transform(rng, 80.0)
    T_base_marker = random_transform(rng, 800.0)
    _, _, T_base_eff, _ = marker_in_hand(rng, 30)
    T_cam_marker = np.array([inv(T_eff_camera) @ inv(T) @ T_base_marker for T in T_base_eff])
    A, B = pose_noise(rng, scaled_robot(T_base_eff, 0.998), T_cam_marker, robot=(2e-5, 0.005),
                      tracker_rot=3e-4, tracker_t=(0.05, 0.05, 0.05))
    r = gbec.handeye(A, B, setup="camera-in-hand", refine=True, diagnose_residual_mm=math.inf)
    assert abs(r.robot_translation_scale - 1.0 / 0.998) < 4 * r.robot_translation_scale_sigma
    assert np.linalg.norm(r.T_eff_camera[:3, 3] - T_eff_camera[:3, 3]) < 0.1


def test_ml_takes_no_scale_from_noise_alone() -> None:
    # Without a scale the score test stays below its threshold (chi2_1 at 99.9 %): the scale is
    # exactly 1 and the fit is the rigid one, so a one-pose change cannot flip the model.
    used = 0
    for seed in range(30):
        rng = np.random.default_rng(860 + seed)
        _, _, T_base_eff, T_cam_marker = marker_in_hand(rng, 30)
        A, B = pose_noise(rng, T_base_eff, T_cam_marker, robot=(3e-4, 0.1), tracker_rot=5e-4, tracker_t=(0.1, 0.1, 0.1))
        r = gbec.handeye(A, B, refine=True)
        used += r.robot_translation_scale != 1.0
        if r.robot_translation_scale == 1.0:
            assert r.robot_translation_scale_sigma == 0.0
    assert used <= 1
    # ... and with fewer than 22 poses it is never estimated, however large.
    rng = np.random.default_rng(870)
    _, _, T_base_eff, T_cam_marker = marker_in_hand(rng, 12)
    A, B = pose_noise(rng, scaled_robot(T_base_eff, 1.01), T_cam_marker, tracker_rot=3e-4, tracker_t=(0.05, 0.05, 0.05))
    assert gbec.handeye(A, B, refine=True, diagnose_residual_mm=math.inf).robot_translation_scale == 1.0


def test_ml_covariance_includes_the_uncertainty_of_the_estimated_noise() -> None:
    # The noise was estimated from the same 30 poses, so the covariance is wider than the inverse
    # information at the reported noise (handeye_covariance there, which treats it as known): by
    # Kenward & Roger's term, a few per cent, and positive semi-definite.
    rng = np.random.default_rng(820)
    X, _, T_base_eff, T_cam_marker = marker_in_hand(rng, 30)
    A, B = pose_noise(rng, T_base_eff, T_cam_marker, robot=(3e-4, 0.05), tracker_rot=8e-4, tracker_t=(0.05, 0.08, 0.4))
    r = gbec.handeye(A, B, refine=True)
    assert not r.outlier_poses
    known = gbec.handeye_covariance(A, B, r.T_eff_marker, r.T_base_cam, r.noise)
    reported = np.block([[r.covariance_eff_sensor, r.cross_covariance], [r.cross_covariance.T, r.covariance_base_world]])
    ratio = np.sqrt(np.diag(reported) / np.diag(known))
    assert np.all(ratio > 1.0 + 1e-3) and np.all(ratio < 1.3)
    assert np.linalg.eigvalsh(reported - known).min() > -1e-9 * np.abs(reported).max()


def test_ml_refinement_is_robust_by_default_and_names_the_outlier() -> None:
    rng = np.random.default_rng(801)
    X, _, T_base_eff, T_cam_marker = marker_in_hand(rng, 20)
    A, B = pose_noise(rng, T_base_eff, T_cam_marker, tracker_rot=3e-4, tracker_t=(0.05, 0.05, 0.05))
    B[5, :3, 3] += [25.0, -10.0, 5.0]
    r = gbec.handeye(A, B, refine=True)
    assert np.linalg.norm(r.T_eff_marker[:3, 3] - X[:3, 3]) < 0.2
    assert 5 in r.outlier_poses
    assert max(r.noise["tracker_translation_mm"]) < 0.1


def test_ml_refinement_leaves_outlier_poses_out_instead_of_only_down_weighting_them() -> None:
    # 3 of 30 poses off by 5 mm and 20 mrad: the result should be that of the 27 inliers alone. A
    # Huber loss alone still lets each outlier pull with k sigma (median shift 0.59x the error before; 0.04x now).
    shift, err = [], []
    for seed in range(10):
        rng = np.random.default_rng(830 + seed)
        X, _, T_base_eff, T_cam_marker = marker_in_hand(rng, 30)
        A, B = pose_noise(rng, T_base_eff, T_cam_marker, robot=(5e-5, 0.02), tracker_rot=5e-4, tracker_t=(0.1, 0.1, 0.1))
        bad = rng.choice(30, size=3, replace=False)
        for i in bad:
            d = rng.normal(size=3)
            B[i, :3, 3] += 5.0 * d / np.linalg.norm(d)
            B[i, :3, :3] = Rotation.from_rotvec(20e-3 * rng.normal(size=3) / math.sqrt(3)).as_matrix() @ B[i, :3, :3]
        good = np.setdiff1d(np.arange(30), bad)
        r = gbec.handeye(A, B, refine=True)
        inliers = gbec.handeye(A[good], B[good], refine=True)
        assert set(bad) <= set(r.outlier_poses)
        shift.append(np.linalg.norm(r.T_eff_marker[:3, 3] - inliers.T_eff_marker[:3, 3]))
        err.append(np.linalg.norm(inliers.T_eff_marker[:3, 3] - X[:3, 3]))
    assert np.median(shift) < 0.1 * np.median(err)


def test_all_pairs_memory_is_linear_in_the_poses() -> None:
    # 3000 poses give 4.5 million pairs: stored as before (~650 bytes a pair) that was ~2.9 GB. The
    # resident set of a fresh process may grow by less than 100 MB.
    import subprocess
    import sys

    code = """
import resource, numpy as np, gbec
from scipy.spatial.transform import Rotation
rng = np.random.default_rng(3)
n = 3000
X = np.eye(4); X[:3, 3] = [30, -20, 60]
Y = np.eye(4); Y[:3, 3] = [1500, 0, 300]
A = np.tile(np.eye(4), (n, 1, 1))
A[:, :3, :3] = Rotation.from_rotvec(rng.normal(scale=0.5, size=(n, 3))).as_matrix()
A[:, :3, 3] = rng.uniform(-300, 300, size=(n, 3))
B = np.linalg.inv(Y) @ A @ X
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
r = gbec.handeye(A, B, pairs="all")
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
assert r.pairs_total == n * (n - 1) // 2, r.pairs_total
print((after - before) / 1024, np.abs(r.T_eff_marker - X).max())
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    grown_mb, err = map(float, out.stdout.split())
    assert grown_mb < 100.0
    assert err < 1e-9


def test_ml_refinement_refuses_degenerate_motion_naming_the_axis() -> None:
    rng = np.random.default_rng(802)
    X, Y = random_transform(rng, 80.0), random_transform(rng, 1500.0)
    T_base_eff = np.array([transform(axis_angle(np.array([0.0, 0.0, 1.0]), math.radians(12 * i)), [100 + 10 * i, 5 * i, 300])
                           for i in range(8)])
    T_cam_marker = np.array([inv(Y) @ T @ X for T in T_base_eff])
    with pytest.raises(gbec.DegenerateGeometryError, match=r"parallel to \[0, 0, 1\]"):
        gbec.handeye(T_base_eff, T_cam_marker, refine=True)


def test_ml_options_and_handeye_covariance_errors() -> None:
    rng = np.random.default_rng(803)
    X, Y, T_base_eff, T_cam_marker = marker_in_hand(rng, 8)
    with pytest.raises(ValueError, match="refine_model"):
        gbec.handeye(T_base_eff, T_cam_marker, refine=True, refine_model="ceres")
    with pytest.raises(ValueError, match="noise_rounds"):
        gbec.handeye(T_base_eff, T_cam_marker, refine=True, noise_rounds=0)
    with pytest.raises(ValueError, match="maximum-likelihood"):
        gbec._core.solve_axxb(T_base_eff, T_cam_marker, refine=True, refine_model="ml")
    with pytest.raises(ValueError, match="unknown noise key"):
        gbec.handeye_covariance(T_base_eff, T_cam_marker, X, Y, {"robot_sigma": 1.0})
    with pytest.raises(ValueError, match=">= 0"):
        gbec.handeye_covariance(T_base_eff, T_cam_marker, X, Y, {"tracker_rotation_rad": -1.0})
    cov = gbec.handeye_covariance(T_base_eff, T_cam_marker, X, Y, {"tracker_translation_mm": 0.1, "tracker_rotation_rad": 1e-3})
    assert cov.shape == (12, 12) and np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0)
