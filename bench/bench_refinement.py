"""Statistical evidence for method="refine" (not a test).

Seeded simulations of the bundled TMS holder (8 slanted grooves around a flange, not parallel,
52 points each, grooves only), isotropic FLE sigma = 0.25 mm per axis, one fixed ground-truth
T_eff_marker, >= 500 trials per scenario:

1. clean data: RMS rotation / translation error of refine against the Cramer-Rao bound of the
   point-to-line model, and the covariance refine reports against the empirical one;
2. 5 % of the groove points replaced by gross errors 2-5 mm off in a random direction: refine
   (Huber, Cauchy) against plain least squares (the same point-to-line problem, loss "none")
   and the paper's sampled method;
3. the operator stops short of the groove ends: 2 mm before each end, and 2 mm inside both
   ends: the bias of refine and of the paper's sampled method.

Errors are the left perturbation of uncertainty.hpp: R_est = Exp(dtheta) R_true (dtheta about
the end-effector axes) and dt = t_est - t_true, the order the reported covariance uses.

Run: make build && .venv/bin/python bench/bench_refinement.py [--trials N]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import gbec
from gbec.examples import example_tool
from gbec.sim import random_transform, simulate_digitization

SIGMA = 0.25
POINTS = 52


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (rad), valid away from pi (errors here are < 1 deg)."""
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    return w if angle < 1e-12 else w * angle / np.sin(angle)


def pose_error(T: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """[dtheta (rad), dt (mm)] with T = (Exp(dtheta) R_true, t_true + dt)."""
    return np.concatenate([log_so3(T[:3, :3] @ truth[:3, :3].T), T[:3, 3] - truth[:3, 3]])


def cramer_rao_bound(tool: gbec.Tool, truth: np.ndarray, sigma: float, points: int) -> np.ndarray:
    """6x6 CRB of [dtheta, dt] for the point-to-line measurement model.

    Model: the k-th point of groove g is p_gk = T^-1 (a_g + s_gk u_g) + n_gk, n ~ N(0, sigma^2 I)
    in the marker frame, with T = T_eff_marker (6 unknowns) and the along-groove positions s_gk
    unknown nuisance parameters (one per point: the operator's hand decides where the probe is).
    Because the noise is isotropic, mapping by the true T leaves it N(0, sigma^2 I) in the
    end-effector frame, so the residual e_gk = T p_gk - a_g - s_gk u_g has the Jacobians
    de/dxi = J_gk = [-[R p_gk]x, I] (left perturbation) and de/ds_gk = -u_g.
    The Fisher information of (xi, s) is (1/sigma^2) sum [J, -u]^T [J, -u]. Each s_gk enters only
    its own point, so it is eliminated point by point (Schur complement; u^T u = 1):
        I_xi = (1/sigma^2) sum_gk (J^T J - J^T u u^T J) = (1/sigma^2) sum_gk J^T (I - u u^T) J,
    i.e. only the two components of the noise perpendicular to the groove carry information.
    The bound for any unbiased estimator of xi with the s_gk unknown is CRB = I_xi^-1. (Not a
    Neyman-Scott trap: the profile likelihood over s_gk is exactly the point-to-line least
    squares, whose Hessian is I_xi, so its asymptotics are regular in the 6 pose parameters.)
    Evaluated at the true pose with the simulator's nominal, evenly spaced positions.

    The paper's sampled method is not bound by it: it also assumes that the extreme digitized
    points sit at the CAD groove ends, information outside this model. When that holds exactly
    (the simulator's default) it can beat the bound; when it does not (scenario 3) it is biased.
    """
    info = np.zeros((6, 6))
    for a, b in tool.grooves.values():
        u = (b - a) / np.linalg.norm(b - a)
        P = np.eye(3) - np.outer(u, u)
        for s in np.linspace(0.0, 1.0, points):
            x_eff = a + s * (b - a)
            J = np.hstack([-skew(x_eff - truth[:3, 3]), np.eye(3)])  # R p = x_eff - t
            info += J.T @ P @ J
    return np.linalg.inv(info / sigma**2)


def rms_parts(errs: np.ndarray) -> tuple[float, float]:
    """RMS rotation (deg) and translation (mm) error of (trials, 6) errors."""
    e2 = np.mean(np.sum(errs[:, :3] ** 2, axis=1)), np.mean(np.sum(errs[:, 3:] ** 2, axis=1))
    return float(np.degrees(np.sqrt(e2[0]))), float(np.sqrt(e2[1]))


def run(tool, truth, rng, trials, methods, **sim):
    """errs[name] (trials, 6), covs[name] list of reported covariances (refine only)."""
    errs = {m: [] for m in methods}
    covs = {m: [] for m in methods}
    for _ in range(trials):
        dig, _ = simulate_digitization(tool, truth, rng, points_per_groove=POINTS, sigma_mm=SIGMA, landmarks=False, **sim)
        for name, kwargs in methods.items():
            r = gbec.calibrate(tool, grooves=dig.grooves, **kwargs)
            errs[name].append(pose_error(r.T_eff_marker, truth))
            if r.covariance is not None:
                covs[name].append(r.covariance)
    return {m: np.array(v) for m, v in errs.items()}, covs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=1000)
    args = ap.parse_args()
    n = args.trials
    tool = example_tool("tms_holder")
    truth = random_transform(np.random.default_rng(20261214), 100.0)
    t0 = time.perf_counter()

    refine = {"method": "refine"}
    methods = {
        "refine (huber)": refine,
        "refine (cauchy)": {"method": "refine", "loss": "cauchy"},
        "refine + ends 1mm": {"method": "refine", "endpoint_sigma_mm": 1.0},
        "least squares": {"method": "refine", "loss": "none"},
        "grooves (paper)": {"method": "grooves"},
        "grooves robust": {"method": "grooves", "robust": True},
    }
    print(f"gbec {gbec.__version__}: refine on the TMS holder, 8 grooves x {POINTS} points, sigma {SIGMA} mm, "
          f"{n} trials per scenario\n")

    # 1. Clean data against the Cramer-Rao bound.
    crb = cramer_rao_bound(tool, truth, SIGMA, POINTS)
    crb_rot = float(np.degrees(np.sqrt(np.trace(crb[:3, :3]))))
    crb_tr = float(np.sqrt(np.trace(crb[3:, 3:])))
    clean, covs = run(tool, truth, np.random.default_rng(1), n, methods)
    print("1. clean data: RMS error against the Cramer-Rao bound (point-to-line model, along-line")
    print("   positions as nuisance parameters)")
    print(f"   {'method':<18}{'rot RMS deg':>12}{'/CRB':>7}{'trans RMS mm':>14}{'/CRB':>7}")
    print(f"   {'Cramer-Rao bound':<18}{crb_rot:>12.4f}{1.0:>7.3f}{crb_tr:>14.4f}{1.0:>7.3f}")
    clean_rms = {}
    for m, e in clean.items():
        rot, tr = rms_parts(e)
        clean_rms[m] = (rot, tr)
        print(f"   {m:<18}{rot:>12.4f}{rot / crb_rot:>7.3f}{tr:>14.4f}{tr / crb_tr:>7.3f}")
    rot, tr = clean_rms["refine (huber)"]
    ok_crb = abs(rot / crb_rot - 1.0) <= 0.10 and abs(tr / crb_tr - 1.0) <= 0.10
    print(f"   target refine within 10% of the bound: {'met' if ok_crb else 'MISSED'}\n")

    # Reported covariance against the empirical one (refine, Huber).
    e = clean["refine (huber)"]
    emp = np.cov(e.T)
    rep = np.mean(covs["refine (huber)"], axis=0)
    labels = ["rx", "ry", "rz", "tx", "ty", "tz"]
    print("   reported vs empirical covariance of refine (huber), 1-sigma per parameter")
    print(f"   {'':<6}{'reported':>12}{'empirical':>12}{'ratio':>8}{'CRB':>12}")
    ratios = []
    for i, lab in enumerate(labels):
        f = np.degrees(1.0) if i < 3 else 1.0
        unit = "deg" if i < 3 else "mm"
        r_, e_ = np.sqrt(rep[i, i]) * f, np.sqrt(emp[i, i]) * f
        ratios.append(r_ / e_)
        print(f"   {lab + ' ' + unit:<6}{r_:>12.5f}{e_:>12.5f}{r_ / e_:>8.3f}{np.sqrt(crb[i, i]) * f:>12.5f}")
    tr_rot = np.trace(rep[:3, :3]) / np.trace(emp[:3, :3])
    tr_tr = np.trace(rep[3:, 3:]) / np.trace(emp[3:, 3:])
    # Whitened comparison: eigenvalues of emp^-1/2 rep emp^-1/2 (1 = identical); with n trials
    # their sampling spread alone is about +-2 sqrt(6/n).
    w, V = np.linalg.eigh(emp)
    W = V @ np.diag(w**-0.5) @ V.T
    whitened = np.linalg.eigvalsh(W @ rep @ W)
    print(f"   trace ratio reported/empirical: rotation {tr_rot:.3f}, translation {tr_tr:.3f}")
    print(f"   whitened eigenvalues (1 = same): {np.array2string(whitened, precision=3)}"
          f"  (sampling spread ~ +-{2 * np.sqrt(6 / n):.2f})")
    ok_cov = all(abs(np.sqrt(x) - 1.0) <= 0.15 for x in [tr_rot, tr_tr]) and all(abs(r - 1.0) <= 0.15 for r in ratios)
    print(f"   target reported 1-sigma within 15% of empirical: {'met' if ok_cov else 'MISSED'}\n")

    # 2. Gross errors.
    dirty, dirty_covs = run(tool, truth, np.random.default_rng(2), n, methods, outlier_fraction=0.05)
    print("2. 5% of points replaced by gross errors 2-5 mm off (3 of 52 per groove), random direction")
    print(f"   {'method':<18}{'rot RMS deg':>12}{'x clean':>9}{'trans RMS mm':>14}{'x clean':>9}")
    factors = {}
    for m, e in dirty.items():
        rot, tr = rms_parts(e)
        fr, ft = rot / clean_rms[m][0], tr / clean_rms[m][1]
        factors[m] = (fr, ft)
        print(f"   {m:<18}{rot:>12.4f}{fr:>9.2f}{tr:>14.4f}{ft:>9.2f}")
    ok_rob = max(factors["refine (huber)"]) <= 1.5
    ok_ls = min(factors["least squares"]) >= 3.0
    print(f"   target refine (huber) within 1.5x of its clean error: {'met' if ok_rob else 'MISSED'}")
    print(f"   target plain least squares degrades >= 3x: {'met' if ok_ls else 'MISSED'}")
    # Why plain least squares cannot reach 3x here: random-direction slips are zero-mean, so they
    # only add variance. Per point the perpendicular residual variance is 2 sigma^2, plus, for the
    # fraction f of slips of length d ~ U(2, 5) mm, 2/3 E[d^2] (2 of 3 random-direction
    # components are perpendicular): the error grows by sqrt(1 + f (2/3) E[d^2] / (2 sigma^2)).
    f = round(0.05 * POINTS) / POINTS
    ed2 = (5.0**3 - 2.0**3) / (3 * (5.0 - 2.0))
    predicted = np.sqrt(1 + f * (2 / 3) * ed2 / (2 * SIGMA**2))
    f3 = 8 * 2 * SIGMA**2 / ((2 / 3) * ed2)
    print(f"   (theory for plain least squares with these slips: x{predicted:.2f}; it reaches x3 only from "
          f"{100 * f3:.1f}% slips)")
    e = dirty["refine (huber)"]
    rep_d = np.mean(dirty_covs["refine (huber)"], axis=0)
    emp_d = np.cov(e.T)
    print(f"   refine (huber) reported/empirical trace: rotation "
          f"{np.trace(rep_d[:3, :3]) / np.trace(emp_d[:3, :3]):.3f}, translation "
          f"{np.trace(rep_d[3:, 3:]) / np.trace(emp_d[3:, 3:]):.3f}\n")

    # 3. Stopping short of the groove ends.
    short_methods = {
        "refine (huber)": refine,
        "refine + ends 1mm": methods["refine + ends 1mm"],
        "grooves (paper)": {"method": "grooves"},
    }
    centre = np.array([0.0, 0.0, 7.5])  # middle of the holder, end-effector frame
    print("3. operator stops short: bias (mean error over the trials, +- its standard error)")
    print(f"   {'scenario, method':<40}{'|mean dtheta| deg':>18}{'|mean dt| mm':>14}{'shift at centre mm':>20}")
    ok_bias = True
    for label, sim in (("2 mm short of each end", {"end_margin_mm": 2.0}), ("2 mm inside both ends", {"margin_mm": 2.0})):
        errs, _ = run(tool, truth, np.random.default_rng(3), n, short_methods, **sim)
        for m, e in errs.items():
            mean = e.mean(axis=0)
            se = e.std(axis=0, ddof=1) / np.sqrt(n)
            # Shift of the holder centre: dtheta x (c - t) + dt (first order).
            J = np.hstack([-skew(centre - truth[:3, 3]), np.eye(3)])
            shift = J @ mean
            shift_se = np.sqrt(np.diag(J @ np.cov(e.T) @ J.T) / n)
            rot_b = np.degrees(np.linalg.norm(mean[:3]))
            rot_se = np.degrees(np.linalg.norm(se[:3]))
            print(f"   {label + ', ' + m:<40}{rot_b:>10.4f} +-{rot_se:.4f}{np.linalg.norm(mean[3:]):>8.4f} +-"
                  f"{np.linalg.norm(se[3:]):.4f}{np.linalg.norm(shift):>12.4f} +-{np.linalg.norm(shift_se):.4f}")
            if m == "refine (huber)" and np.linalg.norm(shift) > 3 * np.linalg.norm(shift_se):
                ok_bias = False
    print(f"   target refine unbiased (centre shift within 3 standard errors): {'met' if ok_bias else 'MISSED'}")
    print(f"\n(total {time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
