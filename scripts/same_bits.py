"""Check that a change leaves the numbers alone: dump a build's outputs, compare two dumps.

    python scripts/same_bits.py dump OUT.npz [--designs N]   # with one build installed
    python scripts/same_bits.py compare BEFORE.npz AFTER.npz

``dump`` records every output of eigenstructure designs (the paper's problem in every mode and
``N`` random systems of 2 to 12 states, with real and complex eigenvalues, partly specified and
free columns, ``min_norm``, ``robust`` and ``projection``; a refused design records its error)
and the metrics of sweeps in eight variants (fixed gain, redesign, the thrusters with and
without back-calculation and feedforward, sampled control with and without a delay) on the
slope and the depth step. ``compare`` says which arrays differ, floats compared bit for bit,
and exits 1 if any does. Install the old build, dump, install the new one, dump, compare: a
refactor that claims to keep the results must pass it. It is not a test, since it compares two
builds; a dump takes a few seconds.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from typing import Any

import numpy as np

import mares_ea as ea
from mares_ea import mares

DESIGN_FIELDS = ("K", "eigenvalues", "eigenvectors", "residuals", "eigenvalue_condition_numbers")

SWEEPS: dict[str, dict[str, Any]] = {
    "fixed": {},
    "redesign": {"mode": "redesign"},
    "thrusters": {"saturation": "thrusters"},
    "thrusters_back_calculation": {"saturation": "thrusters", "anti_windup": "back_calculation"},
    "thrusters_feedforward": {"saturation": "thrusters", "feedforward": True},
    "feedforward": {"feedforward": True},
    "sampled": {"Ts": 0.1},
    "sampled_delay_thrusters": {"Ts": 0.1, "delay": 1, "saturation": "thrusters"},
}


def _record(out: dict[str, np.ndarray], key: str, *args: Any, **kwargs: Any) -> None:
    """Every output of ``assign_eigenstructure(*args, **kwargs)``, or its error, under ``key``."""
    try:
        d = ea.assign_eigenstructure(*args, **kwargs)
    except ea.MaresEaError as exc:
        out[f"{key}/error"] = np.array(f"{type(exc).__name__}: {exc}")
        return
    for name in DESIGN_FIELDS:
        out[f"{key}/{name}"] = np.asarray(getattr(d, name))
    out[f"{key}/conditioning"] = np.array(
        [d.condition_number, d.initial_condition_number, d.iterations]
    )
    out[f"{key}/warnings"] = np.array("\n".join(d.warnings))


def _random_problem(rng: np.random.Generator, t: int) -> tuple[Any, Any, Any, Any]:
    n = int(rng.integers(2, 13))
    m = int(rng.integers(1, n + 1))
    A, B = rng.standard_normal((n, n)), rng.standard_normal((n, m))
    if t % 7 == 0:
        B[: n // 2] = 0.0  # uncontrollable modes, or nearly
    lams: list[complex] = []
    while len(lams) < n:
        if len(lams) < n - 1 and rng.random() < 0.4:
            re, im = -3 * rng.random(), 2 * rng.random()
            lams += [complex(re, im), complex(re, -im)]
        else:
            lams.append(complex(-4 * rng.random() - 0.1, 0.0))
    eig = np.array(lams)
    D = np.full((n, n), complex(np.nan, 0.0))
    for j in range(n):
        if eig[j].imag < 0 or rng.random() < 0.4:
            continue
        rows = rng.choice(n, size=min(int(rng.integers(1, m + 2)), n), replace=False)
        imag = 1j * rng.standard_normal(len(rows)) if eig[j].imag else 0
        D[rows, j] = rng.standard_normal(len(rows)) + imag
    for j in range(n):
        if eig[j].imag < 0:
            D[:, j] = np.conj(D[:, int(np.argmin(np.abs(eig - eig[j].conjugate())))])
    return A, B, eig, D


def dump(path: str, designs: int) -> None:
    warnings.simplefilter("ignore")
    out: dict[str, np.ndarray] = {}
    plant = mares.paper_plant()
    lams, desired = mares.PAPER_EIGENVALUES, mares.PAPER_EIGENVECTORS
    for free in ("min_norm", "robust"):
        for method in ("cls", "projection"):
            key = f"paper/{free}/{method}"
            _record(out, key, plant, eigenvalues=lams, desired=desired, free=free, method=method)
        _record(out, f"paper/{free}/placement", plant, eigenvalues=lams, free=free)
    rng = np.random.default_rng(12345)
    for t in range(designs):
        A, B, eig, D = _random_problem(rng, t)
        for free in ("min_norm", "robust"):
            _record(out, f"random{t}/{free}", A, B, eigenvalues=eig, desired=D, free=free)
        if t % 3 == 0:
            key = f"random{t}/projection"
            _record(
                out, key, A, B, eigenvalues=eig, desired=D, free="min_norm", method="projection"
            )
    design, uncertainty = mares.paper_design(), mares.uncertainty(0.3)
    for name, kwargs in SWEEPS.items():
        for scenario in ("slope", "depth_step"):
            r = ea.monte_carlo(
                design, uncertainty, n_samples=600, seed=4, scenario=scenario, workers=2, **kwargs
            )
            for metric, values in r.metrics.items():
                out[f"sweep/{name}/{scenario}/{metric}"] = np.asarray(values)
    np.savez(path, **out)
    errors = sum(k.endswith("/error") for k in out)
    print(f"{path}: {len(out)} arrays ({errors} refused designs), mares-ea {ea.__version__}")


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.dtype.kind in "fc":
        return bool(np.array_equal(a.view(np.uint8), b.view(np.uint8)))
    return bool(np.array_equal(a, b))


def compare(before: str, after: str) -> int:
    a, b = np.load(before), np.load(after)
    only = sorted(set(a.files) ^ set(b.files))
    differ = [k for k in sorted(set(a.files) & set(b.files)) if not _same(a[k], b[k])]
    for k in only:
        print(f"only in {before if k in a.files else after}: {k}")
    for k in differ:
        print(f"differs: {k}")
    print(
        f"{len(a.files)} and {len(b.files)} arrays: {len(only)} in one only, {len(differ)} differ"
    )
    return 1 if only or differ else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    d = sub.add_parser("dump", help="write this build's outputs")
    d.add_argument("out")
    d.add_argument("--designs", type=int, default=1500, help="random systems (default 1500)")
    c = sub.add_parser("compare", help="compare two dumps bit for bit")
    c.add_argument("before")
    c.add_argument("after")
    args = parser.parse_args()
    if args.command == "dump":
        dump(args.out, args.designs)
        return 0
    return compare(args.before, args.after)


if __name__ == "__main__":
    sys.exit(main())
