"""Regenerate the Table 3 reading comparison of docs/paper-design.md:
``python benches/paper_reading.py``.

Table 3 labels its integrator rows ``r_theta`` and ``r_z``. The library reads them as the
integrals of the pitch and depth errors (``xi_theta``, ``xi_z``, eq. 22 of the paper); the
other reading swaps the two rows. Both are designed as the paper does (least squares,
``free="min_norm"``) and simulated on the paper's scenarios.
"""

from __future__ import annotations

import warnings

import numpy as np

from mares_ea import assign_eigenstructure, mares, simulate

XI_THETA, XI_Z = 5, 6  # rows of xi_theta and xi_z in mares.paper_plant()


def reading_metrics(swap: bool) -> dict[str, object]:
    """Residuals, cond(V), depth-step coupling into pitch and slope metrics of one reading."""
    desired = np.array(mares.PAPER_EIGENVECTORS)
    if swap:
        desired[[XI_THETA, XI_Z]] = desired[[XI_Z, XI_THETA]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # both readings ask for unachievable entries
        design = assign_eigenstructure(
            mares.paper_plant(),
            eigenvalues=mares.PAPER_EIGENVALUES,
            desired=desired,
            free="min_norm",
        )
    runs = {}
    for name in mares.SCENARIOS:
        sc = mares.scenario(name)
        runs[name] = simulate(design, None, sc.reference, sc.t_final).metrics().outputs
    return {
        "residuals": design.residuals,
        "condition_number": design.condition_number,
        "gain_norm": float(np.linalg.norm(design.K, 2)),
        "step_max_abs_theta": runs["depth_step"]["theta"]["max_error"],
        "slope_overshoot_z": runs["slope"]["z"]["overshoot"],
        "slope_overshoot_theta": runs["slope"]["theta"]["overshoot"],
        "slope_ramp_end_error_z": runs["slope"]["z"]["ramp_end_error"],
        "slope_max_error_z": runs["slope"]["z"]["max_error"],
    }


def main() -> None:
    for label, swap in (
        ("current (r_theta = xi_theta)", False),
        ("swapped (r_theta = xi_z)", True),
    ):
        m = reading_metrics(swap)
        print(label)
        print("  residuals v1..v7:", " ".join(f"{r:.3g}" for r in m.pop("residuals")))
        for key, value in m.items():
            print(f"  {key}: {value:.4g}")


if __name__ == "__main__":
    main()
