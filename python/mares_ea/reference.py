"""Reference signals for tracked outputs: steps, ramps, piecewise-linear and sampled signals.

Every reference is a piecewise-linear function of time with possible jumps; references add
(``Reference.step(5, 0.26) + Reference.ramp(5, -0.26, end=20)``) and scale. The simulator
evaluates each RK4 step ``[t_k, t_k + h]`` on the signal *on that interval*: right limit at
``t_k``, value at the midpoint, left limit at ``t_k + h``, so a jump on a grid point acts from
that point on. Kinks between grid points are evaluated where they are (a signal sampled finer
than the grid is followed exactly at these times); a jump between grid points is snapped to
the nearest grid point (with a ``RuntimeWarning``). Breakpoints before ``t = 0`` only set the
initial value, the left limit at 0. :func:`~mares_ea.simulate` warns (:class:`ReferenceWarning`)
when a reference still changes after the run ends, or a sampled one ends before it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._core import MaresEaError

__all__ = ["Reference", "ReferenceWarning"]

Component = tuple[list[float], list[float], list[float], float]


def _finite(values: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        arr = np.asarray(values, dtype=np.float64).reshape(-1)
    except OverflowError:
        raise MaresEaError(f"{name} must be finite (an integer too large for a float)") from None
    if not np.all(np.isfinite(arr)):
        raise MaresEaError(f"{name} must be finite (no NaN or Inf)")
    return arr


def _component(part: Component) -> Component:
    """A ``(times, left, right, tail_slope)`` piece as finite floats (the core checks order)."""
    try:
        times, left, right, slope = part
    except (TypeError, ValueError):
        raise MaresEaError(
            f"a reference component is (times, left, right, tail_slope), got {part!r}"
        ) from None
    (s,) = _finite([slope], "tail slope")
    return (
        _finite(times, "times").tolist(),
        _finite(left, "left values").tolist(),
        _finite(right, "right values").tolist(),
        float(s),
    )


class ReferenceWarning(UserWarning):
    """A reference is legal but probably not what was meant for the run (see the message)."""


class Reference:
    """A scalar reference signal ``r(t)``, the sum of its components.

    Build with the class methods and combine with ``+``, ``-``, scalar ``*`` and ``/``. Call it to
    evaluate: ``ref(t)`` (right limits at jumps) or ``ref(t, side="left")``.
    """

    __slots__ = ("_parts", "_sample_end")

    def __init__(self, parts: Sequence[Component] = ()) -> None:
        self._parts: tuple[Component, ...] = tuple(_component(part) for part in parts)
        self._sample_end: float | None = None

    # -- constructors ----------------------------------------------------------------------
    @classmethod
    def constant(cls, value: float) -> Reference:
        """``r(t) = value``."""
        (v,) = _finite([value], "value")
        return cls([([0.0], [float(v)], [float(v)], 0.0)])

    @classmethod
    def step(cls, time: float, amplitude: float, initial: float = 0.0) -> Reference:
        """``initial`` before ``time``, ``initial + amplitude`` from ``time`` on (s)."""
        t, a, i = _finite([time, amplitude, initial], "step time, amplitude and initial value")
        return cls([([float(t)], [float(i)], [float(i + a)], 0.0)])

    @classmethod
    def ramp(cls, start: float, slope: float, end: float | None = None) -> Reference:
        """0 before ``start``, then rising with ``slope`` (units/s) until ``end`` (held after),
        or forever when ``end`` is None."""
        start_, slope_ = _finite([start, slope], "ramp start and slope")
        if end is None:
            return cls([([float(start_)], [0.0], [0.0], float(slope_))])
        (end_,) = _finite([end], "ramp end")
        if not end_ > start_:
            raise MaresEaError(f"ramp end ({end_}) must be after its start ({start_})")
        top = float(slope_ * (end_ - start_))
        return cls([([float(start_), float(end_)], [0.0, top], [0.0, top], 0.0)])

    @classmethod
    def piecewise_linear(cls, times: ArrayLike, values: ArrayLike) -> Reference:
        """Linear interpolation through ``(times, values)``, constant outside.

        Repeat a time to make a jump: ``times=[0, 5, 5, 10]``, ``values=[0, 0, 1, 1]``.
        """
        t = _finite(times, "times")
        v = _finite(values, "values")
        if t.shape != v.shape or t.size == 0:
            raise MaresEaError("times and values must be non-empty and of the same length")
        if np.any(np.diff(t) < 0):
            raise MaresEaError("times must be non-decreasing")
        uniq, first = np.unique(t, return_index=True)
        last = np.searchsorted(t, uniq, side="right") - 1
        if np.any(last - first > 1):
            raise MaresEaError("a time may appear at most twice (once for each side of a jump)")
        return cls([(uniq.tolist(), v[first].tolist(), v[last].tolist(), 0.0)])

    @classmethod
    def sampled(cls, t: ArrayLike, values: ArrayLike) -> Reference:
        """A signal sampled at times ``t`` (s), linear between samples (so on the simulation
        grid RK4's midpoint sees the average of neighbouring samples; sampled finer than the
        grid, the simulation follows it at RK4's stage times)."""
        t_ = _finite(t, "t")
        if np.any(np.diff(t_) <= 0):
            raise MaresEaError("sample times must be strictly increasing")
        ref = cls.piecewise_linear(t_, values)
        ref._sample_end = float(t_[-1])
        return ref

    # -- algebra ---------------------------------------------------------------------------
    def __add__(self, other: Reference | float) -> Reference:
        if isinstance(other, (int, float, np.floating, np.integer)):
            other = Reference.constant(other)
        if not isinstance(other, Reference):
            return NotImplemented
        out = Reference(self._parts + other._parts)
        ends = [e for e in (self._sample_end, other._sample_end) if e is not None]
        out._sample_end = min(ends, default=None)
        return out

    __radd__ = __add__

    def __mul__(self, factor: float) -> Reference:
        if not isinstance(factor, (int, float, np.floating, np.integer)):
            return NotImplemented
        (f,) = _finite([factor], "factor")
        f = float(f)
        out = Reference(
            [(t, [f * x for x in lv], [f * x for x in rv], f * s) for t, lv, rv, s in self._parts]
        )
        out._sample_end = self._sample_end
        return out

    __rmul__ = __mul__

    def __neg__(self) -> Reference:
        return self * -1.0

    def __sub__(self, other: Reference | float) -> Reference:
        if not isinstance(other, (Reference, int, float, np.floating, np.integer)):
            return NotImplemented
        return self + (-other)

    def __rsub__(self, other: float) -> Reference:
        if not isinstance(other, (int, float, np.floating, np.integer)):
            return NotImplemented
        return -self + other

    def __truediv__(self, divisor: float) -> Reference:
        if not isinstance(divisor, (int, float, np.floating, np.integer)):
            return NotImplemented
        d = float(_finite([divisor], "divisor")[0])
        if d == 0 or not math.isfinite(1.0 / d):
            raise MaresEaError(f"cannot divide a reference by {d!r}: its reciprocal is not finite")
        return self * (1.0 / d)

    # -- evaluation ------------------------------------------------------------------------
    def __call__(
        self, t: ArrayLike, side: Literal["left", "right"] = "right"
    ) -> NDArray[np.float64]:
        """Values at times ``t``; at a jump, its right (default) or left limit."""
        arr = np.asarray(t, dtype=np.float64)
        out = _core.reference_values(list(self._parts), arr.reshape(-1), side)
        return out.reshape(arr.shape)

    @property
    def components(self) -> tuple[Component, ...]:
        """The ``(times, left, right, tail_slope)`` pieces whose sum is the signal."""
        return self._parts

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """The times (s) of every component's breakpoints (jumps, kinks, ramp starts and
        ends, samples), sorted, without repeats."""
        return tuple(sorted({t for times, _, _, _ in self._parts for t in times}))

    @property
    def sample_end(self) -> float | None:
        """The last sample time (s) of a :meth:`sampled` signal (the earliest, if a sum holds
        several); None for a signal without sampled data. After it the signal holds its last
        sample."""
        return self._sample_end

    def __repr__(self) -> str:
        return f"Reference({len(self._parts)} component(s))"
