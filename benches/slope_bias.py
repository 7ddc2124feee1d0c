"""Numbers of the "The slope bias of one beam" section of
docs/bottom-following.md: ``python benches/slope_bias.py``.

Bottom following of the redesign (``report.consistent_design``) on its linear plant with the
10 N thrusters, 2 m altitude, 60 s, the default reference generator; each row is the mean over
``SEEDS`` sensor seeds of the slope estimate's angle over 30-60 s (degrees, the sign of the
seabed's angle: -15 true on the descent), its spread within a run, and the time fraction
with a vertical thruster at 10 N; then the filter's mean innovation and altitude-estimate error
(a consistent filter's innovations are zero-mean).
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np

from mares_ea import mares, report
from mares_ea.bottom import Altimeter, BottomEstimator, Seabed, follow

warnings.simplefilter("ignore")  # the design's eigenvector warnings are expected
SAT = mares.thruster_saturation()
LIMIT = 10.0  # N per thruster, mares.THRUSTER_LIMIT
SEEDS = 10
DESIGN = report.consistent_design()


def vertical_clipped(u: np.ndarray) -> float:
    """Time fraction with a vertical thruster (F3, F4) at its limit."""
    f = np.abs(u @ np.linalg.pinv(SAT.allocation).T) >= LIMIT - 1e-9
    return float(f[:, 2:].any(axis=1).mean())


def row(label: str, angle: float, **kw) -> None:
    """One table row: ``kw`` overrides ``follow``'s arguments (the 10 N thrusters by default)."""
    kw.setdefault("saturation", SAT)
    est, spread, ref, clip, rejected = [], [], [], [], 0
    for seed in range(SEEDS):
        r = follow(DESIGN, Seabed.slope(angle), altitude=2.0, duration=60.0, seed=seed, **kw)
        tail = r.t >= 30.0
        a = np.degrees(np.arctan(-r.slope_estimate[tail]))
        est.append(a.mean())
        spread.append(a.std())
        ref.append(np.degrees(r.pitch_reference[tail]).mean())
        clip.append(vertical_clipped(r.u))
        rejected += int(r.metrics.rejected)
    print(
        f"| {label} | {angle:+.0f} | {np.mean(est):+.2f} (seeds {np.std(est):.2f}) | "
        f"{np.mean(spread):.2f} | {np.mean(ref):+.2f} | {np.mean(clip):.1%} | {rejected} |"
    )


def innovations(angle: float) -> None:
    """Mean innovation of the core's filter over 30-60 s, and its altitude estimate's mean error.

    The prior at a ping is the previous ping's estimate carried along its slope (the filter's
    own prediction); the predicted range is the filter's measurement model (the nearest point of
    the estimated plane inside the cone, rust/core/src/bottom/estimator.rs). A consistent filter
    has zero-mean innovations.
    """
    nus, alt = [], []
    half = math.radians(Altimeter().beam_width_deg) / 2
    for seed in range(SEEDS):
        r = follow(
            DESIGN, Seabed.slope(angle), altitude=2.0, duration=60.0, saturation=SAT, seed=seed
        )
        tail = r.t >= 30.0
        alt.append(np.mean(r.altitude_estimate[tail] - r.altitude[tail]))
        k = np.rint(r.echoes["t"] / (r.t[1] - r.t[0])).astype(int)
        for j in range(1, len(k)):
            a, b = k[j - 1], k[j]
            if r.t[b] < 30.0:
                continue
            s = r.slope_estimate[a]
            d = r.bottom_estimate[a] + s * (r.x[b] - r.x[a]) - r.depth[b]
            axis = r.echoes["axis"][j]
            phi = min(max(math.atan(-s), axis - half), axis + half)
            nus.append(r.echoes["range"][j] - d / (math.cos(phi) - s * math.sin(phi)))
    print(
        f"slope {angle:+.0f} deg, 3 cm, 30-60 s: mean innovation {np.mean(nus) * 1e3:+.2f} mm "
        f"(standard error {np.std(nus) / math.sqrt(len(nus)) * 1e3:.2f} mm), altitude estimate "
        f"error {np.mean(alt) * 1e3:+.1f} mm"
    )


def main() -> None:
    print(
        "| case | slope [deg] | slope estimate 30-60 s [deg] | spread in a run [deg] | "
        "pitch reference [deg] | vertical clipped | rejected echoes |"
    )
    print("|" + "---|" * 7)
    for noise in (0.0, 0.01, 0.03, 0.1):
        for angle in (-15.0, 0.0, 15.0):
            row(f"noise {noise * 100:.0f} cm", angle, altimeter=Altimeter(noise_std=noise))
    base = BottomEstimator()
    row("3 cm, no gate", -15.0, estimator=dataclasses.replace(base, gate=1e6))
    row("3 cm, no saturation", -15.0, saturation=None)
    row("3 cm, beam 1 deg", -15.0, altimeter=Altimeter(beam_width_deg=1.0))
    for walk in (0.05, 0.1):
        for angle in (-15.0, 15.0):
            row(
                f"3 cm, slope_walk {walk}",
                angle,
                estimator=dataclasses.replace(base, slope_walk=walk),
            )
    for angle in (-15.0, 15.0):
        row("3 cm, beams 0 and 30 deg", angle, altimeter=Altimeter(tilts_deg=(0.0, 30.0)))
    for angle in (-15.0, 0.0, 15.0):
        innovations(angle)


if __name__ == "__main__":
    main()
