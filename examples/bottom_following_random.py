"""Bottom following over a random seabed.

The paper's design flies 2 m above band-limited random terrain (0.5 m RMS, wavelengths 5 to
50 m) with a two-beam altimeter (straight down and 30 degrees ahead, 5 % outliers), the
Kalman bottom estimator and the reference generator in the loop, first on the linear model
and then on the nonlinear MARES with its 10 N thrusters (where the paper's gain meets
Fossen's kinematic sign, not the paper's: see docs/vehicle-model.md). A Monte Carlo then
draws a new
seabed, new sensor noise and +/-20 % on the model for every sample and reports the
probability of striking the bottom.

Run from any directory; figures go to the current one. ``MARES_EA_EXAMPLE_QUICK=1`` flies
60 s instead of 300 s and sweeps 50 samples instead of 2,000.
"""

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import mares_ea as ea
from mares_ea import mares, vehicles
from mares_ea.bottom import Altimeter, FollowScenario, Seabed, follow

QUICK = os.environ.get("MARES_EA_EXAMPLE_QUICK") == "1"
DURATION = 60.0 if QUICK else 300.0

design = mares.paper_design()
seabed = Seabed.random(rms=0.5, wavelength_min=5.0, wavelength_max=50.0, seed=7)
altimeter = Altimeter(tilts_deg=(0, 30), outlier=0.05)

runs = {
    "linear model": follow(design, seabed, altitude=2.0, duration=DURATION, altimeter=altimeter),
    "nonlinear MARES, 10 N thrusters": follow(
        design,
        seabed,
        altitude=2.0,
        duration=DURATION,
        altimeter=altimeter,
        truth=vehicles.mares(),
        saturation=mares.thruster_saturation(),
    ),
}
fig, axes = plt.subplots(len(runs), 1, figsize=(9, 7), sharex=True)
for ax, (name, run) in zip(axes, runs.items(), strict=True):
    m = run.metrics
    print(
        f"{name}: altitude error RMS {m.altitude_error_rms:.3f} m, max "
        f"{m.altitude_error_max:.3f} m, min altitude {m.min_altitude:.2f} m, "
        f"{'HIT THE BOTTOM' if m.hit_bottom else 'no strike'}, {m.distance:.0f} m flown"
    )
    run.plot_path(ax=ax)
    ax.set_title(name)
fig.tight_layout()
fig.savefig("bottom-following-random.png", dpi=100)
plt.close("all")

sweep = ea.monte_carlo(
    design,
    mares.uncertainty(relative=0.2),
    scenario=FollowScenario(seabed, altitude=2.0, duration=DURATION, altimeter=altimeter),
    n_samples=50 if QUICK else 2_000,
    seed=0,
)
print(f"P(strike) = {sweep.summary().probability_strike:.4f}")
print("wrote bottom-following-random.png")
