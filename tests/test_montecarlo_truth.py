"""monte_carlo(..., truth=vehicle): sweeps over a nonlinear vehicle's coefficients, each
sample flown on its own nonlinear dynamics."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import mares_ea as ea
from mares_ea import SweepError, Uniform, mares, monte_carlo, vehicles
from mares_ea.bottom import Altimeter, FollowScenario, Seabed, follow
from mares_ea.scenario import paper_scenario


@pytest.fixture(scope="module")
def mares_vehicle() -> ea.vehicle.Vehicle:
    return vehicles.mares()


@pytest.fixture(scope="module")
def paper() -> ea.EigenstructureDesign:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mares.paper_design()


def _table(r: ea.SweepResult) -> np.ndarray:
    return np.hstack([r.parameters, *(v[:, None] for v in r.metrics.values())])


def test_truth_sweeps_are_bit_identical_across_workers_and_chunks(paper, mares_vehicle):
    unc = mares_vehicle.uncertainty(0.2)
    runs = [
        monte_carlo(paper, unc, scenario="slope", n_samples=60, seed=3, truth=mares_vehicle, **kw)
        for kw in ({"workers": 1}, {"workers": 2, "chunk_size": 7}, {"workers": 2})
    ]
    for r in runs[1:]:
        np.testing.assert_array_equal(_table(runs[0]), _table(r))
        np.testing.assert_array_equal(runs[0].eigenvalues, r.eigenvalues)


def test_a_sample_at_the_nominal_coefficients_is_the_single_truth_run(paper, mares_vehicle):
    """Two entry points, one answer: a sweep without spread is simulate(truth=...)."""
    r = monte_carlo(
        paper,
        mares_vehicle.uncertainty(0.0),
        scenario="depth_step",
        n_samples=2,
        seed=0,
        truth=mares_vehicle,
        saturation=mares.thruster_saturation(),
    )
    sc = mares.scenario("depth_step")
    tr = ea.simulate(
        paper,
        None,
        sc.reference,
        sc.t_final,
        truth=mares_vehicle,
        saturation=mares.thruster_saturation(),
    )
    for name, value in tr.metrics().flat().items():
        np.testing.assert_array_equal(r.metrics[name], value, err_msg=name)
    # The spectrum is that of the paper's gain on the vehicle's linearisation.
    plant = ea.augment_integrators(mares_vehicle.linearize(), ["theta", "z"])
    expected = np.linalg.eigvals(plant.A - plant.B @ paper.K)
    assert r.metrics["spectral_abscissa"][0] == pytest.approx(expected.real.max(), abs=1e-12)


@pytest.mark.filterwarnings("ignore::mares_ea.EigenstructureWarning")
def test_kept_trajectories_and_sample_vehicles_match_the_sweep(paper, mares_vehicle):
    unc = mares_vehicle.uncertainty(0.2)
    r = monte_carlo(
        paper,
        unc,
        scenario="depth_step",
        n_samples=8,
        seed=5,
        truth=mares_vehicle,
        mode="redesign",
        keep_trajectories=[3],
    )
    tr = r.trajectories[3]
    for name, value in tr.metrics().flat().items():
        np.testing.assert_array_equal(r.metrics[name][3], value, err_msg=name)
    v = r.vehicle(3)
    assert v.parameters.as_dict() == dict(zip(r.parameter_names, r.parameters[3], strict=True))
    np.testing.assert_array_equal(r.plant(3).A, v.linearize().A)


def test_a_vehicle_that_cannot_trim_counts_as_a_failure_not_as_left_out():
    remus = vehicles.remus100()
    design = ea.assign_eigenstructure(
        ea.augment_integrators(remus.linearize(), ["theta", "z"]),
        eigenvalues=mares.PAPER_EIGENVALUES,
    )
    # Stern planes of at most 1-3 degrees cannot hold REMUS level (it needs -8.7 degrees).
    unc = remus.uncertainty(0.0, ds_max=Uniform(np.deg2rad(1), np.deg2rad(3)))
    r = monte_carlo(design, unc, scenario="depth_step", n_samples=5, seed=0, truth=remus)
    assert np.all(r.metrics["valid"] == 1)
    assert np.all(r.metrics["design_ok"] == 0)
    s = r.summary()
    assert s.n_physical == 5 and s.n_failed == 5
    assert s.probability_stable == 0.0


def test_bottom_following_sweeps_fly_the_vehicle(paper, mares_vehicle):
    sc = FollowScenario(Seabed.slope(10.0), 2.0, 30.0, Altimeter(noise_std=0.0), vary_terrain=False)
    r = monte_carlo(
        paper, mares_vehicle.uncertainty(0.0), scenario=sc, n_samples=2, seed=0, truth=mares_vehicle
    )
    single = follow(
        paper,
        sc.seabed,
        altitude=2.0,
        duration=30.0,
        altimeter=sc.altimeter,
        truth=mares_vehicle,
        seed=0,
    )
    m = single.metrics
    for name in ("altitude_error_rms", "min_altitude", "pitch_error_max", "distance"):
        np.testing.assert_array_equal(r.metrics[name][0], getattr(m, name), err_msg=name)
    # The nonlinear run differs from the linear one: the sweep flew the vehicle.
    linear = follow(paper, sc.seabed, altitude=2.0, duration=30.0, altimeter=sc.altimeter)
    assert linear.metrics.distance != m.distance


def test_truth_sweeps_refuse_what_does_not_fit(paper, mares_vehicle):
    unc = mares_vehicle.uncertainty(0.1)
    with pytest.raises(SweepError, match="pass truth=vehicle"):
        monte_carlo(paper, unc, n_samples=2, seed=0)
    with pytest.raises(SweepError, match=r"truth\.uncertainty"):
        monte_carlo(paper, mares.uncertainty(0.1), n_samples=2, seed=0, truth=mares_vehicle)
    remus = vehicles.remus100()
    with pytest.raises(SweepError, match="coefficients of mares, but the truth model is remus"):
        monte_carlo(paper, unc, n_samples=2, seed=0, truth=remus)
    plant = ea.LinearPlant(-np.eye(2), np.eye(2)[:, :1], state_names=["a", "b"])
    other = ea.assign_eigenstructure(plant, eigenvalues=[-1.0, -2.0])
    with pytest.raises(SweepError, match="states"):
        monte_carlo(other, unc, n_samples=2, seed=0, truth=mares_vehicle)
    with pytest.raises(SweepError, match="in \\[0, 1\\]"):
        mares_vehicle.uncertainty(1.5)
    with pytest.raises(SweepError, match="unknown parameter"):
        mares_vehicle.uncertainty(0.1, Z_nonsense=0.1)


def test_readme_example_of_the_nonlinear_vehicle_runs(tmp_path, monkeypatch):
    import re
    from pathlib import Path

    readme = (Path(__file__).parents[1] / "README.md").read_text()
    (code,) = re.findall(r"## The nonlinear vehicle\n.*?```python\n(.*?)```", readme, re.DOTALL)
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the example is clean: no design or reference warning
        exec(compile(code, "README.md", "exec"), scope)
    dive, tr, linear, trim = scope["dive"], scope["tr"], scope["linear"], scope["trim"]
    result, remus = scope["result"], scope["remus"]
    # Both runs step at the scenario's dt, and the vehicle, not its linearisation, flew.
    assert len(tr.t) == len(linear.t) == dive.n_steps + 1 and tr.t[1] == dive.dt
    assert not tr.diverged and not np.array_equal(tr.y, linear.y)
    assert tr.state("z")[-1] - trim.state[4] == pytest.approx(2.0, abs=0.02 * 2.0)
    # The sweep is over REMUS's coefficients; its samples rebuild as vehicles.
    assert result.info["model"] == "vehicle" and result.info["vehicle"] == "remus100"
    assert result.parameter_names == remus.parameters.names
    v3 = result.vehicle(3)
    np.testing.assert_array_equal(v3.parameters.as_array(), result.parameters[3])
    np.testing.assert_array_equal(result.plant(3).A, v3.linearize(result.info["u0"]).A)
    loaded = ea.EigenstructureDesign.load(tmp_path / "remus-design.json")
    np.testing.assert_array_equal(loaded.K, scope["design"].K)


def test_a_run_that_never_reaches_its_reference_is_not_overshoot_free(paper, mares_vehicle):
    """With the 10 N thrusters the paper design loses the nonlinear vehicle: depth runs away
    the other way (zero overshoot, never settled). That is no overshoot-free response."""
    r = monte_carlo(
        paper,
        mares_vehicle.uncertainty(0.2),
        scenario="depth_step",
        n_samples=20,
        seed=0,
        truth=mares_vehicle,
        saturation=mares.thruster_saturation(),
    )
    assert np.all(r.metrics["overshoot_z"] < 0.1)
    assert not np.any(np.isfinite(r.metrics["settling_time_z"]))
    s = r.summary()
    assert s.probability_no_overshoot["overshoot_z"] == 0.0
    assert s.probability_settled["settling_time_z"] == 0.0
    assert "and settled" in str(s)


def test_the_nominal_controller_flies_every_vehicle_about_the_design_trim(mares_vehicle):
    """Fixed gain: one controller (its tau0 and x_trim the design's) on every vehicle;
    operating_point='sample' re-trims it per vehicle, which changes the answer."""
    plant = ea.augment_integrators(mares_vehicle.linearize(), ["theta", "z"])
    design = ea.assign_eigenstructure(plant, eigenvalues=mares.PAPER_EIGENVALUES)
    unc = mares_vehicle.uncertainty(0.2)
    kw = dict(scenario="depth_step", n_samples=6, seed=1, truth=mares_vehicle)
    nominal = monte_carlo(design, unc, keep_trajectories=[2], **kw)
    own = monte_carlo(design, unc, operating_point="sample", **kw)
    assert nominal.info["operating_point"] == "nominal"
    assert not np.array_equal(nominal.metrics["peak_X"], own.metrics["peak_X"])
    np.testing.assert_array_equal(nominal.operating_point(2).inputs, plant.base.trim.inputs)
    sc = mares.scenario("depth_step")
    for r in (nominal, own):
        tr = ea.simulate(
            design, None, sc.reference, sc.t_final, truth=r.vehicle(2), trim=r.operating_point(2)
        )
        for name, value in tr.metrics().flat().items():
            np.testing.assert_array_equal(r.metrics[name][2], value, err_msg=name)
        if r is nominal:
            np.testing.assert_array_equal(nominal.trajectories[2].x, tr.x)
    with pytest.raises(SweepError, match="operating_point"):
        monte_carlo(design, unc, operating_point="trimmed", **kw)


def test_a_named_slope_on_a_vehicle_descends_at_the_design_speed(mares_vehicle):
    """As the CLI does: the slope's depth ramp is the descent rate at the trimmed speed."""
    plant = ea.augment_integrators(mares_vehicle.linearize(1.5), ["theta", "z"])
    design = ea.assign_eigenstructure(plant, eigenvalues=mares.PAPER_EIGENVALUES)
    r = monte_carlo(
        design,
        mares_vehicle.uncertainty(0.0),
        scenario="slope",
        n_samples=1,
        seed=0,
        truth=mares_vehicle,
    )
    sc = paper_scenario("slope", 1.5)
    tr = ea.simulate(
        design, None, sc.reference, sc.t_final, truth=mares_vehicle, trim=r.operating_point(0)
    )
    for name, value in tr.metrics().flat().items():
        np.testing.assert_array_equal(r.metrics[name][0], value, err_msg=name)
