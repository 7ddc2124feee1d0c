"""Closed-loop tracking scenarios (references per tracked output, a duration and a step) for
:func:`mares_ea.simulate` and :func:`mares_ea.monte_carlo`, and the reference paper's."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import time_grid
from ._core import SimulationError
from .reference import Reference

__all__ = ["SCENARIOS", "SLOPE_ANGLE", "Scenario", "paper_scenario"]


@dataclass(frozen=True)
class Scenario:
    """A closed-loop tracking test for any plant: what each tracked output follows, for how
    long, on which time step.

    Parameters
    ----------
    name : str
        Recorded in a sweep's ``info["scenario"]``.
    reference : dict of str -> Reference
        One reference per tracked output, keyed by the output's name (``plant.output_names``:
        the states :func:`~mares_ea.augment_integrators` integrated, e.g. ``"theta"`` and
        ``"z"``); a sweep needs one for every tracked output of the design.
    t_final : float
        Duration, s.
    description : str, optional
    dt : float, default 0.01
        RK4 step, s; the grid is ``t_k = k dt`` for ``k = 0..ceil(t_final / dt)``.

    Raises
    ------
    SimulationError
        ``t_final`` or ``dt`` not a positive finite number, or a grid of more than 2**40
        steps.

    Examples
    --------
    >>> from mares_ea import Reference, Scenario
    >>> sc = Scenario("dive", {"z": Reference.step(2.0, 1.0)}, t_final=30.0, dt=0.02)
    >>> sc.n_steps
    1500
    """

    name: str
    reference: dict[str, Reference]
    t_final: float
    description: str = ""
    dt: float = 0.01

    def __post_init__(self) -> None:
        time_grid(self.t_final, self.dt, SimulationError)

    @property
    def n_steps(self) -> int:
        """Steps of the run, ``ceil(t_final / dt)``."""
        return time_grid(self.t_final, self.dt, SimulationError)


SLOPE_ANGLE = np.deg2rad(15.0)
"""The paper's constant-slope bottom, 15 degrees, in radians."""


def paper_scenario(name: str, u0: float = 1.0) -> Scenario:
    """The paper's Section 5 scenarios, from rest at the linearisation point (speed ``u0``,
    m/s).

    ``"depth_step"`` (Fig. 3): depth reference +1 m at t = 1 s, pitch reference 0; 20 s.
    ``"slope"`` (Figs. 4-5): pitch reference +15 degrees (0.2618 rad) at t = 5 s; depth
    reference 0 until 5 s, then a ramp of ``-u0 sin(15 deg)`` (-0.2588 m/s) until 20 s, then
    held; 40 s.
    """
    if name == "depth_step":
        return Scenario(
            name,
            {"theta": Reference.constant(0.0), "z": Reference.step(1.0, 1.0)},
            20.0,
            "depth reference step of +1 m at t = 1 s, pitch reference 0 (paper Fig. 3)",
        )
    if name == "slope":
        rate = -u0 * float(np.sin(SLOPE_ANGLE))
        return Scenario(
            name,
            {
                "theta": Reference.step(5.0, float(SLOPE_ANGLE)),
                "z": Reference.ramp(5.0, rate, end=20.0),
            },
            40.0,
            "15-degree constant-slope bottom: pitch step to 15 deg at 5 s, depth ramp "
            f"{rate:.4f} m/s from 5 s to 20 s (paper Figs. 4-5)",
        )
    raise SimulationError(f"unknown scenario {name!r}: use 'depth_step' or 'slope'")


SCENARIOS = ("depth_step", "slope")
