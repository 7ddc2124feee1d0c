"""A Monte Carlo with an uncertainty of your own, and its plots.

The paper's MARES design swept over the uncertainty a user believes in rather than a flat
+/-20 %: the masses known well (normal, 2 % sigma), the hydrodynamic derivatives poorly
(uniform +/-40 %), the heave force per pitch angle as a range, the speed between 0.9 and
1.1 m/s, the lever arm of the thrusters fixed. Each sample is flown with the nominal gain
(``mode="fixed"``) or redesigned (``"redesign"``: the gain recomputed on the perturbed
model, as an adaptive scheme would); both are compared on the paper's slope scenario with
the 10 N thrusters.

Run from any directory; figures go to the current one. ``MARES_EA_EXAMPLE_QUICK=1`` sweeps
400 samples instead of 20,000.
"""

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import mares_ea as ea
from mares_ea import mares

QUICK = os.environ.get("MARES_EA_EXAMPLE_QUICK") == "1"
N = 400 if QUICK else 20_000

nominal = mares.MaresParameters()
uncertainty = ea.Uncertainty(
    {
        "m11": ea.Normal(nominal.m11, 0.02 * nominal.m11),
        "m33": ea.Normal(nominal.m33, 0.02 * nominal.m33),
        "m55": ea.TruncatedNormal(
            nominal.m55, 0.05 * nominal.m55, low=0.5 * nominal.m55, high=1.5 * nominal.m55
        ),
        "X_u": ea.Uniform.relative(nominal.X_u, 0.4),
        "X_q": ea.Uniform.relative(nominal.X_q, 0.4),
        "Z_w": ea.Uniform.relative(nominal.Z_w, 0.4),
        "Z_theta": ea.Uniform(1.5 * nominal.Z_theta, 0.5 * nominal.Z_theta),
        "M_u": ea.Uniform.relative(nominal.M_u, 0.4),
        "M_q": ea.Uniform.relative(nominal.M_q, 0.4),
        "u0": ea.Uniform(0.9, 1.1),
        "l_v": ea.Fixed(nominal.l_v),
    }
)

design = mares.paper_design()
results = {
    mode: ea.monte_carlo(
        design,
        uncertainty,
        scenario="slope",
        n_samples=N,
        seed=1,
        mode=mode,
        saturation="thrusters",
    )
    for mode in ("fixed", "redesign")
}
for mode, result in results.items():
    s = result.summary()
    print(
        f"{mode}: P(stable) = {s.probability_stable:.3f}, "
        f"P(no overshoot in z) = {s.probability_no_overshoot['overshoot_z']:.3f}"
    )

fixed = results["fixed"]
print(fixed.summary())
fixed.plot_histogram("max_error_z")
plt.savefig("mc-max-error-z.png", dpi=100)
fixed.plot_scatter("max_error_z", "Z_w")
plt.savefig("mc-max-error-z-vs-Z_w.png", dpi=100)
fixed.plot_eigenvalues()
plt.savefig("mc-eigenvalues.png", dpi=100)
plt.close("all")
worst = int(fixed.to_pandas()["max_error_z"].idxmax())
print(f"worst sample {worst}: its plant's A =\n{fixed.plant(worst).A.round(3)}")
print("wrote mc-max-error-z.png, mc-max-error-z-vs-Z_w.png and mc-eigenvalues.png")
