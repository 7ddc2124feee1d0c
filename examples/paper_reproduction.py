"""The paper's design and its two scenarios.

Designs the MARES pitch-depth controller of the paper (Tables 2 and 3, the paper's
minimum-norm choice for the free entries), prints its report, simulates the 1 m depth step
and the 15 degree slope, writes one figure per scenario, and sweeps the slope over +/-20 % on
every physical parameter. ``mares-ea reproduce`` does the full reproduction (claims checked,
saturation, the nonlinear vehicle); this is the part a user adapts.

Run from any directory; figures go to the current one. ``MARES_EA_EXAMPLE_QUICK=1`` sweeps
500 samples instead of 20,000.
"""

import os

import matplotlib

matplotlib.use("Agg")  # files, not windows: the example also runs unattended
import matplotlib.pyplot as plt

import mares_ea as ea
from mares_ea import mares

QUICK = os.environ.get("MARES_EA_EXAMPLE_QUICK") == "1"

design = mares.paper_design()
print(design.report())

for name in ("depth_step", "slope"):
    scenario = mares.scenario(name)
    run = ea.simulate(design, None, scenario.reference, scenario.t_final)
    z = run.metrics().outputs["z"]
    print(
        f"{name}: depth overshoot {z['overshoot']:.2f} %, settling time "
        f"{z['settling_time']:.2f} s, steady error {z['steady_state_error']:.4f} m"
    )
    run.plot()
    plt.savefig(f"paper-{name}.png", dpi=100)
    plt.close("all")
    print(f"wrote paper-{name}.png")

result = ea.monte_carlo(
    design,
    mares.uncertainty(relative=0.2),
    scenario="slope",
    n_samples=500 if QUICK else 20_000,
    seed=0,
)
print(result.summary())
