"""mares-ea: eigenstructure assignment, closed-loop simulation and Monte Carlo robustness
sweeps for AUV pitch-depth control, with the MARES bottom-following design as reference, and
bottom following in closed loop (:mod:`mares_ea.bottom`).

Conventions: state feedback ``u = -K x`` (closed loop ``A - B K``, as scipy, python-control
and MATLAB); integrator states ``xi' = r - E x`` appended after the plant states; angles in
radians; frame NED (``x`` forward, depth ``z`` down, pitch ``theta`` positive nose up). The
MARES plant keeps the paper's kinematic row ``z' = w + u0 theta`` verbatim, which reads the
other way (see docs/bottom-following.md).

Errors: every request the package cannot carry out raises a :class:`MaresEaError` (a
``ValueError``), as one of :class:`EigenstructureError`, :class:`SimulationError`,
:class:`SweepError`, :class:`BottomFollowingError` or :class:`ExportError`.
"""

from . import bottom, export, mares, vehicle, vehicles
from ._core import (
    BottomFollowingError,
    EigenstructureError,
    MaresEaError,
    SimulationError,
    SweepError,
)
from ._core import __version__ as __version__
from .eigenstructure import EigenstructureDesign, EigenstructureWarning, assign_eigenstructure
from .export import ExportError, SampledController
from .montecarlo import (
    Fixed,
    Normal,
    SweepResult,
    SweepSummary,
    TruncatedNormal,
    Uncertainty,
    Uniform,
    monte_carlo,
)
from .plant import LinearPlant, augment_integrators
from .reference import Reference, ReferenceWarning
from .scenario import Scenario
from .simulate import (
    Feedforward,
    SampledPoles,
    Saturation,
    Trajectory,
    TrajectoryMetrics,
    feedforward,
    sampled_poles,
    simulate,
)

__all__ = [
    "BottomFollowingError",
    "EigenstructureDesign",
    "EigenstructureError",
    "EigenstructureWarning",
    "ExportError",
    "Feedforward",
    "Fixed",
    "LinearPlant",
    "MaresEaError",
    "Normal",
    "Reference",
    "ReferenceWarning",
    "SampledController",
    "SampledPoles",
    "Saturation",
    "Scenario",
    "SimulationError",
    "SweepError",
    "SweepResult",
    "SweepSummary",
    "Trajectory",
    "TrajectoryMetrics",
    "TruncatedNormal",
    "Uncertainty",
    "Uniform",
    "assign_eigenstructure",
    "augment_integrators",
    "bottom",
    "export",
    "feedforward",
    "mares",
    "monte_carlo",
    "sampled_poles",
    "simulate",
    "vehicle",
    "vehicles",
]
