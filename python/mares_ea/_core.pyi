"""Type stubs of the Rust extension module ``mares_ea._core`` (checked by mypy stubtest)."""

from typing import Any, Literal, TypedDict, final

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ANTI_WINDUP_GAIN",
    "DEADBEAT_POLE",
    "ECHO_COLUMNS",
    "FOLLOW_COLUMNS",
    "FOLLOW_METRIC_NAMES",
    "INPUT_METRIC_NAMES",
    "MARES_INPUT_NAMES",
    "MARES_NOMINAL",
    "MARES_PARAMETER_NAMES",
    "MARES_STATE_NAMES",
    "MARES_THRUSTER_LIMIT",
    "MAX_DELAY",
    "OUTPUT_METRIC_NAMES",
    "VEHICLE_STATE_NAMES",
    "BottomFollowingError",
    "EigenstructureError",
    "Feedforward",
    "MaresEaError",
    "SimulationError",
    "SweepError",
    "SweepPlan",
    "Vehicle",
    "__version__",
    "anti_windup_map",
    "assign_eigenstructure",
    "check_config",
    "distribution_ppf",
    "follow",
    "mares_allocation",
    "mares_diving_model",
    "reference_values",
    "sampled_transition",
    "seabed_points",
    "simulate",
    "vehicle_model",
]

__version__: str
ANTI_WINDUP_GAIN: float
DEADBEAT_POLE: float
MAX_DELAY: int
MARES_PARAMETER_NAMES: list[str]
MARES_NOMINAL: list[float]
MARES_STATE_NAMES: list[str]
MARES_INPUT_NAMES: list[str]
MARES_THRUSTER_LIMIT: float
OUTPUT_METRIC_NAMES: list[str]
INPUT_METRIC_NAMES: list[str]
FOLLOW_COLUMNS: list[str]
ECHO_COLUMNS: list[str]
FOLLOW_METRIC_NAMES: list[str]
VEHICLE_STATE_NAMES: list[str]

class MaresEaError(ValueError): ...
class EigenstructureError(MaresEaError): ...
class SimulationError(MaresEaError): ...
class SweepError(MaresEaError): ...
class BottomFollowingError(MaresEaError): ...

class _Design(TypedDict):
    """What :func:`assign_eigenstructure` returns."""

    K: NDArray[np.float64]
    eigenvalues: NDArray[np.complex128]
    eigenvectors: NDArray[np.complex128]
    residuals: NDArray[np.float64]
    condition_number: float
    initial_condition_number: float
    iterations: int
    converged: bool
    eigenvalue_condition_numbers: NDArray[np.float64]
    warnings: list[tuple[str, int | None, str]]
    """``(kind, eigenvector column or None, message)``; kind as the core's WarningKind."""

class _MetricValues(TypedDict):
    """Flat tracking metrics: per output ``output_names``, then per input ``input_names``."""

    values: list[float]
    output_names: list[str]
    input_names: list[str]

class _Run(TypedDict):
    """What :func:`simulate` returns (rows are grid samples up to divergence)."""

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    u: NDArray[np.float64]
    u_commanded: NDArray[np.float64]
    r: NDArray[np.float64]
    diverged: bool
    snapped: bool
    metrics: _MetricValues

class _FollowRun(TypedDict):
    """What :func:`follow` returns: ``FOLLOW_COLUMNS`` (then one per input) per step,
    ``ECHO_COLUMNS`` per echo, and ``FOLLOW_METRIC_NAMES`` then per-input values."""

    steps: NDArray[np.float64]
    echoes: NDArray[np.float64]
    metrics: list[float]

def assign_eigenstructure(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    eigenvalues: NDArray[np.complex128],
    desired: NDArray[np.complex128] | None = None,
    weights: NDArray[np.float64] | None = None,
    method: str = "cls",
    state_names: list[str] = ...,
    free: str = "robust",
) -> _Design: ...
def mares_diving_model(
    params: list[float],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def mares_allocation(l_v: float) -> NDArray[np.float64]: ...

_Component = tuple[list[float], list[float], list[float], float]

def reference_values(
    parts: list[_Component], t: NDArray[np.float64], side: str = "right"
) -> NDArray[np.float64]: ...
def anti_windup_map(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    g: NDArray[np.float64],
    e: NDArray[np.float64],
    k: NDArray[np.float64],
    sampling: tuple[float, int, int] | None,
    anti_windup: tuple[str, float, int],
) -> NDArray[np.float64]: ...
def sampled_transition(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    k: NDArray[np.float64],
    sampling: tuple[float, int, int],
) -> NDArray[np.float64]: ...
def simulate(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    g: NDArray[np.float64],
    e: NDArray[np.float64],
    k: NDArray[np.float64],
    references: list[list[_Component]],
    dt: float,
    n_steps: int,
    x0: list[float],
    bounds: tuple[list[float], list[float]] | None = None,
    allocation: NDArray[np.float64] | None = None,
    lag: list[float] | None = None,
    divergence_limit: float = 1e10,
    truth: tuple[Vehicle, list[float], list[float], list[int]] | None = None,
    sampling: tuple[float, int, int] | None = None,
    anti_windup: tuple[str, float, int] | None = None,
    feedforward: Feedforward | None = None,
) -> _Run: ...

_DistSpec = tuple[str, float, float, float, float]

class _MaresFamily(TypedDict):
    """The MARES diving model in its 11 physical parameters."""

    kind: Literal["mares"]
    distributions: list[_DistSpec]

class _EntriesFamily(TypedDict):
    """Entries ``(in_B, row, column)`` of a linear plant, named ``names``."""

    kind: Literal["entries"]
    a: NDArray[np.float64]
    b: NDArray[np.float64]
    input_names: list[str]
    entries: list[tuple[bool, int, int]]
    names: list[str]
    distributions: list[_DistSpec]

class _PlantsFamily(TypedDict):
    """Given plants: ``a`` is ``(N, n, n)``, ``b`` ``(N, n, m)``; no parameters."""

    kind: Literal["plants"]
    a: NDArray[np.float64]
    b: NDArray[np.float64]
    input_names: list[str]
    distributions: list[_DistSpec]

_Family = _MaresFamily | _EntriesFamily | _PlantsFamily

class _FixedGain(TypedDict):
    mode: Literal["fixed"]
    k: NDArray[np.float64]

class _Redesign(TypedDict):
    mode: Literal["redesign"]
    eigenvalues: NDArray[np.complex128]
    desired: NDArray[np.complex128] | None
    weights: NDArray[np.float64] | None
    method: str
    free: str

class _Controller(TypedDict):
    """The augmented (integrator) structure of the design and how each sample gets its gain."""

    a_aug: NDArray[np.float64]
    g: NDArray[np.float64]
    e: NDArray[np.float64]
    gain: _FixedGain | _Redesign

class _Tracking(TypedDict):
    kind: Literal["tracking"]
    references: list[list[_Component]]
    outputs: list[str]
    dt: float
    n_steps: int

class _Follow(TypedDict):
    kind: Literal["follow"]
    seabed: dict[str, Any]
    altimeter: dict[str, Any]
    estimator: dict[str, Any]
    guidance: dict[str, Any]
    channels: tuple[int | None, int, int, int, int]
    timing: tuple[float, float, float, float]
    vary_terrain: bool

_Scenario = _Tracking | _Follow

class _Actuators(TypedDict):
    """The family's own actuators, each sample's as it has them."""

    kind: Literal["actuators"]

class _BoxSaturation(TypedDict):
    kind: Literal["box"]
    lower: list[float]
    upper: list[float]

class _AllocationSaturation(TypedDict):
    kind: Literal["allocation"]
    allocation: NDArray[np.float64]
    lower: list[float]
    upper: list[float]

_Saturation = _Actuators | _BoxSaturation | _AllocationSaturation

class _SampleSaturation(TypedDict):
    """Per-input bounds (``allocation`` None) or actuator bounds behind ``u = P f``."""

    lower: list[float]
    upper: list[float]
    allocation: NDArray[np.float64] | None

@final
class Feedforward:
    """The two-degree-of-freedom ramp feedforward of a loop (see ``mares_ea.feedforward``)."""

    def __new__(
        cls,
        a: NDArray[np.float64],
        b: NDArray[np.float64],
        e: NDArray[np.float64],
        k: NDArray[np.float64],
        measured: int,
        kind: Literal["full", "ramp", "model"] = "full",
        tau: float | None = None,
    ) -> Feedforward: ...
    @property
    def kind(self) -> Literal["full", "ramp", "model"]: ...
    @property
    def tau(self) -> float | None: ...
    @property
    def measured(self) -> int: ...
    @property
    def N_x0(self) -> NDArray[np.float64]: ...
    @property
    def N_x1(self) -> NDArray[np.float64]: ...
    @property
    def N_u0(self) -> NDArray[np.float64]: ...
    @property
    def N_u1(self) -> NDArray[np.float64]: ...
    @property
    def N_u2(self) -> NDArray[np.float64]: ...
    @property
    def F0(self) -> NDArray[np.float64]: ...
    @property
    def F1(self) -> NDArray[np.float64]: ...

@final
class SweepPlan:
    """A validated Monte Carlo sweep; ``run`` computes the rows of an index range."""

    def __new__(
        cls,
        family: _Family,
        controller: _Controller,
        scenario: _Scenario | None = None,
        saturation: _Saturation | None = None,
        *,
        seed: int,
        divergence_limit: float = 1e10,
        sampling: tuple[float, int] | None = None,
        anti_windup: tuple[str, float] | None = None,
        feedforward: Feedforward | None = None,
    ) -> SweepPlan: ...
    @property
    def parameter_names(self) -> list[str]: ...
    @property
    def columns(self) -> list[str]: ...
    @property
    def snapped(self) -> bool: ...
    @property
    def n_eigenvalues(self) -> int: ...
    def sample_saturation(self, index: int) -> _SampleSaturation | None: ...
    def run(self, start: int, count: int, workers: int) -> NDArray[np.float64]: ...

def distribution_ppf(spec: _DistSpec, u: NDArray[np.float64]) -> NDArray[np.float64]: ...
def check_config(part: str, cfg: dict[str, Any]) -> None: ...
def seabed_points(
    profile_cfg: dict[str, Any], x_min: float, x_max: float
) -> tuple[list[float], list[float]]: ...
def follow(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    g: NDArray[np.float64],
    e: NDArray[np.float64],
    k: NDArray[np.float64],
    seabed: dict[str, Any],
    altimeter: dict[str, Any],
    estimator: dict[str, Any],
    guidance: dict[str, Any],
    channels: tuple[int | None, int, int, int, int],
    timing: tuple[float, float, float, float],
    seed: int,
    bounds: tuple[list[float], list[float]] | None = None,
    allocation: NDArray[np.float64] | None = None,
    lag: list[float] | None = None,
    divergence_limit: float = 1e6,
    truth: tuple[Vehicle, list[float], list[float], list[int]] | None = None,
    sampling: tuple[float, int, int] | None = None,
    anti_windup: tuple[str, float, int] | None = None,
    feedforward: Feedforward | None = None,
) -> _FollowRun: ...

@final
class Vehicle:
    def __new__(cls, name: str, params: list[float] | None = None) -> Vehicle: ...
    @property
    def name(self) -> str: ...
    @property
    def params(self) -> list[float]: ...
    @property
    def input_limits(self) -> list[float]: ...
    def dynamics(
        self, state: NDArray[np.float64], inputs: NDArray[np.float64]
    ) -> NDArray[np.float64]: ...
    def jacobian(
        self, state: NDArray[np.float64], inputs: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
    def trim(self, u0: float) -> tuple[list[float], list[float]]: ...
    def linearize(self, u0: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...

def vehicle_model(
    name: str,
) -> tuple[list[str], list[float], list[str], list[str], float]: ...
