"""Bottom following: seabed, altimeter, estimator, reference generator and the loop."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from mares_ea import BottomFollowingError, mares, vehicles
from mares_ea.bottom import (
    Altimeter,
    BottomEstimator,
    FollowScenario,
    ReferenceGenerator,
    Seabed,
    follow,
)
from mares_ea.cli import main


@pytest.fixture(scope="module")
def design():
    return mares.paper_design()


def test_seabed_profiles_evaluate_as_documented():
    assert np.allclose(Seabed.flat(12.0).depth([0.0, 50.0]), 12.0)
    s = Seabed.slope(15.0, depth=20.0, start=10.0)
    assert s.depth(30.0) == pytest.approx(20.0 - 20.0 * math.tan(math.radians(15.0)))
    assert Seabed.step(2.0, at=5.0, width=0.5).depth(10.0) == pytest.approx(18.0)
    sin = Seabed.sinusoid(1.0, 40.0)
    assert sin.depth(10.0) == pytest.approx(21.0, abs=2e-3)
    a, b = Seabed.random(0.5, seed=1), Seabed.random(0.5, seed=1)
    x = np.linspace(0.0, 500.0, 2001)
    assert np.array_equal(a.depth(x), b.depth(x))
    assert not np.array_equal(a.depth(x), a.with_seed(2).depth(x))
    assert np.std(a.depth(x)) == pytest.approx(0.5, rel=0.3)


def test_seabed_parse_and_csv(tmp_path):
    assert Seabed.parse("slope:15") == Seabed.slope(15.0)
    assert Seabed.parse("flat") == Seabed.flat()
    assert Seabed.parse("step:2@30") == Seabed.step(2.0, at=30.0)
    assert Seabed.parse("random:0.5") == Seabed.random(0.5)
    assert Seabed.parse("random:0.5,3") == Seabed.random(0.5, seed=3)
    assert Seabed.parse("sinusoid:1,40") == Seabed.sinusoid(1.0, 40.0)
    path = tmp_path / "bed.csv"
    path.write_text("x,depth\n0,20\n10,19\n20,21\n")
    bed = Seabed.parse(f"csv:{path}")
    assert bed.depth(5.0) == pytest.approx(19.5)
    with pytest.raises(BottomFollowingError, match="cannot read the seabed"):
        Seabed.parse("mountain:3")


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Seabed.sampled([0, 1, 1], [1, 2, 3]), "strictly increasing"),
        (lambda: Seabed.sampled([0, 1, 2], [1, np.nan, 3]), r"depth\[1\]"),
        (lambda: Seabed.sampled([0], [1]), "at least 2 points"),
        (lambda: Seabed.slope(85.0), "80 degrees"),
        (lambda: Seabed.random(0.5, wavelength_min=10, wavelength_max=5), "wavelength_max"),
        (lambda: Altimeter(tilts_deg=(85.0,)), "80 degrees"),
        (lambda: Altimeter(beam_width_deg=0.0), "beam width"),
        (lambda: Altimeter(range_min=5.0, range_max=2.0), "range window"),
        (lambda: Altimeter(outlier=1.5), "outlier probability"),
        (lambda: BottomEstimator(gate=0.0), "gate"),
        (lambda: ReferenceGenerator(max_pitch_deg=95.0), "max_pitch"),
    ],
)
def test_bad_configurations_are_typed_errors(make, match):
    with pytest.raises(BottomFollowingError, match=match):
        make()


def test_parse_reports_the_underlying_error():
    with pytest.raises(BottomFollowingError, match="80 degrees"):
        Seabed.parse("slope:85")
    with pytest.raises(BottomFollowingError, match="wavelength must be positive"):
        Seabed.parse("sinusoid:1,0")
    with pytest.raises(BottomFollowingError, match="cannot read"):
        Seabed.parse("step:1,2")
    with pytest.raises(BottomFollowingError, match="1-D"):
        Seabed.sampled([[0, 1], [2, 3]], [[1, 2], [3, 4]])


def test_bad_run_settings_are_typed_errors(design):
    flat = Seabed.flat()
    with pytest.raises(BottomFollowingError, match="range window"):
        follow(design, Seabed.flat(100.0), altitude=40, duration=10)
    with pytest.raises(BottomFollowingError, match="points"):
        follow(design, Seabed.sinusoid(0.1, 1e-9), altitude=2, duration=10)
    with pytest.raises(BottomFollowingError, match="points"):
        Seabed.random(0.5, wavelength_min=1e-300, wavelength_max=1.0).points(0.0, 10.0)
    with pytest.raises(BottomFollowingError, match="above the surface"):
        follow(design, Seabed.flat(1.0), altitude=2, duration=10)
    with pytest.raises(BottomFollowingError, match="seed"):
        follow(design, flat, altitude=2, duration=10, seed=-1)
    with pytest.raises(BottomFollowingError, match="at least one step"):
        follow(design, flat, altitude=2, duration=0.001)
    with pytest.raises(BottomFollowingError, match="too many"):
        follow(design, flat, altitude=2, duration=1e9)
    with pytest.raises(BottomFollowingError, match="above the minimum altitude"):
        follow(design, flat, altitude=0.5, duration=10)
    with pytest.raises(BottomFollowingError, match="above the simulation rate"):
        follow(design, flat, altitude=2, duration=10, altimeter=Altimeter(rate=500.0))
    with pytest.raises(BottomFollowingError, match="above the simulation rate"):
        follow(design, flat, altitude=2, duration=10, guidance=ReferenceGenerator(rate=200.0))
    assert issubclass(BottomFollowingError, ValueError)


def test_flat_bottom_altitude_converges_without_overshoot(design):
    quiet = Altimeter(noise_std=0.0)
    r = follow(
        design, Seabed.flat(), altitude=2.0, duration=60, initial_altitude=4.0, altimeter=quiet
    )
    assert r.altitude[-1] == pytest.approx(2.0, abs=1e-3)
    # Descending from 4 m to 2 m: the altitude never goes below the set point.
    assert r.altitude.min() >= 2.0 - 1e-6
    assert r.metrics.min_altitude == pytest.approx(r.altitude.min())
    assert not r.metrics.hit_bottom
    assert math.isnan(r.metrics.strike_time)


def test_constant_slope_pitch_reference_and_slope_estimate_converge(design):
    angle = math.radians(15.0)
    bed = Seabed.slope(15.0, depth=30.0)
    exact = follow(design, bed, altitude=2, duration=60, altimeter=Altimeter(noise_std=0.0))
    assert exact.slope_estimate[-1] == pytest.approx(-math.tan(angle), abs=1e-6)
    assert exact.pitch_reference[-1] == pytest.approx(angle, abs=1e-6)
    noisy = follow(design, bed, altitude=2, duration=60, altimeter=Altimeter(tilts_deg=(0, 30)))
    tail = slice(-2000, None)
    err = noisy.slope_estimate[tail] + math.tan(angle)
    sd = math.sqrt(noisy.slope_variance[tail].mean())
    assert abs(err.mean()) < 0.5 * sd
    assert np.sqrt(np.mean(err**2)) < 2 * sd


@pytest.mark.parametrize("width_deg", [0.2, 6.0])
def test_a_nose_up_pitch_turns_the_beams_forward(design, width_deg):
    # NED, pitch positive nose up: a beam's world axis is tilt + pitch from the vertical.
    # Checked on the altimeter's own outputs (axis, true range), not through the estimator.
    alpha, start = math.radians(15.0), 10.0
    bed = Seabed.slope(15.0, depth=30.0, start=start)
    alt = Altimeter(tilts_deg=(0.0, 10.0), beam_width_deg=width_deg, noise_std=0.0)
    r = follow(design, bed, altitude=2, duration=60, altimeter=alt)
    e = r.echoes
    k = np.rint(e["t"] / 0.01).astype(int)
    x, pitch = r.x[k], r.pitch[k]
    on_slope = x > start + 5.0
    assert on_slope.sum() > 500
    tilt = np.radians(np.array(alt.tilts_deg))[e["beam"].astype(int)]
    axis = tilt + pitch
    np.testing.assert_allclose(e["axis"], axis, rtol=0, atol=1e-15)
    # The plane's normal is alpha forward of the vertical; along a direction phi the plane is
    # perpendicular / cos(phi - alpha) away, and the first echo comes from the direction in
    # the cone closest to the normal (for the narrow beam, at most 0.1 degree off its axis).
    perpendicular = (bed.depth(x) - r.depth[k]) * math.cos(alpha)
    half = math.radians(0.5 * width_deg)
    phi = np.clip(alpha, axis - half, axis + half)
    want = perpendicular / np.cos(phi - alpha)
    np.testing.assert_allclose(e["true_range"][on_slope], want[on_slope], rtol=1e-12)
    np.testing.assert_array_equal(e["range"], e["true_range"])
    if width_deg == 6.0:
        # Pitched nose up to within 3 degrees of the slope (the climb passes 12.35 degrees on
        # its way to 15), the default down beam measures the perpendicular distance.
        level = on_slope & (e["beam"] == 0) & (np.abs(pitch - alpha) < half)
        assert level.sum() > 100
        np.testing.assert_allclose(e["range"][level], perpendicular[level], rtol=1e-12)


def test_five_percent_outliers_are_rejected(design):
    r = follow(
        design,
        Seabed.flat(),
        altitude=2,
        duration=200,
        altimeter=Altimeter(outlier=0.05),
        seed=3,
    )
    m = r.metrics
    assert m.outliers > 50
    assert m.outliers_rejected / m.outliers > 0.95
    assert (m.rejected - m.outliers_rejected) / m.echoes < 0.01
    assert m.altitude_error_max < 0.2
    e = r.echoes
    assert int((e["outlier"] == 1).sum()) == m.outliers
    assert int((e["verdict"] == 2).sum()) == m.rejected


def test_runs_are_deterministic_in_the_seed(design):
    bed = Seabed.random(0.5, seed=4)
    alt = Altimeter(outlier=0.02, dropout=0.05)
    a = follow(design, bed, altitude=2, duration=40, altimeter=alt, seed=1)
    b = follow(design, bed, altitude=2, duration=40, altimeter=alt, seed=1)
    c = follow(design, bed, altitude=2, duration=40, altimeter=alt, seed=2)
    assert np.array_equal(a.depth, b.depth) and a.metrics.as_dict() == b.metrics.as_dict()
    assert not np.array_equal(a.depth, c.depth)
    assert a.metrics.dropouts > 0


def test_terrain_and_sensor_noise_of_one_seed_are_unrelated(design):
    # Regression: Seabed.random(seed=s) and follow(seed=s) used to read the same stream. A
    # one-wavelength terrain is a Im(Z exp(ikx)), Z the sum of exp(2 pi i U) over its 64
    # phase draws (draws 1, 3, ..., 127 of its stream); the sensor draws (event, noise,
    # spurious) per echo, so the noise of the even echoes is Phi^-1 of draws 1, 7, ..., 127,
    # 22 of those phases. A shared stream correlates Z with their sum (about sqrt(22 / 64),
    # 0.51 over these seeds on the old code); independent streams do not (0.08).
    lam, n_seeds = 10.0, 100
    x = np.arange(0.0, 20 * lam, lam / 200)
    quiet = Altimeter(outlier=0.0, dropout=0.0)
    terrain, sensor = [], []
    for s in range(n_seeds):
        bed = Seabed.random(1.0, wavelength_min=lam, wavelength_max=lam, seed=s)
        h = bed.depth(x) - 20.0
        terrain.append(1j * np.mean(h * np.exp(-2j * np.pi * x / lam)))
        e = follow(design, Seabed.flat(), altitude=2, duration=5, altimeter=quiet, seed=s).echoes
        noise = (e["range"][0:43:2] - e["true_range"][0:43:2]) / quiet.noise_std
        u = np.array([0.5 * math.erfc(-n / math.sqrt(2)) for n in noise])
        sensor.append(np.exp(2j * np.pi * u).sum())
    t, p = np.array(terrain), np.array(sensor)
    r = abs(np.vdot(t, p)) / math.sqrt(np.vdot(t, t).real * np.vdot(p, p).real)
    assert r < 0.3, r


def test_a_lost_bottom_is_a_reported_state(design):
    # The bottom drops 40 m: beyond the altimeter's 30 m reach.
    r = follow(design, Seabed.step(-40.0, at=10.0), altitude=2, duration=40)
    assert r.metrics.lost_time > 20
    assert r.lost[-1] and r.safety[-1]
    assert r.depth[-1] < r.depth[0] - 5.0  # climbing


def test_a_forward_beam_and_look_ahead_clear_a_step_a_down_beam_alone_does_not(design):
    step = Seabed.step(1.5, at=15.0)
    ahead = follow(
        design,
        step,
        altitude=2,
        duration=60,
        altimeter=Altimeter(tilts_deg=(0, 45)),
        guidance=ReferenceGenerator(look_ahead=2.0),
    )
    down = follow(design, step, altitude=2, duration=60)
    assert ahead.metrics.min_altitude > 0.75 and ahead.metrics.safety_time == 0
    assert down.metrics.min_altitude < 0.6 and down.metrics.safety_time > 0
    assert ahead.altitude[-1] == pytest.approx(2.0, abs=0.05)


def test_a_cliff_higher_than_the_altitude_is_a_reported_strike(design):
    r = follow(design, Seabed.step(3.0, at=15.0), altitude=2, duration=60)
    assert r.metrics.hit_bottom and r.metrics.min_altitude < 0
    assert 15.0 <= r.metrics.strike_time < 16.0  # reaching the cliff at 1 m/s
    assert r.altitude[-1] == pytest.approx(2.0, abs=0.1)  # and it recovers


def test_plant_without_pitch_and_depth_is_rejected():
    from mares_ea import LinearPlant, assign_eigenstructure, augment_integrators

    plant = augment_integrators(LinearPlant([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]]), [0])
    d = assign_eigenstructure(plant, eigenvalues=[-1.0, -2.0, -3.0])
    with pytest.raises(BottomFollowingError, match="'theta'"):
        follow(d, Seabed.flat(), altitude=2, duration=1)


def test_leaving_a_sampled_profile_warns(design):
    bed = Seabed.sampled([0.0, 10.0], [20.0, 20.0])
    with pytest.warns(RuntimeWarning, match="beyond the seabed profile"):
        follow(design, bed, altitude=2, duration=30)


def test_thruster_saturation_is_reported(design):
    r = follow(
        design,
        Seabed.step(2.0, at=10.0),
        altitude=2,
        duration=30,
        saturation=mares.thruster_saturation(),
    )
    assert r.metrics.inputs["Z"]["saturated_fraction"] > 0
    assert r.metrics.inputs["Z"]["peak"] <= 20.0 + 1e-9


def test_cli_follow_writes_figure_and_metrics(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["follow", "--profile", "slope:15", "--altitude", "2", "--out", str(out)]) == 0
    assert (out / "follow.png").stat().st_size > 10_000
    data = json.loads((out / "metrics.json").read_text())
    assert data["metrics"]["hit_bottom"] is False
    assert "altitude error RMS" in capsys.readouterr().out
    bad = tmp_path / "never"
    assert main(["follow", "--profile", "nope", "--out", str(bad)]) == 1
    assert "cannot read the seabed" in capsys.readouterr().err
    assert not bad.exists()  # nothing is written for a rejected run
    sweep = tmp_path / "mc"
    args = ["follow", "--profile", "random:0.5", "--samples", "40", "--quiet", "--out", str(sweep)]
    assert main(args) == 0
    assert "P(bottom strike)" in capsys.readouterr().out
    assert (sweep / "sweep.npz").exists()


def test_monte_carlo_over_terrain_sensor_and_model(design):
    from mares_ea import SweepError, monte_carlo

    sc = FollowScenario(
        Seabed.random(0.7, wavelength_min=8.0),
        altitude=2.0,
        duration=60,
        altimeter=Altimeter(outlier=0.02, dropout=0.02),
    )
    unc = mares.uncertainty(0.2)
    a = monte_carlo(design, unc, scenario=sc, n_samples=64, seed=5, workers=1, progress=False)
    b = monte_carlo(
        design, unc, scenario=sc, n_samples=64, seed=5, workers=2, chunk_size=7, progress=False
    )
    for name in ("altitude_error_rms", "min_altitude", "hit_bottom", "distance"):
        assert np.array_equal(a.metrics[name], b.metrics[name]), name
    s = a.summary()
    usable = a.usable()
    assert s.probability_strike == pytest.approx(np.mean(a.metrics["hit_bottom"][usable] == 1))
    assert "P(bottom strike)" in str(s)
    # Each sample draws its own terrain: the same plant over a fixed terrain differs.
    fixed = monte_carlo(
        design,
        unc,
        scenario=FollowScenario(sc.seabed, 2.0, 60, sc.altimeter, vary_terrain=False),
        n_samples=64,
        seed=5,
        progress=False,
    )
    assert not np.array_equal(fixed.metrics["min_altitude"], a.metrics["min_altitude"])
    # Without sensor randomness a sample flown again on its own plant gives the sweep's
    # metrics exactly.
    quiet = FollowScenario(Seabed.slope(10.0), 2.0, 40, Altimeter(noise_std=0.0))
    swept = monte_carlo(design, unc, scenario=quiet, n_samples=3, seed=2, progress=False)
    i = 1
    base = swept.plant(i)
    sample = SimpleNamespace(plant=design.plant.with_matrices(base.A, base.B), K=design.K)
    p = mares.MaresParameters.from_array(swept.parameters[i])
    again = follow(
        sample, quiet.seabed, altitude=2, duration=40, altimeter=quiet.altimeter, speed=p.u0
    )
    for name in ("altitude_error_rms", "min_altitude", "pitch_error_max", "distance", "peak_Z"):
        got = (
            again.metrics.inputs["Z"]["peak"] if name == "peak_Z" else getattr(again.metrics, name)
        )
        assert got == swept.metrics[name][i], name
    with pytest.raises(SweepError, match="keep_trajectories"):
        monte_carlo(
            design, unc, scenario=sc, n_samples=4, seed=0, keep_trajectories=[0], progress=False
        )


def test_paper_design_slows_down_on_a_climb_and_surge_hold_does_not(design):
    # Paper design: steady surge u = 0.328 theta + 0.131 dz, so a climb brakes the vehicle.
    plant = design.plant
    x_ss = -np.linalg.solve(plant.A - plant.B @ design.K, plant.G)
    assert x_ss[0] == pytest.approx([0.3276, 0.1306], abs=1e-3)
    bed = Seabed.slope(10.0, depth=60.0)
    paper = follow(design, bed, altitude=2, duration=150)
    hold = follow(mares.surge_hold_design(), bed, altitude=2, duration=150)
    assert paper.metrics.distance < 90
    assert hold.metrics.distance > 145
    assert abs(hold.pitch_reference[-1] - math.radians(10.0)) < 0.02
    assert not hold.metrics.hit_bottom
    held = mares.surge_hold_design()
    x_hold = -np.linalg.solve(held.plant.A - held.plant.B @ held.K, held.plant.G)
    assert np.allclose(x_hold[0], [0.0, 0.0, 1.0], atol=1e-9)


def test_a_seabed_above_the_surface_warns(design):
    with pytest.warns(RuntimeWarning, match="shallower than"):
        follow(mares.surge_hold_design(), Seabed.slope(15.0), altitude=2, duration=120)


def test_paper_design_speeds_up_on_a_descent_and_surge_hold_does_not(design):
    descent = Seabed.slope(-15.0, depth=20.0)
    paper = follow(design, descent, altitude=2, duration=100)
    hold = follow(mares.surge_hold_design(), descent, altitude=2, duration=100)
    assert paper.metrics.distance > 240.0  # u = 0.131 dz: +2.6 m/s after a 20 m descent
    assert 95.0 < hold.metrics.distance < 105.0
    assert paper.metrics.off_profile_time == 0  # generated profiles cover [-u0 T, 4 u0 T]


def test_bad_sweep_scenarios_fail_before_running(design):
    from mares_ea import SweepError, monte_carlo

    for sc in (
        FollowScenario(Seabed.sinusoid(0.1, 1e-7), altitude=2.0, duration=10),
        FollowScenario(Seabed.flat(), altitude=2.0, duration=1e9),
    ):
        with pytest.raises(SweepError):
            monte_carlo(design, mares.uncertainty(0.2), scenario=sc, n_samples=4, seed=0)


def test_samples_that_cannot_fly_are_left_out(design):
    from mares_ea import Uncertainty, Uniform, monte_carlo

    sc = FollowScenario(Seabed.flat(), altitude=2.0, duration=5, altimeter=Altimeter(noise_std=0))
    # A speed range through 0 (a relative spread cannot reach it: it would flip signs).
    spread = {**dict.fromkeys(mares.PARAMETER_NAMES, 0.2), "u0": Uniform(-0.5, 2.5)}
    r = monte_carlo(design, Uncertainty(spread), scenario=sc, n_samples=200, seed=1)
    u0 = r.parameters[:, r.parameter_names.index("u0")]
    assert (u0 <= 0).sum() > 10
    assert (r.metrics["valid"][u0 <= 0] == 0).all()
    usable = r.usable()
    assert usable.any() and np.isfinite(r.metrics["hit_bottom"][usable]).all()


def _updates(r, gen):
    """The references, their rates and accelerations at the generator's updates."""
    k = round(1.0 / (gen.rate * float(r.t[1] - r.t[0])))
    t = r.t[::k]
    out = []
    for ref in (r.depth_reference[::k], r.pitch_reference[::k]):
        rate = np.diff(ref) / np.diff(t)
        out.append((rate, np.diff(rate) / np.diff(t[1:])))
    return out


def test_shaped_references_respect_their_rate_and_acceleration_limits():
    from mares_ea import report

    d = report.consistent_design()
    sat = mares.thruster_saturation()
    shaped = ReferenceGenerator.from_limits(d.plant, sat, margin=0.9)
    runs = {
        g: follow(d, Seabed.slope(15.0), altitude=2.0, duration=40.0, saturation=sat, guidance=g)
        for g in (shaped, ReferenceGenerator())
    }
    (zr, za), (pr, pa) = _updates(runs[shaped], shaped)
    tol = 1e-9
    assert np.abs(zr).max() <= shaped.max_depth_rate + tol
    assert np.abs(za).max() <= shaped.max_depth_acceleration * (1 + tol)
    assert np.abs(pr).max() <= math.radians(shaped.max_pitch_rate_deg) + tol
    assert np.abs(pa).max() <= math.radians(shaped.max_pitch_acceleration_deg) * (1 + tol)
    # The limits bind on this run: unshaped, the same slope change is sharper.
    (_, za0), (_, pa0) = _updates(runs[ReferenceGenerator()], shaped)
    assert np.abs(za0).max() > shaped.max_depth_acceleration
    assert np.abs(pa0).max() > math.radians(shaped.max_pitch_acceleration_deg)


def test_derived_shaping_keeps_a_drop_of_the_bottom_within_the_thrusters():
    from mares_ea import report

    d = report.consistent_design()
    sat = mares.thruster_saturation()
    drop = Seabed.step(-2.0, at=10.0, width=0.5)
    runs = [
        follow(d, drop, altitude=2.0, duration=40.0, saturation=sat, guidance=g).metrics
        for g in (ReferenceGenerator(), ReferenceGenerator.from_limits(d.plant, sat))
    ]
    assert runs[0].inputs["Z"]["saturated_fraction"] > 0.05
    assert runs[1].inputs["Z"]["saturated_fraction"] == 0.0
    # The thrusters keep the depth under control: no dip toward the bottom after the drop.
    assert runs[1].min_altitude > runs[0].min_altitude


def test_acceleration_limits_that_never_bind_change_nothing(design):
    loose = ReferenceGenerator(max_depth_acceleration=1e9, max_pitch_acceleration_deg=1e9)
    runs = [
        follow(design, Seabed.slope(15.0), altitude=2.0, duration=30.0, guidance=g)
        for g in (ReferenceGenerator(), loose)
    ]
    for name in ("depth_reference", "pitch_reference", "depth", "pitch"):
        assert np.allclose(getattr(runs[0], name), getattr(runs[1], name), rtol=0, atol=1e-9)
    assert np.allclose(runs[0].u, runs[1].u, rtol=0, atol=1e-6)


def test_derived_limits_scale_with_the_force_limits():
    from mares_ea.simulate import Saturation

    plant = mares.paper_plant()
    fields = ("max_depth_rate", "max_depth_acceleration")
    fields += ("max_pitch_rate_deg", "max_pitch_acceleration_deg")
    one, two = (
        ReferenceGenerator.from_limits(plant, mares.thruster_saturation(f), margin=0.5)
        for f in (10.0, 20.0)
    )
    half = ReferenceGenerator.from_limits(plant, mares.thruster_saturation(10.0), margin=0.25)
    for f in fields:
        assert getattr(two, f) == pytest.approx(2 * getattr(one, f), rel=1e-12)
        assert getattr(half, f) == pytest.approx(0.5 * getattr(one, f), rel=1e-12)
    # The vertical acceleration bound is margin * Z / (m - Z_wdot) = margin * B[w, Z] * Z.
    box = Saturation.symmetric([50.0, 7.0, 3.0])
    g = ReferenceGenerator.from_limits(plant, box, margin=0.5, look_ahead=2.0)
    w, q = plant.index("w"), plant.index("q")
    assert g.max_depth_acceleration == pytest.approx(0.5 * plant.B[w, 1] * 7.0, rel=1e-12)
    assert math.radians(g.max_pitch_acceleration_deg) == pytest.approx(
        0.5 * plant.B[q, 2] * 3.0, rel=1e-12
    )
    assert g.look_ahead == 2.0
    # Thrusters: the largest Z with zero M is both vertical thrusters at their limit.
    alloc = ReferenceGenerator.from_limits(plant, mares.thruster_saturation(10.0), margin=0.5)
    assert alloc.max_depth_acceleration == pytest.approx(0.5 * plant.B[w, 1] * 20.0, rel=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"margin": 0.0}, "margin"),
        ({"margin": 1.5}, "margin"),
        ({"margin": float("nan")}, "margin"),
        ({"speed": 0.0}, "speed"),
        ({"max_depth_rate": 0.3}, "derived"),
        ({"saturation": None}, "Saturation"),
        ({"plant": "mares"}, "LinearPlant"),
        ({"saturation": "short"}, "inputs"),
        ({"plant": "no_w"}, "'w'"),
        ({"min_altitude": -1.0}, "min_altitude"),
    ],
)
def test_bad_shaping_inputs_are_typed_errors(kwargs, match):
    from mares_ea import LinearPlant
    from mares_ea.simulate import Saturation

    plant = mares.paper_plant()
    args = {"plant": plant, "saturation": mares.thruster_saturation()}
    named = {
        "short": Saturation.symmetric([1.0, 1.0]),
        "mares": "mares",
        "no_w": LinearPlant(plant.A, plant.B, ["u", "heave", "q", "theta", "z", "a", "b"]),
    }
    args.update({k: named.get(v, v) if isinstance(v, str) else v for k, v in kwargs.items()})
    with pytest.raises(BottomFollowingError, match=match):
        ReferenceGenerator.from_limits(**args)


@pytest.mark.parametrize("value", [0.0, -1.0, float("nan")])
def test_bad_acceleration_limits_are_typed_errors(value):
    for name in ("max_depth_acceleration", "max_pitch_acceleration_deg"):
        with pytest.raises(BottomFollowingError, match="acceleration"):
            ReferenceGenerator(**{name: value})


def test_from_limits_reads_a_saturation_as_the_simulation_does():
    from mares_ea.simulate import Saturation

    plant = mares.paper_plant()
    scalar = ReferenceGenerator.from_limits(plant, Saturation.symmetric(10.0))
    vector = ReferenceGenerator.from_limits(plant, Saturation.symmetric([10.0, 10.0, 10.0]))
    assert scalar == vector
    with pytest.raises(BottomFollowingError, match="leaves no force"):
        ReferenceGenerator.from_limits(plant, mares.thruster_saturation(0.0))


def test_from_limits_takes_the_speed_from_the_depth_row():
    plant = vehicles.mares().linearize(1.0)
    sat = mares.thruster_saturation()
    assert ReferenceGenerator.from_limits(plant, sat) == ReferenceGenerator.from_limits(
        plant, sat, speed=abs(plant.A[4, 3])
    )
    fast = vehicles.mares().linearize(1.5)
    assert abs(fast.A[4, 3]) == pytest.approx(1.5)
    assert ReferenceGenerator.from_limits(fast, sat) != ReferenceGenerator.from_limits(
        fast, sat, speed=1.0
    )


@pytest.mark.parametrize("law", [True, "ramp"])
def test_a_sampled_controller_samples_the_references_of_its_instant(design, law):
    # Starting 1 m above the target altitude, the generator's first update already moves
    # the references: the sampled controller's first command (held over the first period)
    # is the one the continuous controller commands at t = 0, from the same references.
    kw = dict(altitude=3.0, duration=1.0, initial_altitude=4.0, feedforward=law)
    quiet = Altimeter(noise_std=0.0)
    sampled = follow(design, Seabed.flat(), altimeter=quiet, Ts=0.1, **kw)
    continuous = follow(design, Seabed.flat(), altimeter=quiet, **kw)
    assert np.max(abs(continuous.u[0])) > 1.0
    np.testing.assert_allclose(sampled.u[:10], np.tile(continuous.u[0], (10, 1)), atol=1e-9)


def test_follow_needs_a_design_and_a_sweep_a_positive_count(tmp_path, capsys):
    with pytest.raises(BottomFollowingError, match="design must be an EigenstructureDesign"):
        follow(mares.paper_plant(), Seabed.flat(), altitude=2.0, duration=5.0)
    args = ["follow", "--samples", "0", "--out", str(tmp_path / "f")]
    assert main(args) == 1
    assert "--samples must be a positive integer" in capsys.readouterr().err
