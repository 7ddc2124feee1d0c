"""Sampled control (``Ts``, ``delay``): a zero-order-hold controller acting at ``t_k = k Ts``
on a plant integrated by RK4 between samples."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest
import scipy.linalg as sl

import mares_ea as ea
from mares_ea import _core, mares, vehicles
from mares_ea.bottom import Altimeter, Seabed, follow

DEPTH_STEP = {"theta": 0.0, "z": ea.Reference.step(1.0, 1.0)}


@pytest.fixture(scope="module")
def design() -> ea.EigenstructureDesign:
    return mares.paper_design()


def zoh_loop(design, reference, Ts, t_final, delay=0):
    """The sampled loop by the exact zero-order-hold discretisation of the plant
    (augmented-matrix exponential) and forward-Euler integrators, at ``t_k = k Ts``."""
    P, K = design.plant, design.K
    nb, n, m = P.base.n_states, P.n_states, P.n_inputs
    M = np.zeros((nb + m, nb + m))
    M[:nb, :nb], M[:nb, nb:] = P.A[:nb, :nb], P.B[:nb]
    F = sl.expm(M * Ts)
    Phi, Gam = F[:nb, :nb], F[:nb, nb:]
    refs = [reference[o] for o in P.output_names]
    x = np.zeros(n)
    seen = [x[:nb].copy()] * (delay + 1)
    xs, us = [x.copy()], []
    for k in range(round(t_final / Ts)):
        r = np.array([float(ref(k * Ts)) if callable(ref) else ref for ref in refs])
        seen = [*seen[1:], x[:nb].copy()]
        meas = np.concatenate([seen[0], x[nb:]])
        u = -K @ meas
        nxt = np.empty(n)
        # References enter the integrator rows only (checked by the caller).
        nxt[:nb] = Phi @ x[:nb] + Gam @ u
        nxt[nb:] = x[nb:] + Ts * (P.A[nb:] @ meas + P.B[nb:] @ u + P.G[nb:] @ r)
        x = nxt
        xs.append(x.copy())
        us.append(u)
    return np.array(xs), np.array(us)


# Two periods of delay at Ts = 0.1 s destabilise the paper design; one does not.
@pytest.mark.parametrize("delay", [0, 1])
def test_linear_run_equals_the_exact_zoh_discretisation(design, delay):
    P = design.plant
    assert not P.G[: P.base.n_states].any()
    Ts, dt, t_final = 0.1, 0.01, 20.0
    tr = ea.simulate(design, None, DEPTH_STEP, t_final, dt=dt, Ts=Ts, delay=delay)
    xs, us = zoh_loop(design, DEPTH_STEP, Ts, t_final, delay)
    stride = round(Ts / dt)
    assert np.max(np.abs(tr.x[::stride] - xs)) < 1e-9
    # The command is held over each period and is the discretisation's (whose state error
    # the gain amplifies by at most its largest row sum).
    held = tr.u[:-1].reshape(-1, stride, P.n_inputs)
    assert np.all(held == held[:, :1])
    gain = np.abs(design.K).sum(axis=1).max()
    assert np.max(np.abs(held[:, 0] - us)) < 1e-9 * gain
    assert np.array_equal(tr.u, tr.u_commanded)


def test_a_control_period_of_one_step_converges_to_the_continuous_loop(design):
    sc = mares.scenario("depth_step")
    gaps = {}
    for dt in (0.01, 0.005):
        cont = ea.simulate(design, None, sc.reference, sc.t_final, dt=dt)
        samp = ea.simulate(design, None, sc.reference, sc.t_final, dt=dt, Ts=dt)
        gaps[dt] = float(np.max(np.abs(cont.x - samp.x)))
    # First order in Ts (the hold and forward Euler), about 0.27 dt on this run.
    assert gaps[0.01] < 0.5 * 0.01
    assert 1.8 < gaps[0.01] / gaps[0.005] < 2.2, gaps


def test_continuous_is_the_default(design):
    a = ea.simulate(design, None, DEPTH_STEP, 5.0)
    b = ea.simulate(design, None, DEPTH_STEP, 5.0, Ts=None, delay=0)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u)


def test_delay_shifts_the_command_by_whole_periods():
    # With B = 0 the plant ignores the controller, so the command is -K x(t_{k-d}).
    plant = ea.LinearPlant([[0.0, 1.0], [-1.0, -0.2]], [[0.0], [0.0]])
    K = np.array([[2.0, -3.0]])
    x0 = [1.0, 0.5]
    Ts, dt, stride = 0.2, 0.02, 10
    runs = {
        d: ea.simulate(plant, K, None, 10.0, dt=dt, x0=x0, Ts=Ts, delay=d).u_commanded[::stride, 0]
        for d in (0, 3)
    }
    assert np.array_equal(runs[3][3:], runs[0][:-3])
    # Before the start the delayed measurement is the initial state.
    assert np.all(runs[3][:3] == -K[0] @ x0)
    assert not np.allclose(runs[3], runs[0])


def test_recorded_integrators_are_those_the_controller_holds(design):
    Ts, dt = 0.1, 0.01
    tr = ea.simulate(design, None, DEPTH_STEP, 10.0, dt=dt, Ts=Ts)
    xi = tr.x[:-1, -2:].reshape(-1, 10, 2)
    assert np.all(xi == xi[:, :1])
    # Forward Euler of xi' = r - y from the sample instants.
    k = np.arange(0, len(tr.t) - 10, 10)
    step = tr.x[k + 10, -2:] - tr.x[k, -2:]
    np.testing.assert_allclose(step, Ts * (tr.r[k] - tr.y[k]), rtol=0, atol=1e-14)


def test_the_sampled_controller_holds_the_trim_of_the_nonlinear_mares(design):
    v = vehicles.mares()
    tr = ea.simulate(design, None, {"theta": 0.0, "z": 0.0}, 60.0, truth=v, Ts=0.1)
    trim = v.trim()  # the paper's plant is not a linearisation: the vehicle's nominal trim
    nt = len(v.state_names)
    dev = tr.x[:, :nt] - trim.state
    ix = v.state_names.index("x")
    ground = trim.state[0] * np.cos(trim.state[3]) + trim.state[1] * np.sin(trim.state[3])
    dev[:, ix] -= ground * tr.t
    assert np.max(np.abs(dev)) < 1e-8
    assert np.max(np.abs(tr.x[:, nt:])) < 1e-8
    np.testing.assert_allclose(tr.u, np.broadcast_to(trim.inputs, tr.u.shape), atol=1e-8)


def test_sampled_truth_run_is_held_and_tracks(design):
    v = vehicles.mares()
    sc = mares.scenario("depth_step")
    tr = ea.simulate(design, None, sc.reference, sc.t_final, truth=v, Ts=0.1)
    held = tr.u[:-1].reshape(-1, 10, 3)
    assert np.all(held == held[:, :1])
    assert abs(tr.metrics().outputs["z"]["steady_state_error"]) < 1e-3


def test_sweep_with_a_control_period_is_bit_identical_across_workers_and_chunks(design):
    unc = mares.uncertainty(0.2)
    kw = dict(scenario="depth_step", n_samples=60, seed=5, Ts=0.1, delay=1)
    a = ea.monte_carlo(design, unc, workers=1, **kw)
    b = ea.monte_carlo(design, unc, workers=2, chunk_size=7, **kw)
    for k in a.metrics:
        assert np.array_equal(a.metrics[k], b.metrics[k], equal_nan=True), k
    assert np.array_equal(a.eigenvalues, b.eigenvalues)
    cont = ea.monte_carlo(design, unc, workers=2, scenario="depth_step", n_samples=60, seed=5)
    assert not np.array_equal(a.metrics["overshoot_z"], cont.metrics["overshoot_z"])


def transition(plant, K, Ts, delay):
    """The sampled loop's one-period transition, built independently of the core: state
    ``[x_p(k), xi_k, x_p(k-1), .., x_p(k-delay)]``, the plant by the exact ZOH."""
    nb, n, m = plant.base.n_states, plant.n_states, plant.n_inputs
    M = np.zeros((nb + m, nb + m))
    M[:nb, :nb], M[:nb, nb:] = plant.A[:nb, :nb], plant.B[:nb]
    F = sl.expm(M * Ts)
    size = n + delay * nb
    lagged = [np.arange(nb)] + [n + (j - 1) * nb + np.arange(nb) for j in range(1, delay + 1)]
    # m_k = [x_p(k - delay); xi_k] as rows over the loop state.
    meas = np.zeros((n, size))
    meas[np.arange(nb), lagged[delay]] = 1.0
    meas[np.arange(nb, n), np.arange(nb, n)] = 1.0
    U = -K @ meas
    T = np.zeros((size, size))
    T[:nb, :nb] = F[:nb, :nb]
    T[:nb] += F[:nb, nb:] @ U
    T[nb:n] = meas[nb:] + Ts * (plant.A[nb:] @ meas + plant.B[nb:] @ U)
    for j in range(1, delay + 1):
        T[lagged[j], lagged[j - 1]] = 1.0
    return T


def to_z(s, Ts):
    """``exp(s Ts)``, with ``s = -inf`` (deadbeat) at ``z = 0``."""
    return np.exp(s.real * Ts) * np.exp(1j * s.imag * Ts)


def same_spectrum(a, b):
    """Equal multisets of eigenvalues (to 1e-9 relative), pairing each with its nearest. A
    delay line makes a defective cluster at 0, whose eigenvalues move by about eps^(1/k)
    for a block of size k: those are compared to 1e-6."""
    b = list(b)
    for z in a:
        k = int(np.argmin(np.abs(np.array(b) - z)))
        tol = 1e-9 * max(1.0, abs(z)) + (1e-6 if abs(z) < 1e-4 else 0.0)
        assert abs(b.pop(k) - z) <= tol, (z, a)


@pytest.mark.parametrize(("Ts", "delay"), [(0.1, 0), (0.2, 0), (0.5, 0), (0.1, 1), (0.2, 2)])
def test_sampled_poles_are_those_of_the_sampled_loop(design, Ts, delay):
    poles = ea.sampled_poles(design, Ts=Ts, delay=delay)
    z = np.linalg.eigvals(transition(design.plant, design.K, Ts, delay))
    assert poles.z.shape == z.shape == (design.plant.n_states + delay * 5,)
    same_spectrum(poles.z, z)
    assert np.allclose(to_z(poles.s, Ts), poles.z, rtol=1e-12, atol=1e-15)
    assert not np.any(np.isnan(poles.s))
    assert poles.stable == (np.max(np.abs(z)) < 1)


def test_sampled_poles_converge_to_the_continuous_eigenvalues(design):
    cont = np.linalg.eigvals(design.closed_loop)
    gaps = []
    for Ts in (0.02, 0.01, 0.005, 0.0025):
        s = ea.sampled_poles(design, Ts=Ts).s
        gaps.append(max(np.min(np.abs(s - c)) for c in cont))
    # Forward-Euler integrators perturb the loop by O(Ts); the close pair -2, -1.7 of the
    # design splits into a complex pair and converges more slowly, like sqrt(Ts).
    assert all(b < 0.8 * a for a, b in itertools.pairwise(gaps)), gaps
    assert gaps[-1] < 0.2


def test_a_sampled_sweep_reports_the_sampled_spectrum(design):
    unc = mares.uncertainty(0.2)
    for Ts, delay in ((0.1, 0), (0.2, 1)):
        r = ea.monte_carlo(
            design, unc, scenario="depth_step", n_samples=6, seed=4, Ts=Ts, delay=delay
        )
        assert r.eigenvalues.shape == (6, 7 + delay * 5)
        for i in range(6):
            sample = design.plant.with_matrices(r.plant(i).A, r.plant(i).B)
            z = np.linalg.eigvals(transition(sample, design.K, Ts, delay))
            same_spectrum(to_z(r.eigenvalues[i], Ts), z)
            # The same poles as sampled_poles (another eigensolver), the delay line's
            # deadbeat ones as -inf in both.
            s_sweep = r.eigenvalues[i]
            s_poles = ea.sampled_poles(sample, design.K, Ts=Ts, delay=delay).s
            assert np.sum(np.isneginf(s_sweep.real)) == np.sum(np.isneginf(s_poles.real))
            assert (np.sum(np.isneginf(s_poles.real)) > 0) == (delay > 0)
            same_spectrum(s_sweep[np.isfinite(s_sweep)], s_poles[np.isfinite(s_poles)])
            radius = np.max(np.abs(z))
            assert r.metrics["spectral_abscissa"][i] == pytest.approx(np.log(radius) / Ts)
            assert bool(r.metrics["stable"][i]) == (radius < 1)
    # One period of delay at 0.2 s destabilises the paper design (its continuous loop is
    # stable): the summary says so.
    assert r.summary().probability_stable < 0.5


def test_kept_trajectories_of_a_sampled_sweep_match_its_metrics(design):
    unc = mares.uncertainty(0.2)
    r = ea.monte_carlo(
        design, unc, scenario="depth_step", n_samples=5, seed=2, Ts=0.1, keep_trajectories=[3]
    )
    flat = r.trajectories[3].metrics().flat()
    for name in ("overshoot_z", "settling_time_z", "peak_Z"):
        assert flat[name] == r.metrics[name][3], name


def test_bottom_following_with_a_control_period(design):
    kw = dict(altitude=3.0, duration=20.0, altimeter=Altimeter(noise_std=0.0))
    bed = Seabed.slope(10.0, depth=20.0, start=5.0)
    samp = follow(design, bed, Ts=0.1, **kw)
    cont = follow(design, bed, **kw)
    held = samp.u[:-1].reshape(-1, 10, 3)
    assert np.all(held == held[:, :1])
    assert not np.array_equal(samp.u, cont.u)
    assert not samp.metrics.diverged
    assert abs(samp.metrics.altitude_error_rms - cont.metrics.altitude_error_rms) < 0.1


def test_sampled_bottom_following_on_the_nonlinear_mares_holds_its_altitude(design):
    quiet = Altimeter(noise_std=0.0)
    r = follow(
        design,
        Seabed.flat(),
        altitude=2.0,
        duration=10.0,
        altimeter=quiet,
        truth=vehicles.mares(),
        Ts=0.1,
    )
    assert np.max(np.abs(r.altitude - 2.0)) < 1e-9


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"Ts": 0.0}, "Ts must be a positive finite number"),
        ({"Ts": -0.1}, "Ts must be a positive finite number"),
        ({"Ts": float("nan")}, "Ts must be a positive finite number"),
        ({"Ts": "0.1"}, "Ts must be a positive finite number"),
        ({"Ts": 0.105}, r"dt must divide Ts: dt = 0.01 s, Ts = 0.105 s"),
        ({"Ts": 0.005}, "dt must divide Ts"),
        ({"Ts": 0.1, "delay": -1}, "delay must be a whole number"),
        ({"Ts": 0.1, "delay": 1.5}, "delay must be a whole number"),
        ({"delay": 2}, "needs a control period"),
    ],
)
def test_bad_sampling_is_a_typed_error_everywhere(design, kw, match):
    with pytest.raises(ea.SimulationError, match=match):
        ea.simulate(design, None, DEPTH_STEP, 1.0, **kw)
    with pytest.raises(ea.SweepError, match=match):
        ea.monte_carlo(
            design, mares.uncertainty(0.2), scenario="depth_step", n_samples=2, seed=0, **kw
        )
    with pytest.raises(ea.BottomFollowingError, match=match):
        follow(design, Seabed.flat(), altitude=3.0, duration=1.0, **kw)


def test_a_control_period_needs_a_scenario_in_a_sweep(design):
    with pytest.raises(ea.SweepError, match="need a scenario"):
        ea.monte_carlo(design, mares.uncertainty(0.2), n_samples=2, seed=0, Ts=0.1)


@pytest.mark.parametrize("delay", [_core.MAX_DELAY + 1, 2**40, 2**62])
def test_an_overlong_delay_is_a_typed_error_everywhere(design, delay):
    sc = mares.scenario("depth_step")
    with pytest.raises(ea.SimulationError, match="delay"):
        ea.simulate(design, None, sc.reference, 1.0, Ts=0.1, delay=delay)
    with pytest.raises(ea.SimulationError, match="delay"):
        ea.sampled_poles(design, Ts=0.1, delay=delay)
    with pytest.raises(ea.SweepError, match="delay"):
        ea.monte_carlo(
            design,
            mares.uncertainty(0.2),
            scenario="slope",
            n_samples=2,
            seed=0,
            Ts=0.1,
            delay=delay,
        )
    with pytest.raises(ea.ExportError, match="delay"):
        design.export("unused.json", Ts=0.1, delay=delay)
    # The core checks too: a caller of _core cannot make it allocate without bound.
    P = design.plant
    with pytest.raises(ea.SimulationError, match="delay"):
        _core.sampled_transition(P.A, P.B, design.K, (0.1, delay, 5))


def test_the_core_rejects_bad_sampling_without_panicking(design):
    P = design.plant
    args = (P.A, P.B, P.G, P.E, design.K, [[], []], 0.01, 10, [0.0] * P.n_states)
    with pytest.raises(ea.SimulationError, match="dt must divide Ts"):
        _core.simulate(*args, sampling=(0.015, 0, 5))
    with pytest.raises(ea.SimulationError, match="measured states"):
        _core.simulate(*args, sampling=(0.1, 0, P.n_states + 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        truth = ea.vehicle.TruthMapping.of(P, vehicles.mares()).binding()
        with pytest.raises(ea.SimulationError, match="measures 4 states but 5 map"):
            _core.simulate(*args, truth=truth, sampling=(0.1, 0, 4))


def test_sampled_poles_do_not_depend_on_the_order_of_the_outputs(design):
    swapped = ea.augment_integrators(design.plant.base, ["z", "theta"])
    K = design.K[:, [0, 1, 2, 3, 4, 6, 5]]
    for delay in (0, 1):
        a = ea.sampled_poles(design, Ts=0.1, delay=delay).z
        b = ea.sampled_poles(swapped, K, Ts=0.1, delay=delay).z
        same_spectrum(a, b)
