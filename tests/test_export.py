"""Export of the sampled controller (JSON, C99): the compiled C controller commands what the
simulation applies, and the JSON form reads back as written."""

from __future__ import annotations

import ctypes
import dataclasses
import json
import shutil
import subprocess

import numpy as np
import pytest

import mares_ea as ea
from mares_ea import cli, mares, vehicles
from mares_ea.export import ExportError, SampledController
from mares_ea.simulate import ANTI_WINDUP_GAIN
from mares_ea.vehicle import STATE_NAMES

TS, DT, T_FINAL = 0.1, 0.01, 40.0
MODEL_TAU = 0.1  # s, the model law's time constant where a test flies it
CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on PATH")


@pytest.fixture(scope="module")
def design() -> ea.EigenstructureDesign:
    return mares.paper_design()


def compiled(files, tmp_path):
    """The exported C controller as a shared object, with its ``init`` and ``step``."""
    so = tmp_path / "controller.so"
    flags = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2", "-fPIC", "-shared"]
    subprocess.run([CC, *flags, "-o", str(so), str(files[1])], check=True)
    lib = ctypes.CDLL(str(so))
    stem = files[1].stem
    return getattr(lib, f"{stem}_init"), getattr(lib, f"{stem}_step")


def run_c(init, step, states, references, n_out):
    ptr = ctypes.POINTER(ctypes.c_double)
    init(None)
    outs = np.zeros((len(states), n_out))
    for k, (x, r) in enumerate(zip(states, references, strict=True)):
        x, r, o = (np.ascontiguousarray(v, dtype=np.float64) for v in (x, r, outs[k]))
        step(x.ctypes.data_as(ptr), r.ctypes.data_as(ptr), o.ctypes.data_as(ptr))
        outs[k] = o
    return outs


@needs_cc
@pytest.mark.parametrize(
    ("on_truth", "limits", "delay"),
    [(False, "thrusters", 0), (True, "thrusters", 0), (False, "box", 1), (False, None, 0)],
)
def test_the_c_controller_commands_what_the_simulation_applies(
    design, tmp_path, on_truth, limits, delay
):
    saturation = {
        "thrusters": mares.thruster_saturation(),
        "box": ea.Saturation.symmetric([40.0, 25.0, 10.0]),
        None: None,
    }[limits]
    truth = vehicles.mares() if on_truth else None
    trim = truth.trim() if truth is not None else None
    reference = mares.scenario("depth_step").reference
    tr = ea.simulate(
        design,
        None,
        reference,
        T_FINAL,
        dt=DT,
        Ts=TS,
        delay=delay,
        saturation=saturation,
        truth=truth,
    )
    assert not tr.diverged
    files = design.export(
        tmp_path / "pitch_depth", "c", Ts=TS, saturation=saturation, trim=trim, delay=delay
    )
    init, step = compiled(files, tmp_path)
    base = design.plant.base.state_names
    cols = [STATE_NAMES.index(s) for s in base] if on_truth else list(range(len(base)))
    k = np.arange(0, len(tr.t) - 1, round(TS / DT))
    q = 4 if limits == "thrusters" else 0
    m = design.plant.n_inputs
    out = run_c(init, step, tr.x[k][:, cols], tr.r[k], m + q)
    # The same operations in the same order: bit for bit, beyond the 1e-12 asked for.
    assert np.array_equal(out[:, :m], tr.u[k])
    if limits is not None:
        # The limits were active, so the saturation path is what was compared.
        assert np.any(tr.u[k] != tr.u_commanded[k])
    if q:
        forces = out[:, m:]
        assert np.all(np.abs(forces) <= mares.THRUSTER_LIMIT)
        P = mares.allocation_matrix()
        np.testing.assert_allclose(forces @ P.T, tr.u[k], rtol=0, atol=1e-12)


def grid_references(reference, tr, k, with_rates):
    """The references at the samples ``k`` as the simulation reads them and, with
    ``with_rates``, followed by the rate of the grid step starting there: ``(r(t_k + dt^-) -
    r(t_k^+)) / dt``, the feedforward's ``r'_k``."""
    t = np.arange(len(tr.t)) * DT
    start = np.column_stack([reference[name](t[k]) for name in tr.output_names])
    assert np.array_equal(start, tr.r[k])
    if not with_rates:
        return start
    end = np.column_stack([reference[name](t[k + 1], side="left") for name in tr.output_names])
    return np.hstack([start, (end - start) / DT])


@needs_cc
@pytest.mark.parametrize(
    ("scenario", "law", "on_truth", "delay", "ff"),
    [
        ("slope", "back_calculation", False, 0, True),
        ("slope", "conditioning", False, 0, True),
        ("depth_step", "back_calculation", False, 0, True),
        ("depth_step", "conditioning", False, 0, True),
        ("slope", "conditioning", True, 1, True),
        ("slope", "back_calculation", False, 0, "ramp"),
        ("depth_step", "conditioning", False, 0, "ramp"),
        ("slope", "conditioning", True, 1, "ramp"),
        ("slope", "back_calculation", False, 0, "model"),
        ("slope", "conditioning", True, 1, "model"),
    ],
)
def test_the_c_controller_with_anti_windup_and_feedforward_commands_what_the_simulation_applies(
    design, tmp_path, scenario, law, on_truth, delay, ff
):
    saturation = mares.thruster_saturation()
    reference = mares.scenario(scenario).reference
    truth = vehicles.mares() if on_truth else None
    options = {
        "Ts": TS,
        "delay": delay,
        "saturation": saturation,
        "anti_windup": law,
        "feedforward": ff,
        "feedforward_tau": MODEL_TAU if ff == "model" else None,
    }
    tr = ea.simulate(design, None, reference, T_FINAL, dt=DT, truth=truth, **options)
    assert not tr.diverged
    trim = None if truth is None else truth.trim()
    init, step = compiled(design.export(tmp_path / "awff", "c", trim=trim, **options), tmp_path)
    k = np.arange(0, len(tr.t) - 1, round(TS / DT))
    base = design.plant.base.state_names
    cols = [STATE_NAMES.index(s) for s in base] if on_truth else list(range(len(base)))
    m, q = design.plant.n_inputs, 4
    out = run_c(init, step, tr.x[k][:, cols], grid_references(reference, tr, k, True), m + q)
    u, forces = out[:, :m], out[:, m:]
    # The limits acted, so the anti-windup correction is part of what was compared.
    assert np.any(tr.u[k] != tr.u_commanded[k])
    # The C controller's ramp part adds Ts r'_k per period where the simulation adds dt r'
    # per step, and its reference model decays by exp(-Ts / tau) per period where the
    # simulation decays by exp(-dt / tau) per step (the scenarios' rates are constant over
    # each period): equal up to the rounding of these sums, so 1e-12 relative to the
    # commands (measured: 7e-14).
    tol = 1e-12 * (1.0 if ff is True else np.abs(tr.u[k]).max())
    if ff is True:
        # The core's own map and gains, summed in its order: bit for bit, beyond the 1e-12
        # asked.
        assert np.array_equal(u, tr.u[k])
    assert np.abs(u - tr.u[k]).max() <= tol
    ctl = SampledController.of(design, trim=trim, **options)
    lim = mares.THRUSTER_LIMIT
    wanted = np.clip(tr.u_commanded[k] @ ctl.pinv.T, -lim, lim)
    assert np.abs(forces - wanted).max() <= tol
    assert np.abs(forces @ mares.allocation_matrix().T - tr.u[k]).max() <= tol
    # The law and the feedforward change the run, so the comparison checks both (the ramp
    # law flies the depth step as no feedforward: against the full law, which does not).
    other_law = {True: {"feedforward": False}, "ramp": {"feedforward": True}}.get(
        ff, {"feedforward": "ramp", "feedforward_tau": None}
    )
    for other in ({"anti_windup": None}, other_law):
        changed = ea.simulate(
            design, None, reference, T_FINAL, dt=DT, truth=truth, **(options | other)
        )
        assert np.abs(changed.u[k] - tr.u[k]).max() > 1e-3


@needs_cc
def test_a_design_without_integrators_or_references_exports_too(tmp_path):
    plant = ea.LinearPlant([[0.0, 1.0], [-1.0, -0.2]], [[0.0], [1.0]])
    d = ea.assign_eigenstructure(plant, eigenvalues=[-1.0, -2.0])
    limits = ea.Saturation.symmetric(0.5)
    tr = ea.simulate(
        d, None, None, 10.0, dt=0.02, x0=[1.0, 0.5], Ts=0.2, delay=2, saturation=limits
    )
    init, step = compiled(
        d.export(tmp_path / "plain", "c", Ts=0.2, saturation=limits, delay=2), tmp_path
    )
    k = np.arange(0, len(tr.t) - 1, 10)
    out = run_c(init, step, tr.x[k], np.zeros((len(k), 0)), 1)
    assert np.any(tr.u[k] != tr.u_commanded[k])
    assert np.array_equal(out, tr.u[k])


@needs_cc
def test_the_c_controller_restarts_from_given_integrators(design, tmp_path):
    init, step = compiled(design.export(tmp_path / "c1", "c", Ts=TS), tmp_path)
    xi0 = np.array([0.3, -0.2])
    tr = ea.simulate(design, None, None, 2.0, dt=DT, Ts=TS, x0=[0.0] * 5 + list(xi0))
    ptr = ctypes.POINTER(ctypes.c_double)
    x, r, o = np.zeros(5), np.zeros(2), np.zeros(3)
    init(xi0.ctypes.data_as(ptr))
    step(x.ctypes.data_as(ptr), r.ctypes.data_as(ptr), o.ctypes.data_as(ptr))
    assert np.array_equal(o, tr.u[0]) and np.any(o != 0)


@pytest.mark.parametrize(
    ("limits", "law", "gain", "feedforward"),
    [
        (None, None, None, False),
        ("box", "back_calculation", 0.75, True),
        ("thrusters", "conditioning", None, True),
        ("thrusters", "back_calculation", None, False),
        ("thrusters", "conditioning", None, "ramp"),
        ("box", "back_calculation", None, "model"),
    ],
)
def test_the_json_export_reads_back_as_written(design, tmp_path, limits, law, gain, feedforward):
    saturation = {
        "thrusters": mares.thruster_saturation(),
        "box": ea.Saturation.symmetric(30.0),
        None: None,
    }[limits]
    v = vehicles.mares()
    path = tmp_path / "controller.json"
    options = {
        "Ts": 0.05,
        "saturation": saturation,
        "trim": v.trim(),
        "delay": 2,
        "anti_windup": law,
        "anti_windup_gain": gain,
        "feedforward": feedforward,
        "feedforward_tau": MODEL_TAU if feedforward == "model" else None,
    }
    design.export(path, **options)
    a = SampledController.of(design, **options)
    b = SampledController.load(path)
    assert (b.anti_windup, b.anti_windup_gain) == (a.anti_windup, a.anti_windup_gain)
    if law == "back_calculation":
        assert b.anti_windup_gain == (ANTI_WINDUP_GAIN if gain is None else gain)
    assert (b.windup is None) == (law is None) and (b.F0 is None) == (not feedforward)
    assert (
        b.feedforward_kind
        == a.feedforward_kind
        == {False: None, True: "full"}.get(feedforward, feedforward)
    )
    assert b.n_reference_inputs == 2 * (2 if feedforward else 1)
    for name in (
        "K",
        "tau0",
        "x_trim",
        "A_int",
        "B_int",
        "G_int",
        "lower",
        "upper",
        "allocation",
        "pinv",
        "windup",
        "F0",
        "F1",
        "N_u2",
        "eigenvalues",
        "requested_eigenvalues",
    ):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None and y is None) or np.array_equal(x, y), name
    assert (b.Ts, b.delay, b.state_names, b.integrator_names) == (
        0.05,
        2,
        ("u", "w", "q", "theta", "z"),
        ("xi_theta", "xi_z"),
    )
    assert np.array_equal(b.plant.A, design.plant.A) and np.array_equal(b.plant.B, design.plant.B)
    assert np.array_equal(b.K, design.K) and np.any(b.tau0 != 0)
    # The file carries everything the C controller is generated from.
    assert b.c_sources("ctl") == a.c_sources("ctl")
    assert b.feedforward_tau == a.feedforward_tau == options["feedforward_tau"]


def test_the_exported_maps_are_the_laws(design):
    nb = design.plant.base.n_states
    K_xi, G_i = design.K[:, nb:], design.plant.G[nb:]
    back = SampledController.of(
        design, Ts=0.1, anti_windup="back_calculation", anti_windup_gain=3.0, feedforward=True
    )
    cond = SampledController.of(design, Ts=0.1, anti_windup="conditioning")
    # The core's SVD may differ from numpy's in the last bits only.
    np.testing.assert_allclose(back.windup, -3.0 * np.linalg.pinv(K_xi), rtol=1e-12, atol=0)
    np.testing.assert_allclose(
        cond.windup, -G_i @ np.linalg.pinv(K_xi @ G_i), rtol=1e-12, atol=1e-18
    )
    ff = ea.feedforward(design)
    assert np.array_equal(back.F0, ff.F0) and np.array_equal(back.F1, ff.F1)
    assert cond.F0 is None and cond.anti_windup_gain is None


def test_a_version_1_file_loads_as_no_anti_windup_and_no_feedforward(design, tmp_path):
    saturation = mares.thruster_saturation()
    a = SampledController.of(design, Ts=0.1, saturation=saturation)
    data = a.to_dict()
    # What version 1 wrote: the same object without the two sections.
    del data["anti_windup"], data["feedforward"]
    (tmp_path / "v1.json").write_text(json.dumps(data | {"version": 1}))
    b = SampledController.load(tmp_path / "v1.json")
    assert (b.anti_windup, b.windup, b.F0, b.F1) == (None, None, None, None)
    assert b.c_sources("ctl") == a.c_sources("ctl")
    # Version 2 requires them.
    (tmp_path / "v2.json").write_text(json.dumps(data))
    with pytest.raises(ExportError, match="malformed mares-ea controller: missing 'anti_windup'"):
        SampledController.load(tmp_path / "v2.json")
    (tmp_path / "v5.json").write_text(json.dumps(data | {"version": 5}))
    with pytest.raises(ExportError, match="version 5; this mares-ea reads version 1 or 2 or 3"):
        SampledController.load(tmp_path / "v5.json")


def test_a_version_2_ramp_feedforward_is_the_full_law(design, tmp_path):
    full = SampledController.of(design, Ts=0.1, feedforward=True)
    data = full.to_dict()
    # Version 2 called the full law "ramp".
    data["feedforward"]["kind"] = "ramp"
    (tmp_path / "v2.json").write_text(json.dumps(data | {"version": 2}))
    b = SampledController.load(tmp_path / "v2.json")
    assert b.feedforward_kind == "full" and b.c_sources("ctl") == full.c_sources("ctl")
    # Version 3's "ramp" is the ramp law, whose C controller integrates the rates.
    (tmp_path / "v3.json").write_text(json.dumps(data | {"version": 3}))
    ramp = SampledController.load(tmp_path / "v3.json")
    assert ramp.feedforward_kind == "ramp" and "ramp[j] +=" in ramp.c_sources("ctl")[1]
    assert ramp.c_sources("ctl") == SampledController.of(
        design, Ts=0.1, feedforward="ramp"
    ).c_sources("ctl")
    # Version 3 had no model law.
    model = SampledController.of(design, Ts=0.1, feedforward="model", feedforward_tau=0.1)
    data = model.to_dict()
    (tmp_path / "v3m.json").write_text(json.dumps(data | {"version": 3}))
    with pytest.raises(ExportError, match="unknown feedforward kind 'model'"):
        SampledController.load(tmp_path / "v3m.json")
    data["feedforward"]["tau"] = -1.0
    (tmp_path / "v4.json").write_text(json.dumps(data))
    with pytest.raises(ExportError, match="the model law's tau must be a positive finite"):
        SampledController.load(tmp_path / "v4.json")


def test_bad_anti_windup_and_feedforward_are_typed_errors(design, tmp_path):
    path = tmp_path / "c"
    bad = [
        ({"anti_windup": "clamp"}, "anti_windup must be None, 'back_calculation' or"),
        ({"anti_windup_gain": 1.0}, "anti_windup_gain needs an anti-windup law"),
        ({"anti_windup": "back_calculation", "anti_windup_gain": -1.0}, "finite and >= 0"),
        ({"anti_windup": "back_calculation", "anti_windup_gain": "2"}, "must be a number"),
        ({"anti_windup": "conditioning", "anti_windup_gain": 1.0}, "conditioning' has no gain"),
        ({"feedforward": "yes"}, "feedforward must be True, False, 'ramp', 'model' or a"),
        ({"feedforward": "model"}, "feedforward='model' needs feedforward_tau"),
        ({"feedforward": True, "feedforward_tau": 0.1}, "not of feedforward=True"),
    ]
    for options, message in bad:
        with pytest.raises(ExportError, match=message):
            design.export(path, "c", Ts=0.1, **options)
    # A feedforward for another plant, and a plant whose output cannot be held.
    spring = ea.LinearPlant([[0.0, 1.0], [-1.0, -0.2]], [[0.0], [1.0]], ["p", "v"], ["F"])
    foreign = ea.feedforward(ea.augment_integrators(spring, ["p"]), np.zeros((1, 3)))
    with pytest.raises(ExportError, match="the feedforward is for 2 plant states"):
        design.export(path, "c", Ts=0.1, feedforward=foreign)
    # b' = 0 whatever the input: b can sit at a constant, never follow a ramp.
    held = ea.LinearPlant([[-1.0, 0.0], [0.0, 0.0]], [[1.0], [0.0]], ["a", "b"], ["F"])
    none = np.zeros(3, dtype=complex)
    stuck = dataclasses.replace(
        design,
        plant=ea.augment_integrators(held, ["b"]),
        K=np.zeros((1, 3)),
        eigenvalues=none,
        requested_eigenvalues=none,
    )
    with pytest.raises(ExportError, match=r"output 0 \(b\) cannot be held at a constant rate"):
        stuck.export(path, "c", Ts=0.1, feedforward=True)
    # Malformed sections of a version-2 file.
    design.export(tmp_path / "ok.json", Ts=0.1, anti_windup="back_calculation", feedforward=True)
    good = json.loads((tmp_path / "ok.json").read_text())
    for section, change, message in [
        ("anti_windup", {"law": "clamp"}, "unknown anti-windup law 'clamp'"),
        ("anti_windup", {"gain": -1.0}, "gain must be finite and >= 0"),
        ("anti_windup", {"map": [[0.0]]}, "map must have shape"),
        ("feedforward", {"kind": "other"}, "unknown feedforward kind 'other'"),
        ("feedforward", {"F1": [[1.0]]}, "F1 must have shape"),
    ]:
        data = json.loads(json.dumps(good))
        data[section] |= change
        (tmp_path / "bad.json").write_text(json.dumps(data))
        with pytest.raises(ExportError, match=message):
            SampledController.load(tmp_path / "bad.json")


def test_bad_exports_are_typed_errors(design, tmp_path):
    path = tmp_path / "c"
    with pytest.raises(ExportError, match="sampled controller: pass the control period Ts"):
        design.export(path, "c")
    for Ts in (0.0, -0.1, float("nan"), float("inf"), "0.1"):
        with pytest.raises(ExportError, match="Ts must be a positive finite"):
            design.export(path, "c", Ts=Ts)
    with pytest.raises(ExportError, match="unknown export format 'xml'"):
        design.export(path, "xml", Ts=0.1)  # type: ignore[arg-type]
    with pytest.raises(ExportError, match="delay must be a whole number"):
        design.export(path, Ts=0.1, delay=-1)
    with pytest.raises(ExportError, match="bounds for 3 inputs"):
        design.export(path, Ts=0.1, saturation=ea.Saturation.symmetric([1.0, 2.0]))
    with pytest.raises(ExportError, match="allocation has 2 rows"):
        design.export(path, Ts=0.1, saturation=ea.Saturation.actuators(np.eye(2), 1.0))
    with pytest.raises(ExportError, match="full row rank"):
        design.export(path, Ts=0.1, saturation=ea.Saturation.actuators(np.ones((3, 4)), 1.0))
    with pytest.raises(ExportError, match="C identifier"):
        design.export(tmp_path / "2-bad", "c", Ts=0.1)
    assert issubclass(ExportError, ea.MaresEaError) and issubclass(ExportError, ValueError)
    (tmp_path / "other.json").write_text('{"format": "mares-ea-design"}')
    with pytest.raises(ExportError, match="not a mares-ea controller"):
        SampledController.load(tmp_path / "other.json")
    design.export(tmp_path / "ok.json", Ts=0.1)
    text = (tmp_path / "ok.json").read_text().replace('"Ts": 0.1', '"Ts": -1')
    (tmp_path / "bad.json").write_text(text)
    with pytest.raises(ExportError, match="Ts must be a positive"):
        SampledController.load(tmp_path / "bad.json")


@needs_cc
def test_the_command_line_exports_a_saved_design(design, tmp_path, capsys):
    design.save(tmp_path / "design.json")
    common = ["export", "--design", str(tmp_path / "design.json"), "--Ts", "0.1"]
    assert cli.main([*common, "--format", "c", "--out", str(tmp_path / "ctl"), "--thrusters"]) == 0
    compiled([tmp_path / "ctl.h", tmp_path / "ctl.c"], tmp_path)
    thrusters = SampledController.of(design, Ts=0.1, saturation=mares.thruster_saturation())
    header, source = thrusters.c_sources("ctl")
    assert (tmp_path / "ctl.h").read_text() == header and (tmp_path / "ctl.c").read_text() == source
    assert cli.main([*common, "--format", "json", "--out", str(tmp_path / "ctl.json")]) == 0
    assert SampledController.load(tmp_path / "ctl.json").n_actuators == 0
    delayed = tmp_path / "delayed.json"
    assert cli.main([*common, "--format", "json", "--out", str(delayed), "--delay", "2"]) == 0
    assert SampledController.load(delayed).delay == 2
    for law, extra in (("conditioning", []), ("back_calculation", ["--anti-windup-gain", "0.5"])):
        flags = ["--thrusters", "--feedforward", "--anti-windup", law, *extra]
        out = tmp_path / f"{law}.json"
        assert cli.main([*common, "--format", "json", "--out", str(out), *flags]) == 0
        got = SampledController.load(out)
        want = SampledController.of(
            design,
            Ts=0.1,
            saturation=mares.thruster_saturation(),
            anti_windup=law,
            anti_windup_gain=0.5 if extra else None,
            feedforward=True,
        )
        assert got.c_sources("ctl") == want.c_sources("ctl")
        assert (got.anti_windup, got.anti_windup_gain) == (law, 0.5 if extra else None)
    ramp = tmp_path / "ramp.json"
    assert cli.main([*common, "--format", "json", "--out", str(ramp), "--feedforward", "ramp"]) == 0
    assert SampledController.load(ramp).feedforward_kind == "ramp"
    model = tmp_path / "model.json"
    flags = ["--feedforward", "model", "--feedforward-tau", "0.25"]
    assert cli.main([*common, "--format", "json", "--out", str(model), *flags]) == 0
    got = SampledController.load(model)
    assert (got.feedforward_kind, got.feedforward_tau) == ("model", 0.25)
    assert "wrote" in capsys.readouterr().err
    # The model law without its time constant: an error message, exit status 1.
    flags = ["--feedforward", "model"]
    assert cli.main([*common, "--format", "json", "--out", str(model), *flags]) == 1
    assert "--feedforward model needs --feedforward-tau" in capsys.readouterr().err
    assert (
        cli.main(
            [
                "export",
                "--design",
                str(tmp_path / "design.json"),
                "--format",
                "c",
                "--out",
                str(tmp_path / "x"),
                "--Ts",
                "-1",
            ]
        )
        == 1
    )
    assert "error: --Ts, the control period, must be a positive" in capsys.readouterr().err
    gain_alone = [*common, "--format", "c", "--out", str(tmp_path / "y"), "--anti-windup-gain", "1"]
    assert cli.main(gain_alone) == 1
    assert (
        "error: --anti-windup-gain needs an anti-windup law: pass --anti-windup back_calculation"
        in capsys.readouterr().err
    )
    # A path that cannot be written: said as a Unix tool says it, exit status 1.
    missing = tmp_path / "no" / "such" / "dir" / "ctl.json"
    assert cli.main([*common, "--format", "json", "--out", str(missing)]) == 1
    assert capsys.readouterr().err == (
        f"mares-ea export: error: {missing}: No such file or directory\n"
    )


def test_the_command_line_does_not_export_over_its_design(design, tmp_path, capsys):
    path = tmp_path / "design.json"
    design.save(path)
    before = path.read_bytes()
    args = ["export", "--design", str(path), "--Ts", "0.1", "--format", "json", "--out", str(path)]
    with pytest.raises(SystemExit) as exc:
        cli.main(args)
    assert exc.value.code == 2
    assert "is the --design file; give another name" in capsys.readouterr().err
    assert path.read_bytes() == before
