"""Input conversions shared by the package's modules (not public API)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

MAX_STEPS = 2**40
"""Most steps a time grid may have: far beyond any run that could be recorded or swept, so a
``t_final / dt`` above it is a mistake (a dt in the wrong unit), refused before any work."""


def to_float(
    value: Any, name: str, error: type[ValueError] = ValueError, *, array: bool = False
) -> Any:
    """``float(value)`` (a float64 array with ``array``). An integer too large for a float
    raises ``error`` rather than an OverflowError, like any other value out of range, and so
    does a complex array (numpy would drop its imaginary parts with a warning)."""
    if array and np.iscomplexobj(value):
        raise error(f"{name} must be real, got complex values")
    try:
        return np.asarray(value, dtype=np.float64) if array else float(value)
    except OverflowError:
        raise error(f"{name} has an integer too large for a float") from None


def is_int(value: Any) -> bool:
    """Whether ``value`` is an integer, a Python or numpy one, and not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def positive_finite(value: Any, name: str, error: type[ValueError] = ValueError) -> float:
    """``value`` as a float if it is a real number, positive and finite, else ``error``."""
    if not (
        isinstance(value, (int, float, np.integer, np.floating))
        and not isinstance(value, bool)
        and math.isfinite(to_float(value, name, error))
        and value > 0
    ):
        raise error(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


def time_grid(t_final: Any, dt: Any, error: type[ValueError] = ValueError) -> int:
    """The number of steps ``ceil(t_final / dt)`` of the grid ``t_k = k dt`` that covers
    ``[0, t_final]``, after checking that both are positive finite numbers (s) and the grid
    has at most :data:`MAX_STEPS` steps; else ``error``."""
    steps = positive_finite(t_final, "t_final", error) / positive_finite(dt, "dt", error)
    if not steps <= MAX_STEPS:  # also inf, when the ratio overflows
        raise error(
            f"t_final / dt = {steps:.3g} steps is too many (at most {MAX_STEPS:.3g}); "
            "increase dt or shorten t_final"
        )
    # A t_final that is a whole number of steps up to rounding needs no extra step; any
    # positive t_final needs one.
    return max(1, math.ceil(steps - 1e-9))


def read_format(
    path: str | Path,
    name: str,
    version: int | tuple[int, ...],
    what: str,
    error: type[ValueError],
) -> dict[str, Any]:
    """The JSON object of the file ``path`` written in format ``name``, ``version`` (a
    mares-ea ``what`` file; a tuple: any of these versions), else ``error`` saying which of
    the three it is not. An unreadable file raises OSError."""
    versions = version if isinstance(version, tuple) else (version,)
    try:
        data = json.loads(Path(path).read_text())
    except UnicodeDecodeError:
        # Its message would quote the bytes.
        raise error(f"{path} is not a mares-ea {what} file (not UTF-8 text)") from None
    except (json.JSONDecodeError, RecursionError) as exc:
        raise error(f"{path} is not a mares-ea {what} file: {exc!r}") from None
    if not isinstance(data, dict) or data.get("format") != name:
        raise error(f'{path} is not a mares-ea {what} file (no "format": "{name}")')
    found = data.get("version")
    if type(found) is not int or found not in versions:
        raise error(
            f"{path} has {what} format version {found!r}; this mares-ea reads "
            f"version {' or '.join(map(str, versions))}"
        )
    return data
