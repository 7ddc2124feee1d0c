"""Type stubs of the Rust extension module ``mares_ea._core`` (checked by mypy stubtest)."""

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "EigenstructureError",
    "MARES_NOMINAL",
    "MARES_PARAMETER_NAMES",
    "SimulationError",
    "SweepError",
    "__version__",
    "assign_eigenstructure",
    "mares_allocation",
    "mares_diving_model",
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
