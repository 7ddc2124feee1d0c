"""Numbers of the "Reference shaping" section of docs/bottom-following.md:
``python benches/reference_shaping.py``.

Bottom following with the 10 N thrusters (``mares.thruster_saturation()``), the paper design and
the redesign of ``report.consistent_design``, on the linear model and on the nonlinear MARES,
with the default reference generator and with ``ReferenceGenerator.from_limits`` (limits from
the model the run flies: the design's plant, or the vehicle's own linearisation).
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np

from mares_ea import mares, report, simulate, vehicles
from mares_ea.bottom import ReferenceGenerator, Seabed, follow

warnings.simplefilter("ignore")  # the designs' eigenvector and seabed warnings are expected
SAT = mares.thruster_saturation()
LIMIT = 10.0  # N per thruster, mares.THRUSTER_LIMIT
VEHICLE = vehicles.mares()
SEABEDS = {
    "slope +15": Seabed.slope(15),
    "slope -15": Seabed.slope(-15),
    "drop 2 m": Seabed.step(-2.0, at=10.0, width=0.5),
}


def clipped(u: np.ndarray) -> tuple[float, float]:
    """Time fractions with a vertical (F3, F4) and a horizontal (F1, F2) thruster at its limit."""
    f = np.abs(u @ np.linalg.pinv(SAT.allocation).T) >= LIMIT - 1e-9
    return float(f[:, 2:].any(axis=1).mean()), float(f[:, :2].any(axis=1).mean())


def generators(model) -> list[tuple[str, ReferenceGenerator]]:
    half = ReferenceGenerator.from_limits(model, SAT, margin=0.5)
    return [
        ("default", ReferenceGenerator()),
        ("from_limits 0.5", half),
        ("from_limits 0.9", ReferenceGenerator.from_limits(model, SAT)),
        ("0.5, accel only", dataclasses.replace(half, max_depth_rate=0.5, max_pitch_rate_deg=10)),
    ]


def follow_table() -> None:
    print(
        "| seabed | design | plant | guidance | peak Z [N] | vertical clipped | horizontal "
        "clipped | altitude error max / RMS [m] | min altitude [m] | pitch overshoot | "
        "ref. depth accel. max [m/s^2] |"
    )
    print("|" + "---|" * 11)
    for bed_name, bed in SEABEDS.items():
        angle = abs(bed.params.get("angle", 0.0))
        for name, design in (
            ("paper", mares.paper_design()),
            ("redesign", report.consistent_design()),
        ):
            for truth in (None, VEHICLE):
                model = design.plant if truth is None else VEHICLE.linearize()
                for label, gen in generators(model):
                    r = follow(
                        design,
                        bed,
                        altitude=2.0,
                        duration=60.0,
                        saturation=SAT,
                        truth=truth,
                        guidance=gen,
                    )
                    m = r.metrics
                    vert, horiz = clipped(r.u)
                    e = r.altitude - 2.0
                    pitch = np.abs(r.pitch - r.pitch[0]).max()
                    over = f"{max(0.0, pitch / angle - 1) * 100:.1f} %" if angle else "-"
                    k = round(1.0 / (gen.rate * float(r.t[1] - r.t[0])))
                    acc = np.abs(np.diff(r.depth_reference[::k], 2)).max() * gen.rate**2
                    flags = " (strikes)" if m.hit_bottom else ""
                    print(
                        f"| {bed_name} | {name} | {'nonlinear' if truth else 'linear'} | {label} | "
                        f"{m.inputs['Z']['peak']:.2f} | {vert:.1%} | {horiz:.1%} | "
                        f"{np.abs(e).max():.3f} / {np.sqrt(np.mean(e**2)):.3f} | "
                        f"{m.min_altitude:.3f}{flags} | {over} | {acc:.3f} |"
                    )


def paper_slope_scenario() -> None:
    """Where the paper's slope scenario (reference step + ramp, no generator) saturates."""
    sc = mares.scenario("slope")
    tr = simulate(
        report.consistent_design(), None, sc.reference, sc.t_final, truth=VEHICLE, saturation=SAT
    )
    m = tr.metrics()
    z = tr.u[:, tr.input_names.index("Z")]
    print(
        "paper slope scenario, redesign, nonlinear, 10 N: depth overshoot "
        f"{m.outputs['z']['overshoot']:.1f} %, "
        f"Z saturated {m.inputs['Z']['saturated_fraction']:.1%}"
    )
    for a, b in ((0, 5), (5, 20), (20, 40)):
        s = (tr.t >= a) & (tr.t < b)
        print(
            f"  {a:2d}-{b:2d} s: peak |Z| {np.abs(z[s]).max():.2f} N, "
            f"at 20 N {np.mean(np.abs(z[s]) >= 20 - 1e-9):.0%}"
        )
    # Holding 15 degrees of pitch at constant depth (the scenario after 20 s): w = u0 theta.
    lin = VEHICLE.linearize()
    w, th, zi = (lin.index(n) for n in ("w", "theta", "z"))
    theta = math.radians(15.0)
    x = np.zeros(lin.n_states)
    x[th], x[w] = theta, -lin.A[zi, th] * theta / lin.A[zi, w]
    print(f"  steady Z for 15 deg pitch at constant depth: {-(lin.A[w] @ x) / lin.B[w, 1]:.1f} N")


if __name__ == "__main__":
    follow_table()
    paper_slope_scenario()
