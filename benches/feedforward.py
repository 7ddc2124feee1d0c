"""The two-degree-of-freedom ramp feedforward against the issue's targets:
``python benches/feedforward.py [n_samples]``.

The slope scenario (unsaturated, linear model, dt = 0.01 s) for the paper design, the paper
design with ``feedforward=True`` (the full law) and ``feedforward="ramp"`` (the ramp law) and
the second-integrator design, continuous and with ``Ts = 0.1`` s: depth error at the ramp's
end (t = 20 s), the largest depth error on the ramp from 3 s in (8 to 20 s), depth and pitch
overshoot; and the 1 m depth step's overshoot and 2 % settling time. Then a fixed-gain Monte
Carlo over ``mares.uncertainty(0.2)`` (seed 2026) without feedforward and with each law (the
nominal one on every sample): P(no overshoot) per output (below ``NO_OVERSHOOT_TOLERANCE``)
and the quantiles of the depth ramp-end error.
"""

from __future__ import annotations

import sys
import warnings

import numpy as np

import mares_ea as ea
from mares_ea import mares
from mares_ea.montecarlo import NO_OVERSHOOT_TOLERANCE
from mares_ea.report import second_integrator_design

RAMP = (5.0, 20.0)  # s
TAU = 0.02  # s, the model law's time constant: lag tau |v| = 0.0052 m on the slope's ramp


def model(tau: float) -> dict:
    return {"feedforward": "model", "feedforward_tau": tau}


def slope_row(design, **kw) -> tuple[float, float, float, float, float]:
    """Depth error at the ramp's end and its largest size from 3 s in (m), depth and pitch
    overshoot (%), and the peak heave force commanded (N)."""
    sc = mares.scenario("slope")
    tr = ea.simulate(design, None, sc.reference, sc.t_final, **kw)
    z = tr.output_names.index("z")
    end = int(np.argmin(abs(tr.t - RAMP[1])))
    on_ramp = (tr.t >= RAMP[0] + 3.0) & (tr.t <= RAMP[1])
    m = tr.metrics().outputs
    return (
        abs(tr.error[end, z]),
        float(abs(tr.error[on_ramp, z]).max()),
        m["z"]["overshoot"],
        m["theta"]["overshoot"],
        float(abs(tr.u_commanded[:, design.plant.input_names.index("Z")]).max()),
    )


def step_row(design, **kw) -> tuple[float, float]:
    """The 1 m depth step's overshoot (%) and 2 % settling time (s)."""
    sc = mares.scenario("depth_step")
    m = ea.simulate(design, None, sc.reference, sc.t_final, **kw).metrics().outputs["z"]
    return m["overshoot"], m["settling_time"]


def main() -> None:
    n_samples = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    warnings.simplefilter("ignore")
    paper, second = mares.paper_design(), second_integrator_design()
    print(
        f"{'design':<28} {'Ts':>5} {'|e_z(20 s)| m':>13} {'max|e_z| 8-20 s':>15} "
        f"{'OS z %':>7} {'OS theta %':>10} {'|Z| N':>6} {'step OS %':>9} {'step ts s':>9}"
    )
    for name, design, kw in (
        ("paper", paper, {}),
        ("paper + feedforward", paper, {"feedforward": True}),
        ("paper + ramp feedforward", paper, {"feedforward": "ramp"}),
        *((f"paper + model tau={tau}", paper, model(tau)) for tau in (TAU, 0.05, 0.2)),
        ("second depth integrator", second, {}),
    ):
        for Ts in (None, 0.1):
            end, ramp, os_z, os_th, heave = slope_row(design, Ts=Ts, **kw)
            step_os, step_ts = step_row(design, Ts=Ts, **kw)
            print(
                f"{name:<28} {Ts or '-':>5} {end:13.5f} {ramp:15.5f} {os_z:7.3f} {os_th:10.3f} "
                f"{heave:6.0f} {step_os:9.3f} {step_ts:9.2f}"
            )
    print(
        f"\nMonte Carlo: {n_samples} samples, mares.uncertainty(0.2), seed 2026, fixed gain "
        f"(nominal feedforward) unless redesign, slope scenario (no overshoot: below "
        f"{NO_OVERSHOOT_TOLERANCE} %; P(OS <= 0.5 %): the issue's target)"
    )
    print(
        f"{'':<18} {'P(no OS z)':>10} {'P(no OS th)':>11} {'P(<=0.5 % z/th)':>15} "
        f"{'|e_z(20 s)| q05 / q50 / q95 m':>32} {'OS z q50/q95 %':>15} {'OS th q50/q95 %':>16}"
    )
    for name, kw in (
        ("paper", {}),
        ("feedforward", {"feedforward": True}),
        ("ramp feedforward", {"feedforward": "ramp"}),
        (f"model tau={TAU}", model(TAU)),
        ("model, redesign", {**model(TAU), "mode": "redesign"}),
    ):
        r = ea.monte_carlo(
            paper,
            mares.uncertainty(0.2),
            scenario="slope",
            n_samples=n_samples,
            seed=2026,
            **kw,
        )
        s = r.summary()
        usable = r.usable()
        q = np.quantile(abs(r.metrics["ramp_end_error_z"][usable]), [0.05, 0.5, 0.95])
        oz_all, oth_all = (r.metrics[f"overshoot_{k}"][usable] for k in ("z", "theta"))
        oz, oth = (np.quantile(o, [0.5, 0.95]) for o in (oz_all, oth_all))
        print(
            f"{name:<18} "
            f"{s.probability_no_overshoot['overshoot_z']:10.3f} "
            f"{s.probability_no_overshoot['overshoot_theta']:11.3f} "
            f"{np.mean(oz_all <= 0.5):7.3f}/{np.mean(oth_all <= 0.5):.3f} "
            f"{q[0]:10.2e} / {q[1]:.2e} / {q[2]:.2e} "
            f"{oz[0]:7.3f}/{oz[1]:.3f} {oth[0]:8.3f}/{oth[1]:.3f}  ({int(usable.sum())} usable)"
        )


if __name__ == "__main__":
    main()
