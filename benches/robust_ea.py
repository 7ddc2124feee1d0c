"""Conditioning of robust eigenstructure assignment against scipy's place_poles.

    python benches/robust_ea.py [--quick] [--systems N] [--seed S] [--json PATH]

On a seeded set of random systems (n 3-10, m 1-4, real and complex eigenvalues, some nearly
repeated) it compares the 2-norm condition number of the unit-column eigenvector matrix,
``cond(V)``, of ``assign_eigenstructure(free="robust")`` with scipy ``place_poles`` (default
method and iterations) and with ``free="min_norm"``; then, with random partial eigenvector
specifications, it checks that the robust residuals are the least-squares optimum (computed
independently with scipy) and that its ``cond(V)`` is never above the minimum-norm one.
Exit status 1 if an invariant fails (residuals, never worse than min_norm) or, in the full
run, a ratio target of issue 11 (at most 1.05x place_poles on 95% of the systems, median at
most 1 up to rounding: with one input neither side has a choice). ``--quick`` (30 systems,
run by the test suite) checks the invariants only: too few systems for a percentile.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings

import numpy as np
import scipy.linalg
import scipy.signal

import mares_ea as ea


def unit_cond(X: np.ndarray) -> float:
    return float(np.linalg.cond(X / np.linalg.norm(X, axis=0)))


def random_system(rng: np.random.Generator):
    n = int(rng.integers(3, 11))
    m = int(rng.integers(1, min(4, n) + 1))
    A, B = rng.normal(size=(n, n)), rng.normal(size=(n, m))
    lams: list[complex] = []
    while len(lams) < n:
        if n - len(lams) >= 2 and rng.random() < 0.35:
            re, im = -rng.uniform(0.5, 5), rng.uniform(0.2, 3)
            lams += [complex(re, im), complex(re, -im)]
        else:
            lams.append(complex(-rng.uniform(0.5, 5), 0))
    real = [i for i, z in enumerate(lams) if z.imag == 0]
    if len(real) >= 2 and rng.random() < 0.2:
        lams[real[1]] = lams[real[0]] + 1e-3  # nearly repeated
    return A, B, np.array(lams)


def random_specification(rng: np.random.Generator, lams: np.ndarray, m: int) -> np.ndarray:
    """Real entries in some governing columns (a real value in a complex column fixes its
    imaginary part to 0), at most m - 1 of them so that some freedom is left."""
    n = len(lams)
    D = np.full((n, n), complex(np.nan, 0.0))
    for j, lam in enumerate(lams):
        if lam.imag < 0 or m < 2 or rng.random() < 0.4:
            continue
        rows = rng.choice(n, size=int(rng.integers(1, m)), replace=False)
        D[rows, j] = np.where(rng.random(len(rows)) < 0.5, 0.0, 1.0)
        D[rows[0], j] = 1.0
    return D


def optimal_residual(A, B, lam, column) -> float:
    """Least-squares optimum of the specified entries, with scipy only."""
    n = A.shape[0]
    N = scipy.linalg.null_space(np.hstack([lam * np.eye(n) - A, B.astype(complex)]))[:n]
    spec = ~np.isnan(column.real)
    if not spec.any():
        return 0.0
    coef, *_ = np.linalg.lstsq(N[spec], column[spec], rcond=None)
    return float(np.linalg.norm(N[spec] @ coef - column[spec]))


def run(n_systems: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    ratios, above_min_norm, failures = [], 0, {"place_poles": 0, "mares_ea": 0}
    spec_checked, spec_bad_residual, spec_above_min_norm = 0, 0, 0
    iterations, converged = [], []
    for _ in range(n_systems):
        A, B, lams = random_system(rng)
        D = random_specification(rng, lams, B.shape[1])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                robust = ea.assign_eigenstructure(A, B, eigenvalues=lams)
                base = ea.assign_eigenstructure(A, B, eigenvalues=lams, free="min_norm")
            except ea.EigenstructureError:
                failures["mares_ea"] += 1
                robust = None
            try:
                pp = scipy.signal.place_poles(A, B, lams)
            except (ValueError, np.linalg.LinAlgError):
                failures["place_poles"] += 1
                pp = None
            if robust is not None:
                iterations.append(robust.iterations)
                converged.append(robust.converged)
                above_min_norm += robust.condition_number > base.condition_number * (1 + 1e-9)
                if pp is not None:
                    ratios.append(robust.condition_number / unit_cond(pp.X))
            try:
                srob = ea.assign_eigenstructure(A, B, eigenvalues=lams, desired=D)
                sbase = ea.assign_eigenstructure(A, B, eigenvalues=lams, desired=D, free="min_norm")
            except ea.EigenstructureError:
                continue
        spec_checked += 1
        spec_above_min_norm += srob.condition_number > sbase.condition_number * (1 + 1e-9)
        for j, lam in enumerate(lams):
            if lam.imag < 0:
                continue
            best = optimal_residual(A, B, lam, D[:, j])
            scale = max(1.0, float(np.linalg.norm(np.nan_to_num(D[:, j]))))
            spec_bad_residual += abs(srob.residuals[j] - best) > 1e-9 * scale
    r = np.array(ratios)
    return {
        "systems": n_systems,
        "seed": seed,
        "both_succeed": len(r),
        "failures": failures,
        "ratio_median": float(np.median(r)),
        "ratio_p90": float(np.quantile(r, 0.9)),
        "ratio_p95": float(np.quantile(r, 0.95)),
        "ratio_max": float(r.max()),
        "fraction_within_1.05": float(np.mean(r <= 1.05)),
        "fraction_better": float(np.mean(r < 1 - 1e-6)),
        "robust_above_min_norm": int(above_min_norm),
        "iterations_median": float(np.median(iterations)),
        "iterations_max": int(max(iterations)),
        "fraction_converged": float(np.mean(converged)),
        "specified_systems": spec_checked,
        "specified_residuals_not_optimal": int(spec_bad_residual),
        "specified_robust_above_min_norm": int(spec_above_min_norm),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="30 systems, invariants only")
    parser.add_argument("--systems", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=str, default=None)
    args = parser.parse_args()
    n = args.systems or (30 if args.quick else 300)
    out = run(n, args.seed)
    width = max(len(k) for k in out)
    for key, value in out.items():
        print(f"{key:<{width}}  {value}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    ok = (
        out["robust_above_min_norm"] == 0
        and out["specified_residuals_not_optimal"] == 0
        and out["specified_robust_above_min_norm"] == 0
    )
    if not args.quick:
        ok = ok and out["fraction_within_1.05"] >= 0.95 and out["ratio_median"] <= 1 + 1e-9
    print("targets met" if ok else "TARGETS NOT MET")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
