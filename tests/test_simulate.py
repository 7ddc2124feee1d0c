"""Tests of mares_ea.simulate: accuracy against the exact solution, metrics, saturation, errors."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
import scipy.linalg

import mares_ea as ea
from mares_ea import LinearPlant, Reference, Saturation, SimulationError, mares, simulate


def exact_solution(plant, K, reference, t_final, dt):
    """Exact solution for references linear inside each step (first-order-hold expm)."""
    n, p = plant.n_states, plant.n_outputs
    M = plant.A - plant.B @ K
    big = np.zeros((n + 2 * p, n + 2 * p))
    big[:n, :n] = M * dt
    big[:n, n : n + p] = plant.G * dt
    big[n : n + p, n + p :] = np.eye(p)
    F = scipy.linalg.expm(big)
    Phi, Ga, Gb = F[:n, :n], F[:n, n : n + p], F[:n, n + p :]
    steps = round(t_final / dt)
    t = np.arange(steps + 1) * dt
    refs = [reference[name] for name in plant.output_names]
    right = np.array([r(t, "right") for r in refs]).T
    left = np.array([r(t, "left") for r in refs]).T
    x = np.zeros((steps + 1, n))
    for k in range(steps):
        x[k + 1] = Phi @ x[k] + Ga @ right[k] + Gb @ (left[k + 1] - right[k])
    return x


@pytest.mark.parametrize("name", ["depth_step", "slope"])
def test_rk4_matches_exact_solution_to_1e_6(name):
    design = mares.paper_design()
    sc = mares.scenario(name)
    tr = simulate(design, None, sc.reference, sc.t_final, dt=0.01)
    exact = exact_solution(design.plant, design.K, sc.reference, sc.t_final, 0.01)
    assert np.max(np.abs(tr.x - exact)) < 1e-6


def test_rk4_is_fourth_order():
    design = mares.paper_design()
    sc = mares.scenario("slope")
    errors = []
    for dt in (0.04, 0.02):
        tr = simulate(design, None, sc.reference, sc.t_final, dt=dt)
        errors.append(
            np.max(
                np.abs(tr.x - exact_solution(design.plant, design.K, sc.reference, sc.t_final, dt))
            )
        )
    assert 12 < errors[0] / errors[1] < 20  # 2^4 = 16


def first_order(tau):
    # x' = (r - x) / tau, no feedback: the reference drives the state directly.
    return LinearPlant([[-1 / tau]], [[0.0]], ["x"], E=[[1.0]], G=[[1 / tau]])


def test_first_order_step_rise_and_settling_time():
    tau = 0.5
    tr = simulate(first_order(tau), [[0.0]], Reference.step(1.0, 1.0), 6.0, dt=0.001)
    m = tr.metrics().outputs["x"]
    assert m["rise_time"] == pytest.approx(tau * np.log(9), abs=1e-4)
    assert m["settling_time"] == pytest.approx(tau * np.log(50), abs=1e-4)
    assert m["overshoot"] == pytest.approx(0.0, abs=1e-9)
    assert m["steady_state_error"] == pytest.approx(np.exp(-5 / tau), rel=1e-3)
    assert m["max_error"] == pytest.approx(1.0)


def test_ramp_end_error_of_first_order_lag():
    tau = 0.5
    ref = Reference.ramp(1.0, 2.0, end=5.0)
    tr = simulate(first_order(tau), [[0.0]], ref, 10.0, dt=0.001)
    # A first-order lag trails a ramp of slope s by s * tau (minus a decaying transient).
    expected = 2.0 * tau * (1 - np.exp(-4.0 / tau))
    assert tr.metrics().outputs["x"]["ramp_end_error"] == pytest.approx(expected, rel=1e-6)


def test_paper_no_overshoot_claim_nominal():
    design = mares.paper_design()
    for name in mares.SCENARIOS:
        sc = mares.scenario(name)
        m = simulate(design, None, sc.reference, sc.t_final).metrics().outputs
        assert m["z"]["overshoot"] < 0.1
        if name == "slope":
            assert m["theta"]["overshoot"] < 0.1


def test_thruster_saturation_is_respected():
    design = mares.paper_design()
    sc = mares.scenario("depth_step")
    sat = mares.thruster_saturation(10.0)
    tr = simulate(design, None, sc.reference, sc.t_final, saturation=sat)
    thrust = tr.u @ np.linalg.pinv(mares.allocation_matrix()).T
    assert np.max(np.abs(thrust)) <= 10.0 + 1e-9
    assert np.max(np.abs(tr.u_commanded[:, 1])) > 20.0  # the command asked for more
    assert tr.metrics().inputs["Z"]["saturated_fraction"] > 0.5


def test_box_saturation_and_lag():
    design = mares.paper_design()
    sc = mares.scenario("depth_step")
    sat = Saturation.symmetric([20.0, 20.0, 5.0])
    tr = simulate(design, None, sc.reference, sc.t_final, saturation=sat, lag=0.1)
    assert np.all(np.abs(tr.u) <= np.array([20.0, 20.0, 5.0]) + 1e-12)
    # A lag smooths the applied input: it starts at the saturated command of x0 (zero).
    assert tr.u[0].tolist() == [0.0, 0.0, 0.0]


def test_lagged_linear_loop_matches_four_stage_path():
    design = mares.paper_design()
    sc = mares.scenario("slope")
    a = simulate(design, None, sc.reference, sc.t_final, lag=0.05)
    b = simulate(
        design, None, sc.reference, sc.t_final, lag=0.05, saturation=Saturation.symmetric(1e9)
    )
    assert np.max(np.abs(a.x - b.x)) < 1e-10


def test_divergence_is_flagged_and_arrays_are_finite():
    plant = mares.paper_plant()
    K = np.zeros((3, 7))
    K[2, 3] = -50.0  # positive pitch feedback
    with pytest.warns(RuntimeWarning, match="diverged"):
        tr = simulate(plant, K, [0.0, 1.0], 200.0, x0=[0, 0, 0, 0.1, 0, 0, 0], divergence_limit=1e6)
    assert tr.diverged and tr.metrics().diverged
    assert np.all(np.isfinite(tr.x)) and len(tr.t) == len(tr.x) < 20001


def test_off_grid_step_is_snapped_with_warning():
    with pytest.warns(RuntimeWarning, match="not on the time grid"):
        tr = simulate(first_order(1.0), [[0.0]], Reference.step(1.004, 1.0), 2.0, dt=0.01)
    assert tr.r[100, 0] == 1.0 and tr.r[99, 0] == 0.0


def test_references_by_name_and_trajectory_accessors():
    design = mares.paper_design()
    tr = simulate(design, None, {"z": Reference.step(1.0, 1.0)}, 5.0)
    assert tr.output_names == ("theta", "z")
    assert np.array_equal(tr.state("z"), tr.y[:, 1])
    assert tr.error.shape == (501, 2)
    assert set(tr.metrics().flat()) >= {"overshoot_z", "settling_time_theta", "peak_X"}


@pytest.mark.parametrize(
    ("kwargs", "match_"),
    [
        ({"dt": 0.0}, "dt must be a positive"),
        ({"dt": float("nan")}, "dt must be a positive"),
        ({"t_final": -1.0}, "t_final must be a positive"),
        ({"x0": [np.nan] * 7}, "x0 must be 7 finite"),
        ({"K": np.zeros((2, 7))}, r"K must be \(3, 7\)"),
        ({"K": np.full((3, 7), np.inf)}, "NaN or Inf"),
        ({"t_final": 1e8, "dt": 1e-3}, "GiB"),
        ({"reference": [0.0]}, "1 reference"),
        ({"reference": {"depth": 1.0}}, "tracked outputs are"),
        # The constructor bypasses box's check: simulate checks again.
        ({"saturation": Saturation((1.0, 1.0, 1.0), (2.0, 2.0, 2.0))}, "lower <= 0 <= upper"),
        ({"lag": -1.0}, "positive finite time constants"),
    ],
)
def test_bad_input(kwargs, match_):
    design = mares.paper_design()
    args = {"plant": design.plant, "K": design.K, "reference": [0.0, 1.0], "t_final": 1.0, **kwargs}
    with pytest.raises(SimulationError, match=match_):
        simulate(**args)


def test_simulation_error_is_value_error():
    assert issubclass(ea.SimulationError, ValueError)


def test_no_warnings_for_clean_run():
    design = mares.paper_design()
    sc = mares.scenario("slope")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        simulate(design, None, sc.reference, sc.t_final)


def test_step_at_time_zero_is_a_change():
    tr = simulate(first_order(0.5), [[0.0]], Reference.step(0.0, 1.0), 6.0, dt=0.001)
    m = tr.metrics().outputs["x"]
    assert m["rise_time"] == pytest.approx(0.5 * np.log(9), abs=1e-3)
    assert m["overshoot"] == pytest.approx(0.0, abs=1e-9)


# -- bad allocations and grids are typed errors (review defects 4-6) ------------------------

_NAN_ALLOCATION_RUN = """
import numpy as np, mares_ea as ea
from mares_ea import mares
P = np.array(mares.thruster_saturation().allocation)
P[0, 0] = np.nan
sat = ea.Saturation((-10.0,) * 4, (10.0,) * 4, P)  # past the constructor's own check
d = mares.paper_design()
sc = mares.scenario("slope")
for call in (
    lambda: ea.simulate(d, None, sc.reference, sc.t_final, saturation=sat),
    lambda: ea.monte_carlo(d, mares.uncertainty(0.1), scenario="slope", n_samples=2, seed=0,
                           saturation=sat),
):
    try:
        call()
    except ValueError as e:
        print(type(e).__name__, e)
"""


def test_nan_allocation_is_an_error_not_a_hang():
    # In a subprocess with a time limit: the old pseudo-inverse looped forever on NaN with the
    # GIL held, which no in-process timeout can interrupt.
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-c", _NAN_ALLOCATION_RUN],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout.splitlines()
    assert len(out) == 2 and all("NaN" in line for line in out), out


@pytest.mark.parametrize(
    ("allocation", "match_"),
    [
        (np.zeros((3, 0)), "non-empty|at least 3 actuators"),
        (np.array([[1.0, np.inf], [0.0, 1.0]]), "NaN or Inf"),
        (np.array([[1.0, 1.0], [1.0, 1.0]]), "full row rank"),
        (np.ones((3, 2)), "at least 3 actuators"),
    ],
)
@pytest.mark.parametrize("checked", [True, False], ids=["constructor", "core"])
def test_bad_allocation_is_a_simulation_error(allocation, match_, checked):
    # The constructor refuses what it can see; the core refuses the rest, and everything
    # when the Saturation is built by hand.
    m, q = allocation.shape
    plant = LinearPlant(-np.eye(m), np.eye(m))
    with pytest.raises(SimulationError, match=match_):
        if checked:
            sat = Saturation.actuators(allocation, 1.0)
        else:
            sat = Saturation((-1.0,) * q, (1.0,) * q, allocation)
        simulate(plant, np.zeros((m, m)), None, 1.0, saturation=sat)


def test_huge_grids_are_simulation_errors_from_every_entry_point():
    design = mares.paper_design()
    with pytest.raises(SimulationError, match="too many"):
        simulate(design, None, None, 1e300, dt=1e-10)
    p = design.plant
    args = (p.A, p.B, p.G, p.E, design.K, [[]] * p.n_outputs, 0.01)
    with pytest.raises(SimulationError, match="GiB"):
        ea._core.simulate(*args, 2**64 - 1, [0.0] * p.n_states)
    with pytest.raises(SimulationError, match="n_steps must be an integer"):
        ea._core.simulate(*args, 2**70, [0.0] * p.n_states)


def second_order(zeta, omega):
    # y'' + 2 zeta omega y' + omega^2 y = omega^2 r, driven by the reference alone.
    A = [[0.0, 1.0], [-(omega**2), -2 * zeta * omega]]
    return LinearPlant(A, [[0.0], [0.0]], ["y", "v"], E=[[1.0, 0.0]], G=[[0.0], [omega**2]])


def test_transient_metrics_are_those_of_the_final_transition():
    # 0 -> 2 at 1 s, then -> 1 at 10 s: the first response has died out by 10 s, so the
    # final transition is a unit step down from rest at 2, with the textbook overshoot.
    zeta, omega = 0.7, 3.0
    plant = second_order(zeta, omega)
    ref = Reference.step(1.0, 2.0) + Reference.step(10.0, -1.0)
    m = simulate(plant, [[0.0, 0.0]], ref, 25.0, dt=0.001).metrics().outputs["y"]
    single = simulate(plant, [[0.0, 0.0]], Reference.step(1.0, 1.0), 16.0, dt=0.001)
    s = single.metrics().outputs["y"]
    textbook = 100 * np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2))
    assert m["overshoot"] == pytest.approx(textbook, rel=1e-4)
    assert m["undershoot"] == pytest.approx(0.0, abs=1e-3)
    assert m["rise_time"] == pytest.approx(s["rise_time"], abs=1e-6)
    assert m["settling_time"] == pytest.approx(s["settling_time"], abs=1e-6)
    assert m["max_error"] == pytest.approx(2.0)  # whole run: the first step


@pytest.mark.parametrize(
    "ref",
    [
        Reference.step(-1.0, 1.0) + Reference.step(0.0, 1.0),
        Reference.piecewise_linear([-1, 0, 0, 10], [0, 0, 1, 1]),
    ],
)
def test_change_at_zero_after_earlier_breakpoints_counts(ref):
    # The initial value is the left limit at 0, whatever breakpoints lie before it.
    tau = 0.5
    tr = simulate(first_order(tau), [[0.0]], ref, 6.0, dt=0.001, x0=[ref(0.0, "left")])
    m = tr.metrics().outputs["x"]
    assert m["rise_time"] == pytest.approx(tau * np.log(9), abs=1e-3)
    assert m["settling_time"] == pytest.approx(tau * np.log(50), abs=1e-3)
    assert m["overshoot"] == pytest.approx(0.0, abs=1e-9)


def test_fine_sampled_reference_is_not_snapped():
    # A reference sampled at 1 kHz on a 10 ms grid: no jumps, so nothing moves and the
    # recorded reference is the signal at the grid points.
    t = np.arange(5001) * 1e-3
    ref = Reference.sampled(t, np.sin(2 * np.pi * 0.5 * t))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tr = simulate(first_order(0.5), [[0.0]], ref, 5.0, dt=0.01)
    assert np.max(np.abs(tr.r[:, 0] - ref(tr.t))) < 1e-12
    assert np.max(np.abs(tr.r[:, 0] - np.sin(2 * np.pi * 0.5 * tr.t))) < 1e-5


# -- pandas and plots -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def slope_run():
    design = mares.paper_design()
    sc = mares.scenario("slope")
    return simulate(design, None, sc.reference, sc.t_final, saturation=mares.thruster_saturation())


def test_to_pandas_has_one_column_per_signal_named_by_the_plant(slope_run):
    tr = slope_run
    df = tr.to_pandas()
    assert df.index.name == "t" and np.array_equal(df.index.to_numpy(), tr.t)
    for signal, names in (
        ("x", tr.state_names),
        ("u", tr.input_names),
        ("u_commanded", tr.input_names),
        ("r", tr.output_names),
        ("y", tr.output_names),
    ):
        assert tuple(df[signal].columns) == names
        assert np.array_equal(df[signal].to_numpy(), getattr(tr, signal))
    assert df.shape == (len(tr.t), len(tr.state_names) + 2 * len(tr.input_names) + 4)
    assert np.array_equal(df["y", "z"].to_numpy(), tr.state("z"))
    assert df.attrs["diverged"] is False


def test_to_pandas_without_pandas_says_how_to_install_it(slope_run, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "pandas", None)  # makes `import pandas` fail
    with pytest.raises(ImportError, match=r"Trajectory.to_pandas needs pandas: pip install"):
        slope_run.to_pandas()


def test_plot_draws_outputs_with_references_and_inputs(slope_run):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes = slope_run.plot()
    try:
        assert len(axes) == 3 and axes[0].figure is axes[-1].figure
        y_line, r_line = axes[1].get_lines()
        assert np.array_equal(y_line.get_ydata(), slope_run.state("z"))
        assert np.array_equal(r_line.get_ydata(), slope_run.r[:, 1])
        # Three applied inputs; commanded too where the 10 N limits cut them.
        saturated = sum(
            not np.array_equal(slope_run.u[:, k], slope_run.u_commanded[:, k]) for k in range(3)
        )
        assert saturated > 0 and len(axes[2].get_lines()) == 3 + saturated
        _fig, own = plt.subplots(3, 1)
        assert list(slope_run.plot(own)) == list(own)
        with pytest.raises(ValueError, match="plot needs 3 axes"):
            slope_run.plot(own[:2])
    finally:
        plt.close("all")


def test_plot_without_tracked_outputs_draws_the_states():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plant = LinearPlant([[-1.0, 0], [1, -2]], [[1.0], [0]])
    tr = simulate(plant, [[0.5, 0]], None, 2.0, x0=[1.0, 0.0])
    axes = tr.plot()
    try:
        assert len(axes) == 2 and len(axes[0].get_lines()) == 2
    finally:
        plt.close("all")


# -- references the run does not cover ------------------------------------------------------


def run_warnings(reference, t_final=10.0, dt=0.01):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        simulate(first_order(0.5), [[0.0]], reference, t_final, dt=dt)
    return [w for w in caught if issubclass(w.category, ea.ReferenceWarning)]


@pytest.mark.parametrize(
    ("reference", "match_"),
    [
        (Reference.step(12.0, 1.0), "changes at t = 12 s, after the run ends at t = 10 s"),
        (Reference.ramp(2.0, 0.1, end=15.0), "changes at t = 15 s"),
        (Reference.ramp(11.0, 0.1), "changes at t = 11 s"),
        (Reference.step(1.0, 1.0) + Reference.step(10.5, -1.0), "changes at t = 10.5 s"),
        (Reference.piecewise_linear([0, 20], [0, 1]), "changes at t = 20 s"),
        (Reference.sampled(np.arange(0, 5, 0.01), np.ones(500)), "ends at t = 4.99 s, before"),
        (2 * Reference.sampled([0, 8], [0, 1]) + 1.0, "ends at t = 8 s"),
    ],
)
def test_reference_beyond_the_run_or_sampled_short_warns(reference, match_):
    (w,) = run_warnings(reference)
    assert re.search(match_, str(w.message)), str(w.message)
    assert w.filename == __file__  # points at the caller's simulate line


@pytest.mark.parametrize(
    "reference",
    [
        Reference.step(10.0, 1.0),  # on the last grid point: it acts there
        Reference.ramp(2.0, 0.1),  # a ramp forever runs past the end as meant
        Reference.ramp(2.0, 0.1, end=8.0),
        Reference.piecewise_linear([0, 5, 30], [0, 1, 1]),  # held to 30 s: no change after 10
        Reference.sampled(np.arange(0, 10, 0.01), np.ones(1000)),  # ends one step short
        Reference.sampled(np.arange(0, 20, 0.5), np.ones(40)),  # longer than the run
    ],
)
def test_references_covering_the_run_do_not_warn(reference):
    assert run_warnings(reference) == []


def test_the_run_end_is_the_last_grid_point():
    # t_final = 9.995 with dt = 0.01 runs to the grid point 10.0, where this step acts.
    assert run_warnings(Reference.step(10.0, 1.0), t_final=9.995) == []
    assert len(run_warnings(Reference.step(10.0, 1.0), t_final=9.98)) == 1


def test_arguments_of_the_wrong_kind_are_simulation_errors():
    design = mares.paper_design()
    refs = mares.scenario("depth_step").reference
    with pytest.raises(SimulationError, match="one per input"):
        simulate(design, None, refs, 5, lag=[0.1, 0.2])
    with pytest.raises(SimulationError, match="truth must be a Vehicle"):
        simulate(design, None, refs, 5, truth=object())
    with pytest.raises(SimulationError, match="lower <= 0 <= upper"):
        Saturation.box([1, 1, 1], [2, 2, 2])
    with pytest.raises(SimulationError, match="lower <= 0 <= upper"):
        Saturation.symmetric([np.nan] * 3)
    with pytest.raises(SimulationError, match="takes a larger Ts"):
        simulate(design, None, refs, 5, Ts=0.1, delay=10**9)
    # The references' own errors are the package's too.
    with pytest.raises(ea.MaresEaError, match="finite"):
        Reference.step(np.nan, 1)
    with pytest.raises(ea.MaresEaError, match="after its start"):
        Reference.ramp(2, 1, end=1)


def test_rk4_grows_outside_its_stability_region_only():
    """RK4's region reaches about -2.785 on the real axis and 2.828 on the imaginary one."""
    from mares_ea.simulate import rk4_grows

    assert rk4_grows([-2.78, -2.79, 2.82j, 2.84j, -1 + 1j, 0.01], 1.0).tolist() == [
        False,
        True,
        False,
        True,
        False,
        True,
    ]


def test_rounding_noise_in_a_sampled_hold_is_no_movement():
    """A ramp from 0 to 1 then held, the hold carrying a few ulp of arithmetic noise: the
    same final transition and metrics as without it (noise read as a last change gave an
    overshoot of 1540 % and no settling)."""
    t = np.arange(0.0, 20.0001, 0.01)
    clean = np.clip((t - 1) / 4, 0, 1)
    noisy = clean.copy()
    noisy[-300:] += 2e-15 * np.sin(np.arange(300))
    design = mares.paper_design()
    got = [
        simulate(design, None, {"theta": 0.0, "z": Reference.sampled(t, v)}, 20.0)
        .metrics()
        .outputs["z"]
        for v in (clean, noisy)
    ]
    for name, value in got[0].items():
        assert got[1][name] == pytest.approx(value, rel=1e-9, abs=1e-9), name
    assert got[0]["overshoot"] < 1e-9 and np.isfinite(got[0]["settling_time"])


def test_a_run_shorter_than_a_step_takes_one_step():
    """The grid covers [0, t_final] with ceil(t_final / dt) steps, at least one: a t_final
    below 1e-9 dt used to give none."""
    design = mares.paper_design()
    for t_final in (1e-12, 0.004, 0.01):
        tr = simulate(design, None, {"theta": 0.0, "z": 1.0}, t_final, dt=0.01)
        assert tr.t.tolist() == [0.0, 0.01], t_final


def test_a_small_change_on_a_large_offset_is_a_change():
    """A ramp of 1e-4/s on an offset of 1000: the same metrics as without the offset
    (a tolerance of 1e-9 of the reference's size swallowed it)."""
    design = mares.paper_design()
    ramp = Reference.ramp(1.0, 1e-4, end=15.0)
    got = []
    plant = design.plant
    for offset in (0.0, 1000.0):
        # Start in the closed loop's equilibrium for the offset, so the runs differ by it.
        r0 = np.array([0.0 if name != "z" else offset for name in plant.output_names])
        x0 = -np.linalg.solve(plant.A - plant.B @ design.K, plant.G @ r0)
        tr = simulate(design, None, {"theta": 0.0, "z": ramp + offset}, 20.0, x0=x0)
        got.append(tr.metrics().outputs["z"])
    for name in ("rise_time", "ramp_end_error", "undershoot"):
        assert got[1][name] == pytest.approx(got[0][name], rel=1e-3, abs=1e-6), name


def test_a_lagged_or_saturated_divergence_is_not_blamed_on_the_time_step():
    """The eigenvalues of A - B K tell a linear loop's divergence apart from RK4's only
    without limits or lags: with them the loop can diverge at any dt."""
    double = LinearPlant([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]])
    unstable = LinearPlant([[1.0]], [[1.0]])
    runs = [
        lambda: simulate(double, [[1e4, 600.0]], None, 10.0, dt=0.01, lag=0.1, x0=[1.0, 0.0]),
        lambda: simulate(
            unstable, [[500.0]], None, 30.0, saturation=Saturation.symmetric(1.0), x0=[2.0]
        ),
    ]
    for run in runs:
        with pytest.warns(RuntimeWarning, match="diverged") as caught:
            run()
        assert not any("integrator diverged" in str(w.message) for w in caught)
