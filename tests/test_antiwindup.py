"""Anti-windup: while the saturation clips the command, back-calculation
(``anti_windup="back_calculation"``) drives the integrators back by
``-Kb pinv(K_xi) (u_sat - u_cmd)``; conditioning (``"conditioning"``) moves them at each
sample by ``-G_i pinv(K_xi G_i) (u_sat - u_cmd)``, or, continuous with a feedforward, has
them integrate the realisable reference ``r + pinv(F0) (u_sat - u_cmd)``."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import mares_ea as ea
from mares_ea import _core, mares, vehicles
from mares_ea.bottom import Altimeter, Seabed, follow
from mares_ea.report import consistent_design

AW = {"anti_windup": "back_calculation"}
COND = {"anti_windup": "conditioning", "Ts": 0.1}
TARGET_OVERSHOOT, TARGET_SETTLING = 5.0, 20.0  # %, s: the targets


@pytest.fixture(scope="module")
def design() -> ea.EigenstructureDesign:
    return mares.paper_design()


def depth(design, name, **kw):
    sc = mares.scenario(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = ea.simulate(
            design, None, sc.reference, sc.t_final, saturation=mares.thruster_saturation(), **kw
        )
    return tr, tr.metrics().outputs["z"]


def same(a: ea.Trajectory, b: ea.Trajectory) -> bool:
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("x", "u", "u_commanded"))


@pytest.mark.parametrize("Ts", [None, 0.1])
@pytest.mark.parametrize("name", ["depth_step", "slope"])
def test_the_10N_thrusters_meet_the_targets_on_the_linear_model(design, name, Ts):
    _, wound = depth(design, name, Ts=Ts)
    tr, z = depth(design, name, Ts=Ts, **AW)
    # Without anti-windup the same run misses the targets: the integrators wind up.
    assert wound["overshoot"] > TARGET_OVERSHOOT and not wound["settling_time"] < TARGET_SETTLING
    assert z["overshoot"] <= TARGET_OVERSHOOT
    assert z["settling_time"] <= TARGET_SETTLING
    assert abs(z["steady_state_error"]) < 1e-3
    assert np.any(tr.u != tr.u_commanded)  # the thrusters did saturate


@pytest.mark.parametrize("Ts", [None, 0.1])
def test_the_depth_step_meets_the_targets_on_the_nonlinear_mares(Ts):
    # The design on the vehicle's own linearisation: the paper's kinematic row has the
    # opposite sign of theta and is no controller for the vehicle once it saturates.
    d = consistent_design()
    _, wound = depth(d, "depth_step", truth=vehicles.mares(), Ts=Ts)
    _, z = depth(d, "depth_step", truth=vehicles.mares(), Ts=Ts, **AW)
    assert wound["overshoot"] > TARGET_OVERSHOOT
    assert z["overshoot"] <= TARGET_OVERSHOOT and z["settling_time"] <= TARGET_SETTLING


@pytest.mark.parametrize("truth", [None, "mares"])
@pytest.mark.parametrize("Ts", [None, 0.1])
def test_without_clipping_anti_windup_changes_nothing(design, truth, Ts):
    sc = mares.scenario("depth_step")
    kw = dict(truth=None if truth is None else vehicles.mares(), Ts=Ts)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = ea.simulate(design, None, sc.reference, sc.t_final, **kw)
        unlimited = ea.simulate(design, None, sc.reference, sc.t_final, **kw, **AW)
        wide = ea.Saturation.symmetric(1e9)
        loose = ea.simulate(design, None, sc.reference, sc.t_final, saturation=wide, **kw)
        loose_aw = ea.simulate(design, None, sc.reference, sc.t_final, saturation=wide, **kw, **AW)
    assert same(plain, unlimited)
    assert same(loose, loose_aw)
    if Ts is not None:
        cond = {"anti_windup": "conditioning"}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            unlimited = ea.simulate(design, None, sc.reference, sc.t_final, **kw, **cond)
            loose_c = ea.simulate(
                design, None, sc.reference, sc.t_final, saturation=wide, **kw, **cond
            )
        assert same(plain, unlimited)
        assert same(loose, loose_c)


def test_a_zero_gain_is_no_anti_windup(design):
    for Ts in (None, 0.1):
        a, _ = depth(design, "depth_step", Ts=Ts)
        b, _ = depth(design, "depth_step", Ts=Ts, anti_windup_gain=0.0, **AW)
        assert same(a, b)


def test_the_gain_sets_how_closely_the_command_tracks_the_limit(design):
    # Back-calculation pulls the clipped command towards what is applied with rate Kb: the
    # larger the gain, the smaller the excess of the command over the limit.
    excess = {}
    for kb in (0.5, 2.0, 20.0):
        tr, _ = depth(design, "depth_step", anti_windup_gain=kb, **AW)
        excess[kb] = float(np.max(np.abs(tr.u_commanded - tr.u)))
    tr, _ = depth(design, "depth_step")
    wound = float(np.max(np.abs(tr.u_commanded - tr.u)))
    assert wound > excess[0.5] > excess[2.0] > excess[20.0], (wound, excess)


def test_sampled_anti_windup_is_forward_euler_at_the_samples(design):
    # Between samples the integrators hold; at a sample they step by
    # Ts (r - y) - Ts Kb pinv(K_xi) (u_sat - u_cmd) of that sample.
    Ts, kb = 0.1, 2.0
    tr, _ = depth(design, "depth_step", Ts=Ts, anti_windup_gain=kb, **AW)
    nb = design.plant.base.n_states
    corr = -kb * np.linalg.pinv(design.K[:, nb:])
    k = np.arange(0, len(tr.t) - 10, 10)
    step = tr.x[k + 10, nb:] - tr.x[k, nb:]
    want = Ts * (tr.r[k] - tr.y[k]) + Ts * (tr.u[k] - tr.u_commanded[k]) @ corr.T
    np.testing.assert_allclose(step, want, rtol=0, atol=1e-12)
    assert np.any(tr.u[k] != tr.u_commanded[k])


def test_conditioning_moves_the_sample_command_onto_the_applied_one(design):
    # At a sample the integrators move by c_k, then by Ts (r - y); the recording holds
    # them before the move, so c_k = xi_{k+1} - xi_k - Ts (r_k - y_k). The paper design has
    # three inputs and two integrators, so c_k is the least-squares move: the command's
    # remaining excess, -K_xi c_k - (u_sat - u_cmd), is orthogonal to what the integrators
    # can reach (the exact case, K_xi G_i invertible, is a Rust unit test).
    Ts = COND["Ts"]
    tr, _ = depth(design, "depth_step", **COND)
    nb = design.plant.base.n_states
    k_xi = design.K[:, nb:]
    k = np.arange(0, len(tr.t) - 10, 10)
    c = tr.x[k + 10, nb:] - tr.x[k, nb:] - Ts * (tr.r[k] - tr.y[k])
    clipped = tr.u[k] - tr.u_commanded[k]
    hit = np.any(clipped != 0, axis=1)
    assert np.count_nonzero(hit) > 10
    residual = (-c @ k_xi.T - clipped) @ k_xi
    scale = np.abs(clipped).max() * np.abs(k_xi).max()
    np.testing.assert_allclose(residual / scale, 0.0, rtol=0, atol=1e-9)
    # The move is not nothing where something was clipped, and nothing elsewhere.
    assert np.all(np.linalg.norm(c[hit], axis=1) > 0)
    assert np.all(np.abs(c[~hit]) < 1e-12)


def test_conditioning_is_back_calculation_with_gain_one_over_ts_for_plain_integrators(design):
    # The paper design's integrators are xi' = r - y (G_i = I) with a square invertible
    # K_xi: -G_i pinv(K_xi G_i) = -pinv(K_xi) = -Ts (1/Ts) pinv(K_xi), the same law.
    nb = design.plant.base.n_states
    assert np.array_equal(design.plant.G[nb:], np.eye(design.plant.n_outputs))
    cond, _ = depth(design, "depth_step", **COND)
    back, _ = depth(design, "depth_step", Ts=0.1, anti_windup_gain=1 / 0.1, **AW)
    wound, _ = depth(design, "depth_step", Ts=0.1)
    np.testing.assert_allclose(cond.x, back.x, rtol=0, atol=1e-8)
    assert np.max(np.abs(cond.x - wound.x)) > 0.1


@pytest.mark.parametrize("name", ["depth_step", "slope"])
def test_conditioning_meets_the_targets_on_the_linear_model(design, name):
    _, wound = depth(design, name, Ts=COND["Ts"])
    tr, z = depth(design, name, **COND)
    assert wound["overshoot"] > TARGET_OVERSHOOT and not wound["settling_time"] < TARGET_SETTLING
    assert z["overshoot"] <= TARGET_OVERSHOOT and z["settling_time"] <= TARGET_SETTLING
    assert np.any(tr.u != tr.u_commanded)


def test_conditioning_meets_the_depth_step_targets_on_the_nonlinear_mares():
    d = consistent_design()
    _, wound = depth(d, "depth_step", truth=vehicles.mares(), Ts=COND["Ts"])
    _, z = depth(d, "depth_step", truth=vehicles.mares(), **COND)
    assert wound["overshoot"] > TARGET_OVERSHOOT
    assert z["overshoot"] <= TARGET_OVERSHOOT and z["settling_time"] <= TARGET_SETTLING


@pytest.mark.parametrize("law", [True, "ramp"])
def test_continuous_conditioning_integrates_the_realisable_reference(design, law):
    # Measured (the 5 % is met on the slope, not on the depth step): the
    # feedforward's F0 is a weak feedthrough for the paper design, so the correction acts
    # like back-calculation with a small gain.
    cond = {"anti_windup": "conditioning", "feedforward": law}
    _, wound = depth(design, "depth_step", feedforward=law)
    tr, z = depth(design, "depth_step", **cond)
    _, back = depth(design, "depth_step", **AW, feedforward=law)
    assert wound["overshoot"] > 50 and not wound["settling_time"] < TARGET_SETTLING
    assert back["overshoot"] < 1 < z["overshoot"] < 12 and z["settling_time"] < 9
    assert np.any(tr.u != tr.u_commanded)
    _, slope = depth(design, "slope", **cond)
    assert slope["overshoot"] <= 0.2 and slope["settling_time"] <= 5
    # Nothing clipped, nothing corrected: under bounds never reached (the four-stage step,
    # where the correction is evaluated) the run is the one without it.
    sc = mares.scenario("depth_step")
    wide = ea.Saturation.symmetric(1e9)
    free = [
        ea.simulate(
            design, None, sc.reference, sc.t_final, saturation=wide, feedforward=law, anti_windup=a
        )
        for a in (None, "conditioning")
    ]
    assert np.array_equal(free[0].x, free[1].x)


def test_sweep_with_anti_windup_is_deterministic_and_matches_its_kept_runs(design):
    unc = mares.uncertainty(0.2)
    kw = dict(scenario="depth_step", n_samples=40, seed=3, saturation=mares.thruster_saturation())
    a = ea.monte_carlo(design, unc, workers=1, keep_trajectories=[4], **kw, **AW)
    b = ea.monte_carlo(design, unc, workers=2, chunk_size=7, **kw, **AW)
    for k in a.metrics:
        assert np.array_equal(a.metrics[k], b.metrics[k], equal_nan=True), k
    flat = a.trajectories[4].metrics().flat()
    for name in ("overshoot_z", "settling_time_z", "peak_Z"):
        assert flat[name] == a.metrics[name][4], name
    wound = ea.monte_carlo(design, unc, workers=2, **kw)
    assert np.median(a.metrics["overshoot_z"]) < np.median(wound.metrics["overshoot_z"])


@pytest.mark.parametrize(
    "cond", [COND, {"anti_windup": "conditioning", "feedforward": "ramp"}], ids=["Ts", "F0"]
)
def test_sweep_with_conditioning_is_deterministic_and_matches_its_kept_runs(design, cond):
    unc = mares.uncertainty(0.2)
    kw = dict(scenario="depth_step", n_samples=24, seed=5, saturation=mares.thruster_saturation())
    a = ea.monte_carlo(design, unc, workers=1, keep_trajectories=[3], **kw, **cond)
    b = ea.monte_carlo(design, unc, workers=2, chunk_size=5, **kw, **cond)
    for k in a.metrics:
        assert np.array_equal(a.metrics[k], b.metrics[k], equal_nan=True), k
    flat = a.trajectories[3].metrics().flat()
    for name in ("overshoot_z", "settling_time_z", "peak_Z"):
        assert flat[name] == a.metrics[name][3], name
    wound = ea.monte_carlo(design, unc, workers=2, **kw, **{**cond, "anti_windup": None})
    assert np.median(a.metrics["overshoot_z"]) < np.median(wound.metrics["overshoot_z"])


# The paper's eigenvectors are not exactly assignable: the redesigns warn, as the nominal
# design does.
@pytest.mark.filterwarnings("ignore::UserWarning")
def test_a_redesigning_sweep_unwinds_each_sample_with_its_own_gain(design):
    # Each sample's correction is -Kb pinv(K_xi) of its redesigned K: the kept run, which
    # simulate flies with that K, reproduces the sweep's metrics.
    r = ea.monte_carlo(
        design,
        mares.uncertainty(0.2),
        mode="redesign",
        scenario="slope",
        n_samples=6,
        seed=4,
        saturation=mares.thruster_saturation(),
        keep_trajectories=[2, 5],
        **AW,
    )
    for i in (2, 5):
        flat = r.trajectories[i].metrics().flat()
        for name in ("overshoot_z", "settling_time_z", "peak_Z", "saturated_fraction_Z"):
            assert flat[name] == r.metrics[name][i], (i, name)


def test_bottom_following_with_anti_windup(design):
    kw = dict(
        altitude=3.0,
        duration=30.0,
        altimeter=Altimeter(noise_std=0.0),
        saturation=mares.thruster_saturation(),
    )
    bed = Seabed.slope(15.0, depth=20.0, start=5.0)
    wound = follow(design, bed, **kw)
    aw = follow(design, bed, **kw, **AW)
    assert not aw.metrics.diverged
    assert aw.metrics.altitude_error_rms < wound.metrics.altitude_error_rms
    # Without saturation it changes nothing.
    free = {k: v for k, v in kw.items() if k != "saturation"}
    a, b = follow(design, bed, **free), follow(design, bed, **free, **AW)
    assert np.array_equal(a.u, b.u) and np.array_equal(a.altitude, b.altitude)
    wound = follow(design, bed, **kw, Ts=0.1)
    cond = follow(design, bed, **kw, **COND)
    assert not cond.metrics.diverged
    assert cond.metrics.altitude_error_rms < wound.metrics.altitude_error_rms


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"anti_windup": "clamp"}, "anti_windup must be None, 'back_calculation'"),
        ({"anti_windup": True}, "anti_windup must be None, 'back_calculation'"),
        (
            {"anti_windup": "conditioning"},
            "'conditioning' needs a sampled controller or a feedforward: pass Ts= or",
        ),
        ({**COND, "anti_windup_gain": 2.0}, "'conditioning' has no gain"),
        ({**AW, "anti_windup_gain": -1.0}, "anti_windup_gain must be finite and >= 0"),
        ({**AW, "anti_windup_gain": float("nan")}, "anti_windup_gain must be finite"),
        ({**AW, "anti_windup_gain": float("inf")}, "anti_windup_gain must be finite"),
        ({**AW, "anti_windup_gain": "2"}, "anti_windup_gain must be a number"),
        ({**AW, "anti_windup_gain": True}, "anti_windup_gain must be a number"),
        ({"anti_windup_gain": 2.0}, "anti_windup_gain needs an anti-windup law"),
    ],
)
def test_bad_anti_windup_is_a_typed_error_everywhere(design, kw, match):
    sat = mares.thruster_saturation()
    with pytest.raises(ea.SimulationError, match=match):
        ea.simulate(design, None, {"theta": 0.0, "z": 1.0}, 1.0, saturation=sat, **kw)
    with pytest.raises(ea.SweepError, match=match):
        ea.monte_carlo(
            design, mares.uncertainty(0.2), scenario="depth_step", n_samples=2, seed=0, **kw
        )
    with pytest.raises(ea.BottomFollowingError, match=match):
        follow(design, Seabed.flat(), altitude=3.0, duration=1.0, **kw)


def test_anti_windup_without_integrators_is_a_typed_error_not_a_panic():
    # A plant without integrators: every controller state is the plant's (this panicked in
    # the core's pseudo-inverse of an empty matrix before it was checked).
    plant = ea.LinearPlant(A=[[-1.0]], B=[[1.0]], E=[[1.0]], G=[[1.0]])
    with pytest.raises(ea.SimulationError, match="augment the plant with integrators"):
        ea.simulate(
            plant,
            [[1.0]],
            ea.Reference.step(0.5, 1.0),
            2.0,
            saturation=ea.Saturation.box([-0.1], [0.1]),
            anti_windup="back_calculation",
        )


def test_anti_windup_needs_a_scenario_in_a_sweep(design):
    with pytest.raises(ea.SweepError, match="needs a scenario"):
        ea.monte_carlo(design, mares.uncertainty(0.2), n_samples=2, seed=0, **AW)


def test_the_core_rejects_bad_anti_windup_without_panicking(design):
    P = design.plant
    args = (P.A, P.B, P.G, P.E, design.K, [[], []], 0.01, 10, [0.0] * P.n_states)
    bc = "back_calculation"
    with pytest.raises(ea.SimulationError, match="anti-windup gain must be finite"):
        _core.simulate(*args, anti_windup=(bc, -1.0, 5))
    with pytest.raises(ea.SimulationError, match="plant states for a controller of 7 states"):
        _core.simulate(*args, anti_windup=(bc, 1.0, 6 + P.n_states))
    with pytest.raises(ea.SimulationError, match="this loop has none"):
        _core.simulate(*args, anti_windup=(bc, 1.0, P.n_states))
    with pytest.raises(ea.SimulationError, match="the sampled controller measures"):
        _core.simulate(*args, sampling=(0.1, 0, 5), anti_windup=(bc, 1.0, 4))
    with pytest.raises(ea.SimulationError, match="conditioning anti-windup needs a sampled"):
        _core.simulate(*args, anti_windup=("conditioning", 0.0, 5))
    with pytest.raises(ea.SimulationError, match="anti_windup must be 'back_calculation'"):
        _core.simulate(*args, anti_windup=("clamp", 1.0, 5))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        truth = ea.vehicle.TruthMapping.of(P, vehicles.mares()).binding()
    with pytest.raises(ea.SimulationError, match="splits 4 plant states but 5 map"):
        _core.simulate(*args, truth=truth, anti_windup=(bc, 1.0, 4))
