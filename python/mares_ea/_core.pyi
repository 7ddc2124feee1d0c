"""Type stubs of the Rust extension module ``mares_ea._core`` (checked by mypy stubtest)."""

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "MARES_NOMINAL",
    "MARES_PARAMETER_NAMES",
    "EigenstructureError",
    "SimulationError",
    "SweepError",
    "__version__",
    "assign_eigenstructure",
    "mares_allocation",
    "mares_diving_model",
    "reference_values",
    "simulate",
]

__version__: str
MARES_PARAMETER_NAMES: list[str]
MARES_NOMINAL: list[float]

class EigenstructureError(ValueError): ...
class SimulationError(ValueError): ...
class SweepError(ValueError): ...

def assign_eigenstructure(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    eigenvalues: NDArray[np.complex128],
    desired: NDArray[np.complex128] | None = None,
    weights: NDArray[np.float64] | None = None,
    method: str = "cls",
    state_names: list[str] = ...,
) -> dict[str, Any]: ...
def mares_diving_model(
    params: list[float],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def mares_allocation(l_v: float) -> NDArray[np.float64]: ...

_Component = tuple[list[float], list[float], list[float], float]

def reference_values(
    parts: list[_Component], t: NDArray[np.float64], side: str = "right"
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
) -> dict[str, Any]: ...
