"""Side-by-side timings: mares-ea against what a user would otherwise write, in one run.

    python benches/compare.py [--quick] [--json PATH]

Every comparison first checks that both sides compute the same thing (so a fast wrong answer
cannot win), then reports the median time of repeated calls and the ratio; the Monte Carlo
rows, which take seconds a run, the best of a few whole runs (and the dgemm rate the best of as
many). Machines are noisy: read the ratios, not the absolute times, and rerun before trusting a
small difference.
Last, the cost of the nonlinear truth model: one run and a sweep on the nonlinear MARES
against the same on the linear plant.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import scipy.linalg
import scipy.signal

import mares_ea as ea
from mares_ea import mares, vehicles

# Whole runs of the Monte Carlo rows (ours on each worker count, the numpy batch, the dgemm
# rate), of which the best is reported.
SWEEP_REPEATS = 3
NUMPY_SWEEP_REPEATS = 2


def median_time(fn: Callable[[], object], min_time: float = 0.3, max_reps: int = 100_000) -> float:
    """Median seconds per call over batches filling about ``min_time`` seconds."""
    fn()
    start = time.perf_counter()
    fn()
    once = max(time.perf_counter() - start, 1e-7)
    per_batch = max(1, int(0.02 / once))
    samples = []
    total = 0.0
    while total < min_time and len(samples) * per_batch < max_reps:
        t0 = time.perf_counter()
        for _ in range(per_batch):
            fn()
        dt = time.perf_counter() - t0
        samples.append(dt / per_batch)
        total += dt
    return float(np.median(samples))


def numpy_ea(A, B, eigenvalues, desired):
    """Straightforward EA: null_space + lstsq per (real) eigenvalue, K = W V^-1."""
    n = A.shape[0]
    V, W = [], []
    for lam, d in zip(eigenvalues.real, desired.T, strict=True):
        N = scipy.linalg.null_space(np.hstack([lam * np.eye(n) - A, B]))
        spec = ~np.isnan(d.real)
        c = np.linalg.lstsq(N[:n][spec], d.real[spec], rcond=None)[0]
        x = N @ c
        V.append(x[:n])
        W.append(x[n:])
    V, W = np.array(V).T, np.array(W).T
    return np.linalg.solve(V.T, W.T).T


def numpy_rk4(M, G, r_start, r_mid, r_end, dt, n):
    x = np.zeros(M.shape[0])
    out = np.empty((len(r_start), M.shape[0]))
    out[0] = x
    for k in range(len(r_start) - 1):
        k1 = M @ x + G @ r_start[k]
        k2 = M @ (x + 0.5 * dt * k1) + G @ r_mid[k]
        k3 = M @ (x + 0.5 * dt * k2) + G @ r_mid[k]
        k4 = M @ (x + dt * k3) + G @ r_end[k]
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k + 1] = x
    return out


def single_core_peak_gmacs() -> float:
    """Multiply-adds per second of a large single-threaded BLAS dgemm: the machine's practical
    single-core peak for dense floating-point code, the best of ``SWEEP_REPEATS`` fresh
    interpreters (so the thread limit takes effect), as the sweep's own rate is its best run."""
    code = (
        "import numpy as np, time\n"
        "a = np.random.rand(1500, 1500); a @ a\n"
        "t = time.perf_counter(); [a @ a for _ in range(3)]\n"
        "print(3 * 1500**3 / (time.perf_counter() - t) / 1e9)"
    )
    env = {
        **os.environ,
        "OPENBLAS_NUM_THREADS": "1",
        "OMP_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
    }
    runs = (
        subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
        )
        for _ in range(SWEEP_REPEATS)
    )
    return max(float(out.stdout.strip()) for out in runs)


def numpy_batch_sweep(params, K, r_start, r_mid, r_end, dt):
    """Vectorised numpy over samples: closed-loop matrices, eigvals, four-stage RK4 and the
    max depth error, for the MARES parameters ``params`` (n_samples x 11)."""
    m11, m33, m55, X_u, X_q, Z_w, Z_th, M_u, M_q, u0, _ = params.T
    n = len(params)
    A = np.zeros((n, 7, 7))
    A[:, 0, 0], A[:, 0, 2] = X_u / m11, X_q / m11
    A[:, 1, 1], A[:, 1, 3] = Z_w / m33, Z_th / m33
    A[:, 2, 0], A[:, 2, 2] = M_u / m55, M_q / m55
    A[:, 3, 2], A[:, 4, 1], A[:, 4, 3] = 1.0, 1.0, u0
    A[:, 5, 3], A[:, 6, 4] = -1.0, -1.0
    B = np.zeros((n, 7, 3))
    B[:, 0, 0], B[:, 1, 1], B[:, 2, 2] = 1 / m11, 1 / m33, 1 / m55
    M = A - B @ K
    np.linalg.eigvals(M)
    x = np.zeros((n, 7))
    max_err = np.zeros(n)
    Mt = np.transpose(M, (0, 2, 1))

    def f(x, r):
        out = np.matmul(x[:, None, :], Mt)[:, 0, :]
        out[:, 5:] += r
        return out

    for k in range(len(r_start) - 1):
        max_err = np.maximum(max_err, np.abs(r_start[k, 1] - x[:, 4]))
        k1 = f(x, r_start[k])
        k2 = f(x + 0.5 * dt * k1, r_mid[k])
        k3 = f(x + 0.5 * dt * k2, r_mid[k])
        k4 = f(x + dt * k3, r_end[k])
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.maximum(max_err, np.abs(r_start[-1, 1] - x[:, 4]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter timing windows")
    parser.add_argument("--json", type=Path, default=Path("bench-results/compare.json"))
    args = parser.parse_args()
    min_time = 0.1 if args.quick else 0.5
    warnings.simplefilter("ignore")
    rows: list[dict[str, object]] = []

    def compare(task: str, ours: Callable[[], object], theirs: dict[str, Callable[[], object]]):
        t_ours = median_time(ours, min_time)
        for name, fn in theirs.items():
            t = median_time(fn, min_time)
            rows.append(
                {
                    "task": task,
                    "baseline": name,
                    "mares_ea_s": t_ours,
                    "baseline_s": t,
                    "ratio": t / t_ours,
                }
            )

    # -- EA design --------------------------------------------------------------------------
    plant = mares.paper_plant()
    A, B = plant.A, plant.B
    lams, D = mares.PAPER_EIGENVALUES, mares.PAPER_EIGENVECTORS
    # The straightforward numpy EA makes the minimum-norm choice, as free="min_norm" does.
    ours = ea.assign_eigenstructure(plant, eigenvalues=lams, desired=D, free="min_norm")
    ref_K = numpy_ea(A, B, lams, D)
    assert np.allclose(ours.K, ref_K, rtol=1e-7, atol=1e-7), "EA results disagree"
    compare(
        "EA design, MARES 7-state (Table 2 + Table 3), free='min_norm'",
        lambda: ea.assign_eigenstructure(plant, eigenvalues=lams, desired=D, free="min_norm"),
        {"numpy/scipy EA (null_space + lstsq)": lambda: numpy_ea(A, B, lams, D)},
    )
    poles = lams.real
    pp = scipy.signal.place_poles(A, B, poles)
    assert np.allclose(np.sort(np.linalg.eigvals(A - B @ pp.gain_matrix).real), np.sort(poles))
    theirs = {"scipy.signal.place_poles": lambda: scipy.signal.place_poles(A, B, poles)}
    try:
        import control

        theirs["python-control place"] = lambda: control.place(A, B, poles)
    except ImportError:
        pass
    # Both sides optimise the conditioning of the eigenvector matrix (free="robust").
    compare(
        "pole placement only, MARES 7-state, free='robust'",
        lambda: ea.assign_eigenstructure(plant, eigenvalues=lams),
        theirs,
    )

    # -- one simulation ---------------------------------------------------------------------
    sc = mares.scenario("slope")
    dt = 0.01
    tr = ea.simulate(ours, None, sc.reference, sc.t_final, dt=dt)
    t = tr.t
    refs = [sc.reference[name] for name in plant.output_names]
    r_start = np.array([r(t) for r in refs]).T
    r_mid = np.array([r(t[:-1] + dt / 2) for r in refs]).T
    r_end = np.array([r(t[1:], "left") for r in refs]).T
    M = A - B @ ours.K
    x_np = numpy_rk4(M, plant.G, r_start, r_mid, r_end, dt, len(t))
    assert np.max(np.abs(x_np - tr.x)) < 1e-9, "RK4 results disagree"
    theirs = {"numpy RK4 loop": lambda: numpy_rk4(M, plant.G, r_start, r_mid, r_end, dt, len(t))}
    try:
        import control

        sys_cl = control.ss(M, plant.G, np.eye(7), np.zeros((7, 2)))
        resp = control.forced_response(sys_cl, T=t, U=r_start.T)
        diff = float(np.max(np.abs(np.asarray(resp.states).T - tr.x)))
        # forced_response interpolates the input linearly between samples, so the pitch step
        # becomes a one-step ramp: agreement is to O(dt), checked loosely.
        assert diff < 0.05, f"forced_response disagrees by {diff}"
        theirs["python-control forced_response"] = lambda: control.forced_response(
            sys_cl, T=t, U=r_start.T
        )
    except ImportError:
        pass
    compare(
        "one 40 s simulation, dt = 0.01 s (slope)",
        lambda: ea.simulate(ours, None, sc.reference, sc.t_final, dt=dt),
        theirs,
    )

    # -- Monte Carlo, fixed mode, slope scenario --------------------------------------------
    n_mc = 2000 if args.quick else 10_000
    unc = mares.uncertainty(0.2)
    one = ea.monte_carlo(ours, unc, scenario="slope", n_samples=n_mc, seed=0, workers=1)
    params = one.parameters
    n_steps = len(t) - 1
    numpy_max_z = numpy_batch_sweep(params, ours.K, r_start, r_mid, r_end, dt)
    assert np.allclose(numpy_max_z, one.metrics["max_error_z"], rtol=1e-9, atol=1e-12), (
        "batch RK4 disagrees with the sweep"
    )
    cores = os.cpu_count() or 1
    # A sweep takes seconds, so it is timed whole, the best of a few runs; the worker counts
    # alternate, so that a burst of load on this shared machine cannot set one of them alone.
    timings = {w: math.inf for w in sorted({1, cores})}
    for _ in range(SWEEP_REPEATS):
        for w in timings:
            t0 = time.perf_counter()
            ea.monte_carlo(ours, unc, scenario="slope", n_samples=n_mc, seed=0, workers=w)
            timings[w] = min(timings[w], time.perf_counter() - t0)
    t_numpy = math.inf
    for _ in range(NUMPY_SWEEP_REPEATS):
        t0 = time.perf_counter()
        numpy_batch_sweep(params, ours.K, r_start, r_mid, r_end, dt)
        t_numpy = min(t_numpy, time.perf_counter() - t0)
    rows.append(
        {
            "task": f"Monte Carlo slope, fixed gain ({n_mc} samples), samples/s",
            "baseline": "vectorised numpy batch RK4 (+ eigvals)",
            "mares_ea_s": timings[cores] / n_mc,
            "baseline_s": t_numpy / n_mc,
            "ratio": t_numpy / timings[cores],
        }
    )
    try:
        import control

        n_ctrl = 20
        t0 = time.perf_counter()
        for i in range(n_ctrl):
            aug = ea.augment_integrators(one.plant(i), ["theta", "z"])
            Mi = aug.A - aug.B @ ours.K
            np.linalg.eigvals(Mi)
            control.forced_response(
                control.ss(Mi, aug.G, np.eye(7), np.zeros((7, 2))), T=t, U=r_start.T
            )
        t_ctrl = (time.perf_counter() - t0) / n_ctrl
        rows.append(
            {
                "task": f"Monte Carlo slope, fixed gain ({n_mc} samples), samples/s",
                "baseline": "per-sample python-control loop",
                "mares_ea_s": timings[cores] / n_mc,
                "baseline_s": t_ctrl,
                "ratio": t_ctrl / (timings[cores] / n_mc),
            }
        )
    except ImportError:
        pass
    speedup = timings[1] / timings[cores]
    print(
        f"Monte Carlo: {n_mc / timings[1]:,.0f} samples/s on 1 thread, "
        f"{n_mc / timings[cores]:,.0f} on {cores}: speed-up {speedup:.2f}x, "
        f"parallel efficiency {100 * speedup / cores:.0f} %  (n_steps = {n_steps}; the best of "
        f"{SWEEP_REPEATS} runs each)\n"
    )
    parallel = {
        "threads": cores,
        "samples_per_s_1": n_mc / timings[1],
        "samples_per_s_all": n_mc / timings[cores],
        "speedup": speedup,
    }

    # -- cost model ----------------------------------------------------------------------------
    n, m, p = plant.n_states, plant.n_inputs, plant.n_outputs
    macs_step = n * n + 3 * p * n + m * n + p * n  # P x, [G0 G1 G2] r, K x, E x
    macs_sample = macs_step * n_steps
    achieved = macs_sample * parallel["samples_per_s_1"] / 1e9
    peak = single_core_peak_gmacs()
    cost = {
        "macs_per_step": macs_step,
        "macs_per_sample": macs_sample,
        "achieved_gmacs_1_thread": achieved,
        "dgemm_peak_gmacs_1_core": peak,
        "peak_over_achieved": peak / achieved,
    }
    print(
        f"cost model: {macs_step} multiply-adds per RK4 step, {macs_sample / 1e6:.2f} M per "
        f"sample; achieved {achieved:.2f} G/s on one thread; single-core dgemm peak "
        f"{peak:.1f} G/s ({peak / achieved:.1f}x the achieved rate)\n"
    )
    parallel["cost_model"] = cost

    # -- nonlinear truth model against the linear plant -----------------------------------
    truth = vehicles.mares()
    # Two entry points, one answer: a sweep without spread is the single nonlinear run.
    single = ea.simulate(ours, None, sc.reference, sc.t_final, dt=dt, truth=truth)
    nominal = ea.monte_carlo(
        ours, truth.uncertainty(0.0), scenario="slope", n_samples=2, seed=0, truth=truth
    )
    for name, value in single.metrics().flat().items():
        np.testing.assert_array_equal(nominal.metrics[name], [value, value], err_msg=name)
    t_single = {
        "linear": median_time(
            lambda: ea.simulate(ours, None, sc.reference, sc.t_final, dt=dt), min_time
        ),
        "nonlinear": median_time(
            lambda: ea.simulate(ours, None, sc.reference, sc.t_final, dt=dt, truth=truth),
            min_time,
        ),
    }
    n_nl = 200 if args.quick else n_mc
    sweeps = {
        "linear": lambda: ea.monte_carlo(
            ours, unc, scenario="slope", n_samples=n_nl, seed=0, workers=cores
        ),
        "nonlinear": lambda: ea.monte_carlo(
            ours,
            truth.uncertainty(0.2),
            scenario="slope",
            n_samples=n_nl,
            seed=0,
            workers=cores,
            truth=truth,
        ),
    }
    rates = {}
    for name, sweep in sweeps.items():
        t0 = time.perf_counter()
        result = sweep()
        rates[name] = n_nl / (time.perf_counter() - t0)
        # Untrimmed or diverged samples would be cheap: none may hide in the timing.
        summary = result.summary()
        assert summary.n_design_failed == summary.n_diverged == 0, f"{name} sweep failed"
    nonlinear = {
        "single_run_s": t_single,
        "single_run_ratio": t_single["nonlinear"] / t_single["linear"],
        "sweep_samples": n_nl,
        "sweep_workers": cores,
        "sweep_samples_per_s": rates,
        "sweep_ratio": rates["linear"] / rates["nonlinear"],
    }
    print(
        f"nonlinear MARES vs linear plant, slope, dt = {dt} s: one 40 s run "
        f"{t_single['nonlinear'] * 1e3:.2f} ms vs {t_single['linear'] * 1e3:.2f} ms "
        f"({nonlinear['single_run_ratio']:.1f}x); sweep of {n_nl} (+/-20 %, fixed gain, "
        f"{cores} workers) {rates['nonlinear']:,.0f} vs {rates['linear']:,.0f} samples/s "
        f"({nonlinear['sweep_ratio']:.1f}x the time)\n"
    )

    width = max(len(str(r["task"])) for r in rows)
    bw = max(len(str(r["baseline"])) for r in rows)
    print(f"{'task':<{width}}  {'baseline':<{bw}}  {'mares-ea':>10}  {'baseline':>10}  ratio")
    for r in rows:
        print(
            f"{r['task']:<{width}}  {r['baseline']:<{bw}}  {r['mares_ea_s'] * 1e6:8.1f}us "
            f"{r['baseline_s'] * 1e6:9.1f}us  {r['ratio']:6.1f}x"
        )
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(
        json.dumps(
            {
                "machine": platform.platform(),
                "rows": rows,
                "monte_carlo_parallel": parallel,
                "nonlinear_vs_linear": nonlinear,
            },
            indent=2,
        )
    )
    print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
