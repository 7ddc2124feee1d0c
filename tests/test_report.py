"""Tests of mares_ea.report and the command line."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np

from mares_ea.cli import main
from mares_ea.report import reproduce


def test_reproduce_writes_report_metrics_and_figures(tmp_path):
    out = tmp_path / "rep"
    assert main(["reproduce", "--out", str(out)]) == 0
    for name in (
        "fig3_depth_step.png",
        "fig4_slope_states.png",
        "fig5_slope_errors.png",
        "eigenvalues.png",
        "saturated_depth_step.png",
        "saturated_slope.png",
    ):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["runs"]["slope"]["paper"]["overshoot_z"] < 0.1
    assert abs(metrics["runs"]["slope"]["second_integrator"]["ramp_end_error_z"]) < 1e-4
    text = (out / "report.md").read_text()
    assert "no overshoot in depth" in text and "second depth integrator" in text


def test_design_command_prints_report(capsys):
    assert main(["design"]) == 0
    assert "tied by the 'xi_theta' row" in capsys.readouterr().out


def test_module_entry_point_and_errors():
    r = subprocess.run(
        [sys.executable, "-m", "mares_ea", "--version"], capture_output=True, text=True
    )
    assert r.returncode == 0 and "mares-ea" in r.stdout
    r = subprocess.run([sys.executable, "-m", "mares_ea", "nope"], capture_output=True, text=True)
    assert r.returncode == 2 and "invalid choice" in r.stderr


def test_cli_quiet_on_closed_pipe():
    # The reader closes its end before the command writes (it is still importing), so the
    # first write meets a broken pipe, as with `mares-ea design | head -0`.
    proc = subprocess.Popen(
        [sys.executable, "-m", "mares_ea", "design"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141
    assert "Broken pipe" not in err and "Traceback" not in err


def test_reproduce_shows_the_robust_variant_beside_the_paper_design(tmp_path):
    metrics = reproduce(tmp_path, samples=50)
    paper, robust = metrics["design"], metrics["robust_design"]
    assert paper["free"] == "min_norm" and robust["free"] == "robust"
    assert robust["condition_number"] <= paper["condition_number"]
    assert robust["gain_norm"] > 0 and robust["converged"]
    np.testing.assert_allclose(robust["residuals"], paper["residuals"], rtol=0, atol=1e-9)
    for scenario in ("depth_step", "slope"):
        run = metrics["runs"][scenario]["robust"]
        for key in ("overshoot_z", "settling_time_z", "peak_X", "peak_Z", "peak_M"):
            assert key in run, (scenario, key)
    assert "ramp_end_error_z" in metrics["runs"]["slope"]["robust"]
    text = (tmp_path / "report.md").read_text()
    assert "## Beside the paper: the remaining freedom spent on conditioning" in text
    assert (
        f"| `cond(V)` | {paper['condition_number']:.3g} | {robust['condition_number']:.3g} |"
        in text
    )


def test_reproduce_flies_the_designs_on_the_nonlinear_mares(tmp_path):
    from mares_ea import report

    metrics = reproduce(tmp_path, samples=200)
    sign = metrics["sign"]
    # The paper's plant and the vehicle's linearisation differ in the sign of A[z, theta].
    assert sign["depth_row_paper"] == 1.0 and sign["depth_row_consistent"] == -1.0
    # The paper's gain on the consistent plant: two complex pairs (measured damping 0.65).
    assert len(sign["complex_pair_damping"]) == 2
    assert 0.6 < min(sign["complex_pair_damping"]) < 0.7
    consistent = report.consistent_design()
    assert consistent.plant.A[4, 3] == -1.0
    runs = metrics["runs"]["depth_step"]
    for label in ("nonlinear", "nonlinear_saturated", "consistent", "consistent_nonlinear"):
        assert label in runs
    # The same design on the vehicle differs from the linear model: a finding, not a copy.
    assert runs["nonlinear"]["overshoot_z"] != runs["paper"]["overshoot_z"]
    # The sign shows at any step size, the nonlinearity only as the step grows.
    amp = metrics["step_amplitudes"]
    assert min(amp["paper"]) > 1.0
    assert amp["consistent"][0] < 0.1 < amp["consistent"][-1]
    assert amp["consistent"] == sorted(amp["consistent"])
    mc = metrics["nonlinear_monte_carlo"]
    for key in ("depth_step/paper", "depth_step/consistent", "slope/paper", "slope/paper_linear"):
        assert mc[key]["n_physical"] == 200, key
    # Measured: the linear model keeps the claim in most samples, the vehicle in almost none.
    assert mc["depth_step/paper_linear"]["probability_no_overshoot_z"] > 0.9
    assert mc["depth_step/paper"]["probability_no_overshoot_z"] < 0.1
    text = (tmp_path / "report.md").read_text()
    assert "## On the nonlinear MARES (the truth model)" in text
    # Towards the vehicle, measured: at Ts = 0.1 s the feedforward removes the ramp error,
    # anti-windup the 10 N thrusters' windup (issue 13's targets), and the slope's hold
    # after the ramp is beyond the thrusters on the vehicle.
    tv = metrics["towards_vehicle"]
    slope = {v: tv[f"linear/paper/unlimited/slope/{v}"] for v in ("paper", "feedforward")}
    assert abs(slope["paper"]["ramp_end_error_z"]) > 0.3
    assert abs(slope["feedforward"]["ramp_end_error_z"]) <= 0.01
    assert slope["feedforward"]["ramp_error_z"] <= 0.05
    step = {v: tv[f"linear/paper/10 N/depth_step/{v}"] for v in ("paper", "anti_windup", "both")}
    assert step["paper"]["overshoot_z"] > 50 and math.isinf(step["paper"]["settling_time_z"])
    for v in ("anti_windup", "both"):
        assert step[v]["overshoot_z"] <= 5 and step[v]["settling_time_z"] <= 20, v
    ramp = tv["linear/paper/unlimited/slope/both_ramp"]
    assert abs(ramp["ramp_end_error_z"]) <= 0.01 and ramp["overshoot_theta"] < 3
    # No ramp in the depth step: the ramp law flies it as the feedback alone (NaN: the
    # pitch reference does not change).
    same = tv["linear/paper/unlimited/depth_step/both_ramp"]
    paper = tv["linear/paper/unlimited/depth_step/paper"]
    assert same.keys() == paper.keys()
    assert all(same[k] == paper[k] or (math.isnan(same[k]) and math.isnan(paper[k])) for k in same)
    assert tv["slope_hold_force"] > 20
    # The model law meets the slope targets continuous (issue 13's overshoot target).
    model = tv["model_law/continuous"]
    assert max(model["overshoot_z"], model["overshoot_theta"]) <= 0.5
    assert abs(model["ramp_end_error_z"]) <= 0.01 and model["ramp_error_z"] <= 0.05
    assert "`feedforward='model'`" in text
    assert "## Towards the vehicle" in text and "{" not in text.split("## Towards")[1]
    assert "## Monte Carlo on the nonlinear MARES" in text
    assert "{" not in text and "}" not in text  # every placeholder filled
    assert (tmp_path / "nonlinear_slope.png").stat().st_size > 0
