"""A design for a vehicle of your own: the REMUS 100 depth plane, written by hand.

Everything the library does for MARES works on any linear plant you write with numpy. Here
it is the heave-pitch model of the REMUS 100 linearised about level flight at U = 1.54 m/s,
with the stern plane ``delta_s`` (rad) as the only input, built from the coefficients of

    T. Prestero, "Verification of a six-degree of freedom simulation model for the REMUS
    autonomous underwater vehicle", MS thesis, MIT/WHOI, 2001 (W from its Table 2.3, the
    coefficients from its tables of hydrodynamic coefficients; kg, m, rad),

in the depth-plane equations linearised about level flight, with ``x_g = 0`` (the library's
nonlinear model, ``vehicles.remus100()``, keeps the buoyancy B = 306 N and the quadratic
terms that this linear model drops):

    (m - Z_wdot) w' - Z_qdot q' = Z_uw U w + (m + Z_uq) U q + Z_uu_ds U^2 delta_s
    -M_wdot w' + (I_yy - M_qdot) q' = M_uw U w + M_uq U q - z_g W theta + M_uu_ds U^2 delta_s
    theta' = q,   z' = w - U theta   (NED: z down, theta nose up)

The design places five real closed-loop poles (a single input leaves no eigenvector
freedom), flies a 2 m depth change with the 15 degree stern-plane limit and sweeps +/-25 %
on the hydrodynamic terms (the spread of a published REMUS Monte Carlo study).

Run from any directory; files go to the current one. ``MARES_EA_EXAMPLE_QUICK=1`` sweeps
300 samples instead of 10,000.
"""

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import mares_ea as ea

QUICK = os.environ.get("MARES_EA_EXAMPLE_QUICK") == "1"

# Prestero (2001): weight, metacentric offset, inertia, speed; added mass and damping.
W, g, z_g, I_yy, U = 299.0, 9.81, 0.0196, 3.45, 1.54
m = W / g
Z_wdot, Z_qdot, M_wdot, M_qdot = -35.5, -1.93, -1.93, -4.88
Z_uw, Z_uq, M_uw, M_uq = -28.6, -5.22, 24.0, -2.00
Z_uu_ds, M_uu_ds = -9.64, -6.15

M = np.array([[m - Z_wdot, -Z_qdot], [-M_wdot, I_yy - M_qdot]])
forces = np.array(
    [  # columns w, q, theta: the right-hand sides of the heave and pitch equations
        [Z_uw * U, (m + Z_uq) * U, 0.0],
        [M_uw * U, M_uq * U, -z_g * W],
    ]
)
dynamics = np.linalg.solve(M, forces)
control = np.linalg.solve(M, [Z_uu_ds * U**2, M_uu_ds * U**2])

A = np.zeros((4, 4))
A[:2, :3] = dynamics
A[2, 1] = 1.0  # theta' = q
A[3, 0], A[3, 2] = 1.0, -U  # z' = w - U theta
B = np.zeros((4, 1))
B[:2, 0] = control
remus = ea.LinearPlant(A, B, state_names=["w", "q", "theta", "z"], input_names=["delta_s"])
print("open-loop eigenvalues:", np.round(np.linalg.eigvals(A), 4))

plant = ea.augment_integrators(remus, ["z"])  # + xi_z: no steady depth error
design = ea.assign_eigenstructure(plant, eigenvalues=[-0.5, -0.6, -0.7, -0.8, -0.3])
print(design.report())

stern_plane = ea.Saturation.symmetric([np.radians(15.0)])
dive = ea.Scenario("dive 2 m", {"z": ea.Reference.step(1.0, 2.0)}, t_final=40.0, dt=0.01)
run = ea.simulate(design, None, dive.reference, dive.t_final, saturation=stern_plane)
z = run.metrics().outputs["z"]
print(
    f"2 m dive: overshoot {z['overshoot']:.2f} %, settling {z['settling_time']:.1f} s, "
    f"peak stern plane {np.degrees(np.abs(run.u).max()):.1f} deg"
)
run.plot()
plt.savefig("remus100-dive.png", dpi=100)
plt.close("all")
design.save("remus100-design.json")

hydrodynamic = {f"A[{row},{col}]": 0.25 for row in ("w", "q") for col in ("w", "q")}
hydrodynamic |= {"B[w,delta_s]": 0.25, "B[q,delta_s]": 0.25}
result = ea.monte_carlo(
    design,
    ea.Uncertainty.for_plant(remus, hydrodynamic),
    scenario=dive,
    n_samples=300 if QUICK else 10_000,
    seed=0,
    saturation=stern_plane,
)
print(result.summary())
print("wrote remus100-dive.png and remus100-design.json")
