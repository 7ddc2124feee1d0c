"""Two-degree-of-freedom ramp feedforward (``feedforward=True``): ``u = -K x + F0 r + F1 r'``
with the plant's steady state ``x_ff = N_x0 r + N_x1 r'`` for a reference and its rate; its
ramp law (``feedforward="ramp"``), ``F0`` on the references' ramp part; and its model law
(``feedforward="model"``), the feedback around a reference model of the ramp part."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import mares_ea as ea
from mares_ea import mares, vehicles
from mares_ea.bottom import Altimeter, Seabed, follow
from mares_ea.report import consistent_design

FF = {"feedforward": True}
LAWS = [True, "ramp"]
# The model law's time constant: its ramp lag tau |v| (v = 0.259 m/s) meets the ramp-end
# target below tau = 0.0386 s.
TAU = 0.02
ALL_LAWS = [*LAWS, "model"]


# A depth step flown continuous, sampled, and with the 10 N thrusters and anti-windup.
STEP_FLIGHTS = pytest.mark.parametrize(
    "kw",
    [{}, {"Ts": 0.1}, {"saturation": "thrusters", "anti_windup": "back_calculation"}],
    ids=["continuous", "Ts=0.1", "saturated"],
)


def flight(kw: dict) -> dict:
    """``kw`` of ``STEP_FLIGHTS`` with the thrusters' saturation object."""
    if kw.get("saturation") == "thrusters":
        return {**kw, "saturation": mares.thruster_saturation()}
    return kw


def law_kw(law) -> dict:
    """The keywords that fly ``law`` (a value of ``ALL_LAWS``)."""
    return {"feedforward": law, **({"feedforward_tau": TAU} if law == "model" else {})}


# The targets on the slope scenario, unsaturated.
RAMP_END, RAMP_AFTER_3S, OVERSHOOT = 0.01, 0.05, 0.5  # m, m, %
RAMP = (5.0, 20.0)  # s, the slope scenario's depth ramp


@pytest.fixture(scope="module")
def design() -> ea.EigenstructureDesign:
    return mares.paper_design()


def slope(design, **kw) -> ea.Trajectory:
    sc = mares.scenario("slope")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ea.simulate(design, None, sc.reference, sc.t_final, **kw)


def depth_errors(tr: ea.Trajectory) -> tuple[float, float]:
    """The depth error at the ramp's end and its largest size on the ramp from 3 s in."""
    z = tr.output_names.index("z")
    end = int(np.argmin(abs(tr.t - RAMP[1])))
    on_ramp = (tr.t >= RAMP[0] + 3.0) & (tr.t <= RAMP[1])
    return abs(tr.error[end, z]), float(abs(tr.error[on_ramp, z]).max())


def test_the_steady_state_holds_a_ramp_of_the_plant(design):
    ff = ea.feedforward(design)
    base = design.plant.base
    A, B, C = base.A, base.B, design.plant.E[:, : base.n_states]
    # A_p x_ff + B_p u_ff = x_ff' and C_p x_ff = r, for r and r' independently.
    assert np.allclose(A @ ff.N_x0 + B @ ff.N_u0, 0.0, atol=1e-12)
    assert np.allclose(C @ ff.N_x0, np.eye(2), atol=1e-12)
    assert np.allclose(A @ ff.N_x1 + B @ ff.N_u1, ff.N_x0, atol=1e-12)
    assert np.allclose(C @ ff.N_x1, 0.0, atol=1e-12)
    Kx = design.K[:, : base.n_states]
    assert np.allclose(ff.F0, ff.N_u0 + Kx @ ff.N_x0)
    assert np.allclose(ff.F1, ff.N_u1 + Kx @ ff.N_x1)


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("lag", [None, 0.2])
def test_collapsed_and_four_stage_agree_with_feedforward(design, lag, law):
    # Bounds never reached take the four-stage path on the same linear loop.
    wide = ea.Saturation.symmetric(1e9)
    ff = {"feedforward": law}
    a, b = slope(design, lag=lag, **ff), slope(design, saturation=wide, lag=lag, **ff)
    assert np.max(abs(a.x - b.x)) < 1e-9
    assert np.max(abs(a.u_commanded - b.u_commanded)) < 1e-9
    # ... and the feedforward changed the run.
    assert np.max(abs(a.x - slope(design).x)) > 0.1


def test_no_reference_no_feedforward(design):
    # F0 r + F1 r' is zero without references: the run is the feedback's, bit for bit.
    x0 = np.linspace(0.1, 0.7, 7)
    runs = [
        ea.simulate(design, None, [0.0, 0.0], 10.0, x0=x0, feedforward=f) for f in (False, *LAWS)
    ]
    for run in runs[1:]:
        assert all(np.array_equal(getattr(runs[0], k), getattr(run, k)) for k in ("x", "u"))


def _closed_loop_flow(design, t):
    """``exp((A - B K) t)`` for each time, by the eigendecomposition (the paper's
    eigenvalues are real and distinct)."""
    lam, V = np.linalg.eig(design.plant.A - design.plant.B @ design.K)
    Vi = np.linalg.inv(V)
    return np.real(np.einsum("ij,tj,jk->tik", V, np.exp(np.outer(t, lam)), Vi))


@pytest.mark.parametrize("offset", [0.0, 1.0])
def test_the_error_from_the_ramp_steady_state_decays_with_the_closed_loop(design, offset):
    ff = ea.feedforward(design)
    v = np.array([0.0, 0.3])  # a 0.3 m/s depth ramp from t = 0, pitch 0
    ref = {"theta": 0.0, "z": ea.Reference.ramp(0.0, v[1])}
    e0 = offset * np.array([0.0, 0.2, -0.1, 0.05, 0.3, 0.1, -0.2])
    x0 = np.concatenate([ff.N_x1 @ v, np.zeros(2)]) + e0
    tr = ea.simulate(design, None, ref, 8.0, x0=x0, **FF)
    x_ff = np.hstack([(ff.N_x0 @ (np.outer(tr.t, v)).T).T + ff.N_x1 @ v, np.zeros((len(tr.t), 2))])
    err = tr.x - x_ff
    want = _closed_loop_flow(design, tr.t) @ e0
    # RK4's own error (h = 0.01 s) is below 1e-7 here; a wrong feedforward leaves O(0.1).
    assert np.max(abs(err - want)) < 1e-6
    if offset == 0.0:
        # On the steady state: no tracking error, and the integrators see none.
        assert np.max(abs(tr.error)) < 1e-9 and np.max(abs(tr.x[:, 5:])) < 1e-9


@pytest.mark.parametrize("law", ALL_LAWS)
@pytest.mark.parametrize("Ts", [None, 0.1])
def test_the_ramp_targets_are_met(design, Ts, law):
    assert min(depth_errors(slope(design, Ts=Ts))) > RAMP_AFTER_3S  # the paper's lag
    end, ramp = depth_errors(slope(design, Ts=Ts, **law_kw(law)))
    assert end <= RAMP_END and ramp <= RAMP_AFTER_3S


@STEP_FLIGHTS
def test_the_ramp_law_flies_a_step_as_the_feedback_alone(design, kw):
    # The depth step has no ramp part: F0 r_s + F1 r' is zero throughout.
    kw = flight(kw)
    sc = mares.scenario("depth_step")
    runs = [
        ea.simulate(design, None, sc.reference, sc.t_final, feedforward=f, **kw)
        for f in (False, "ramp", True)
    ]
    for k in ("x", "u", "u_commanded"):
        assert np.array_equal(getattr(runs[0], k), getattr(runs[1], k))
    # The full law passes the step through F0: another run, which overshoots when the
    # thrusters do not cap it.
    assert np.max(abs(runs[2].x - runs[0].x)) > 0.01
    overshoot = [r.metrics().outputs["z"]["overshoot"] for r in runs]
    assert "saturation" in kw or overshoot[2] > overshoot[1] + 10.0


@pytest.mark.parametrize("Ts", [None, 0.1])
def test_the_ramp_law_leaves_the_pitch_step_to_the_integrators(design, Ts):
    # The slope's 15-degree pitch step is no ramp: F0 never sees it, the full law does.
    full, ramp = (slope(design, Ts=Ts, feedforward=f).metrics().outputs for f in LAWS)
    assert ramp["theta"]["overshoot"] < 0.2 * full["theta"]["overshoot"]


ZERO_RAMP_ERROR_OVERSHOOTS = pytest.mark.xfail(
    strict=True,
    reason="measured: the full law's +F0 r on the 15-degree pitch step and both laws' "
    "F1 r' on the depth ramp's rate jumps overshoot (full: pitch 21.5 %, depth 0.72 %; "
    "ramp law, steps left to the integrators: pitch 2.1 %, depth 0.72 %); a loop with zero "
    "ramp error in a channel overshoots a step in it (integral of the step error is "
    "-T'(0) = 0); the model law trades the zero steady ramp error for the lag tau |v|",
)


@pytest.mark.parametrize(
    "law", [pytest.param(law, marks=ZERO_RAMP_ERROR_OVERSHOOTS) for law in LAWS] + ["model"]
)
def test_the_overshoot_target_is_met(design, law):
    tr = slope(design, **law_kw(law))
    m = tr.metrics().outputs
    assert m["z"]["overshoot"] <= OVERSHOOT and m["theta"]["overshoot"] <= OVERSHOOT
    end, ramp = depth_errors(tr)
    assert end <= RAMP_END and ramp <= RAMP_AFTER_3S


def test_the_model_law_follows_its_reference_model(design):
    # From rest, a 0.3 m/s depth ramp from t = 0: on the nominal plant the state is the
    # model's, x_m = N_x0 r_m + N_x1 v_f with v_f = v (1 - e^(-t/tau)) and
    # r_m = v (t - tau (1 - e^(-t/tau))), and the integrators see no error.
    tau, v = 0.2, np.array([0.0, 0.3])
    ff = ea.feedforward(design, kind="model", tau=tau)
    assert (ff.kind, ff.tau) == ("model", tau)
    base = design.plant.base
    np.testing.assert_allclose(base.B @ ff.N_u2, ff.N_x1, atol=1e-12)
    ref = {"theta": 0.0, "z": ea.Reference.ramp(0.0, v[1])}

    def off_the_model(**kw) -> tuple[ea.Trajectory, float, float]:
        tr = ea.simulate(design, None, ref, 6.0, **kw)
        decay = 1.0 - np.exp(-tr.t / tau)
        x_m = np.outer(tr.t - tau * decay, v) @ ff.N_x0.T + np.outer(decay, v) @ ff.N_x1.T
        nb = base.n_states
        return tr, np.max(abs(tr.x[:, :nb] - x_m)), np.max(abs(tr.x[:, nb:]))

    # What is left is RK4's own error: 2.4e-9 at h = 0.01 s, 16 times less at half the step
    # (fourth order; a law whose model is not a plant trajectory would not shrink). The
    # ramp law on the same run is 0.01 m off the model at the start.
    tr, dx, xi = off_the_model(feedforward=ff)
    _, dx_half, xi_half = off_the_model(feedforward=ff, dt=0.005)
    assert dx < 1e-8 and xi < 1e-9
    assert dx_half < dx / 10 and xi_half < xi / 10
    assert off_the_model(feedforward="ramp")[1] > 1e-2
    # The lag behind the ramp settles at tau v.
    assert tr.error[-1, tr.output_names.index("z")] == pytest.approx(tau * v[1], rel=1e-9)


def test_the_model_law_follows_its_model_through_rate_changes(design):
    # Rates that change mid-run in both channels: the model is the sum of one first-order
    # response per rate jump dv_j at t_j, v_f = sum dv_j (1 - e_j), r_m = sum dv_j
    # (t - t_j - tau (1 - e_j)), e_j = exp(-(t - t_j) / tau) after t_j.
    tau = 0.1
    jumps = {"theta": [(1.0, 0.05), (2.5, -0.05)], "z": [(0.5, 0.3), (2.0, -0.5), (3.0, 0.2)]}
    ref = {
        name: sum((ea.Reference.ramp(t_j, dv) for t_j, dv in js), ea.Reference.constant(0.0))
        for name, js in jumps.items()
    }
    ff = ea.feedforward(design, kind="model", tau=tau)
    tr = ea.simulate(design, None, ref, 5.0, feedforward=ff)
    r_m, v_f = np.zeros((len(tr.t), 2)), np.zeros((len(tr.t), 2))
    for c, name in enumerate(tr.output_names):
        for t_j, dv in jumps[name]:
            after = np.clip(tr.t - t_j, 0.0, None)
            decay = 1.0 - np.exp(-after / tau)
            r_m[:, c] += dv * (after - tau * decay)
            v_f[:, c] += dv * decay
    x_m = r_m @ ff.N_x0.T + v_f @ ff.N_x1.T
    nb = design.plant.base.n_states
    # RK4's error at h = 0.01 s (a wrong rate or lag at a jump leaves 1e-3 or more).
    assert np.max(abs(tr.x[:, :nb] - x_m)) < 1e-7
    assert np.max(abs(tr.x[:, nb:])) < 1e-8


def test_a_model_faster_than_the_step_warns(design):
    sc = mares.scenario("slope")
    with pytest.warns(ea.ReferenceWarning, match="below 2 dt"):
        ea.simulate(design, None, sc.reference, 25.0, feedforward="model", feedforward_tau=0.015)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ea.simulate(design, None, sc.reference, 25.0, feedforward="model", feedforward_tau=0.02)


@STEP_FLIGHTS
def test_the_model_law_flies_a_step_as_the_ramp_law(design, kw):
    # No ramp part, so the reference model rests: the same command as the ramp law's (wide
    # bounds: a continuous ramp law takes the four-stage step too, not its collapsed form).
    kw = flight(kw)
    kw.setdefault("saturation", ea.Saturation.symmetric(1e9))
    sc = mares.scenario("depth_step")
    ramp, model = (
        ea.simulate(design, None, sc.reference, sc.t_final, **law_kw(f), **kw)
        for f in ("ramp", "model")
    )
    for k in ("x", "u", "u_commanded"):
        assert np.array_equal(getattr(ramp, k), getattr(model, k))


def test_an_output_the_plant_cannot_hold_is_named():
    # x1' = 0 whatever the input: x1 can sit at a constant, never follow a ramp.
    plant = ea.LinearPlant([[-1.0, 0.0], [0.0, 0.0]], [[1.0], [0.0]], ["a", "b"], ["F"])
    aug = ea.augment_integrators(plant, ["b"])
    K = np.zeros((1, 3))
    with pytest.raises(
        ea.SimulationError, match=r"output 0 \(b\) cannot be held at a constant rate"
    ):
        ea.feedforward(aug, K)
    with pytest.raises(ea.SimulationError, match=r"\(b\) cannot be held"):
        ea.simulate(aug, K, [1.0], 1.0, feedforward=True)
    # One input for two outputs: no steady state holds the first alone.
    two = ea.augment_integrators(
        ea.LinearPlant(-np.eye(2), [[1.0], [1.0]], ["a", "b"], ["F"]), ["a", "b"]
    )
    with pytest.raises(
        ea.SimulationError, match=r"output 0 \(a\) cannot be held at a constant value"
    ):
        ea.feedforward(two, np.zeros((1, 4)))


def test_the_model_law_needs_the_rate_reachable_through_the_inputs():
    # A triple integrator tracking its position: the rate's steady state (velocity 1) is
    # not an input's direct effect, so the reference model would not be a plant trajectory.
    plant = ea.LinearPlant(np.eye(3, k=1), [[0.0], [0.0], [1.0]], ["p", "v", "a"], ["F"])
    aug = ea.augment_integrators(plant, ["p"])
    K = np.zeros((1, 4))
    assert ea.feedforward(aug, K).kind == "full"
    with pytest.raises(
        ea.SimulationError, match=r"steady state of tracked output 0 \(p\) for a unit rate"
    ):
        ea.feedforward(aug, K, kind="model", tau=0.1)
    with pytest.raises(ea.SimulationError, match="reachable through the inputs"):
        ea.simulate(aug, K, [1.0], 1.0, feedforward="model", feedforward_tau=0.1)


def test_bad_feedforward_arguments_are_typed_errors(design):
    with pytest.raises(ea.SimulationError, match="True, False, 'ramp', 'model' or a Feedforward"):
        ea.simulate(design, None, [0.0, 0.0], 1.0, feedforward="yes")
    with pytest.raises(ea.SimulationError, match="kind must be 'full', 'ramp' or 'model'"):
        ea.feedforward(design, kind="step")
    with pytest.raises(ea.SimulationError, match="'model' law needs tau"):
        ea.feedforward(design, kind="model")
    with pytest.raises(ea.SimulationError, match="the 'ramp' law has none"):
        ea.feedforward(design, kind="ramp", tau=0.1)
    for tau in (0.0, -1.0, float("nan"), float("inf"), "0.1"):
        with pytest.raises(ea.SimulationError, match="tau must be a positive finite number"):
            ea.feedforward(design, kind="model", tau=tau)
    with pytest.raises(ea.SimulationError, match="feedforward='model' needs feedforward_tau"):
        ea.simulate(design, None, [0.0, 0.0], 1.0, feedforward="model")
    with pytest.raises(ea.SimulationError, match="not of feedforward=True"):
        ea.simulate(design, None, [0.0, 0.0], 1.0, feedforward=True, feedforward_tau=0.1)
    with pytest.raises(ea.SimulationError, match="a Feedforward has its own"):
        ea.simulate(
            design, None, [0.0, 0.0], 1.0, feedforward=ea.feedforward(design), feedforward_tau=1
        )
    with pytest.raises(ea.SweepError, match="needs feedforward_tau"):
        ea.monte_carlo(
            design,
            mares.uncertainty(0.1),
            scenario="slope",
            n_samples=2,
            seed=1,
            feedforward="model",
        )
    with pytest.raises(ea.BottomFollowingError, match="tau must be a positive finite"):
        follow(
            design,
            Seabed.flat(),
            altitude=2.0,
            duration=1.0,
            feedforward="model",
            feedforward_tau=0.0,
        )
    other = ea.feedforward(mares.surge_hold_design())
    with pytest.raises(ea.SimulationError, match="this plant has 5 plant states"):
        ea.simulate(design, None, [0.0, 0.0], 1.0, feedforward=other)
    with pytest.raises(ea.SweepError, match="True, False, 'ramp' or 'model'"):
        ea.monte_carlo(
            design, mares.uncertainty(0.1), scenario="slope", n_samples=2, seed=1, feedforward=1
        )
    with pytest.raises(ea.BottomFollowingError, match="'ramp', 'model' or a Feedforward"):
        follow(design, Seabed.flat(), altitude=2.0, duration=1.0, feedforward=None)


@pytest.mark.parametrize("law", ALL_LAWS)
@pytest.mark.parametrize("Ts", [None, 0.1])
def test_the_nonlinear_mares_flies_the_feedforward(Ts, law):
    d = consistent_design()
    plain = slope(d, truth=vehicles.mares(), Ts=Ts)
    tr = slope(d, truth=vehicles.mares(), Ts=Ts, **law_kw(law))
    assert not tr.diverged and np.all(np.isfinite(tr.x))
    # The vehicle is not its linearisation, but the ramp lag is mostly gone.
    assert depth_errors(tr)[0] < 0.2 * depth_errors(plain)[0]


def test_a_given_feedforward_is_flown_as_given(design):
    # The nominal feedforward on a perturbed plant (what a fixed-gain sweep flies) differs
    # from the perturbed plant's own.
    params = mares.MaresParameters.from_array(mares.MaresParameters().as_array() * 1.1)
    plant = design.plant.with_matrices(mares.diving_model(params).A, mares.diving_model(params).B)
    nominal = ea.feedforward(design)
    sc = mares.scenario("slope")
    a = ea.simulate(plant, design.K, sc.reference, sc.t_final, feedforward=nominal)
    b = ea.simulate(plant, design.K, sc.reference, sc.t_final, feedforward=True)
    assert not np.array_equal(a.x, b.x)
    # Either way the integrators remove the ramp error at its end.
    assert depth_errors(a)[0] < 0.02 and depth_errors(b)[0] < 1e-3


@pytest.mark.parametrize("law", ALL_LAWS)
@pytest.mark.parametrize("mode", ["fixed", "redesign"])
def test_sweeps_with_feedforward_are_deterministic(design, mode, law):
    run = {"scenario": "slope", "n_samples": 24, "seed": 5, "mode": mode}
    kw = {**run, **law_kw(law)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = ea.monte_carlo(design, mares.uncertainty(0.2), workers=1, **kw).to_pandas()
        b = ea.monte_carlo(design, mares.uncertainty(0.2), workers=2, chunk_size=5, **kw)
        plain = ea.monte_carlo(design, mares.uncertainty(0.2), workers=2, **run, **law_kw(False))
    assert a.equals(b.to_pandas())
    ramp_end = "ramp_end_error_z"
    assert abs(a[ramp_end]).median() < 0.1 * abs(plain.to_pandas()[ramp_end]).median()
    # A kept trajectory is the sample's run, flown again with the same feedforward.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        k = ea.monte_carlo(design, mares.uncertainty(0.2), keep_trajectories=[3], **kw)
    tr = k.trajectories[3]
    assert tr.metrics().outputs["z"]["ramp_end_error"] == pytest.approx(a[ramp_end][3], abs=1e-12)
    # The laws fly different runs (the pitch step reaches F0 under the full law only, the
    # model law rounds the ramp's corners).
    other = ea.monte_carlo(
        design, mares.uncertainty(0.2), **run, **law_kw("ramp" if law is True else True)
    ).to_pandas()
    assert not a["overshoot_theta"].equals(other["overshoot_theta"])


@pytest.mark.parametrize("law", ALL_LAWS)
def test_bottom_following_flies_the_feedforward(design, law):
    quiet = Altimeter(noise_std=0.0)
    bed = Seabed.slope(10.0, depth=20.0, start=10.0)
    runs = [
        follow(design, bed, altitude=3.0, duration=60.0, altimeter=quiet, **law_kw(f))
        for f in (False, law)
    ]
    # On the slope the references ramp: the feedforward removes most of the depth lag (what
    # is left is mostly the staircase of the 10 Hz held references) and the pitch lag.
    lag = [np.mean(abs(r.depth - r.depth_reference)[r.t > 30]) for r in runs]
    pitch = [np.mean(abs(r.pitch - r.pitch_reference)[r.t > 30]) for r in runs]
    assert lag[1] < 0.1 * lag[0] and pitch[1] < 0.01 * pitch[0]


def test_a_sweep_on_the_nonlinear_mares_flies_the_feedforward():
    v = vehicles.mares()
    kw = {"truth": v, "scenario": "slope", "n_samples": 6, "seed": 1, "workers": 2}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        runs = [
            ea.monte_carlo(consistent_design(), v.uncertainty(relative=0.1), feedforward=f, **kw)
            for f in (False, True)
        ]
    plain, ff = (abs(r.metrics["ramp_end_error_z"][r.usable()]) for r in runs)
    assert len(ff) == 6 and np.all(ff < 0.05 * plain.min())


@pytest.mark.parametrize("law", ALL_LAWS)
def test_the_feedforward_does_not_depend_on_the_order_of_the_outputs(design, law):
    # The same loop with the tracked outputs (and so the integrators) listed the other way
    # round: the gains' columns swap and the run is the same up to rounding.
    swapped = ea.augment_integrators(design.plant.base, ["z", "theta"])
    perm = [0, 1, 2, 3, 4, 6, 5]
    K = design.K[:, perm]
    kind = {"kind": "full" if law is True else law, "tau": TAU if law == "model" else None}
    a, b = ea.feedforward(design, **kind), ea.feedforward(swapped, K, **kind)
    for name in ("N_x0", "N_x1", "N_u0", "N_u1", "N_u2", "F0", "F1"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name)[:, ::-1], atol=1e-12)
    sc = mares.scenario("slope")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ra = ea.simulate(design, None, sc.reference, sc.t_final, **law_kw(law), Ts=0.1)
        rb = ea.simulate(swapped, K, sc.reference, sc.t_final, **law_kw(law), Ts=0.1)
    np.testing.assert_allclose(rb.x[:, perm], ra.x, atol=1e-9)
    np.testing.assert_allclose(rb.u, ra.u, atol=1e-7)
