"""Accuracy of gbec's AX=XB / AX=ZB estimators per noise scenario, and the cost of all pairs (not a test).

Marker-in-hand scenes (seeded): T_eff_marker with a 40-120 mm lever arm, the camera 1.5 m away,
robot poses tilted up to 55 deg about random axes over a 600 mm cube. Noise as gbec's "ml" model
states it (robot: R exp([phi]x), eff frame, and t + rho; tracker: exp([phi]x) R and t + rho, camera
frame) except where a scenario says otherwise:

  robot          robot 0.5 mrad / 0.15 mm, tracker 0.05 mrad / 0.02 mm
  tracker        tracker 1 mrad / 0.2 mm, robot 0.05 mrad / 0.02 mm
  anisotropic    tracker 0.5 mrad, translation 0.05 / 0.05 / 0.5 mm along camera x / y / z (depth)
  kinematic      configuration-dependent robot error (a 0.1 % scale error of the eff position,
                 2 mrad per rad of tilt about a fixed axis) + tracker 0.3 mrad / 0.1 mm: no bound
  kinematic-bias the same kinematic error with the tracker noise at 1/1000 (0.3 urad / 0.1 um): what
                 is left is each estimator's bias under an error no noise model describes
  kinematic-rotation-bias, kinematic-scale-bias
                 the same with only the tilt-dependent rotation, or only the 0.1 % scale
  outliers       as "tracker" at 0.5 mrad / 0.1 mm, with 10 % of the poses off by 5 mm and 20 mrad
                 (bound: of the inlier poses alone)
  few-poses      as "tracker" with 6 poses
  small-rot      as "tracker" with tilts up to 8 deg
  drift          tracker 0.2 mrad / 0.03 mm plus a random-walk drift of 0.1 mm per pose along the
                 sequence (not in the model: no bound)

Per scenario and estimator: median and p95 over the seeds of the translation error |t - t_true|
(mm) and the rotation error (mrad) of T_eff_marker. Estimators: every closed form (AX=XB ones with
pairs "all" and "consecutive"), the old refine (refine_model="fixed-scale", from park1994/all) and
the new one ("ml", from park1994/all and from shah2013). "bound": the Cramér–Rao bound of the
pose-noise model (gbec.handeye_covariance at the truth with the true noise), as the median / p95 of
errors drawn from it. "oracle(known noise)" (where a bound exists): the efficient estimate to first
order, one Gauss-Newton step from the truth with the true noise covariances, written in this script
independently of gbec; what no real estimator can do, its medians check the bound's and its row
says what an estimator at the bound gives per seed. "worse>10%": fraction of seeds where a refine
(or the oracle) ends with a translation error > 1.1 x the closed form park1994/all's, and the same
on the Mahalanobis norm of the 6-dof error under the bound (translation and rotation together,
where a bound exists). "sigma": for
"ml", the RMS error over seeds and axes against the RMS reported 1-sigma (sqrt(mean err_k^2 /
mean sigma_k^2): 1 when the reported 1-sigma matches the spread), then std over seeds and axes of
error_k / sigma_k for translation and rotation, and the same by 1.4826 x the median
|error_k / sigma_k| (insensitive to a few seeds with poor geometry). The ratio err/sigma is
t-distributed when sigma is estimated: its spread exceeds 1 by the estimate's own scatter (with 6
poses, 24 residual degrees of freedom), even for an unbiased sigma. The ratio of the median
translation error of "ml" to the best closed form's comes with a 95 % paired bootstrap interval
over the seeds.

Then time and peak memory (in a fresh process per row) of handeye for 50, 1000 and 10000 poses:
every closed form, the AX=XB ones with pairs "all" and "consecutive", and the ml refine.

Run: make build && .venv/bin/python bench/bench_handeye_refine.py [--seeds 100] [--poses 30]
     [--only-scenarios | --only-scaling] [--scaling-sizes 50 1000 10000] [--scaling-repeats 3]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np

import gbec
from gbec.rotations import matrix_to_rotvec, random_rotation, rotvec_to_matrix

AXXB = ("tsai1989", "park1994", "horaud1995", "andreff1999", "daniilidis1999")
AXZB = ("shah2013", "li2010", "ernst2012")
ORACLE = "oracle(known noise)"

SCENARIOS = {
    "robot": dict(rr=0.5e-3, rt=0.15, tr=0.05e-3, tt=(0.02, 0.02, 0.02)),
    "tracker": dict(rr=0.05e-3, rt=0.02, tr=1e-3, tt=(0.2, 0.2, 0.2)),
    "anisotropic": dict(rr=0.05e-3, rt=0.02, tr=0.5e-3, tt=(0.05, 0.05, 0.5)),
    "kinematic": dict(rr=0.0, rt=0.0, tr=0.3e-3, tt=(0.1, 0.1, 0.1), kinematic=True),
    "kinematic-bias": dict(rr=0.0, rt=0.0, tr=0.3e-6, tt=(1e-4, 1e-4, 1e-4), kinematic=True),
    "kinematic-rotation-bias": dict(rr=0.0, rt=0.0, tr=0.3e-6, tt=(1e-4, 1e-4, 1e-4), kinematic="rotation"),
    "kinematic-scale-bias": dict(rr=0.0, rt=0.0, tr=0.3e-6, tt=(1e-4, 1e-4, 1e-4), kinematic="scale"),
    "outliers": dict(rr=0.05e-3, rt=0.02, tr=0.5e-3, tt=(0.1, 0.1, 0.1), outliers=0.1),
    "few-poses": dict(rr=0.05e-3, rt=0.02, tr=1e-3, tt=(0.2, 0.2, 0.2), poses=6),
    "small-rot": dict(rr=0.05e-3, rt=0.02, tr=1e-3, tt=(0.2, 0.2, 0.2), tilt_deg=8.0),
    "drift": dict(rr=0.05e-3, rt=0.02, tr=0.2e-3, tt=(0.03, 0.03, 0.03), drift_mm=0.1),
}


def transform(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def scene(rng: np.random.Generator, n: int, tilt_deg: float = 55.0):
    lever = rng.normal(size=3)
    X = transform(random_rotation(rng), lever / np.linalg.norm(lever) * rng.uniform(40, 120))
    Z = transform(random_rotation(rng), rng.uniform(-300, 300, 3) + [1500.0, 0.0, 300.0])
    nominal = random_rotation(rng)
    A = []
    for _ in range(n):
        axis = rng.normal(size=3)
        w = axis / np.linalg.norm(axis) * rng.uniform(0, math.radians(tilt_deg))
        A.append(transform(rotvec_to_matrix(w) @ nominal, np.array([500.0, 0.0, 400.0]) + rng.uniform(-300, 300, 3)))
    A = np.array(A)
    B = np.array([np.linalg.inv(Z) @ a @ X for a in A])
    return X, Z, A, B


def noisy(rng, X, Z, A, B, p, return_outliers=False):
    """The measured poses of a scenario p (and, with return_outliers, the indices of the outlier poses)."""
    n = len(A)
    A_m, B_m = A.copy(), B.copy()
    outliers = []
    kinematic = p.get("kinematic")  # True (both parts), "rotation" or "scale"
    if kinematic:
        ref = A[0]
        axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
        for i in range(n):
            if kinematic in (True, "rotation"):
                tilt = np.linalg.norm(matrix_to_rotvec(ref[:3, :3].T @ A[i, :3, :3]))
                A_m[i, :3, :3] = A[i, :3, :3] @ rotvec_to_matrix(2e-3 * tilt * axis)
            if kinematic in (True, "scale"):
                A_m[i, :3, 3] = A[i, :3, 3] * 1.001
    for i in range(n):
        if p["rr"] > 0:
            A_m[i, :3, :3] = A_m[i, :3, :3] @ rotvec_to_matrix(rng.normal(scale=p["rr"], size=3))
        A_m[i, :3, 3] += rng.normal(scale=p["rt"], size=3) if p["rt"] > 0 else 0.0
        B_m[i, :3, :3] = rotvec_to_matrix(rng.normal(scale=p["tr"], size=3)) @ B_m[i, :3, :3]
        B_m[i, :3, 3] += rng.normal(size=3) * np.asarray(p["tt"])
    if p.get("drift_mm"):
        # A slow tracker drift along the sequence (warm-up): a random walk of drift_mm per pose.
        walk = np.cumsum(rng.normal(scale=p["drift_mm"], size=(n, 3)), axis=0)
        B_m[:, :3, 3] += walk
    if p.get("outliers"):
        k = max(1, int(round(p["outliers"] * n)))
        chosen = rng.choice(n, size=k, replace=False)
        outliers = sorted(int(i) for i in chosen)
        for i in chosen:
            d = rng.normal(size=3)
            B_m[i, :3, 3] += 5.0 * d / np.linalg.norm(d)
            B_m[i, :3, :3] = rotvec_to_matrix(20e-3 * rng.normal(size=3) / math.sqrt(3)) @ B_m[i, :3, :3]
    return (A_m, B_m, outliers) if return_outliers else (A_m, B_m)


def errors(T: np.ndarray, X: np.ndarray) -> tuple[float, float, np.ndarray]:
    """|dt| (mm), angle (mrad) and the 6-vector [phi; rho] with T = (exp(phi) R_X, t_X + rho)."""
    phi = matrix_to_rotvec(T[:3, :3] @ X[:3, :3].T)
    rho = T[:3, 3] - X[:3, 3]
    return float(np.linalg.norm(rho)), float(np.linalg.norm(phi) * 1e3), np.concatenate([phi, rho])


def _perturbed(T: np.ndarray, d: np.ndarray, left: bool) -> np.ndarray:
    """T with rotation exp(d[:3]) R (left) or R exp(d[:3]) (right) and translation t + d[3:]."""
    out = T.copy()
    E = rotvec_to_matrix(d[:3])
    out[:3, :3] = E @ T[:3, :3] if left else T[:3, :3] @ E
    out[:3, 3] = T[:3, 3] + d[3:]
    return out


def _pose_residual(X, Z, A, B) -> np.ndarray:
    """[rotation vector; translation] of Z^-1 A X B^-1, the identity for exact poses."""
    E = np.linalg.inv(Z) @ A @ X @ np.linalg.inv(B)
    return np.concatenate([matrix_to_rotvec(E[:3, :3]), E[:3, 3]])


def oracle(X, Z, A_m, B_m, p, use) -> np.ndarray:
    """The efficient estimate of T_eff_marker to first order: one Gauss-Newton step from the truth
    with the true noise covariances (what no real estimator knows), written here independently of
    gbec (numeric Jacobians of the pose residual). Its error covariance is the Cramer-Rao bound; how
    often it ends > 10 % worse than a closed form shows what the "worse than start" target allows."""
    h = 1e-6
    sa = np.array([p["rr"]] * 3 + [p["rt"]] * 3) ** 2
    sb = np.concatenate([[p["tr"]] * 3, np.asarray(p["tt"], float)]) ** 2
    H = np.zeros((12, 12))
    g = np.zeros(12)
    for i in use:
        f0 = _pose_residual(X, Z, A_m[i], B_m[i])
        J = np.empty((6, 12))
        Ja = np.empty((6, 6))
        Jb = np.empty((6, 6))
        for k in range(6):
            e = np.zeros(6)
            e[k] = h
            J[:, k] = (_pose_residual(_perturbed(X, e, True), Z, A_m[i], B_m[i])
                       - _pose_residual(_perturbed(X, -e, True), Z, A_m[i], B_m[i])) / (2 * h)
            J[:, 6 + k] = (_pose_residual(X, _perturbed(Z, e, True), A_m[i], B_m[i])
                           - _pose_residual(X, _perturbed(Z, -e, True), A_m[i], B_m[i])) / (2 * h)
            Ja[:, k] = (_pose_residual(X, Z, _perturbed(A_m[i], e, False), B_m[i])
                        - _pose_residual(X, Z, _perturbed(A_m[i], -e, False), B_m[i])) / (2 * h)
            Jb[:, k] = (_pose_residual(X, Z, A_m[i], _perturbed(B_m[i], e, True))
                        - _pose_residual(X, Z, A_m[i], _perturbed(B_m[i], -e, True))) / (2 * h)
        W = np.linalg.inv(Ja @ np.diag(sa) @ Ja.T + Jb @ np.diag(sb) @ Jb.T)
        H += J.T @ W @ J
        g += J.T @ W @ f0
    d = -np.linalg.solve(H, g)
    return _perturbed(X, d[:6], True)


def noise_of(p) -> dict:
    return {
        "robot_rotation_rad": p["rr"],
        "robot_translation_mm": p["rt"],
        "tracker_rotation_rad": p["tr"],
        "tracker_translation_mm": list(p["tt"]),
    }


def run_scenario(name: str, p: dict, seeds: int, poses: int) -> None:
    n = p.get("poses", poses)
    estimators = [f"{m}/all" for m in AXXB] + [f"{m}/consecutive" for m in AXXB] + list(AXZB)
    estimators += ["old-refine", "ml-refine", "ml-refine(shah2013)"]
    modelled = not (p.get("kinematic") or p.get("drift_mm"))
    if modelled:
        estimators.append(ORACLE)
    err_t = {e: [] for e in estimators}
    err_r = {e: [] for e in estimators}
    worse = {e: 0 for e in ("old-refine", "ml-refine", ORACLE) if e in estimators}
    worse_m = dict(worse)  # on the Mahalanobis norm of the 6-dof error under the bound
    z_t, z_r, bound_t, bound_r = [], [], [], []
    e2_t, e2_r, s2_t, s2_r = [], [], [], []  # squared errors and reported variances, per axis
    kept = 0
    scaled = 0  # seeds where the ml refine estimated a robot translation scale
    t_ml = []
    for seed in range(seeds):
        rng = np.random.default_rng(1000 + seed)
        X, Z, A, B = scene(rng, n, p.get("tilt_deg", 55.0))
        A_m, B_m, outliers = noisy(rng, X, Z, A, B, p, return_outliers=True)
        res = {}
        for m in AXXB:
            for pairs in ("all", "consecutive"):
                try:
                    res[f"{m}/{pairs}"] = gbec.handeye(A_m, B_m, method=m, pairs=pairs, diagnose_residual_mm=math.inf)
                except (ValueError, gbec.GbecError):
                    res[f"{m}/{pairs}"] = None
        for m in AXZB:
            res[m] = gbec.handeye(A_m, B_m, method=m, diagnose_residual_mm=math.inf)
        res["old-refine"] = gbec.handeye(A_m, B_m, refine=True, refine_model="fixed-scale", diagnose_residual_mm=math.inf)
        t0 = time.perf_counter()
        res["ml-refine"] = gbec.handeye(A_m, B_m, refine=True, diagnose_residual_mm=math.inf)
        t_ml.append(time.perf_counter() - t0)
        res["ml-refine(shah2013)"] = gbec.handeye(A_m, B_m, method="shah2013", refine=True, diagnose_residual_mm=math.inf)
        inliers = [i for i in range(n) if i not in outliers]
        if modelled:
            res[ORACLE] = SimpleNamespace(T_eff_marker=oracle(X, Z, A_m, B_m, p, inliers))
        for e in estimators:
            if res[e] is None:
                err_t[e].append(math.inf)
                err_r[e].append(math.inf)
                continue
            et, er, _ = errors(res[e].T_eff_marker, X)
            err_t[e].append(et)
            err_r[e].append(er)
        for e in worse:
            if err_t[e][-1] > 1.1 * err_t["park1994/all"][-1]:
                worse[e] += 1
        ml = res["ml-refine"]
        kept += bool(ml.kept_start)
        scaled += ml.robot_translation_scale != 1.0
        _, _, d = errors(ml.T_eff_marker, X)
        s = np.asarray(ml.sigma_eff_sensor)
        z_r.extend(d[:3] / s[:3])
        z_t.extend(d[3:] / s[3:])
        e2_r.extend(d[:3] ** 2)
        e2_t.extend(d[3:] ** 2)
        s2_r.extend(s[:3] ** 2)
        s2_t.extend(s[3:] ** 2)
        if modelled:
            # The bound of the poses the model describes: an outlier pose (5 mm, 20 mrad off) carries
            # no information any estimator could use, so the attainable bound is that of the inliers.
            cov = gbec.handeye_covariance(A[inliers], B[inliers], X, Z, noise_of(p))[:6, :6]
            info = np.linalg.inv(cov)
            start = errors(res["park1994/all"].T_eff_marker, X)[2]
            for e in worse_m:
                d6 = errors(res[e].T_eff_marker, X)[2]
                if math.sqrt(d6 @ info @ d6) > 1.1 * math.sqrt(start @ info @ start):
                    worse_m[e] += 1
            draws = rng.multivariate_normal(np.zeros(6), cov, size=200)
            bound_t.extend(np.linalg.norm(draws[:, 3:], axis=1))
            bound_r.extend(np.linalg.norm(draws[:, :3], axis=1) * 1e3)

    def stats(v):
        v = np.asarray(v)
        return float(np.median(v)), float(np.percentile(v, 95))

    print(f"\n## {name}: {n} poses, {seeds} seeds")
    print(f"{'estimator':26s} {'t med':>8s} {'t p95':>8s} {'R med':>8s} {'R p95':>8s}   (mm, mrad)")
    if bound_t:
        bt, br = stats(bound_t), stats(bound_r)
        print(f"{'bound (Cramer-Rao)':26s} {bt[0]:8.4f} {bt[1]:8.4f} {br[0]:8.4f} {br[1]:8.4f}")
    best_closed = min((e for e in estimators if "refine" not in e and e != ORACLE), key=lambda e: stats(err_t[e])[0])
    for e in estimators:
        mt, pt = stats(err_t[e])
        mr, pr = stats(err_r[e])
        mark = " <- best closed form" if e == best_closed else ""
        print(f"{e:26s} {mt:8.4f} {pt:8.4f} {mr:8.4f} {pr:8.4f}{mark}")
    ml_t = stats(err_t["ml-refine"])[0]
    # Paired bootstrap over the seeds (the same resampled seeds for both estimators; the best closed
    # form stays the one chosen above, so the interval leaves out that choice's own optimism).
    boot = np.random.default_rng(7)
    a, b = np.asarray(err_t["ml-refine"]), np.asarray(err_t[best_closed])
    ratios = []
    for _ in range(2000):
        idx = boot.integers(0, seeds, seeds)
        ratios.append(np.median(a[idx]) / np.median(b[idx]))
    lo, hi = np.percentile(ratios, [2.5, 97.5])
    print(
        f"ml-refine / best closed form (t median): {ml_t / stats(err_t[best_closed])[0]:.3f}"
        f" (95 % paired bootstrap {lo:.3f}-{hi:.3f})"
        + (f"; / bound: {ml_t / stats(bound_t)[0]:.3f}" if bound_t else "")
    )
    print(
        f"worse>10% than start (park1994/all): old {worse['old-refine'] / seeds:.0%}, ml {worse['ml-refine'] / seeds:.0%}"
        + (f", oracle {worse[ORACLE] / seeds:.0%}" if ORACLE in worse else "")
        + f"; ml kept its start on {kept}/{seeds}, estimated a robot translation scale on {scaled}/{seeds}"
        + (f"; on the 6-dof Mahalanobis error: old {worse_m['old-refine'] / seeds:.0%}, ml {worse_m['ml-refine'] / seeds:.0%},"
           f" oracle {worse_m[ORACLE] / seeds:.0%}" if bound_t else "")
    )
    def mad(z):
        return 1.4826 * float(np.median(np.abs(z)))

    print(f"ml sigma check: RMS error / RMS reported 1-sigma, per axis pooled over seeds: translation"
          f" {math.sqrt(np.mean(e2_t) / np.mean(s2_t)):.3f}, rotation {math.sqrt(np.mean(e2_r) / np.mean(s2_r)):.3f};"
          f" std(err/sigma) translation {np.std(z_t):.3f}, rotation {np.std(z_r):.3f}; robust"
          f" (1.4826 MAD) {mad(z_t):.3f}, {mad(z_r):.3f} (1 = reported 1-sigma matches the spread; err/sigma"
          f" is t-like, wider than 1 when sigma is estimated from few poses);"
          f" ml time median {np.median(t_ml) * 1e3:.1f} ms")


SCALING_CHILD = r"""
import json, math, resource, statistics, sys, time
import numpy as np
sys.path.insert(0, "bench")
import gbec
from bench_handeye_refine import scene, noisy, SCENARIOS
n, method, pairs, refine, repeats = int(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4] == "1", int(sys.argv[5])
rng = np.random.default_rng(5)
X, Z, A, B = scene(rng, n)
A, B = noisy(rng, X, Z, A, B, SCENARIOS["tracker"])
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
times = []
for _ in range(repeats):
    t0 = time.perf_counter()
    r = gbec.handeye(A, B, method=method, pairs=pairs, refine=refine, diagnose_residual_mm=math.inf)
    times.append(time.perf_counter() - t0)
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"best": min(times), "median": statistics.median(times), "peak_mb": after / 1024,
                  "growth_mb": (after - before) / 1024,
                  "t_err": float(np.linalg.norm(r.T_eff_marker[:3, 3] - X[:3, 3]))}))
"""


def run_scaling(sizes=(50, 1000, 10000), repeats: int = 3) -> None:
    print("\n## time and peak memory of gbec.handeye vs the number of poses (tracker scenario; a fresh process per"
          " row, the call repeated in it: best and median wall time of the repeats; peak = the process's maximum"
          " resident set, growth = its rise during the calls; the machine's other load makes times noisy)")
    print(f"{'poses':>6s} {'method':15s} {'pairs':12s} {'refine':7s} {'best s':>9s} {'median s':>9s} {'peak MB':>8s}"
          f" {'growth MB':>9s} {'t err mm':>9s}")
    variants = [(m, p, False) for m in AXXB for p in ("all", "consecutive")]
    variants += [(m, "all", False) for m in AXZB]  # pairs does not apply to AX = ZB
    variants += [("park1994", "all", True), ("park1994", "consecutive", True), ("shah2013", "all", True)]
    for n in sizes:
        for method, pairs, refine in variants:
            out = subprocess.run(
                [sys.executable, "-c", SCALING_CHILD, str(n), method, pairs, "1" if refine else "0", str(repeats)],
                capture_output=True, text=True, check=True,
            )
            d = json.loads(out.stdout.strip().splitlines()[-1])
            shown_pairs = pairs if method in AXXB else "-"
            print(f"{n:6d} {method:15s} {shown_pairs:12s} {'ml' if refine else '-':7s} {d['best']:9.3f} {d['median']:9.3f}"
                  f" {d['peak_mb']:8.1f} {d['growth_mb']:9.1f} {d['t_err']:9.4f}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--poses", type=int, default=30)
    ap.add_argument("--scenario", action="append", choices=list(SCENARIOS))
    ap.add_argument("--only-scenarios", action="store_true")
    ap.add_argument("--only-scaling", action="store_true")
    ap.add_argument("--scaling-sizes", type=int, nargs="+", default=[50, 1000, 10000])
    ap.add_argument("--scaling-repeats", type=int, default=3)
    args = ap.parse_args()
    if not args.only_scaling:
        for name in args.scenario or SCENARIOS:
            run_scenario(name, SCENARIOS[name], args.seeds, args.poses)
    if not args.only_scenarios:
        run_scaling(tuple(args.scaling_sizes), args.scaling_repeats)


if __name__ == "__main__":
    main()
