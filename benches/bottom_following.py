"""Regenerate the numbers of docs/bottom-following.md: ``python benches/bottom_following.py``."""

from __future__ import annotations

import math
import time
import warnings

import numpy as np

from mares_ea import mares, monte_carlo
from mares_ea.bottom import Altimeter, FollowScenario, Seabed, follow

warnings.simplefilter("ignore")  # seabed-above-surface and design warnings are expected here
SLOPE = math.radians(15.0)


def checks(design) -> None:
    quiet = Altimeter(noise_std=0.0)
    r = follow(design, Seabed.flat(), altitude=2, duration=60, initial_altitude=4, altimeter=quiet)
    print(
        f"flat 4->2 m, no noise: final error {r.altitude[-1] - 2:.2e} m, min {r.altitude.min():.6f} m"
    )
    r = follow(design, Seabed.flat(), altitude=2, duration=60, initial_altitude=4)
    tail = np.sqrt(np.mean((r.altitude[-2000:] - 2) ** 2))
    print(
        f"flat 4->2 m, 3 cm noise: min {r.altitude.min():.4f} m, RMS error last 20 s {tail:.4f} m"
    )
    bed = Seabed.slope(15, depth=30)
    r = follow(design, bed, altitude=2, duration=60, altimeter=quiet)
    print(
        f"15 deg slope, no noise: slope error {r.slope_estimate[-1] + math.tan(SLOPE):.2e}, "
        f"pitch reference error {r.pitch_reference[-1] - SLOPE:.2e} rad"
    )
    r = follow(design, bed, altitude=2, duration=60, altimeter=Altimeter(tilts_deg=(0, 30)))
    e = r.slope_estimate[-2000:] + math.tan(SLOPE)
    print(
        f"15 deg slope, 3 cm noise, 2 beams, last 20 s: slope error mean {e.mean():.4f}, "
        f"RMS {np.sqrt(np.mean(e**2)):.4f}, filter sd {math.sqrt(r.slope_variance[-2000:].mean()):.4f}; "
        f"pitch reference mean error {r.pitch_reference[-2000:].mean() - SLOPE:.4f} rad"
    )
    r = follow(
        design, Seabed.flat(), altitude=2, duration=200, altimeter=Altimeter(outlier=0.05), seed=3
    )
    m = r.metrics
    print(
        f"5 % outliers: {m.outliers_rejected} of {m.outliers} rejected, "
        f"{m.rejected - m.outliers_rejected} good echoes of {m.echoes} rejected, "
        f"max altitude error {m.altitude_error_max:.3f} m"
    )


def designs_compared(designs) -> None:
    for name, design in designs:
        for profile in ("slope:10", "random:0.5,1", "step:1.5@15", "sinusoid:1,40"):
            bed = Seabed.slope(10, depth=60) if profile == "slope:10" else Seabed.parse(profile)
            m = follow(design, bed, altitude=2, duration=150).metrics
            print(
                f"{name:10s} {profile:14s} distance {m.distance:6.1f} m, altitude error RMS "
                f"{m.altitude_error_rms:.3f} max {m.altitude_error_max:.3f} m, min altitude "
                f"{m.min_altitude:.2f} m, peak Z {m.inputs['Z']['peak']:.1f} N"
            )


def sweeps(designs) -> None:
    sc = FollowScenario(
        Seabed.random(0.5),
        altitude=2.0,
        duration=100,
        altimeter=Altimeter(outlier=0.02, dropout=0.02),
    )
    for name, design in designs:
        for saturation in (None, "thrusters"):
            start = time.perf_counter()
            result = monte_carlo(
                design,
                mares.uncertainty(0.2),
                scenario=sc,
                n_samples=2000,
                seed=0,
                saturation=saturation,
                progress=False,
            )
            elapsed = time.perf_counter() - start
            s = result.summary()
            st = s.statistics
            print(
                f"sweep {name} ({saturation or 'no saturation'}): 2000 runs in {elapsed:.2f} s; "
                f"P(strike) {s.probability_strike:.4f}; altitude error RMS median "
                f"{st['altitude_error_rms']['median']:.3f} q95 {st['altitude_error_rms']['q95']:.3f} m; "
                f"min altitude q05 {st['min_altitude']['q05']:.3f} m"
            )


if __name__ == "__main__":
    paper = mares.paper_design()
    both = (("paper", paper), ("surge-hold", mares.surge_hold_design()))
    checks(paper)
    designs_compared(both)
    sweeps(both)
