"""How the paper design degrades when it is sampled: ``python benches/sampled_control.py``.

For each control period ``Ts`` the sampled closed loop (the plant discretised exactly with a
zero-order hold, the integrators by forward Euler, as :func:`mares_ea.simulate` with ``Ts``
runs it) has the z-plane poles of :func:`mares_ea.sampled_poles`; ``log(z) / Ts`` maps them
back to the s-plane for comparison with the continuous design. With a measurement delay of
``d`` periods the loop state also holds the last ``d`` plant measurements. The scenario metrics
are those of the linear model run with ``Ts`` (RK4, dt = 0.01 s).
"""

from __future__ import annotations

import warnings

import numpy as np

from mares_ea import mares, sampled_poles, simulate

PERIODS = (0.01, 0.05, 0.1, 0.2, 0.5)


def main() -> None:
    design = mares.paper_design()
    print("continuous eigenvalues:", np.sort_complex(np.linalg.eigvals(design.closed_loop)))
    head = (
        f"{'Ts':>5} {'rho':>7} {'rho d=1':>7}  {'log(z)/Ts (s-plane)':<58} "
        f"{'step OS %':>9} {'step ts':>7} {'slope OS z %':>12} {'slope OS th %':>13} "
        f"{'slope ts z':>10}"
    )
    print(head)
    for Ts in PERIODS:
        poles = sampled_poles(design, Ts=Ts)
        rho = poles.spectral_radius
        rho1 = sampled_poles(design, Ts=Ts, delay=1).spectral_radius
        s = np.sort_complex(poles.s)
        sp = " ".join(
            f"{v.real:.3f}{v.imag:+.2f}j" if abs(v.imag) > 1e-9 else f"{v.real:.3f}" for v in s
        )
        runs = {}
        for name in ("depth_step", "slope"):
            sc = mares.scenario(name)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # an unstable loop diverges: said below
                runs[name] = simulate(design, None, sc.reference, sc.t_final, Ts=Ts)
        if any(tr.diverged for tr in runs.values()):
            print(f"{Ts:5.2f} {rho:7.4f} {rho1:7.4f}  {sp:<58} diverged")
            continue
        st, sl_ = (runs[name].metrics().outputs for name in ("depth_step", "slope"))
        print(
            f"{Ts:5.2f} {rho:7.4f} {rho1:7.4f}  {sp:<58} {st['z']['overshoot']:9.3f} "
            f"{st['z']['settling_time']:7.2f} {sl_['z']['overshoot']:12.3f} "
            f"{sl_['theta']['overshoot']:13.3f} {sl_['z']['settling_time']:10.2f}"
        )
    for name in ("depth_step", "slope"):
        sc = mares.scenario(name)
        o = simulate(design, None, sc.reference, sc.t_final).metrics().outputs
        print(
            f"continuous {name}: overshoot z {o['z']['overshoot']:.3f} %, theta "
            f"{o['theta']['overshoot']:.3f} %, settling z {o['z']['settling_time']:.2f} s"
        )


if __name__ == "__main__":
    main()
