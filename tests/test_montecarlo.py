"""Tests of mares_ea.montecarlo: determinism, agreement with independent computations, errors."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

import mares_ea as ea
from mares_ea import (
    Fixed,
    Normal,
    SweepError,
    SweepResult,
    TruncatedNormal,
    Uncertainty,
    Uniform,
    mares,
    monte_carlo,
    vehicles,
)
from mares_ea.scenario import paper_scenario


@pytest.fixture(scope="module")
def design():
    return mares.paper_design()


def same(a: ea.SweepResult, b: ea.SweepResult) -> bool:
    return (
        np.array_equal(a.parameters, b.parameters)
        and np.array_equal(a.eigenvalues, b.eigenvalues, equal_nan=True)
        and a.metrics.keys() == b.metrics.keys()
        and all(np.array_equal(a.metrics[k], b.metrics[k], equal_nan=True) for k in a.metrics)
    )


def test_bit_identical_across_workers_and_chunks(design):
    unc = mares.uncertainty(0.2)
    kw = dict(scenario="slope", n_samples=300, seed=11)
    a = monte_carlo(design, unc, workers=1, **kw)
    b = monte_carlo(design, unc, workers=2, chunk_size=37, **kw)
    c = monte_carlo(design, unc, workers=2, chunk_size=1000, **kw)
    assert same(a, b) and same(a, c)
    d = monte_carlo(design, unc, workers=2, scenario="slope", n_samples=300, seed=12)
    assert not np.array_equal(a.parameters, d.parameters)


def test_dask_backend_is_identical(design):
    pytest.importorskip("dask.distributed")
    from dask.distributed import Client, LocalCluster

    vehicle = vehicles.mares()
    kw = dict(scenario="depth_step", n_samples=120, seed=3, chunk_size=50)
    cases = [
        (mares.uncertainty(0.2), {}),
        # A truth sweep ships the vehicle's family to the workers: the same engine there.
        (vehicle.uncertainty(0.2), {"truth": vehicle, "n_samples": 40, "chunk_size": 15}),
        # A feedforward ships a tuple of arrays, which must arrive aligned too.
        (mares.uncertainty(0.2), {"feedforward": True}),
        (mares.uncertainty(0.2), {"feedforward": "ramp", "n_samples": 30}),
    ]
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0") as cluster,
        Client(cluster) as client,
    ):
        for unc, extra in cases:
            local = monte_carlo(design, unc, **(kw | extra))
            dask = monte_carlo(design, unc, backend="dask", client=client, **(kw | extra))
            assert same(local, dask)
            assert dask.info["model"] == unc.model


def test_zero_uncertainty_reproduces_nominal_metrics(design):
    result = monte_carlo(design, Uncertainty({}), scenario="slope", n_samples=5, seed=0)
    sc = mares.scenario("slope")
    nominal = ea.simulate(design, None, sc.reference, sc.t_final).metrics().flat()
    for name, value in nominal.items():
        assert np.allclose(result.metrics[name], value, rtol=1e-12, atol=1e-15, equal_nan=True), (
            name
        )
    assert np.allclose(result.parameters, mares.MaresParameters().as_array())


def test_spectral_abscissa_matches_numpy_on_reported_plants(design):
    result = monte_carlo(design, mares.uncertainty(0.3), n_samples=300, seed=5)
    for i in range(result.n_samples):
        aug = ea.augment_integrators(result.plant(i), ["theta", "z"])
        eig = np.linalg.eigvals(aug.A - aug.B @ design.K)
        assert result.metrics["spectral_abscissa"][i] == pytest.approx(eig.real.max(), abs=1e-9)
    assert result.metrics["stable"].all()


def test_a_scenario_of_outputs_the_design_does_not_track_is_refused():
    # simulate refuses such references; the sweep used to fly them as zeros.
    plant = ea.LinearPlant([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]])
    design = ea.assign_eigenstructure(plant, eigenvalues=[-1.0, -2.0])
    unc = ea.Uncertainty.for_plant(design.plant, {"A[0,1]": 0.2})
    with pytest.raises(SweepError, match=r"references for \['theta', 'z'\].*tracked outputs"):
        monte_carlo(design, unc, scenario="depth_step", n_samples=10, seed=0)


def test_a_kept_diverged_sample_has_the_sweep_s_nan_metrics(design):
    """A diverged run has no transient to measure: its kept trajectory (and simulate) report
    NaN metrics as the sweep's row does, not those of the run cut short (overshoot 0 and an
    undershoot of 1.9e10 % before)."""
    A, B = design.plant.base.A[None], -design.plant.base.B[None]  # actuators reversed
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = monte_carlo(design, plants=(A, B), scenario="depth_step", keep_trajectories=[0])
    tr = r.trajectories[0]
    assert r.metrics["diverged"][0] == 1 and tr.diverged
    flat = tr.metrics().flat()
    assert flat and all(np.isnan(v) for v in flat.values())
    assert all(np.isnan(r.metrics[k][0]) for k in flat)


def test_stable_samples_that_rk4_cannot_follow_are_named_as_the_integrator_s():
    """At +/-100 % some samples' loops are stable with an eigenvalue near -7000: RK4 at
    dt = 0.01 s diverges on them. The sweep counts them as diverged and says why; simulate
    of such a sample says so too, and with a small enough dt it settles."""
    design = mares.paper_design()
    with pytest.warns(RuntimeWarning, match=r"integrator's, not the controller's") as caught:
        unc = mares.uncertainty(1.0)
        r = monte_carlo(design, unc, n_samples=300, seed=0, scenario="depth_step")
    assert len(caught) == 1
    m = r.metrics
    i = int(np.flatnonzero((m["stable"] == 1) & (m["diverged"] == 1))[0])
    plant = design.plant.with_matrices(r.plant(i).A, r.plant(i).B)
    sc = mares.scenario("depth_step")
    with pytest.warns(RuntimeWarning, match=r"the integrator diverged, not the loop"):
        ea.simulate(plant, design.K, sc.reference, sc.t_final)
    fast = np.abs(r.eigenvalues[i]).max()
    dt = 1.0 / 2.0 ** np.ceil(np.log2(fast))  # below 1 / |lambda|, and the step at 1 s on the grid
    fine = ea.simulate(plant, design.K, sc.reference, 2.0, dt=dt)
    assert not fine.diverged


def test_a_sweep_warns_about_its_references_as_simulate_does(design):
    """An off-grid jump (snapped to the grid) and a sampled reference that ends before the
    run: the same warnings from a sweep as from simulate of the same scenario."""
    t = np.arange(0.0, 10.0, 0.05)
    sc = ea.Scenario(
        "odd",
        {"theta": ea.Reference.sampled(t, 0.01 * np.sin(t)), "z": ea.Reference.step(1.004, 1.0)},
        t_final=12.0,
        dt=0.01,
    )

    def messages(run):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            run()
        return sorted(str(w.message) for w in caught)

    unc = mares.uncertainty(0.1)
    swept = messages(lambda: monte_carlo(design, unc, n_samples=4, seed=0, scenario=sc))
    # Kept trajectories are flown again without repeating them.
    kept = messages(
        lambda: monte_carlo(design, unc, n_samples=4, seed=0, scenario=sc, keep_trajectories=[1])
    )
    assert kept == swept
    alone = messages(lambda: ea.simulate(design, None, sc.reference, sc.t_final, dt=sc.dt))
    assert len(swept) == 2 and swept == alone, swept


def test_keep_trajectories_may_be_an_iterator(design):
    result = monte_carlo(
        design,
        mares.uncertainty(0.2),
        n_samples=5,
        seed=5,
        scenario="depth_step",
        keep_trajectories=(i for i in (0, 3)),
    )
    assert sorted(result.trajectories) == [0, 3]


@pytest.mark.parametrize("index", [True, 1.5, "3", np.float64(2.0)])
def test_a_sample_index_that_is_no_integer_is_refused(design, index):
    # parameters[True] would be a boolean index, a row of one sample's worth of columns.
    result = monte_carlo(design, mares.uncertainty(0.3), n_samples=5, seed=5)
    with pytest.raises(SweepError, match="a sample index is an integer"):
        result.plant(index)
    assert np.array_equal(result.plant(np.int64(3)).A, result.plant(3).A)


def test_redesign_mode_assigns_requested_eigenvalues(design):
    result = monte_carlo(design, mares.uncertainty(0.2), n_samples=50, seed=1, mode="redesign")
    assert (result.metrics["design_ok"] == 1).all()
    assert np.allclose(result.metrics["spectral_abscissa"], -1.5, atol=1e-8)
    assert np.all(result.metrics["condition_number"] > 1)
    # Table 3's tied entries miss by |lambda| / sqrt(1 + lambda^2) whatever the masses.
    assert np.allclose(result.metrics["max_residual"], 5 / np.sqrt(26), rtol=1e-9)


def test_saturated_sweep_flags_saturation(design):
    result = monte_carlo(
        design,
        mares.uncertainty(0.1),
        scenario="depth_step",
        n_samples=20,
        seed=0,
        saturation="thrusters",
    )
    assert np.all(result.metrics["saturated_fraction_Z"] > 0.5)
    assert np.all(result.metrics["peak_Z"] <= 20.0 + 1e-9)


def test_non_physical_samples_are_flagged_not_counted(design):
    unc = Uncertainty({"m33": Normal(62.25, 60.0)})
    result = monte_carlo(design, unc, n_samples=400, seed=2)
    invalid = result.metrics["valid"] == 0
    assert invalid.any() and (result.parameters[invalid, 1] <= 0).all()
    assert np.isnan(result.metrics["spectral_abscissa"][invalid]).all()
    s = result.summary()
    assert s.n_invalid == int(invalid.sum()) and s.n_usable == 400 - s.n_invalid


def test_distributions_are_sampled_as_specified(design):
    unc = Uncertainty(
        {
            "m11": Uniform(30.0, 36.0),
            "m33": TruncatedNormal(62.0, 5.0, 60.0, 64.0),
            "u0": Fixed(1.5),
            "l_v": Normal(0.45, 0.01),
        }
    )
    p = monte_carlo(design, unc, n_samples=4000, seed=9).parameters
    names = mares.PARAMETER_NAMES
    col = lambda n: p[:, names.index(n)]  # noqa: E731
    assert 30 <= col("m11").min() and col("m11").max() <= 36
    assert abs(col("m11").mean() - 33) < 0.1
    assert 60 <= col("m33").min() and col("m33").max() <= 64
    assert (col("u0") == 1.5).all()
    assert abs(col("l_v").std() - 0.01) < 0.001


def test_generic_plant_entries():
    A = np.array([[0.0, 1.0], [0.0, -0.5]])
    B = np.array([[0.0], [1.0]])
    d = ea.assign_eigenstructure(A, B, eigenvalues=[-1, -2])
    unc = Uncertainty.for_plant(d.plant, {"A[1,1]": 0.5, ("B", 1, 0): Uniform(0.5, 1.5)})
    r = monte_carlo(d, unc, n_samples=100, seed=0)
    assert r.parameter_names == ("A[1,1]", "B[1,0]")
    for i in (0, 50, 99):
        pl = r.plant(i)
        eig = np.linalg.eigvals(pl.A - pl.B @ d.K)
        assert r.metrics["spectral_abscissa"][i] == pytest.approx(eig.real.max(), abs=1e-12)


def test_save_load_roundtrip_pandas_summary_and_plots(design, tmp_path):
    r = monte_carlo(design, mares.uncertainty(0.2), scenario="slope", n_samples=64, seed=4)
    path = tmp_path / "sweep.npz"
    r.save(path)
    back = SweepResult.load(path)
    assert same(r, back) and back.info["seed"] == 4
    df = r.to_pandas()
    assert len(df) == 64 and {"m11", "overshoot_z", "stable"} <= set(df.columns)
    text = str(r.summary())
    assert "P(stable) = 1.0000" in text and "overshoot_z" in text
    import matplotlib

    matplotlib.use("Agg")
    r.plot_eigenvalues()
    r.plot_histogram("max_error_z")
    r.plot_scatter("peak_Z", "m33")
    with pytest.raises(KeyError):
        r.plot_histogram("nope")


@pytest.mark.filterwarnings("ignore::mares_ea.EigenstructureWarning")
def test_a_truth_sweep_round_trips_and_rebuilds_its_samples_after_loading(design, tmp_path):
    vehicle = vehicles.mares()
    r = monte_carlo(
        design,
        vehicle.uncertainty(0.2),
        scenario="depth_step",
        n_samples=6,
        seed=2,
        truth=vehicle,
    )
    path = tmp_path / "truth.npz"
    r.save(path)
    back = SweepResult.load(path)
    assert same(r, back)
    assert back.info["model"] == "vehicle"
    assert (back.info["vehicle"], back.info["u0"]) == ("mares", vehicle.nominal_speed)
    for i in (0, 5):
        assert back.vehicle(i).parameters == r.vehicle(i).parameters
        np.testing.assert_array_equal(back.plant(i).A, r.plant(i).A)
        np.testing.assert_array_equal(back.plant(i).B, r.plant(i).B)
    # The sample's vehicle is the one the sweep varied: not the nominal one.
    assert back.vehicle(0).parameters != vehicle.parameters


@pytest.mark.parametrize(
    ("change", "match_"),
    [
        ({"vehicle": "nautilus"}, "vehicle 'nautilus', which mares-ea lacks"),
        ({"vehicle": "remus100"}, "not the coefficients of remus100"),
        ({"u0": -1.0}, "trim speed"),
        ({"u0": None}, "trim speed"),
    ],
)
def test_load_refuses_a_truth_sweep_it_could_not_rebuild(design, tmp_path, change, match_):
    vehicle = vehicles.mares()
    r = monte_carlo(design, vehicle.uncertainty(0.2), n_samples=2, seed=0, truth=vehicle)
    info = r.info | change
    tampered = SweepResult(r.parameters, r.parameter_names, r.metrics, r.eigenvalues, info)
    tampered.save(tmp_path / "t.npz")
    with pytest.raises(SweepError, match=match_):
        SweepResult.load(tmp_path / "t.npz")


def test_load_rejects_other_files(tmp_path):
    path = tmp_path / "x.npz"
    np.savez(path, info=np.array('{"format": "other"}'))
    with pytest.raises(SweepError, match="not a mares-ea sweep"):
        SweepResult.load(path)
    np.save(tmp_path / "x.npy", np.zeros(3))
    with pytest.raises(SweepError, match=r"is a single \.npy array, not a mares-ea sweep file"):
        SweepResult.load(tmp_path / "x.npy")


@pytest.mark.parametrize(
    ("kwargs", "match_"),
    [
        ({"n_samples": 0}, "n_samples must be a positive"),
        ({"seed": -1}, "seed must be"),
        ({"mode": "both"}, "mode must be"),
        ({"scenario": "cliff"}, "unknown scenario 'cliff'.*or pass a Scenario"),
        ({"backend": "mpi"}, "backend must be"),
        ({"saturation": "thrusters"}, "only matters with a scenario"),
        ({"workers": -2}, "workers must be positive"),
        ({"n_samples": 10**9}, "GiB of results"),
        ({"n_samples": True}, "n_samples must be a positive integer"),
        ({"workers": True}, "workers must be positive, an integer"),
        ({"chunk_size": 1.5}, "chunk_size must be a positive integer"),
        ({"chunk_size": True}, "chunk_size must be a positive integer"),
        ({"chunk_size": "10"}, "chunk_size must be a positive integer"),
        ({"chunk_size": 0}, "chunk_size must be a positive integer"),
        ({"n_samples": 2_000_000, "chunk_size": 1}, "more than 1000000"),
        ({"keep_trajectories": "12", "scenario": "slope"}, "keep_trajectories must be"),
        ({"keep_trajectories": [1.5], "scenario": "slope"}, "keep_trajectories must be"),
        ({"client": object()}, "backend='dask' only"),
        ({"operating_point": "nominal"}, "operating_point is for a sweep on a nonlinear"),
        ({"operating_point": "trim"}, "operating_point must be 'nominal' or 'sample', got"),
    ],
)
def test_bad_sweep_arguments(design, kwargs, match_):
    args = {"n_samples": 10, "seed": 0, **kwargs}
    with pytest.raises(SweepError, match=match_):
        monte_carlo(design, mares.uncertainty(0.2), **args)


@pytest.mark.parametrize(
    ("spec", "match_"),
    [
        ({"m11": Normal(33.0, -1.0)}, "sigma must be >= 0"),
        ({"m11": Uniform(40.0, 30.0)}, "bounds inverted"),
        ({"m11": TruncatedNormal(33.0, 1.0, 34.0, 34.0)}, "low < high"),
        ({"mass": 0.2}, "unknown parameter"),
        ({"m11": Uniform(0.0, np.inf)}, "finite"),
        ({"m11": Uniform(-1.7e308, 1.7e308)}, "overflows"),
    ],
)
def test_bad_distributions(spec, match_):
    with pytest.raises(SweepError, match=match_):
        Uncertainty(spec)


def test_a_relative_spread_is_a_number_of_any_real_type_but_not_a_bool_or_a_string():
    numbers = Uncertainty({"m33": np.float32(0.1), "m11": np.int64(0), "m55": 0.2})
    nominal = dict(zip(numbers.parameter_names, numbers.nominal, strict=True))["m33"]
    assert numbers.distributions["m33"] == Uniform.relative(nominal, np.float32(0.1))
    for wrong in (True, "0.2"):
        with pytest.raises(SweepError):
            Uncertainty({"m33": wrong})
    with pytest.raises(SweepError, match="must be a number in"):
        mares.uncertainty("0.2")


def test_uncertainty_must_match_design():
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    d = ea.assign_eigenstructure(A, [[0.0], [1.0]], eigenvalues=[-1, -2])
    with pytest.raises(SweepError, match="MARES diving model"):
        monte_carlo(d, mares.uncertainty(0.2), n_samples=10, seed=0)


def test_cli_sweep(tmp_path, capsys):
    from mares_ea.cli import main

    out = tmp_path / "s.npz"
    assert (
        main(["sweep", "--samples", "200", "--scenario", "slope", "--out", str(out), "--quiet"])
        == 0
    )
    assert "P(stable)" in capsys.readouterr().out
    assert SweepResult.load(out).n_samples == 200


# Re-simulating a redesigned sample redoes the paper's design, whose known unmet entries
# would warn: as the sweep's own redesigns, silently (every warning is an error here).
@pytest.mark.filterwarnings("error")
def test_kept_trajectories_match_sweep_metrics(design):
    for mode in ("fixed", "redesign"):
        r = monte_carlo(
            design,
            mares.uncertainty(0.2),
            scenario="slope",
            n_samples=30,
            seed=8,
            mode=mode,
            saturation="thrusters",
            keep_trajectories=[3, 17],
        )
        assert set(r.trajectories) == {3, 17}
        for i, tr in r.trajectories.items():
            for name, value in tr.metrics().flat().items():
                assert np.allclose(
                    r.metrics[name][i], value, rtol=1e-12, atol=1e-14, equal_nan=True
                ), (mode, name)


def test_redesign_records_every_residual(design):
    r = monte_carlo(design, mares.uncertainty(0.2), n_samples=5, seed=0, mode="redesign")
    assert np.allclose(r.metrics["residual_v1"], 2 / np.sqrt(5), rtol=1e-9)
    assert np.allclose(r.metrics["residual_v3"], 0, atol=1e-9)


def test_ctrl_c_stops_a_long_sweep_promptly():
    import signal
    import subprocess
    import sys
    import time

    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mares_ea",
            "sweep",
            "--samples",
            "2000000",
            "--scenario",
            "slope",
            "--quiet",
            "--workers",
            "2",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(3.0)
    assert proc.poll() is None, proc.communicate()
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "interrupted" in err
    assert time.monotonic() - sent < 10.0


def test_ctrl_c_at_a_terminal_stops_a_dask_sweep_without_worker_tracebacks():
    """A terminal's Ctrl-C reaches the whole process group, the sweep's own Dask workers too:
    they used to print a traceback each, then their logs of being closed under a running chunk;
    now the sweep alone answers, as a local one does."""
    pytest.importorskip("dask.distributed")
    import os
    import signal
    import subprocess
    import sys
    import time

    args = ["sweep", "--samples", "2000000", "--scenario", "slope", "--quiet"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "mares_ea", *args, "--backend", "dask", "--workers", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    time.sleep(8.0)  # the cluster up and chunks running
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and err.endswith("interrupted\n"), err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    # Nor the workers' logs of their shutdown under running chunks (cancelled tasks, a
    # heartbeat to a scheduler already gone).
    assert "distributed.worker" not in err, err


def test_scalar_box_saturation_applies_to_every_input(design):
    sat = ea.Saturation.symmetric(100.0)
    r = monte_carlo(
        design, mares.uncertainty(0.1), scenario="slope", n_samples=5, seed=0, saturation=sat
    )
    assert np.isfinite(r.metrics["overshoot_z"]).all()


def test_summary_skips_undefined_overshoot(design):
    r = monte_carlo(design, mares.uncertainty(0.1), scenario="depth_step", n_samples=20, seed=0)
    s = r.summary()
    assert set(s.probability_no_overshoot) == {"overshoot_z"}  # theta's reference is constant
    assert s.probability_settled["settling_time_z"] == 1.0
    assert "P(z settled within 2 % by the end) = 1.0000" in str(s)


@pytest.mark.parametrize(
    ("kwargs", "match_"),
    [
        ({"workers": 0}, "workers must be positive"),
        ({"divergence_limit": float("nan")}, "divergence_limit"),
        ({"keep_trajectories": [3]}, "needs a scenario"),
        ({"scenario": "slope", "keep_trajectories": [10]}, r"in \[0, 10\)"),
    ],
)
def test_more_bad_sweep_arguments(design, kwargs, match_):
    with pytest.raises(SweepError, match=match_):
        monte_carlo(design, mares.uncertainty(0.2), n_samples=10, seed=0, **kwargs)


def test_huge_scenario_grid_is_refused(design):
    sc = mares.scenario("slope")
    # 10^10 steps: a grid a Scenario allows, but whose references no sweep could hold.
    big = mares.Scenario("big", sc.reference, 1e8, "too long")
    with pytest.raises(SweepError, match="too large"):
        monte_carlo(design, mares.uncertainty(0.2), scenario=big, n_samples=1, seed=0)


@pytest.mark.parametrize(
    ("t_final", "dt", "match_"),
    [
        (20.0, 0.0, "dt must be a positive finite number"),
        (20.0, -0.01, "dt must be a positive finite number"),
        (20.0, float("nan"), "dt must be a positive finite number"),
        (20.0, "0.01", "dt must be a positive finite number"),
        (float("inf"), 0.01, "t_final must be a positive finite number"),
        (0.0, 0.01, "t_final must be a positive finite number"),
        (1e17, 0.01, "steps is too many"),
        (20.0, 1e-300, "steps is too many"),
    ],
)
def test_a_scenario_refuses_a_bad_grid_when_it_is_made(t_final, dt, match_):
    refs = mares.scenario("depth_step").reference
    with pytest.raises(ea.SimulationError, match=match_):
        ea.Scenario("bad", refs, t_final, dt=dt)


@pytest.mark.parametrize("mode", ["fixed", "redesign"])
@pytest.mark.filterwarnings("ignore::mares_ea.EigenstructureWarning")
def test_a_sweep_steps_at_its_scenarios_dt_as_single_runs_do(design, mode):
    sc = mares.scenario("slope")
    coarse = ea.Scenario("slope, dt 0.02", sc.reference, sc.t_final, dt=0.02)
    r = monte_carlo(design, mares.uncertainty(0.2), scenario=coarse, n_samples=4, seed=7, mode=mode)
    for i in range(r.n_samples):
        sample = r.plant(i)
        plant = design.plant.with_matrices(sample.A, sample.B)
        K = design.K if mode == "fixed" else design.redesign(plant).K
        run = ea.simulate(plant, K, sc.reference, sc.t_final, dt=0.02).metrics().flat()
        for name, value in run.items():
            np.testing.assert_array_equal(r.metrics[name][i], value, err_msg=f"{i} {name}")
    # The step is the scenario's: at the default 0.01 s the same samples differ.
    fine = monte_carlo(design, mares.uncertainty(0.2), scenario=sc, n_samples=4, seed=7, mode=mode)
    assert not np.array_equal(fine.metrics["max_error_z"], r.metrics["max_error_z"])


def test_half_open_truncated_normal(design):
    unc = Uncertainty({"m33": TruncatedNormal(62.25, 30.0, 40.0, np.inf)})
    p = monte_carlo(design, unc, n_samples=500, seed=0).parameters[:, 1]
    assert p.min() >= 40.0 and p.max() > 62.25


# -- the summary tells the truth (review defects 1-3) ---------------------------------------


def _result(metrics: dict[str, list[float]], **flags: list[float]) -> SweepResult:
    """A hand-made SweepResult: every sample physical, designed, stable unless flagged."""
    n = len(next(iter(metrics.values())))
    base = {"valid": [1.0] * n, "design_ok": [1.0] * n, "stable": [1.0] * n, "diverged": [0.0] * n}
    base.update(flags)
    m = {k: np.asarray(v, dtype=float) for k, v in {**base, **metrics}.items()}
    m.setdefault("spectral_abscissa", np.full(n, -1.0))
    m.setdefault("min_damping", np.full(n, 1.0))
    return SweepResult(np.zeros((n, 0)), (), m, np.zeros((n, 0), complex), {})


def test_summary_quantiles_count_never_as_a_value():
    inf = np.inf
    r = _result({"settling_time_z": [3.0, inf, inf, 5.0, inf]})
    st = r.summary().statistics["settling_time_z"]
    assert st["median"] == inf and st["max"] == inf and st["worst"] == inf
    assert st["min"] == 3.0 and st["q05"] == pytest.approx(3.4)
    assert st["n_inf"] == 3 and st["fraction_inf"] == pytest.approx(0.6)
    assert int(st["worst_index"]) in (1, 2, 4)
    # A metric that never has a finite value is still reported, not dropped.
    never = _result({"settling_time_z": [inf, inf]}).summary()
    assert never.statistics["settling_time_z"]["median"] == inf
    assert never.probability_settled["settling_time_z"] == 0.0


def test_summary_probabilities_count_failed_runs_as_failures():
    # 2 usable (one settled, one not), 2 diverged, 1 unstable, 1 non-physical.
    nan = np.nan
    r = _result(
        {
            "settling_time_z": [2.0, np.inf, nan, nan, 4.0, nan],
            "overshoot_z": [0.0, 5.0, nan, nan, 0.0, nan],
        },
        diverged=[0, 0, 1, 1, 0, 0],
        stable=[1, 1, 1, 1, 0, 1],
        valid=[1, 1, 1, 1, 1, 0],
    )
    s = r.summary()
    assert (s.n_physical, s.n_usable, s.n_diverged, s.n_unstable, s.n_invalid) == (5, 2, 2, 1, 1)
    assert s.n_failed == 3
    assert s.probability_settled["settling_time_z"] == pytest.approx(1 / 5)
    assert s.probability_no_overshoot["overshoot_z"] == pytest.approx(1 / 5)
    # The two diverged runs' linear loops are stable, but they flew no stable loop.
    assert s.probability_stable == pytest.approx(2 / 5)
    text = str(s)
    assert "over 5 physical samples" in text and "excluded as non-physical: 1" in text
    assert "among stable samples" not in text


def test_worst_case_follows_each_metrics_direction():
    r = _result(
        {
            "min_altitude": [1.699, 0.345, 1.2],
            "distance": [60.0, 20.0, 40.0],
            "steady_state_error_z": [0.1, -0.3, 0.2],
            "overshoot_z": [1.0, 0.0, 9.0],
            "hit_bottom": [0.0, 1.0, 0.0],
        }
    )
    st = r.summary().statistics
    assert st["min_altitude"]["worst_index"] == 1 and st["min_altitude"]["worst"] == 0.345
    assert st["distance"]["worst_index"] == 1
    assert st["steady_state_error_z"]["worst_index"] == 1
    assert st["overshoot_z"]["worst_index"] == 2
    assert r.to_pandas().attrs["worse"]["min_altitude"] == "lower"
    assert ea.montecarlo.worse("saturated_fraction_X") == "higher"
    with pytest.raises(KeyError, match="declares no worse direction"):
        ea.montecarlo.worse("no_such_metric")


def test_every_sweep_column_declares_its_worse_direction(design):
    redesign = monte_carlo(
        design, mares.uncertainty(0.1), scenario="slope", n_samples=3, seed=0, mode="redesign"
    )
    for name in redesign.metrics:
        if name not in ("valid", "design_ok", "stable", "diverged"):
            assert ea.montecarlo.worse(name) in ("higher", "lower", "magnitude")


def test_thruster_limited_slope_summary_is_not_flattering(design):
    # The review's case, smaller: most samples never settle in depth with the 10 N thrusters.
    r = monte_carlo(
        design,
        mares.uncertainty(0.2),
        scenario="slope",
        n_samples=200,
        seed=0,
        saturation="thrusters",
        divergence_limit=12,
    )
    s = r.summary()
    m = r.metrics
    physical = m["valid"] == 1
    settled = r.usable() & np.isfinite(m["settling_time_z"])
    assert s.probability_settled["settling_time_z"] == settled.sum() / physical.sum()
    assert s.n_diverged > 0
    st = s.statistics["settling_time_z"]
    values = m["settling_time_z"][r.usable()]
    # Independently: "never" as a huge finite time, so numpy's quantile stays defined.
    for key, q in (("q05", 0.05), ("median", 0.5), ("q95", 0.95)):
        expected = np.quantile(np.where(np.isinf(values), 1e300, values), q)
        assert st[key] == (np.inf if expected > 1e290 else pytest.approx(expected))
    assert st["n_inf"] == int(np.isinf(values).sum())


def test_truncated_normal_far_out_is_drawn_inside_its_window_and_usable(design):
    # Z_w 38 sigma out used to draw NaN, counted as unstable; a window beyond ~38.5 sigma used
    # to collapse onto its bound instead of keeping its spread (about sigma / a).
    names = mares.PARAMETER_NAMES
    nominal = dict(zip(names, mares.MaresParameters().as_array(), strict=True))
    sigma = {"Z_w": 0.5, "M_q": 1e-3, "X_u": 1e-3}
    windows = {"Z_w": (38.0, 39.0), "M_q": (-1001.0, -1000.0), "X_u": (40.0, np.inf)}
    dists = {
        n: TruncatedNormal(
            nominal[n], sigma[n], nominal[n] + a * sigma[n], nominal[n] + b * sigma[n]
        )
        for n, (a, b) in windows.items()
    }
    result = monte_carlo(design, Uncertainty(dists), n_samples=200, seed=4)
    for n, d in dists.items():
        p = result.parameters[:, names.index(n)]
        assert np.all(np.isfinite(p)) and np.all((p >= d.low) & (p <= d.high)), n
        assert np.ptp(p) > 0, n
    # Beyond 40 sigma the offset from the bound is close to Exp(1) / 40.
    offset = (result.parameters[:, names.index("X_u")] - nominal["X_u"]) / sigma["X_u"] - 40
    assert 40 * offset.mean() == pytest.approx(1.0, rel=0.2)
    s = result.summary()
    assert s.n_invalid == 0 and s.n_unstable == 0 and s.probability_stable == 1.0


@pytest.mark.parametrize(
    "low, high",
    [
        (-np.inf, np.inf),
        (-np.inf, -1000.0),
        (-60.0, -37.7),
        (-38.5, -38.0),
        (-3.0, 1.0),
        (-0.1, np.inf),
        (0.0, 8.0),
        (1.0, 3.0),
        (8.0, 20.0),
        (37.7, 38.5),
        (38.0, 39.0),
        (40.0, np.inf),
        (1000.0, 1001.0),
    ],
)
def test_truncated_normal_quantiles_match_scipy(low, high):
    stats = pytest.importorskip("scipy.stats")
    # scipy's own error grows past 1 - 1e-4 in some windows (it inverts Phi near 1 there).
    u = np.concatenate(
        [np.logspace(-12, -1, 12), np.linspace(0.05, 0.95, 19), 1 - np.logspace(-1, -4, 4)]
    )
    mean, sigma = 2.0, 3.0
    got = TruncatedNormal(mean, sigma, mean + low * sigma, mean + high * sigma).ppf(u)
    z = (got - mean) / sigma
    ref = stats.truncnorm.ppf(u, low, high)
    assert np.all(np.abs(z - ref) <= 1e-12 * np.maximum(np.abs(ref), 1.0))


def test_normal_quantiles_match_scipy():
    special = pytest.importorskip("scipy.special")
    u = np.concatenate(
        [np.logspace(-300, -1, 40), np.linspace(0.05, 0.95, 19), 1 - np.logspace(-1, -15, 15)]
    )
    assert np.allclose(Normal(0.0, 1.0).ppf(u), special.ndtri(u), rtol=1e-14, atol=1e-15)
    with pytest.raises(SweepError, match=r"\(0, 1\)"):
        Normal(0.0, 1.0).ppf([0.5, 1.0])


# -- any plant, any user --------------------------------------------------------------------


def small_vehicle():
    """A heave-pitch plant that is not MARES, designed with integrated depth."""
    A = np.array([[-1.2, 0.4, 0.0, 0.0], [-0.6, -1.8, -0.3, 0.0], [0, 1, 0, 0], [1, 0, -1.5, 0]])
    B = np.array([[0.1, -0.5], [0.0, -2.0], [0, 0], [0, 0]])
    plant = ea.LinearPlant(A, B, ["w", "q", "theta", "z"], ["T", "ds"])
    aug = ea.augment_integrators(plant, ["z"])
    return plant, ea.assign_eigenstructure(aug, eigenvalues=[-1 + 0.5j, -1 - 0.5j, -2, -3, -1.5])


def test_for_plant_names_and_indices_name_the_same_entries():
    plant, d = small_vehicle()
    dists = [Uniform(-0.8, -0.3), 0.25, Normal(-2.0, 0.1)]
    by_index = {"A[0,1]": dists[0], ("A", 3, 2): dists[1], "B[1,1]": dists[2]}
    by_name = {"A[w,q]": dists[0], ("A", "z", "theta"): dists[1], "B[q,ds]": dists[2]}
    mixed = {"A[ w , 1 ]": dists[0], ("A", 3, "theta"): dists[1], "B[q,1]": dists[2]}
    results = [
        monte_carlo(d, Uncertainty.for_plant(plant, keys), n_samples=64, seed=2)
        for keys in (by_index, by_name, mixed)
    ]
    assert results[1].parameter_names == ("A[w,q]", "A[z,theta]", "B[q,ds]")
    assert results[2].parameter_names == ("A[w,1]", "A[3,theta]", "B[q,1]")
    for r in results[1:]:
        assert same(results[0], r)
    # The relative spread is of the entry named: A[z,theta] = -1.5.
    col = results[1].parameters[:, 1]
    assert -1.875 <= col.min() and col.max() <= -1.125 and col.std() > 0.1


@pytest.mark.parametrize(
    ("key", "match_"),
    [
        ("A[w,pitch]", "unknown state 'pitch'; the states are w, q, theta, z"),
        ("B[q,rudder]", "unknown input 'rudder'; the inputs are T, ds"),
        (("B", "ds", 0), "unknown state 'ds'"),
        ("A[4,0]", r"outside A \(4 x 4\)"),
        ("B[0,-1]", r"outside B \(4 x 2\)"),
        ("A[w]", "must look like 'A\\[w,q\\]'"),
        ("A[w,]", "must look like"),
        ("C[w,q]", "the matrix must be 'A' or 'B'"),
        (("A", 1.0, 0), "names or integers"),
        (("A", True, 0), "names or integers"),
    ],
)
def test_for_plant_rejects_bad_entries(key, match_):
    plant, _ = small_vehicle()
    with pytest.raises(SweepError, match=match_):
        Uncertainty.for_plant(plant, {key: 0.1})


def test_for_plant_rejects_one_entry_given_twice():
    plant, _ = small_vehicle()
    with pytest.raises(SweepError, match=r"A\[0,1\], given twice \(also as 'A\[w,q\]'\)"):
        Uncertainty.for_plant(plant, {"A[w,q]": 0.1, ("A", 0, 1): 0.2})


@pytest.mark.parametrize(
    "make",
    [
        lambda: Uncertainty.for_plant(small_vehicle()[0], {"A[w,w]": 20}),
        lambda: Uncertainty.for_plant(small_vehicle()[0], {"A[1,1]": 1.5}),
        lambda: Uniform.relative(-1.2, 1.5),
        lambda: Uncertainty({"m33": 1.0001}),
        lambda: mares.uncertainty(1.5),
        lambda: mares.uncertainty(-0.1),
    ],
)
def test_relative_spread_above_one_would_flip_signs_and_is_refused(make):
    with pytest.raises(SweepError, match=r"must be in \[0, 1\].*flip the sign"):
        make()


def test_relative_spread_of_one_reaches_zero_and_keeps_the_sign():
    d = Uniform.relative(-1.2, 1)
    assert (d.low, d.high) == (-2.4, 0.0)
    plant, design = small_vehicle()
    r = monte_carlo(design, Uncertainty.for_plant(plant, {"A[w,w]": 1}), n_samples=50, seed=0)
    assert (r.parameters <= 0).all()


def test_for_plant_names_the_entry_whose_spread_is_refused():
    plant, _ = small_vehicle()
    with pytest.raises(SweepError, match=r"^A\[q,q\]: relative uncertainty"):
        Uncertainty.for_plant(plant, {"A[q,q]": 3})


def test_uncertainty_on_a_plant_of_another_size_fails_naming_both_sizes():
    plant, design = small_vehicle()
    assert Uncertainty.for_plant(plant, {}).plant_size == (4, 2)
    assert mares.uncertainty().plant_size == (5, 3)
    # Built on the augmented plant (5 states) instead of the base (4 states).
    wrong = Uncertainty.for_plant(design.plant, {"A[w,q]": 0.1})
    with pytest.raises(SweepError, match="4 states and 2 inputs") as exc:
        monte_carlo(design, wrong, n_samples=10, seed=0)
    assert "5 states and 2 inputs" in str(exc.value)
    one_input = ea.LinearPlant(plant.A, plant.B[:, :1])
    with pytest.raises(SweepError, match=r"4 states and 1 input,.*4 states and 2 inputs"):
        monte_carlo(design, Uncertainty.for_plant(one_input, {}), n_samples=10, seed=0)


def test_cli_sweep_takes_a_saved_design(tmp_path, capsys):
    from mares_ea.cli import main

    args = ["sweep", "--samples", "300", "--seed", "4", "--quiet"]
    path = tmp_path / "paper.json"
    mares.paper_design().save(path)
    assert main([*args, "--out", str(tmp_path / "a.npz")]) == 0
    assert main([*args, "--design", str(path), "--out", str(tmp_path / "b.npz")]) == 0
    assert "every MARES parameter" in capsys.readouterr().out
    assert same(SweepResult.load(tmp_path / "a.npz"), SweepResult.load(tmp_path / "b.npz"))
    # A design on another plant: every non-zero entry of its A and B is swept.
    plant, design = small_vehicle()
    design.save(path)
    assert main([*args, "--relative", "0.1", "--design", str(path)]) == 0
    n_entries = np.count_nonzero(plant.A) + np.count_nonzero(plant.B)
    out = capsys.readouterr().out
    assert f"+/-10 % on the {n_entries} non-zero entries of A and B" in out
    assert "P(stable)" in out


@pytest.mark.parametrize(
    ("args", "code", "match_"),
    [
        (
            ["--relative", "1.5"],
            1,
            r"--relative must be in \[0, 1\], got 1.5: above 1 it would flip the sign of the "
            r"parameter$",
        ),
        (["--workers", "0"], 1, "--workers must be positive"),
        (["--design", "@missing.json"], 1, "No such file"),
        (["--design", "@bad.json"], 1, "not a mares-ea design file"),
        (["--out", "@nowhere/s.npz"], 2, "--out .*nowhere/s.npz: directory .*nowhere does not"),
        (["--out", "@"], 2, "is a directory; give a file name in it"),
        (["--out", "@old.npz"], 2, "--out .*old.npz exists; pass --overwrite to replace it"),
        (
            ["--design", "@paper.json", "--out", "@paper.json", "--overwrite"],
            2,
            "--out .*paper.json is the --design file; give another name",
        ),
        (["--overwrite"], 2, "--overwrite replaces an --out file or a --store dataset"),
    ],
)
def test_cli_sweep_refuses_bad_files_and_spreads_before_sweeping(
    tmp_path, capsys, args, code, match_
):
    from mares_ea.cli import main

    (tmp_path / "bad.json").write_text('{"format": "something else"}')
    (tmp_path / "old.npz").write_text("kept")
    mares.paper_design().save(tmp_path / "paper.json")
    args = [a.replace("@", f"{tmp_path}/") for a in args]
    try:
        result = main(["sweep", "--samples", "50", "--quiet", *args])
    except SystemExit as exc:
        result = exc.code
    assert result == code
    captured = capsys.readouterr()
    assert captured.out == ""  # no sweep ran: it would print its summary
    (line,) = captured.err.splitlines()
    assert line.startswith("mares-ea sweep: error: ") and re.search(match_, line), line
    assert (tmp_path / "old.npz").read_text() == "kept"
    assert ea.EigenstructureDesign.load(tmp_path / "paper.json").K.shape == (3, 7)


def test_cli_sweep_replaces_its_out_file_when_told(tmp_path, capsys):
    from mares_ea.cli import main

    out = tmp_path / "s.npz"
    out.write_text("an older result")
    args = ["sweep", "--samples", "20", "--quiet", "--out", str(out), "--overwrite"]
    assert main(args) == 0
    assert SweepResult.load(out).n_samples == 20


def test_cli_sweep_on_the_nonlinear_mares_is_the_library_truth_sweep(design, tmp_path, capsys):
    from mares_ea.cli import main

    args = ["sweep", "--samples", "12", "--seed", "3", "--scenario", "slope", "--quiet"]
    assert main([*args, "--truth", "mares", "--out", str(tmp_path / "cli.npz")]) == 0
    out = capsys.readouterr().out
    vehicle = vehicles.mares()
    unc = vehicle.uncertainty(0.2)
    n_varied = sum(not isinstance(d, Fixed) for d in unc.distributions.values())
    assert f"on the {n_varied} hydrodynamic coefficients of the nonlinear mares" in out
    assert "flown on the nonlinear mares" in out and "P(stable)" in out
    expected = monte_carlo(
        design,
        unc,
        scenario=paper_scenario("slope", vehicle.nominal_speed),
        n_samples=12,
        seed=3,
        truth=vehicle,
    )
    assert same(SweepResult.load(tmp_path / "cli.npz"), expected)
    # Not the linear sweep under another name.
    assert main([*args, "--out", str(tmp_path / "linear.npz")]) == 0
    assert not same(SweepResult.load(tmp_path / "linear.npz"), expected)


@pytest.mark.filterwarnings("ignore::mares_ea.EigenstructureWarning")
def test_cli_sweep_on_remus100_takes_a_design_on_its_linearisation(tmp_path, capsys):
    from mares_ea.cli import main

    remus = vehicles.remus100()
    design = ea.assign_eigenstructure(
        ea.augment_integrators(remus.linearize(), ["theta", "z"]),
        eigenvalues=mares.PAPER_EIGENVALUES,
    )
    path = tmp_path / "remus.json"
    design.save(path)
    args = ["sweep", "--truth", "remus100", "--samples", "8", "--seed", "1", "--quiet"]
    argv = [*args, "--scenario", "depth_step", "--saturation", "--relative", "0.1"]
    assert main([*argv, "--design", str(path), "--out", str(tmp_path / "r.npz")]) == 0
    assert "flown on the nonlinear remus100" in capsys.readouterr().out
    expected = monte_carlo(
        design,
        remus.uncertainty(0.1),
        scenario="depth_step",
        n_samples=8,
        seed=1,
        truth=remus,
        saturation="thrusters",
    )
    loaded = SweepResult.load(tmp_path / "r.npz")
    assert same(loaded, expected) and loaded.info["vehicle"] == "remus100"
    # No design of its own: a usage error before any sweep, naming what to give.
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    (line,) = captured.err.splitlines()
    assert line.startswith("mares-ea sweep: error: --truth remus100 needs --design FILE")
    # A design MARES's paper made is not one for REMUS's inputs: one line, exit 1.
    mares.paper_design().save(path)
    assert main([*args, "--design", str(path)]) == 1
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("mares-ea sweep: error: ") and "inputs" in line, line


def test_readme_example_on_a_non_mares_plant_runs(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    readme = (Path(__file__).parents[1] / "README.md").read_text()
    (code,) = re.findall(r"## Your own vehicle\n.*?```python\n(.*?)```", readme, re.DOTALL)
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the example is clean: no design or reference warning
        exec(compile(code, "README.md", "exec"), scope)
    plt.close("all")
    result, design = scope["result"], scope["design"]
    assert result.parameter_names == ("A[w,w]", "A[q,q]", "A[q,theta]", "B[w,Z]", "B[q,M]")
    restoring = result.to_pandas()["A[q,theta]"]
    assert -0.9 <= restoring.min() < -0.85 and -0.55 < restoring.max() <= -0.5
    assert result.n_samples == 2000 and result.usable().all()
    loaded = ea.EigenstructureDesign.load(tmp_path / "auv-design.json")
    assert np.array_equal(loaded.K, design.K)


# -- a batch of given plants ------------------------------------------------------------------


def _batch_of(result: SweepResult) -> tuple[np.ndarray, np.ndarray]:
    plants = [result.plant(i) for i in range(result.n_samples)]
    return np.stack([p.A for p in plants]), np.stack([p.B for p in plants])


@pytest.mark.parametrize("mode", ["fixed", "redesign"])
def test_given_plants_sweep_exactly_as_the_family_that_made_them(design, mode):
    # The same plants give the same table whichever family produced them.
    kw = dict(scenario="depth_step", mode=mode, saturation=mares.thruster_saturation(8.0))
    swept = monte_carlo(design, mares.uncertainty(0.2), n_samples=40, seed=6, **kw)
    given = monte_carlo(design, plants=_batch_of(swept), **kw)
    assert given.n_samples == 40 and given.parameters.shape == (40, 0)
    assert given.parameter_names == ()
    assert np.array_equal(given.eigenvalues, swept.eigenvalues, equal_nan=True)
    assert given.metrics.keys() == swept.metrics.keys()
    for name in swept.metrics:
        assert np.array_equal(given.metrics[name], swept.metrics[name], equal_nan=True), name


def test_given_plants_are_bit_identical_across_workers_and_chunks(design):
    rng = np.random.default_rng(0)
    base = design.plant.base
    A = base.A * (1 + 0.2 * rng.uniform(-1, 1, size=(60, 5, 5)))
    B = np.broadcast_to(base.B, (60, 5, 3)).copy()
    a = monte_carlo(design, plants=(A, B), scenario="slope", workers=1)
    b = monte_carlo(design, plants=(A, B), scenario="slope", workers=2, chunk_size=7)
    assert same(a, b)
    # Sample i is plant i: reversing the batch reverses the table.
    r = monte_carlo(design, plants=(A[::-1], B[::-1]), scenario="slope")
    assert np.array_equal(r.eigenvalues, a.eigenvalues[::-1], equal_nan=True)
    kept = monte_carlo(design, plants=(A, B), scenario="slope", keep_trajectories=[4])
    for name, value in kept.trajectories[4].metrics().flat().items():
        assert np.allclose(kept.metrics[name][4], value, rtol=1e-12, atol=1e-14, equal_nan=True)
    with pytest.raises(SweepError, match="does not keep them"):
        a.plant(0)


def test_given_plants_of_the_wrong_shape_name_both_shapes(design):
    A = np.zeros((4, 5, 5))
    B = np.zeros((4, 5, 3))
    for plants, pattern in [
        ((A[:, :4], B), r"\(4, 4, 5\).*\(4, 5, 3\).*\(N, 5, 5\) and \(N, 5, 3\)"),
        ((A, B[:3]), r"\(4, 5, 5\).*\(3, 5, 3\)"),
        ((A[0], B[0]), r"\(5, 5\).*\(5, 3\)"),
        ((A, B, B), "pair"),
        ((A, B[:, :, :2]), r"\(4, 5, 2\)"),
    ]:
        with pytest.raises(SweepError, match=pattern):
            monte_carlo(design, plants=plants)
    with pytest.raises(SweepError, match="not both"):
        monte_carlo(design, mares.uncertainty(), plants=(A, B), n_samples=4, seed=0)
    with pytest.raises(SweepError, match="holds 4 plants"):
        monte_carlo(design, plants=(A, B), n_samples=5)
    with pytest.raises(SweepError, match="no actuator model"):
        monte_carlo(design, plants=(A, B), scenario="depth_step", saturation="thrusters")
    with pytest.raises(SweepError, match="needs n_samples and seed"):
        monte_carlo(design, mares.uncertainty(), seed=0)


def test_thrusters_of_a_fixed_lever_arm_equal_the_fixed_thruster_saturation(design):
    # Per-sample actuators (kept across samples while l_v does not change) and one fixed
    # allocation for the whole sweep are the same limits.
    unc = Uncertainty({"m33": 0.3, "Z_w": 0.3})
    kw = dict(scenario="depth_step", n_samples=120, seed=2)
    own = monte_carlo(design, unc, saturation="thrusters", workers=2, chunk_size=17, **kw)
    fixed = monte_carlo(design, unc, saturation=mares.thruster_saturation(), **kw)
    assert same(own, fixed)
    assert np.nanmax(own.metrics["saturated_fraction_Z"]) > 0


def test_a_non_physical_sample_has_no_plant_and_says_so(design):
    r = monte_carlo(design, Uncertainty({"m33": Uniform(-100.0, 10.0)}), n_samples=20, seed=0)
    i = int(np.flatnonzero(r.metrics["valid"] == 0)[0])
    with pytest.raises(SweepError, match=f"sample {i} has no plant: MaresParameters.m33 must be"):
        r.plant(i)
