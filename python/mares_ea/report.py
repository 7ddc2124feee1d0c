"""The paper reproduction: ``mares-ea reproduce --out DIR``.

Designs the paper's controller, simulates its Section 5 scenarios, checks its claims with
numbers, shows beside it the robust variant (``free="robust"``: the freedom left by the fit
spent on conditioning), goes beyond it (a second depth integrator, the paper's future work;
the 10 N thruster limits), flies the design and its redesign on the consistent linearisation
on the nonlinear MARES (single runs and a Monte Carlo over its hydrodynamic coefficients),
flies the controller as the vehicle's computer would run it (sampled, with anti-windup and
ramp feedforward: "Towards the vehicle") and writes ``report.md``, ``metrics.json`` and PNG
figures.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import mares, vehicles
from .eigenstructure import EigenstructureDesign, assign_eigenstructure
from .montecarlo import SweepSummary, monte_carlo
from .plant import augment_integrators
from .reference import Reference
from .simulate import Trajectory, simulate

__all__ = [
    "NO_OVERSHOOT_TOLERANCE",
    "consistent_design",
    "reproduce",
    "second_integrator_design",
]

NO_OVERSHOOT_TOLERANCE = 0.1
"""Overshoot (% of the reference change) below which a response counts as overshoot-free
(numerical rounding of a monotone response gives ~1e-12 %)."""

SECOND_INTEGRATOR_EIGENVALUE = -1.2
"""The eigenvalue added for the second depth integrator (chosen among -1, -1.2, -2.2, -4 as
the one with the least pitch overshoot on the slope; see report)."""


def second_integrator_design() -> EigenstructureDesign:
    """The paper's future work: a second integrator on depth (``xi2_z' = xi_z``).

    Table 2 eigenvalues plus :data:`SECOND_INTEGRATOR_EIGENVALUE`, Table 3 eigenvectors with
    the new state free, the new column free.
    """
    plant = augment_integrators(mares.diving_model(), {"theta": 1, "z": 2})
    desired = np.full((8, 8), complex(np.nan, 0.0))
    desired[:7, :7] = mares.PAPER_EIGENVECTORS
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return assign_eigenstructure(
            plant,
            eigenvalues=np.r_[mares.PAPER_EIGENVALUES, SECOND_INTEGRATOR_EIGENVALUE],
            desired=desired,
            free="min_norm",
        )


def consistent_design() -> EigenstructureDesign:
    """The paper's Table 2/3 design redone on the nonlinear MARES's own linearisation at
    ``u0 = 1 m/s`` (:meth:`~mares_ea.vehicle.Vehicle.linearize`), whose depth row is Fossen's
    ``z' = w - u0 theta`` instead of the paper's ``+u0 theta``; least squares with
    ``free="min_norm"``, as the paper design."""
    plant = augment_integrators(vehicles.mares().linearize(), ["theta", "z"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return assign_eigenstructure(
            plant,
            eigenvalues=mares.PAPER_EIGENVALUES,
            desired=mares.PAPER_EIGENVECTORS,
            free="min_norm",
        )


def _design_summary(design: EigenstructureDesign) -> dict[str, Any]:
    """What the report compares between designs: gain size, conditioning, fit."""
    return {
        "free": design.free,
        "gain_norm": float(np.linalg.norm(design.K, 2)),
        "condition_number": design.condition_number,
        "initial_condition_number": design.initial_condition_number,
        "iterations": design.iterations,
        "converged": design.converged,
        "residuals": design.residuals.tolist(),
    }


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else ("inf" if v > 0 else "-inf" if v < 0 else None)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def _plot_states(tr: Trajectory, path: Path, title: str) -> None:
    import matplotlib.pyplot as plt

    names = ["u", "w", "q", "theta", "z"]
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 9), sharex=True)
    units = {"u": "m/s", "w": "m/s", "q": "rad/s", "theta": "rad", "z": "m"}
    for ax, name in zip(axes, names, strict=True):
        ax.plot(tr.t, tr.state(name), label=name)
        if name in tr.output_names:
            ax.plot(tr.t, tr.r[:, tr.output_names.index(name)], "--", label=f"r_{name}")
        ax.set_ylabel(f"{name} [{units[name]}]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="right", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_errors(trajectories: dict[str, Trajectory], path: Path, title: str) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for label, tr in trajectories.items():
        for ax, name in zip(axes, ("theta", "z"), strict=True):
            ax.plot(tr.t, tr.error[:, tr.output_names.index(name)], label=label)
    axes[0].set_ylabel("pitch error r - theta [rad]")
    axes[1].set_ylabel("depth error r - z [m]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_eigenvalues(design: EigenstructureDesign, path: Path) -> None:
    import matplotlib.pyplot as plt

    # All three sets are real: one row each, real parts on the x axis.
    rows = [
        ("eig(A - BK), this design", np.linalg.eigvals(design.closed_loop).real, "x"),
        ("Table 2 'obtained' (paper)", mares.PAPER_OBTAINED_EIGENVALUES, "s"),
        ("Table 2 desired", mares.PAPER_EIGENVALUES.real, "o"),
    ]
    fig, ax = plt.subplots(figsize=(7, 2.8))
    for k, (label, values, marker) in enumerate(rows):
        ax.plot(values, np.full(len(values), k), marker, ms=9, mfc="none", label=label)
    ax.set_yticks(range(len(rows)), [r[0] for r in rows])
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.set_xlabel("Re(lambda) [1/s]  (all eigenvalues are real)")
    ax.grid(True, axis="x", alpha=0.3)
    ax.set_title("Closed-loop eigenvalues")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fmt(v: float, digits: int = 3) -> str:
    if isinstance(v, float) and math.isnan(v):
        return "n/a"
    if isinstance(v, float) and math.isinf(v):
        return "not settled"
    return f"{v:.{digits}g}"


def _with_unit(v: float, unit: str) -> str:
    return _fmt(v) + (unit if math.isfinite(v) else "")


def _pct(v: float) -> str:
    return "n/a (reference constant)" if math.isnan(v) else f"{_fmt(v)} %"


MONTE_CARLO_SAMPLES = 1000
"""Samples per scenario and design of the reproduction's sweeps on the nonlinear MARES."""


def reproduce(out: str | Path, samples: int = MONTE_CARLO_SAMPLES) -> dict[str, Any]:
    """Write the reproduction to ``out`` (created if needed); returns the metrics written to
    ``metrics.json``. ``samples`` per scenario and design in the Monte Carlo sweeps on the
    nonlinear MARES (seed 0)."""
    import matplotlib

    matplotlib.use("Agg")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)

    design = mares.paper_design()
    robust = mares.paper_design(free="robust")
    design2 = second_integrator_design()
    consistent = consistent_design()
    vehicle = vehicles.mares()
    sat = mares.thruster_saturation()
    runs: dict[str, dict[str, Trajectory]] = {}
    for name in mares.SCENARIOS:
        sc = mares.scenario(name)
        runs[name] = {
            "paper": simulate(design, None, sc.reference, sc.t_final),
            "robust": simulate(robust, None, sc.reference, sc.t_final),
            "second_integrator": simulate(design2, None, sc.reference, sc.t_final),
            "saturated": simulate(design, None, sc.reference, sc.t_final, saturation=sat),
            "nonlinear": simulate(design, None, sc.reference, sc.t_final, truth=vehicle),
            "nonlinear_saturated": simulate(
                design, None, sc.reference, sc.t_final, truth=vehicle, saturation=sat
            ),
            "consistent": simulate(consistent, None, sc.reference, sc.t_final),
            "consistent_nonlinear": simulate(
                consistent, None, sc.reference, sc.t_final, truth=vehicle
            ),
            "consistent_nonlinear_saturated": simulate(
                consistent, None, sc.reference, sc.t_final, truth=vehicle, saturation=sat
            ),
        }

    _plot_states(
        runs["depth_step"]["paper"],
        out / "fig3_depth_step.png",
        "Depth step of +1 m at t = 1 s (paper Fig. 3)",
    )
    _plot_states(
        runs["slope"]["paper"],
        out / "fig4_slope_states.png",
        "15-degree slope: pitch step + depth ramp (paper Fig. 4)",
    )
    _plot_errors(
        {
            "paper design": runs["slope"]["paper"],
            "second depth integrator": runs["slope"]["second_integrator"],
        },
        out / "fig5_slope_errors.png",
        "Tracking errors on the slope (paper Fig. 5)",
    )
    _plot_eigenvalues(design, out / "eigenvalues.png")
    _plot_states(
        runs["depth_step"]["saturated"],
        out / "saturated_depth_step.png",
        "Depth step with 10 N thruster limits",
    )
    _plot_states(
        runs["slope"]["saturated"], out / "saturated_slope.png", "Slope with 10 N thruster limits"
    )
    _plot_states(
        runs["slope"]["nonlinear"],
        out / "nonlinear_slope.png",
        "The paper's design on the nonlinear MARES: slope",
    )

    metrics = {
        "design": _design_summary(design)
        | {
            "requested_eigenvalues": design.requested_eigenvalues.real.tolist(),
            "achieved_eigenvalues": design.eigenvalues.real.tolist(),
            "max_eigenvalue_error": float(
                np.max(np.abs(design.eigenvalues - design.requested_eigenvalues))
            ),
            "paper_obtained_eigenvalues": mares.PAPER_OBTAINED_EIGENVALUES.tolist(),
            "K": design.K.tolist(),
        },
        "robust_design": _design_summary(robust) | {"K": robust.K.tolist()},
        "second_integrator_design": {
            "eigenvalues": design2.eigenvalues.real.tolist(),
            "condition_number": design2.condition_number,
        },
        "sign": _sign_finding(design, consistent),
        "step_amplitudes": _step_amplitudes({"paper": design, "consistent": consistent}, vehicle),
        "nonlinear_monte_carlo": _nonlinear_monte_carlo(
            {"paper": design, "consistent": consistent}, vehicle, samples
        ),
        "towards_vehicle": _towards_vehicle(design, consistent, vehicle, sat),
        "consistent_design": _design_summary(consistent) | {"K": consistent.K.tolist()},
        "runs": {
            sc: {
                label: tr.metrics().flat() | {"diverged": tr.diverged} for label, tr in trs.items()
            }
            for sc, trs in runs.items()
        },
    }
    (out / "metrics.json").write_text(json.dumps(_json_safe(metrics), indent=2) + "\n")
    (out / "report.md").write_text(
        _report_text(design, robust, design2, runs)
        + _nonlinear_text(metrics["sign"], consistent, runs, metrics["step_amplitudes"])
        + _monte_carlo_text(metrics["nonlinear_monte_carlo"], samples)
        + _towards_vehicle_text(metrics["towards_vehicle"])
    )
    return metrics


def _table(
    header: str,
    columns: Mapping[str, str],
    rows: Sequence[tuple[str, Callable[[str], str]]],
) -> list[str]:
    """A markdown table with ``columns`` (key: heading); one row per ``(name, cell)``, where
    ``cell(key)`` gives the row's entry in that column."""
    return [
        f"| {header} | " + " | ".join(columns.values()) + " |",
        "|---|" + "---|" * len(columns),
        *(f"| {name} | " + " | ".join(cell(c) for c in columns) + " |" for name, cell in rows),
    ]


def _report_text(
    design: EigenstructureDesign,
    robust: EigenstructureDesign,
    design2: EigenstructureDesign,
    runs: dict[str, dict[str, Trajectory]],
) -> str:
    tol = NO_OVERSHOOT_TOLERANCE
    m = {sc: {k: tr.metrics() for k, tr in trs.items()} for sc, trs in runs.items()}
    step, slope = m["depth_step"]["paper"], m["slope"]["paper"]

    def out(sc: str, name: str, key: str, unit: str) -> Callable[[str], str]:
        return lambda run: _with_unit(m[sc][run].outputs[name][key], unit)

    designs = {"paper": design, "robust": robust}

    def peak(sc: str, name: str) -> Callable[[str], str]:
        return lambda run: _fmt(m[sc][run].inputs[name]["peak"])

    ok = lambda cond: "**holds**" if cond else "**does not hold**"  # noqa: E731
    tr_slope = runs["slope"]["paper"]
    ramp = (tr_slope.t > 10.0) & (tr_slope.t <= 20.0)
    pitch_ramp_err = float(
        np.max(np.abs(tr_slope.error[ramp, tr_slope.output_names.index("theta")]))
    )
    err = float(np.max(np.abs(design.eigenvalues - design.requested_eigenvalues)))
    lines = [
        "# Reproduction of the MARES pitch-depth EA controller",
        "",
        "Generated by `mares-ea reproduce`. Model: the paper's `A` (eq. 21) verbatim; `B` "
        "reconstructed from estimated masses (the paper does not give it; see "
        "`mares.MaresParameters.PROVENANCE`). Feedback `u = -K x` (the paper's `K` is the "
        "negative of ours). RK4, dt = 0.01 s.",
        "",
        "## Eigenvalues (Table 2)",
        "",
        "| | " + " | ".join(f"l{i + 1}" for i in range(7)) + " |",
        "|---|" + "---|" * 7,
        "| desired | " + " | ".join(f"{v.real:g}" for v in design.requested_eigenvalues) + " |",
        "| paper 'obtained' | "
        + " | ".join(f"{v:.2f}" for v in mares.PAPER_OBTAINED_EIGENVALUES)
        + " |",
        "| this design | " + " | ".join(f"{v.real:.6f}" for v in design.eigenvalues) + " |",
        "",
        f"A full-state EA assigns the eigenvalues exactly (max error {err:.1e}); the paper's "
        "-4.58 and -1.71 cannot come from `K = U V^-1` with full-state feedback (see "
        "docs/paper-design.md). Eigenvector residuals per column: "
        + ", ".join(f"{r:.3f}" for r in design.residuals)
        + " (columns 1, 2, 6, 7 ask for entries tied by an integrator row). Eigenvector "
        f"condition number {design.condition_number:.0f}. See `eigenvalues.png`.",
        "",
        "## The paper's claims, checked",
        "",
        "| claim | measured | verdict |",
        "|---|---|---|",
        f"| no overshoot in depth, depth step (Fig. 3) | {_pct(step.outputs['z']['overshoot'])} | "
        f"{ok(step.outputs['z']['overshoot'] < tol)} |",
        f"| no overshoot in depth, slope (Fig. 4) | {_pct(slope.outputs['z']['overshoot'])} | "
        f"{ok(slope.outputs['z']['overshoot'] < tol)} |",
        f"| no overshoot in pitch, slope (Fig. 4) | {_pct(slope.outputs['theta']['overshoot'])} | "
        f"{ok(slope.outputs['theta']['overshoot'] < tol)} |",
        f"| zero steady pitch error, slope (Fig. 5) | {_fmt(abs(slope.outputs['theta']['steady_state_error']))} rad "
        f"at 40 s | {ok(abs(slope.outputs['theta']['steady_state_error']) < 1e-3)} |",
        f"| zero pitch error during the ramp (Fig. 5) | max {_fmt(pitch_ramp_err)} rad for "
        f"10 s < t <= 20 s | {ok(pitch_ramp_err < 1e-3)} |",
        f"| depth error during the ramp below 0.25 m (Fig. 5) | max {_fmt(slope.outputs['z']['max_error'])} m, "
        f"{_fmt(abs(slope.outputs['z']['ramp_end_error']))} m at the ramp end | "
        f"{ok(slope.outputs['z']['max_error'] < 0.25)} |",
        "",
        f"Overshoot counts as absent below {tol} % of the reference change. Depth-step coupling "
        f"into pitch: max |theta| = {_fmt(step.outputs['theta']['max_error'])} rad. Depth rise "
        f"time {_fmt(step.outputs['z']['rise_time'])} s, settling (2 %) "
        f"{_fmt(step.outputs['z']['settling_time'])} s. Peak generalised forces on the slope: "
        + ", ".join(f"{k} {_fmt(v['peak'])}" for k, v in slope.inputs.items())
        + " (N, N, N m). Figures: `fig3_depth_step.png`, `fig4_slope_states.png`, "
        "`fig5_slope_errors.png`.",
        "",
        "Two claims differ in number. The depth ramp also pulls pitch off its reference "
        "while the ramp lasts (the depth integrator's demand couples into pitch through "
        "the achieved eigenvectors), and the steady error of a one-integrator loop to a "
        "ramp depends on the gain, hence on `B`, which we had to reconstruct; with our `B` "
        "both errors are larger than the paper shows. The qualitative claims (bounded errors "
        "during the ramp that vanish when it ends, no overshoot) hold.",
        "",
        "## Beside the paper: the remaining freedom spent on conditioning",
        "",
        '`mares.paper_design(free="robust")`: the same eigenvalues and the same '
        "least-squares fit of Table 3 (residuals equal to the paper design's within "
        f"{float(np.max(np.abs(robust.residuals - design.residuals))):.0e}); where the fit "
        "leaves freedom (see docs/paper-design.md) the columns are chosen to make the "
        f"eigenvector matrix well conditioned, {robust.iterations} sweeps, "
        f"{'converged' if robust.converged else 'not converged'}. `cond(V)` measures how "
        "far perturbations of the model move the eigenvalues, not actuator effort: compare "
        "the gains and the peak forces with the 10 N thrusters.",
        "",
        *_table(
            "design",
            {"paper": 'paper (`free="min_norm"`)', "robust": '`free="robust"`'},
            [
                ("gain, 2-norm of K", lambda run: _fmt(float(np.linalg.norm(designs[run].K, 2)))),
                ("`cond(V)`", lambda run: _fmt(designs[run].condition_number)),
                ("depth step: depth overshoot", out("depth_step", "z", "overshoot", " %")),
                ("depth step: depth settling (2 %)", out("depth_step", "z", "settling_time", " s")),
                (
                    "depth step: max pitch (coupling)",
                    out("depth_step", "theta", "max_error", " rad"),
                ),
                ("slope: depth overshoot", out("slope", "z", "overshoot", " %")),
                ("slope: pitch overshoot", out("slope", "theta", "overshoot", " %")),
                ("slope: pitch settling (2 %)", out("slope", "theta", "settling_time", " s")),
                ("slope: depth error at the ramp end", out("slope", "z", "ramp_end_error", " m")),
                *(
                    (f"{sc_label}: peak {name} [{unit}]", peak(sc, name))
                    for sc, sc_label in (("depth_step", "depth step"), ("slope", "slope"))
                    for name, unit in (("X", "N"), ("Z", "N"), ("M", "N m"))
                ),
            ],
        ),
        "",
        "## Beyond the paper: a second depth integrator (its future work)",
        "",
        f"States `[u, w, q, theta, z, xi_theta, xi_z, xi2_z]`, `xi2_z' = xi_z`; eigenvalues "
        f"Table 2 plus {SECOND_INTEGRATOR_EIGENVALUE}, Table 3 eigenvectors (new entries free), "
        f"condition number {design2.condition_number:.0f}.",
        "",
        *_table(
            "slope scenario",
            {"paper": "one integrator (paper)", "second_integrator": "two integrators"},
            [
                ("depth error at the ramp end", out("slope", "z", "ramp_end_error", " m")),
                ("max depth error", out("slope", "z", "max_error", " m")),
                ("depth overshoot", out("slope", "z", "overshoot", " %")),
                ("pitch overshoot", out("slope", "theta", "overshoot", " %")),
                ("depth-step overshoot", out("depth_step", "z", "overshoot", " %")),
            ],
        ),
        "",
        "The second integrator removes the ramp error, but it **cannot** keep the no-overshoot "
        "property, whatever the eigenstructure: at equilibrium `xi2_z' = xi_z = 0`, so "
        "`xi_z(inf) - xi_z(0) = integral of (r_z - z) dt = 0`. After a depth step or a ramp "
        "that stops, the error must change sign, i.e. depth overshoots. Removing the ramp "
        "error without overshoot needs a two-degree-of-freedom structure (reference "
        "feedforward of the ramp rate), not more integral action; that is not implemented "
        "here.",
        "",
        "## With the 10 N thruster limits",
        "",
        "Each of the 4 thrusters limited to 10 N (allocation `X = F1 + F2`, `Z = F3 + F4`, "
        "`M = l_v (F3 - F4)`); the commanded generalised force is allocated with minimum norm, "
        "each thruster clipped.",
        "",
        "| scenario | depth overshoot | pitch overshoot | depth error at the end | depth settled? | time saturated (Z) |",
        "|---|---|---|---|---|---|",
    ]
    for sc in mares.SCENARIOS:
        ms = m[sc]["saturated"]
        lines.append(
            f"| {sc} | {_pct(ms.outputs['z']['overshoot'])} | {_pct(ms.outputs['theta']['overshoot'])} | "
            f"{_fmt(ms.outputs['z']['steady_state_error'])} m | "
            f"{'no' if math.isinf(ms.outputs['z']['settling_time']) else 'yes'} | "
            f"{100 * ms.inputs['Z']['saturated_fraction']:.0f} % |"
        )
    unsettled = [
        sc for sc in mares.SCENARIOS if math.isinf(m[sc]["saturated"].outputs["z"]["settling_time"])
    ]
    unsettled_text = (
        f", and depth has not settled by the end of {' or '.join(unsettled)}" if unsettled else ""
    )
    peak_step = m["depth_step"]["paper"].inputs["Z"]["peak"]
    sat_step = m["depth_step"]["saturated"].outputs["z"]["overshoot"]
    lines += [
        "",
        f"No: the property does not survive saturation. Unsaturated, the depth step asks for "
        f"a heave force of {_fmt(peak_step)} N, far above the 20 N the two vertical thrusters "
        f"give; saturated, the integrators wind up and depth overshoots by {_fmt(sat_step)} %"
        f"{unsettled_text}. "
        "(The estimate of `B` matters here: a heavier vehicle asks for more force.) Figures "
        "`saturated_depth_step.png`, `saturated_slope.png`. Anti-windup or slower "
        "eigenvalues are needed before this controller meets the real thrusters.",
        "",
    ]
    return "\n".join(lines)


#: Control period of the on-board controller in "Towards the vehicle", s.
ON_BOARD_PERIOD = 0.1

#: The controller variants of "Towards the vehicle": keyword arguments of :func:`simulate`.
ON_BOARD_VARIANTS: dict[str, dict[str, Any]] = {
    "paper": {},
    "anti_windup": {"anti_windup": "back_calculation"},
    "feedforward": {"feedforward": True},
    "both": {"anti_windup": "back_calculation", "feedforward": True},
    "both_ramp": {"anti_windup": "back_calculation", "feedforward": "ramp"},
}


#: The model law's time constant in "Towards the vehicle", s: its lag behind the slope's
#: 0.26 m/s depth ramp, ``tau |v|``, is 0.0052 m, inside the ramp-end target of 0.01 m.
MODEL_LAW_TAU = 0.02


def _ramp_error(tr: Trajectory, after: float = 3.0) -> float:
    """Largest depth error (m) during the slope's ramp, from ``after`` s into it to its end."""
    start, end = 5.0, 20.0
    during = (tr.t >= start + after) & (tr.t <= end)
    return float(np.max(np.abs(tr.error[during, tr.output_names.index("z")])))


def _towards_vehicle(
    design: EigenstructureDesign,
    consistent: EigenstructureDesign,
    vehicle: Any,
    sat: Any,
) -> dict[str, Any]:
    """Every :data:`ON_BOARD_VARIANTS` of the controller, sampled at :data:`ON_BOARD_PERIOD`,
    on the depth step and the slope, unlimited and with the 10 N thrusters: the paper design
    on the linear model and on the vehicle, the redesign on the vehicle."""
    flights = {
        "linear/paper": (design, {}),
        "nonlinear/paper": (design, {"truth": vehicle}),
        "nonlinear/redesign": (consistent, {"truth": vehicle}),
    }
    facts: dict[str, Any] = {}
    for flight, (d, where) in flights.items():
        for limits, saturation in (("unlimited", None), ("10 N", sat)):
            for sc_name in mares.SCENARIOS:
                sc = mares.scenario(sc_name)
                for variant, kw in ON_BOARD_VARIANTS.items():
                    with warnings.catch_warnings():
                        # A run that leaves its envelope is reported as such below.
                        warnings.simplefilter("ignore")
                        tr = simulate(
                            d,
                            None,
                            sc.reference,
                            sc.t_final,
                            Ts=ON_BOARD_PERIOD,
                            saturation=saturation,
                            **where,
                            **kw,
                        )
                    out = tr.metrics().outputs
                    cell = {
                        "diverged": tr.diverged,
                        "overshoot_z": out["z"]["overshoot"],
                        "overshoot_theta": out["theta"]["overshoot"],
                        "settling_time_z": out["z"]["settling_time"],
                    }
                    if sc_name == "slope" and not tr.diverged:
                        cell |= {
                            "ramp_end_error_z": out["z"]["ramp_end_error"],
                            "ramp_error_z": _ramp_error(tr),
                        }
                    facts[f"{flight}/{limits}/{sc_name}/{variant}"] = cell
    facts["slope_hold_force"] = _hold_force(consistent, math.radians(15.0))
    sc = mares.scenario("slope")
    for Ts in (None, ON_BOARD_PERIOD):
        tr = simulate(
            design,
            None,
            sc.reference,
            sc.t_final,
            Ts=Ts,
            feedforward="model",
            feedforward_tau=MODEL_LAW_TAU,
        )
        out = tr.metrics().outputs
        facts[f"model_law/{'continuous' if Ts is None else 'sampled'}"] = {
            "overshoot_z": out["z"]["overshoot"],
            "overshoot_theta": out["theta"]["overshoot"],
            "ramp_end_error_z": out["z"]["ramp_end_error"],
            "ramp_error_z": _ramp_error(tr),
            "peak_heave_force": float(
                np.max(np.abs(tr.u_commanded[:, design.plant.input_names.index("Z")]))
            ),
        }
    return facts


def _hold_force(design: EigenstructureDesign, theta: float) -> float:
    """Steady heave force (N) that holds pitch ``theta`` (rad) at constant depth on the
    design's plant (states u, w, q, theta, z; inputs X, Z, M driving u, w, q): the depth row
    fixes ``w``, the driven rows' equilibrium the force."""
    plant = design.plant.base
    x = np.zeros(plant.n_states)
    x[plant.state_names.index("theta")] = theta
    depth_row = plant.A[plant.state_names.index("z")]
    w = plant.state_names.index("w")
    # z' = A[z, w] w + A[z, theta] theta = 0.
    x[w] = -depth_row[plant.state_names.index("theta")] * theta / depth_row[w]
    driven = [plant.state_names.index(s) for s in ("u", "w", "q")]
    tau = np.linalg.solve(plant.B[driven], -(plant.A[driven] @ x))
    return float(abs(tau[plant.input_names.index("Z")]))


def _towards_vehicle_text(facts: Mapping[str, Any]) -> str:
    columns = {
        "paper": "paper design",
        "anti_windup": "+ anti-windup",
        "feedforward": "+ feedforward",
        "both": "+ both",
        "both_ramp": "+ both, ramp law",
    }
    flights = {
        "linear/paper": "linear model, paper design",
        "nonlinear/paper": "nonlinear MARES, paper design",
        "nonlinear/redesign": "nonlinear MARES, redesign",
    }

    def step(key: str) -> Callable[[str], str]:
        def cell(variant: str) -> str:
            f = facts[f"{key}/depth_step/{variant}"]
            if f["diverged"]:
                return "diverged"
            ts = f["settling_time_z"]
            settled = "not settled" if math.isinf(ts) else _with_unit(ts, " s")
            return f"{_pct(f['overshoot_z'])} / {settled}"

        return cell

    def slope(key: str) -> Callable[[str], str]:
        def cell(variant: str) -> str:
            f = facts[f"{key}/slope/{variant}"]
            if f["diverged"]:
                return "diverged"
            unsettled = " (not settled)" if math.isinf(f["settling_time_z"]) else ""
            return (
                f"{_pct(f['overshoot_z'])}{unsettled} / {_pct(f['overshoot_theta'])} / "
                f"{_fmt(abs(f['ramp_end_error_z']))} m / {_fmt(f['ramp_error_z'])} m"
            )

        return cell

    rows = [
        (f"{label}, {limits}", f"{key}/{limits}")
        for key, label in flights.items()
        for limits in ("unlimited", "10 N")
    ]
    lin = {v: facts[f"linear/paper/unlimited/slope/{v}"] for v in columns}
    lin_sat = {v: facts[f"linear/paper/10 N/depth_step/{v}"] for v in columns}
    lin_step = {v: facts[f"linear/paper/unlimited/depth_step/{v}"] for v in columns}
    hold_force = facts["slope_hold_force"]
    model, model_sampled = facts["model_law/continuous"], facts["model_law/sampled"]
    lines = [
        "",
        "## Towards the vehicle",
        "",
        "The controller as the vehicle's computer would run it: sampled at "
        f"`Ts` = {ON_BOARD_PERIOD} s (zero-order hold, forward-Euler integrators), with "
        "back-calculation anti-windup (`anti_windup='back_calculation'`, gain "
        "`ANTI_WINDUP_GAIN`), with the two-degree-of-freedom ramp feedforward "
        "(`feedforward=True`: the steady state and input of the design model for the "
        "reference and its rate), with both, and with both where the feedforward is the "
        "ramp law (`feedforward='ramp'`: the reference's steps are left to the integrators, "
        "only its ramps fed forward); unlimited and with the 10 N thrusters. The "
        "nonlinear rows fly the same controllers on `vehicles.mares()`: the paper design, "
        "and beside it the redesign on the consistent linearisation (the paper's depth row "
        "has the other sign of `u0`, see above).",
        "",
        "Depth step, depth overshoot / 2 % settling time:",
        "",
        *_table("model, limits", columns, [(name, step(key)) for name, key in rows]),
        "",
        "Slope, depth overshoot / pitch overshoot / depth error at the ramp end / largest "
        "depth error during the ramp from 3 s after its start:",
        "",
        *_table("model, limits", columns, [(name, slope(key)) for name, key in rows]),
        "",
        "On the linear model, unlimited, the feedforward takes the slope's depth error at "
        f"the ramp's end from {_fmt(abs(lin['paper']['ramp_end_error_z']))} m to "
        f"{_fmt(abs(lin['feedforward']['ramp_end_error_z']))} m (largest during the ramp "
        f"{_fmt(lin['paper']['ramp_error_z'])} m to {_fmt(lin['feedforward']['ramp_error_z'])} "
        "m), but not without overshoot: depth "
        f"{_pct(lin['feedforward']['overshoot_z'])} and pitch "
        f"{_pct(lin['feedforward']['overshoot_theta'])} on the slope, and "
        f"{_pct(lin_step['feedforward']['overshoot_z'])} on the depth step. `F0 r` passes a "
        "reference step straight to the command, and a linear loop that tracks a ramp in a "
        "channel without steady error overshoots a step in that channel (the integral of its "
        "step error is `-T'(0) = 0`); the issue's 0.5 % is not met by this law. The ramp law "
        "keeps the paper's step response (depth step "
        f"{_pct(lin_step['both_ramp']['overshoot_z'])}) and still removes the ramp-end "
        f"error (to {_fmt(abs(lin['both_ramp']['ramp_end_error_z']))} m), with pitch overshoot "
        f"{_pct(lin['both_ramp']['overshoot_theta'])} and depth "
        f"{_pct(lin['both_ramp']['overshoot_z'])} on the slope, still above 0.5 %: the rate "
        "jumps at the ramp's start and end. The model law (`feedforward='model'`, "
        f"`feedforward_tau={MODEL_LAW_TAU}`: the feedback around a reference model whose rate "
        "follows the reference's with that time constant, the integrators on the model) "
        "gives up the zero steady ramp error for the lag `tau |v|` and then does not "
        "overshoot: continuous and unlimited, depth "
        f"{_pct(model['overshoot_z'])} and pitch {_pct(model['overshoot_theta'])}, depth "
        f"error {_fmt(abs(model['ramp_end_error_z']))} m at the ramp's end and at most "
        f"{_fmt(model['ramp_error_z'])} m during it; the price is a heave force of "
        f"{_fmt(model['peak_heave_force'])} N at the rate jumps, far beyond the thrusters. "
        f"Sampled at {ON_BOARD_PERIOD} s the held command is not the model's (depth "
        f"{_pct(model_sampled['overshoot_z'])}, pitch "
        f"{_pct(model_sampled['overshoot_theta'])}; `benches/feedforward.py` has the "
        "trade-off over `tau`). With the 10 N "
        "thrusters anti-windup takes the depth step's overshoot from "
        f"{_pct(lin_sat['paper']['overshoot_z'])} to "
        f"{_pct(lin_sat['anti_windup']['overshoot_z'])}, and with the feedforward from "
        f"{_pct(lin_sat['feedforward']['overshoot_z'])} to "
        f"{_pct(lin_sat['both']['overshoot_z'])}.",
        "",
        "On the vehicle with the 10 N thrusters no variant settles on the slope: after the ramp "
        "the scenario holds the pitch at 15 degrees at constant depth, which on the vehicle's "
        f"linearisation takes a steady heave force of {_fmt(hold_force)} N, more than the "
        "20 N the two vertical thrusters give (`benches/reference_shaping.py` shows where it "
        "saturates). Bottom following over a rising 15-degree bottom, whose references come "
        "from the bottom estimate, stays within the thrusters (`docs/bottom-following.md`).",
        "",
    ]
    return "\n".join(lines)


def _sign_finding(design: EigenstructureDesign, consistent: EigenstructureDesign) -> dict[str, Any]:
    """The paper's gain on the consistent linearisation (only the sign of ``u0`` in the depth
    row differs from the paper's plant): its closed-loop eigenvalues and damping."""
    eig = np.linalg.eigvals(consistent.plant.A - consistent.plant.B @ design.K)
    eig = eig[np.argsort(-eig.real)]
    damping = [float(-e.real / abs(e)) for e in eig if abs(e.imag) > 1e-9 and e.imag > 0]
    return {
        "depth_row_paper": float(design.plant.A[4, 3]),
        "depth_row_consistent": float(consistent.plant.A[4, 3]),
        "eigenvalues": [[float(e.real), float(e.imag)] for e in eig],
        "complex_pair_damping": damping,
        "stable": bool(np.max(eig.real) < 0),
    }


STEP_AMPLITUDES = (0.1, 0.3, 1.0, 2.0)
"""Depth steps (m) flown on the nonlinear MARES to tell the sign of the depth row (overshoot
at any amplitude) from the nonlinearity (overshoot growing with the amplitude)."""


def _step_amplitudes(
    designs: Mapping[str, EigenstructureDesign], vehicle: Any
) -> dict[str, list[float]]:
    """Depth overshoot (%) of each design on the nonlinear vehicle per step amplitude."""
    return {
        label: [
            simulate(design, None, {"theta": 0.0, "z": Reference.step(1.0, a)}, 20.0, truth=vehicle)
            .metrics()
            .outputs["z"]["overshoot"]
            for a in STEP_AMPLITUDES
        ]
        for label, design in designs.items()
    }


def _nonlinear_text(
    sign: Mapping[str, Any],
    consistent: EigenstructureDesign,
    runs: dict[str, dict[str, Trajectory]],
    amplitudes: Mapping[str, Sequence[float]],
) -> str:
    tol = NO_OVERSHOOT_TOLERANCE
    m = {sc: {k: tr.metrics() for k, tr in trs.items()} for sc, trs in runs.items()}
    eig = ", ".join(
        f"{re:.3f}" + (f" {'+' if im > 0 else '-'} {abs(im):.3f}j" if abs(im) > 1e-9 else "")
        for re, im in sign["eigenvalues"]
    )
    damping = ", ".join(f"{d:.3f}" for d in sign["complex_pair_damping"]) or "none"
    columns = {
        "paper": "paper design, linear (paper's model)",
        "nonlinear": "paper design, nonlinear",
        "nonlinear_saturated": "paper design, nonlinear, 10 N",
        "consistent": "redesign, linear (consistent)",
        "consistent_nonlinear": "redesign, nonlinear",
        "consistent_nonlinear_saturated": "redesign, nonlinear, 10 N",
    }

    def reached(sc: str, run: str, name: str) -> bool:
        return math.isfinite(m[sc][run].outputs[name]["settling_time"])

    def out(sc: str, name: str, key: str, unit: str) -> Callable[[str], str]:
        def cell(run: str) -> str:
            text = _with_unit(m[sc][run].outputs[name][key], unit)
            # No overshoot is no virtue in a response that never reaches its reference.
            return text if key != "overshoot" or reached(sc, run, name) else text + " (not settled)"

        return cell

    def peak(sc: str, name: str) -> Callable[[str], str]:
        return lambda run: _fmt(m[sc][run].inputs[name]["peak"])

    def max_pitch(sc: str, run: str) -> float:
        return float(np.max(np.abs(runs[sc][run].state("theta"))))

    def surge(sc: str) -> Callable[[str], str]:
        # Nonlinear runs record the absolute surge speed, linear ones its deviation.
        def cell(run: str) -> str:
            u = runs[sc][run].state("u")
            return f"{_fmt(float(np.max(np.abs(u - u[0]))))} m/s"

        return cell

    step = m["depth_step"]
    # Overshoot is undefined (NaN) where a reference does not change.
    verdict = {
        run: all(
            not m[sc][run].outputs[o]["overshoot"] >= tol and reached(sc, run, o)
            for sc in m
            for o in ("z", "theta")
            if not math.isnan(m[sc][run].outputs[o]["overshoot"])
        )
        for run in columns
    }
    saturated = (
        ("nonlinear_saturated", "paper design"),
        ("consistent_nonlinear_saturated", "redesign"),
    )
    pitched_over = [
        label for run, label in saturated if any(max_pitch(sc, run) > math.pi / 2 for sc in m)
    ]
    lines = [
        "",
        "## On the nonlinear MARES (the truth model)",
        "",
        "The same controllers flown on the nonlinear longitudinal MARES "
        "(`mares_ea.vehicles.mares()`: Fossen's 3-DOF rigid body with added mass, Coriolis "
        "and Munk moment, linear and quadratic damping, exact NED kinematics; its linear "
        "derivatives reproduce the paper's `A` in the `u`, `w`, `q` rows at 1 m/s, its "
        "quadratic terms are hull estimates, see `VehicleParameters`). The controller "
        "commands `tau = tau0 - K x_dev` about the trim at 1 m/s. RK4, dt = 0.01 s.",
        "",
        "**The sign of the depth row.** The vehicle's exact kinematics linearise to `z' = w - "
        f"u0 theta` (A[z, theta] = {sign['depth_row_consistent']:g}); the paper's plant has "
        f"`+u0 theta` ({sign['depth_row_paper']:g}), which holds only if theta is positive "
        "nose down or z positive up, while its slope scenario (pitch up while depth "
        "decreases) is the NED reading. The paper's `K` with only that sign flipped gives "
        f"closed-loop eigenvalues {eig} (complex-pair damping {damping}): "
        + ("still stable, " if sign["stable"] else "**unstable**, ")
        + "but no longer the designed real eigenstructure. The redesign applies the same "
        "Table 2/3 specification to the consistent linearisation (`report.consistent_design()`"
        f", cond(V) {consistent.condition_number:.0f}).",
        "",
        *_table(
            "metric",
            columns,
            [
                ("depth step: depth overshoot", out("depth_step", "z", "overshoot", " %")),
                ("depth step: depth settling (2 %)", out("depth_step", "z", "settling_time", " s")),
                ("depth step: max pitch", out("depth_step", "theta", "max_error", " rad")),
                ("depth step: max surge speed change", surge("depth_step")),
                ("depth step: peak Z [N]", peak("depth_step", "Z")),
                ("slope: depth overshoot", out("slope", "z", "overshoot", " %")),
                ("slope: pitch overshoot", out("slope", "theta", "overshoot", " %")),
                ("slope: depth error at the ramp end", out("slope", "z", "ramp_end_error", " m")),
                ("slope: max depth error", out("slope", "z", "max_error", " m")),
                ("slope: depth settling (2 %)", out("slope", "z", "settling_time", " s")),
                ("slope: max surge speed change", surge("slope")),
                ("slope: peak X [N]", peak("slope", "X")),
                (
                    "diverged (either scenario)",
                    lambda run: str(any(runs[sc][run].diverged for sc in runs)),
                ),
            ],
        ),
        "",
        "Overshoot-free in both scenarios (below "
        f"{tol} %): "
        + ", ".join(f"{label}: {'yes' if verdict[run] else 'no'}" for run, label in columns.items())
        + ". With the 10 N thrusters max |pitch| reaches "
        + ", ".join(
            f"{_fmt(max_pitch(sc, run))} rad ({label}, {sc})"
            for run, label in saturated
            for sc in m
        )
        + (
            f"; beyond pi/2 = 1.57 rad the vehicle has pitched over, so the "
            f"{' and the '.join(pitched_over)} lose{'s' if len(pitched_over) == 1 else ''} "
            "control of it"
            if pitched_over
            else ""
        )
        + " (the integrators wind up: anti-windup is issue 13). Inputs on the nonlinear vehicle are absolute (the trim force included), on the "
        "linear model deviations from trim. Figure `nonlinear_slope.png`. Depth-step overshoot "
        f"on the nonlinear vehicle: {_pct(step['nonlinear'].outputs['z']['overshoot'])} "
        f"(paper design), {_pct(step['consistent_nonlinear'].outputs['z']['overshoot'])} "
        "(redesign).",
        "",
        "Depth-step overshoot on the nonlinear vehicle by step size"
        + (
            ": the paper design overshoots at every amplitude (the sign of its depth row), "
            "the redesign only as the step grows (the vehicle's nonlinearity; small steps "
            "agree with its linear loop to second order, as the tests check)."
            if min(amplitudes["paper"]) >= tol and amplitudes["consistent"][0] < tol
            else "."
        ),
        "",
        "| step | " + " | ".join(f"{a:g} m" for a in STEP_AMPLITUDES) + " |",
        "|---|" + "---|" * len(STEP_AMPLITUDES),
        *(
            f"| {label} | " + " | ".join(_pct(v) for v in amplitudes[key]) + " |"
            for key, label in (("paper", "paper design"), ("consistent", "redesign"))
        ),
        "",
    ]
    return "\n".join(lines)


MONTE_CARLO_RELATIVE = 0.2
"""Uniform spread of the hydrodynamic coefficients in the reproduction's sweeps."""


def _sweep_facts(s: SweepSummary, outputs: Sequence[str]) -> dict[str, Any]:
    facts: dict[str, Any] = {
        "n_physical": s.n_physical,
        "n_failed": s.n_failed,
        "probability_stable": s.probability_stable,
    }
    for o in outputs:
        facts[f"probability_no_overshoot_{o}"] = s.probability_no_overshoot.get(f"overshoot_{o}")
        facts[f"probability_settled_{o}"] = s.probability_settled.get(f"settling_time_{o}")
        for metric in (f"overshoot_{o}", f"settling_time_{o}"):
            st = s.statistics.get(metric)
            if st is not None:
                facts[f"median_{metric}"] = st["median"]
                facts[f"worst_{metric}"] = st["worst"]
    facts["worst_min_damping"] = s.statistics["min_damping"]["worst"]
    return facts


def _nonlinear_monte_carlo(
    designs: Mapping[str, EigenstructureDesign], vehicle: Any, samples: int
) -> dict[str, Any]:
    """Fixed-gain sweeps over +/-20 % on the nonlinear MARES's hydrodynamic coefficients,
    each sample flown on its own nonlinear dynamics; beside them the paper's linear model
    under ``mares.uncertainty(0.2)`` (its 11 physical parameters)."""
    unc = vehicle.uncertainty(MONTE_CARLO_RELATIVE)
    facts: dict[str, Any] = {}
    for sc in mares.SCENARIOS:
        outputs = ("z",) if sc == "depth_step" else ("z", "theta")
        for label, design in designs.items():
            r = monte_carlo(design, unc, scenario=sc, n_samples=samples, seed=0, truth=vehicle)
            facts[f"{sc}/{label}"] = _sweep_facts(r.summary(), outputs)
            first = r
        r = monte_carlo(
            designs["paper"],
            mares.uncertainty(MONTE_CARLO_RELATIVE),
            scenario=sc,
            n_samples=samples,
            seed=0,
        )
        facts[f"{sc}/paper_linear"] = _sweep_facts(r.summary(), outputs)
    # What the spread does to the couplings the nominal coefficients cancel (the paper's
    # zeros), over the samples' linearisations.
    a = np.array(
        [first.plant(i).A for i in range(min(samples, 200)) if first.metrics["design_ok"][i]]
    )
    nominal = vehicle.linearize().A
    facts["linearised_spread"] = {
        name: [float(a[:, i, j].min()), float(a[:, i, j].max()), float(nominal[i, j])]
        for name, (i, j) in {"A[q,w]": (2, 1), "A[w,q]": (1, 2), "A[q,q]": (2, 2)}.items()
    }
    return facts


def _monte_carlo_text(facts: Mapping[str, Mapping[str, Any]], samples: int) -> str:
    columns = {
        "paper_linear": "paper design, linear model (`mares.uncertainty`)",
        "paper": "paper design, nonlinear",
        "consistent": "redesign, nonlinear",
    }

    def cell(sc: str, key: str, unit: str = "") -> Callable[[str], str]:
        def value(run: str) -> str:
            v = facts[f"{sc}/{run}"].get(key)
            if v is None:
                return "n/a"
            if key.startswith("probability"):
                return f"{v:.3f}"
            return _with_unit(v, unit)

        return value

    rows = [
        ("failed (design, trim, unstable, diverged)", cell("depth_step", "n_failed")),
        ("P(stable): linearised loop, run not diverged", cell("depth_step", "probability_stable")),
        ("worst min damping", cell("depth_step", "worst_min_damping")),
        ("depth step: P(no overshoot, depth)", cell("depth_step", "probability_no_overshoot_z")),
        ("depth step: median depth overshoot", cell("depth_step", "median_overshoot_z", " %")),
        ("depth step: worst depth overshoot", cell("depth_step", "worst_overshoot_z", " %")),
        ("depth step: P(depth settled)", cell("depth_step", "probability_settled_z")),
        ("depth step: worst settling", cell("depth_step", "worst_settling_time_z", " s")),
        ("slope: P(no overshoot, depth)", cell("slope", "probability_no_overshoot_z")),
        ("slope: P(no overshoot, pitch)", cell("slope", "probability_no_overshoot_theta")),
        ("slope: worst pitch overshoot", cell("slope", "worst_overshoot_theta", " %")),
        ("slope: worst depth overshoot", cell("slope", "worst_overshoot_z", " %")),
    ]
    lines = [
        "",
        "## Monte Carlo on the nonlinear MARES",
        "",
        f"{samples} samples per scenario and design, seed 0, fixed gain about the nominal "
        "operating point (`operating_point='nominal'`: the design's trim force and state on "
        f"every vehicle), no actuator limits: uniform +/-{MONTE_CARLO_RELATIVE:.0%} on each "
        "of the vehicle's "
        "hydrodynamic coefficients (`vehicles.mares().uncertainty(0.2)`: added masses, "
        "damping, lift and cross terms; coefficients that are zero stay zero), every sample "
        "trimmed at 1 m/s and flown on its own nonlinear dynamics "
        "(`monte_carlo(..., truth=vehicle)`). The paper's linear model is swept beside it "
        "under its own parametrisation (`mares.uncertainty(0.2)`: the three masses, six "
        "derivatives, u0 and l_v), so that column is a reference, not the same population. "
        "Probabilities are over the physical samples, failures counted as failing.",
        "",
        *_table("criterion", columns, rows),
        "",
    ]
    p, c = facts["depth_step/paper"], facts["depth_step/consistent"]
    spread = facts["linearised_spread"]
    lines += [
        "The spread is on the coefficients, not on the linearised model: the nominal "
        "coefficients cancel the Coriolis and Munk terms where the paper's `A` has zeros, and "
        "perturbing them independently opens those couplings. Over the samples' "
        "linearisations "
        + ", ".join(
            f"{k} ranges over [{_fmt(lo)}, {_fmt(hi)}] (nominal {_fmt(nom)})"
            for k, (lo, hi, nom) in spread.items()
        )
        + ".",
        "",
        f"On the vehicle the paper design's depth step is overshoot-free in "
        f"{p['probability_no_overshoot_z']:.1%} of the samples (median overshoot "
        f"{_fmt(p['median_overshoot_z'])} %), the redesign's in "
        f"{c['probability_no_overshoot_z']:.1%} (median {_fmt(c['median_overshoot_z'])} %), "
        "against "
        f"{facts['depth_step/paper_linear']['probability_no_overshoot_z']:.1%} of the linear "
        "model's samples. "
        + (
            "The paper's no-overshoot claim does not survive the nonlinear vehicle under this "
            "uncertainty."
            if max(p["probability_no_overshoot_z"], c["probability_no_overshoot_z"]) < 0.5
            else ""
        ),
        "",
    ]
    return "\n".join(lines)
