"""Monte Carlo robustness sweeps over model-parameter uncertainty.

The Rust engine computes every sample (parameters, closed-loop spectrum, optional scenario
simulation with metrics) in parallel with the GIL released; this module validates the
request, splits the index range into chunks (for progress bars, Ctrl-C and Dask) and wraps
the table in a :class:`SweepResult`.

Random streams: every random number in the package comes from a ChaCha8 stream keyed by
``(seed, purpose, index)``, the purpose being sweep parameters, terrain or sensor. A single
run uses index 0: ``Seabed.random(seed=s)`` draws its terrain from ``(s, terrain, 0)`` and
``bottom.follow(seed=s)`` its sensor noise, dropouts and outliers from ``(s, sensor, 0)``. A
sweep with ``seed=s`` gives sample ``i`` the streams ``(s, parameters, i)`` (one uniform per
parameter through the distribution's inverse CDF) and, in a bottom-following sweep,
``(s, sensor, i)`` and, with ``vary_terrain``, ``(s, terrain, i)``. Distinct keys never
share numbers: the terrain and the sensor noise of one seed are independent.

Reproducibility: a sample's result depends only on ``(seed, i)``. With the same build on the
same kind of machine, results are bit-identical for any ``workers``, ``chunk_size`` and
``backend`` (across different CPUs or platforms, SIMD kernels and libm may differ in the last
bits).
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import signal
import warnings
import zipfile
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._checks import is_int, positive_finite, to_float
from ._core import SimulationError, SweepError
from .bottom import FollowScenario
from .eigenstructure import EigenstructureDesign, EigenstructureWarning
from .plant import LinearPlant
from .reference import ReferenceWarning
from .scenario import Scenario, paper_scenario
from .simulate import (
    Saturation,
    anti_windup_args,
    feedforward_args,
    rk4_grows,
    rk4_hint,
    sampling_args,
    saturation_args,
    simulate,
    warn_outside_run,
    warn_snapped,
)
from .simulate import feedforward as feedforward_of
from .vehicle import LINEAR_STATE_NAMES, TruthMapping

if TYPE_CHECKING:
    from ._core import _Family, _Saturation
    from .store import StoredSweep
    from .vehicle import Trim, Vehicle

__all__ = [
    "Fixed",
    "Normal",
    "SweepError",
    "SweepResult",
    "SweepSummary",
    "TruncatedNormal",
    "Uncertainty",
    "Uniform",
    "monte_carlo",
    "relative_spread",
]

FORMAT_NAME = "mares-ea-sweep"
FORMAT_VERSION = 1
MAX_WORKERS = 4096
"""Most threads (or Dask workers) a sweep starts."""
MAX_TABLE_BYTES = 8 * 2**30
"""Largest result table a sweep allocates (about 17 million samples with a scenario); with a
``store``, the largest chunk."""
STORE_CHUNK_SAMPLES = 32768
"""Fewest samples per chunk, and so per file, of a sweep streamed to a ``store`` by default."""
MAX_CHUNKS = 1_000_000
"""Most chunks a sweep is split into (with a ``store``, files)."""
NO_OVERSHOOT_TOLERANCE = 0.1
"""Overshoot below this (% of the reference change) counts as none in summaries."""
_FLAGS = frozenset({"stable", "valid", "design_ok", "diverged"})
"""Per-sample flags, not metrics: they have no statistics and no worse direction."""


# -- distributions --------------------------------------------------------------------------


class _Distribution:
    """What every distribution shares: its core spec and inverse CDF."""

    def spec(self) -> tuple[str, float, float, float, float]:
        raise NotImplementedError

    def ppf(self, u: ArrayLike) -> NDArray[np.float64]:
        """The value at probability ``u`` (array-like, each in (0, 1)): the inverse CDF a
        sweep applies to each sample's uniform draws, in the parameter's units.

        A :class:`TruncatedNormal` window on one side of the mean is inverted through tail
        ratios, so its values are finite and inside the window however many sigmas out it
        lies (the tests compare with ``scipy.stats.truncnorm.ppf``)."""
        _validate(type(self).__name__, self)
        q = np.asarray(u, dtype=float)
        if not np.all((q > 0) & (q < 1)):
            raise SweepError("probabilities must be in (0, 1)")
        return _core.distribution_ppf(self.spec(), q.ravel()).reshape(q.shape)


@dataclass(frozen=True)
class Fixed(_Distribution):
    """A parameter held at ``value``."""

    value: float

    def spec(self) -> tuple[str, float, float, float, float]:
        return ("fixed", float(self.value), 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Uniform(_Distribution):
    """Uniform on ``[low, high]``."""

    low: float
    high: float

    @classmethod
    def relative(cls, nominal: float, fraction: float) -> Uniform:
        """``nominal * (1 +/- fraction)``, ``0 <= fraction <= 1`` (see :func:`relative_spread`)."""
        nominal = to_float(nominal, "nominal", SweepError)
        fraction = relative_spread(fraction)
        a, b = nominal * (1 - fraction), nominal * (1 + fraction)
        return cls(min(a, b), max(a, b))

    @classmethod
    def absolute(cls, nominal: float, delta: float) -> Uniform:
        """``nominal +/- delta``."""
        nominal = to_float(nominal, "nominal", SweepError)
        delta = to_float(delta, "absolute uncertainty", SweepError)
        if not delta >= 0:
            raise SweepError(f"absolute uncertainty must be >= 0, got {delta}")
        return cls(nominal - delta, nominal + delta)

    def spec(self) -> tuple[str, float, float, float, float]:
        return ("uniform", float(self.low), float(self.high), 0.0, 0.0)


@dataclass(frozen=True)
class Normal(_Distribution):
    """Normal with ``mean`` and standard deviation ``sigma``."""

    mean: float
    sigma: float

    def spec(self) -> tuple[str, float, float, float, float]:
        return ("normal", float(self.mean), float(self.sigma), 0.0, 0.0)


@dataclass(frozen=True)
class TruncatedNormal(_Distribution):
    """Normal(``mean``, ``sigma``) restricted to ``[low, high]`` (sampled by inverse CDF;
    either bound may be infinite, and the window may lie any number of sigmas out)."""

    mean: float
    sigma: float
    low: float
    high: float

    def spec(self) -> tuple[str, float, float, float, float]:
        return ("truncnorm", float(self.mean), float(self.sigma), float(self.low), float(self.high))


Distribution = Fixed | Uniform | Normal | TruncatedNormal


def relative_spread(fraction: float) -> float:
    """``fraction`` as a float if it is a valid relative spread ``+/- fraction``, else a
    SweepError: every relative uncertainty (:meth:`Uniform.relative`, a number in an
    :class:`Uncertainty`, ``mares.uncertainty(relative)``, ``--relative``) passes here.

    Above 1 the lower bound ``nominal * (1 - fraction)`` has the other sign, so samples would
    flip the sign of the parameter (a damping would become a drive); give such a range
    explicitly as ``Uniform(low, high)`` if it is meant.
    """
    if isinstance(fraction, (str, bytes, bool, np.bool_)):
        raise SweepError(f"relative uncertainty must be a number in [0, 1], got {fraction!r}")
    value = to_float(fraction, "relative uncertainty", SweepError)
    if not 0 <= value <= 1:
        raise SweepError(
            f"relative uncertainty must be in [0, 1], got {fraction!r}: above 1 it would flip "
            "the sign of the parameter; give Uniform(low, high) for such a range"
        )
    return value


def _validate(name: str, d: _Distribution) -> None:
    try:
        vals = [float(v) for v in d.spec()[1:]]
    except (OverflowError, TypeError, ValueError):
        raise SweepError(f"{name}: distribution parameters must be real numbers, got {d}") from None
    # A truncated normal may be open on one side (low=-inf or high=inf).
    finite_needed = vals[:2] if isinstance(d, TruncatedNormal) else vals
    if not all(math.isfinite(v) for v in finite_needed) or any(math.isnan(v) for v in vals):
        raise SweepError(f"{name}: distribution parameters must be finite, got {d}")
    if isinstance(d, Uniform) and d.low > d.high:
        raise SweepError(f"{name}: uniform bounds inverted (low {d.low} > high {d.high})")
    if isinstance(d, Uniform) and not math.isfinite(d.high - d.low):
        # A draw is low + (high - low) u: an infinite width would make every draw infinite.
        raise SweepError(
            f"{name}: the uniform's width high - low = {d.high} - {d.low} overflows a float; "
            "give narrower bounds"
        )
    if isinstance(d, (Normal, TruncatedNormal)) and d.sigma < 0:
        raise SweepError(f"{name}: sigma must be >= 0, got {d.sigma}")
    if isinstance(d, TruncatedNormal) and not d.low < d.high:
        raise SweepError(f"{name}: truncation bounds must satisfy low < high, got {d}")


# -- uncertainty ----------------------------------------------------------------------------


class Uncertainty:
    """Distributions of the uncertain parameters of a plant model.

    ``Uncertainty({"m33": Uniform(50, 75), "u0": 0.1})`` (the MARES model; a number is a
    relative uniform uncertainty, unnamed parameters stay nominal), or
    :meth:`for_plant` for entries of any :class:`LinearPlant`.

    ``plant_size`` is ``(states, inputs)`` of the plant it perturbs (before integrators);
    :func:`monte_carlo` refuses a design on a plant of another size.
    """

    def __init__(
        self,
        distributions: Mapping[str, Distribution | float] | None = None,
        *,
        model: Literal["mares", "entries", "vehicle"] = "mares",
        plant: LinearPlant | None = None,
        entries: tuple[tuple[bool, int, int], ...] = (),
        names: tuple[str, ...] | None = None,
        nominal: NDArray[np.float64] | None = None,
        vehicle: str | None = None,
    ) -> None:
        self.vehicle = vehicle
        if model == "mares":
            names = tuple(_core.MARES_PARAMETER_NAMES)
            nominal = np.array(_core.MARES_NOMINAL)
            self.plant_size = (len(_core.MARES_STATE_NAMES), len(_core.MARES_INPUT_NAMES))
        elif model == "vehicle":
            if vehicle is None or names is None or nominal is None:
                raise SweepError(
                    "use Vehicle.uncertainty(...) for the coefficients of a nonlinear vehicle"
                )
            n_inputs = len(_core.vehicle_model(vehicle)[3])
            self.plant_size = (len(LINEAR_STATE_NAMES), n_inputs)
        elif plant is None or names is None or nominal is None:
            raise SweepError("use Uncertainty.for_plant(plant, {...}) for a generic plant")
        else:
            self.plant_size = (plant.n_states, plant.n_inputs)
        self.model = model
        self.plant = plant
        self.entries = entries
        self.parameter_names: tuple[str, ...] = tuple(names)
        self.nominal = np.asarray(nominal, dtype=float)
        given = dict(distributions or {})
        unknown = set(given) - set(self.parameter_names)
        if unknown:
            raise SweepError(
                f"unknown parameter(s) {sorted(unknown)}; the parameters are "
                f"{', '.join(self.parameter_names)}"
            )
        self.distributions: dict[str, Distribution] = {}
        for name, nom in zip(self.parameter_names, self.nominal, strict=True):
            d = given.get(name, Fixed(float(nom)))
            # A number is a relative spread; True would be a spread of 100 %, so not a number.
            if isinstance(d, (int, float, np.integer, np.floating)) and not isinstance(
                d, (bool, np.bool_)
            ):
                try:
                    d = Uniform.relative(float(nom), d)
                except SweepError as exc:
                    raise SweepError(f"{name}: {exc}") from None
            if not isinstance(d, (Fixed, Uniform, Normal, TruncatedNormal)):
                raise SweepError(f"{name}: expected a distribution or a number, got {d!r}")
            _validate(name, d)
            self.distributions[name] = d

    @classmethod
    def for_plant(
        cls,
        plant: LinearPlant,
        distributions: Mapping[str | tuple[str, int | str, int | str], Distribution | float],
    ) -> Uncertainty:
        """Uncertainty on entries of ``plant.A`` / ``plant.B``.

        Parameters
        ----------
        plant : LinearPlant or python-control StateSpace
            The plant the design's ``K`` was computed for, before integrators (its
            ``.base`` if augmented).
        distributions : mapping entry -> distribution or number
            An entry is ``"A[row,column]"`` or ``("A", row, column)`` (likewise ``B``), row
            and column each a name or an index: rows and the columns of ``A`` are states,
            the columns of ``B`` inputs, so ``"A[w,q]"``, ``"B[q,M]"``, ``"A[1,2]"`` and
            ``"B[q,2]"`` all work. The parameter is named as the key is written. A number is
            a relative uniform uncertainty of the nominal entry, at most 1
            (:func:`relative_spread`).

        Raises
        ------
        SweepError
            A malformed key, an unknown name (the message lists the valid ones), an index
            outside the matrix, one entry given twice, or a bad distribution.

        Examples
        --------
        >>> from mares_ea import LinearPlant, Uncertainty, Uniform
        >>> plant = LinearPlant([[-1.0, 0.5], [0.0, -2.0]], [[0.0], [1.0]], ["w", "q"], ["M"])
        >>> unc = Uncertainty.for_plant(plant, {"A[w,q]": 0.2, ("B", "q", 0): Uniform(0.8, 1.2)})
        >>> unc.parameter_names, unc.distributions["A[w,q]"]
        (('A[w,q]', 'B[q,0]'), Uniform(low=0.4, high=0.6))
        """
        plant = LinearPlant.coerce(plant)
        names: list[str] = []
        entries: list[tuple[bool, int, int]] = []
        nominal: list[float] = []
        dists: dict[str, Distribution | float] = {}
        for key, d in distributions.items():
            mat, row, col = cls._entry_key(key)
            M = plant.A if mat == "A" else plant.B
            columns = plant.state_names if mat == "A" else plant.input_names
            i = cls._entry_index(key, row, plant.state_names, "state", mat, M.shape)
            j = cls._entry_index(
                key, col, columns, "state" if mat == "A" else "input", mat, M.shape
            )
            entry = (mat == "B", i, j)
            if entry in entries:
                raise SweepError(
                    f"entry {key!r} is {mat}[{i},{j}], given twice "
                    f"(also as {names[entries.index(entry)]!r})"
                )
            name = f"{mat}[{row},{col}]"
            names.append(name)
            entries.append(entry)
            nominal.append(float(M[i, j]))
            dists[name] = d
        return cls(
            dists,
            model="entries",
            plant=plant,
            entries=tuple(entries),
            names=tuple(names),
            nominal=np.array(nominal),
        )

    @staticmethod
    def _entry_key(key: Any) -> tuple[str, Any, Any]:
        """``(matrix, row, column)`` of a :meth:`for_plant` key; in a string key an integer
        literal is an index and anything else a name."""
        if isinstance(key, str):
            mat, bracket, rest = key.partition("[")
            parts = (
                [p.strip() for p in rest[:-1].split(",")] if bracket and rest.endswith("]") else []
            )
            if len(parts) != 2 or not all(parts):
                raise SweepError(
                    f"entry {key!r} must look like 'A[w,q]' or 'A[1,3]' (matrix, row, column)"
                )
            row, col = (Uncertainty._index_or_name(p) for p in parts)
        else:
            try:
                mat, row, col = key
            except (TypeError, ValueError):
                raise SweepError(f"entry {key!r} must be ('A' or 'B', row, column)") from None
        if mat not in ("A", "B"):
            raise SweepError(f"entry {key!r}: the matrix must be 'A' or 'B'")
        return mat, row, col

    @staticmethod
    def _index_or_name(text: str) -> int | str:
        try:
            return int(text)
        except ValueError:
            return text

    @staticmethod
    def _entry_index(
        key: Any, position: Any, names: Sequence[str], what: str, mat: str, shape: tuple[int, ...]
    ) -> int:
        """The row or column index of ``position`` (a name among ``names`` or an index)."""
        if isinstance(position, str):
            if position not in names:
                raise SweepError(
                    f"entry {key!r}: unknown {what} {position!r}; the {what}s are "
                    f"{', '.join(names)}"
                )
            return names.index(position)
        if not is_int(position):
            raise SweepError(f"entry {key!r}: row and column must be names or integers")
        if not 0 <= position < len(names):
            raise SweepError(f"entry {key!r} is outside {mat} ({shape[0]} x {shape[1]})")
        return int(position)

    def check_design(self, design: EigenstructureDesign) -> None:
        """Raise SweepError unless ``design``'s plant (before integrators) is one this
        uncertainty perturbs: the MARES diving model, or a plant of ``plant_size``."""
        base = design.plant.base or design.plant
        if self.model == "vehicle":
            if base.state_names != LINEAR_STATE_NAMES:
                raise SweepError(
                    f"a sweep on the nonlinear {self.vehicle} needs a design whose plant "
                    f"(before integrators) has the states {LINEAR_STATE_NAMES} of its "
                    f"linearisation (Vehicle.linearize); got {base.state_names}"
                )
        elif self.model == "mares":
            states, inputs = tuple(_core.MARES_STATE_NAMES), tuple(_core.MARES_INPUT_NAMES)
            if base.state_names != states or base.input_names != inputs:
                raise SweepError(
                    "the MARES uncertainty needs a design on the MARES diving model (states "
                    f"{states}, inputs {inputs}); got {base!r}"
                )
        elif (base.n_states, base.n_inputs) != self.plant_size:

            def size(n: int, m: int) -> str:
                return f"{n} state{'s' * (n != 1)} and {m} input{'s' * (m != 1)}"

            raise SweepError(
                f"the uncertainty was built for a plant with {size(*self.plant_size)}, but the "
                f"design's plant (before integrators) has {size(base.n_states, base.n_inputs)};"
                " build it with Uncertainty.for_plant on design.plant.base (or design.plant if "
                "it has no integrators)"
            )

    def specs(self) -> list[tuple[str, float, float, float, float]]:
        return [self.distributions[n].spec() for n in self.parameter_names]

    def __repr__(self) -> str:
        uncertain = [n for n, d in self.distributions.items() if not isinstance(d, Fixed)]
        return f"Uncertainty(model={self.model!r}, uncertain={uncertain})"


# -- the sweep ------------------------------------------------------------------------------


def _aligned(value: Any) -> Any:
    """``value`` with every array in it aligned: arrays unpickled on a Dask worker may be
    unaligned views of a message buffer."""
    if isinstance(value, np.ndarray):
        return np.require(value, requirements="A")
    if isinstance(value, dict):
        return {k: _aligned(v) for k, v in value.items()}
    return value


def _plan(spec: dict[str, Any]) -> _core.SweepPlan:
    s = _aligned(spec)
    return _core.SweepPlan(
        s["family"],
        s["controller"],
        s["scenario"],
        s["saturation"],
        seed=s["seed"],
        divergence_limit=s["divergence_limit"],
        sampling=s["sampling"],
        anti_windup=s["anti_windup"],
        feedforward=None
        if s["feedforward"] is None
        else _core.Feedforward(*(_aligned(part) for part in s["feedforward"])),
    )


def _plant_batch(plants: Any, base: LinearPlant) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``plants = (A_batch, B_batch)`` as float arrays, checked against the design's plant."""
    try:
        a_batch, b_batch = (
            np.asarray(to_float(p, "plants", SweepError, array=True)) for p in plants
        )
    except SweepError:
        raise
    except (TypeError, ValueError) as exc:
        raise SweepError(
            f"plants must be a pair (A_batch, B_batch) of real arrays: {exc}"
        ) from None
    n, m = base.n_states, base.n_inputs
    N = a_batch.shape[0] if a_batch.ndim == 3 else -1
    if a_batch.shape != (N, n, n) or b_batch.shape != (N, n, m) or N < 1:
        raise SweepError(
            f"plants has A_batch {a_batch.shape} and B_batch {b_batch.shape}; the design's "
            f"plant of {n} states and {m} inputs needs (N, {n}, {n}) and (N, {n}, {m}) with "
            "the same N >= 1"
        )
    return a_batch, b_batch


def _family(
    uncertainty: Uncertainty | None,
    base: LinearPlant,
    batch: tuple[NDArray[np.float64], NDArray[np.float64]] | None,
    trim: Trim | None = None,
    nominal_operating_point: bool = True,
) -> _Family:
    """The core's plant family: the given ``batch`` of plants, or that of ``uncertainty``
    (entries of a generic plant replace those of the design's ``base``; a vehicle's
    coefficients, each sample trimmed at the speed of ``trim`` and flown about it or, unless
    ``nominal_operating_point``, about its own trim)."""
    if uncertainty is None:
        assert batch is not None
        return {
            "kind": "plants",
            "a": batch[0],
            "b": batch[1],
            "input_names": list(base.input_names),
            "distributions": [],
        }
    if uncertainty.model == "mares":
        return {"kind": "mares", "distributions": uncertainty.specs()}
    if uncertainty.model == "vehicle":
        assert uncertainty.vehicle is not None and trim is not None
        return {
            "kind": "vehicle",
            "model": uncertainty.vehicle,
            "u0": trim.u0,
            "trim": (trim.state.tolist(), trim.inputs.tolist())
            if nominal_operating_point
            else None,
            "distributions": uncertainty.specs(),
        }
    return {
        "kind": "entries",
        "a": base.A,
        "b": base.B,
        "input_names": list(base.input_names),
        "entries": list(uncertainty.entries),
        "names": list(uncertainty.parameter_names),
        "distributions": uncertainty.specs(),
    }


def _saturation(saturation: Literal["thrusters"] | Saturation | None, m: int) -> _Saturation | None:
    """The core's sweep saturation: ``"thrusters"`` are the family's own actuators, each
    sample's as it has them."""
    if saturation is None:
        return None
    if isinstance(saturation, str) and saturation == "thrusters":
        return {"kind": "actuators"}
    if not isinstance(saturation, Saturation):
        raise SweepError(
            f"saturation must be 'thrusters', a Saturation or None, got {saturation!r}"
        )
    (lower, upper), allocation, _ = saturation_args(saturation, None, m)
    if allocation is None:
        return {"kind": "box", "lower": lower, "upper": upper}
    return {"kind": "allocation", "allocation": allocation, "lower": lower, "upper": upper}


def _run_chunk(spec: dict[str, Any], start: int, count: int, workers: int) -> NDArray[np.float64]:
    """One index range; module-level so Dask can ship it to workers."""
    return _plan(spec).run(start, count, workers)


def monte_carlo(
    design: EigenstructureDesign,
    uncertainty: Uncertainty | None = None,
    *,
    plants: tuple[ArrayLike, ArrayLike] | None = None,
    scenario: Any = None,
    n_samples: int | None = None,
    seed: int | None = None,
    mode: Literal["fixed", "redesign"] = "fixed",
    workers: int | None = None,
    backend: Literal["local", "dask"] = "local",
    client: Any = None,
    chunk_size: int | None = None,
    progress: bool = False,
    saturation: Literal["thrusters"] | Saturation | None = None,
    divergence_limit: float = 1e10,
    keep_trajectories: Sequence[int] = (),
    truth: Vehicle | None = None,
    operating_point: Literal["nominal", "sample"] | None = None,
    Ts: float | None = None,
    delay: int = 0,
    anti_windup: str | None = None,
    anti_windup_gain: float | None = None,
    feedforward: bool | str = False,
    feedforward_tau: float | None = None,
    store: str | Path | None = None,
    overwrite: bool = False,
) -> SweepResult | StoredSweep:
    """Sweep ``n_samples`` perturbed plants through ``design``.

    Parameters
    ----------
    design : EigenstructureDesign
        The nominal design; its plant (before integrators) must match the uncertainty's model.
    uncertainty : Uncertainty
        e.g. ``mares.uncertainty(relative=0.2)``; or give ``plants`` instead.
    plants : (A_batch, B_batch), optional
        Any family of linear plants, generated by the caller: ``(N, n, n)`` and ``(N, n, m)``
        arrays of the design's plant size (before integrators). Sample ``i`` is plant ``i``
        (``n_samples`` is ``N``); the result has no parameter columns.
    scenario : str, Scenario or bottom.FollowScenario, optional
        ``"depth_step"`` or ``"slope"`` (the paper's; with ``truth``, the slope's depth ramp
        is at the speed the samples are trimmed at), or a :class:`~mares_ea.Scenario` for
        any plant (references by tracked output name, ``t_final``, ``dt``): simulate each
        sample (RK4 at the scenario's ``dt``) and record its metrics. A
        :class:`~mares_ea.bottom.FollowScenario` flies each sample over the seabed with its
        own sensor (and terrain) stream and records the bottom-following metrics
        (``hit_bottom``, ``altitude_error_rms``, ...). Without a scenario only the spectrum is
        computed.
    n_samples : int
        Required with an ``uncertainty``; with ``plants``, ``N`` (or omitted).
    seed : int
        Seed of the per-sample random streams (0 <= seed < 2**64): sample ``i`` draws its
        parameters, and in a bottom-following sweep its sensor noise and terrain, from streams
        keyed by ``(seed, i)`` (see the module docs). Required with an ``uncertainty``; with
        ``plants`` it only seeds bottom-following runs (default 0).
    mode : {'fixed', 'redesign'}
        ``'fixed'``: the nominal gain on every sample (robustness of the controller).
        ``'redesign'``: EA redone per sample with the design's specification (robustness of
        the procedure); per-sample condition numbers and residuals are recorded.
    workers : int, optional
        Threads (local) or Dask workers to start; default all cores.
    backend : {'local', 'dask'}
        ``'dask'`` runs chunks on ``client`` (a ``dask.distributed.Client``) or on a
        ``LocalCluster`` started for the call. Results are identical to ``'local'``.
    chunk_size : int, optional
        Samples per chunk (progress and Ctrl-C granularity; Dask task size). Most tracking
        sweeps fly their samples in groups of 8, a chunk's last group padded, so small chunks
        cost more per sample: chunks of 8 made a 2,000-sample slope sweep 1.6x slower
        than the default, chunks of 1 16x.
    progress : bool
        Show a progress bar (tqdm, on stderr).
    saturation : 'thrusters' or Saturation, optional
        ``'thrusters'``: the MARES 10 N thruster limits with each sample's lever arm.
    divergence_limit : float
        A simulation whose ``max |x|`` exceeds this is stopped and flagged ``diverged``. A
        sample whose linear loop is stable can diverge too, when its fastest modes are too
        fast for RK4 at the scenario's ``dt`` (``|lambda dt|`` beyond 2.6 to 2.8, by the
        eigenvalue's direction): a sweep of a linear, unsaturated, continuous loop then warns
        (``RuntimeWarning``) with the fastest such sample and a ``dt`` that would follow it
        (not for a store, whose rows are not held).
    keep_trajectories : sequence of int
        Sample indices whose full time series to keep (in ``result.trajectories``); they are
        re-simulated after the sweep through the same engine, so they match the sweep's
        metrics exactly. Memory otherwise stays O(n_samples x metrics).
    truth : Vehicle, optional
        Fly every sample on the nonlinear vehicle: ``uncertainty`` is then over its physical
        coefficients (:meth:`Vehicle.uncertainty <mares_ea.vehicle.Vehicle.uncertainty>`),
        each sample's vehicle is trimmed at the design's operating speed (``plant.trim``
        of a :meth:`~mares_ea.vehicle.Vehicle.linearize` plant, else the vehicle's nominal
        speed), its linearisation there gives the spectrum (and the redesign), and the
        scenario is flown on its nonlinear dynamics as :func:`~mares_ea.simulate` with
        ``truth`` does. The design's plant must have the linearisation's states ``u, w, q,
        theta, z`` and the vehicle's inputs. ``saturation='thrusters'`` is the vehicle's own
        input box; for MARES's thrusters pass ``mares.thruster_saturation()``. A sample
        whose vehicle does not trim is physical and counts as a design failure. A
        bottom-following scenario flies each sample's vehicle as
        :func:`~mares_ea.bottom.follow` with ``truth`` does, at the trim speed (the
        scenario's ``speed`` only sizes the seabed).
    operating_point : {'nominal', 'sample'}, optional
        With ``truth``: the trim the controller takes its deviations ``x_dev`` and its
        ``tau0`` from, and every run starts at. ``'nominal'``: the design's (the nominal
        vehicle's trim, as a controller built for it would fly every real vehicle; a vehicle
        whose own trim differs starts off its equilibrium and the integrators take up the
        difference). ``'sample'``: each sample's own trim (a controller re-trimmed for each
        vehicle, which a redesign implies). Default: ``'nominal'`` in ``mode='fixed'``,
        ``'sample'`` in ``mode='redesign'``.
    Ts : float, optional
        Control period (s) of a sampled controller in every sample's scenario run (default
        None: continuous), as in :func:`~mares_ea.simulate`; the scenario's ``dt`` (0.01 s,
        or the FollowScenario's) must divide it. Needs a scenario. The spectrum columns
        (``eigenvalues``, ``spectral_abscissa``, ``min_damping``, ``stable``) are then those
        of the sampled loop, its z-plane poles mapped to ``log(z) / Ts``
        (:func:`~mares_ea.sampled_poles`; with a delay of ``d`` periods, ``d`` times the plant
        states more of them).
    delay : int, default 0
        Measurement delay in whole control periods (needs ``Ts``).
    anti_windup : {None, "back_calculation", "conditioning"}, optional
        Anti-windup of every sample's integrators while its saturation clips the command,
        as in :func:`~mares_ea.simulate` (with its own ``K``, so a redesign gets its own
        correction). Needs a scenario (``"conditioning"``: also ``Ts`` or ``feedforward``).
    anti_windup_gain : float, optional
        The back-calculation gain ``Kb`` (1/s, >= 0; default
        :data:`mares_ea.simulate.ANTI_WINDUP_GAIN`). Needs ``anti_windup="back_calculation"``.
    feedforward : bool, "ramp" or "model", default False
        Two-degree-of-freedom ramp feedforward in every sample's scenario run, as in
        :func:`~mares_ea.simulate` (:func:`~mares_ea.feedforward`; True: the full law,
        "ramp": the ramp law, ``F0`` on the references' ramp part, "model": the model law
        with time constant ``feedforward_tau``; it flies each sample alone, not in lanes).
        ``mode='fixed'``: the
        design model's (nominal) feedforward on every sample, as a vehicle would fly it (the
        integrators absorb the sample's mismatch); ``mode='redesign'``: recomputed per sample
        from its model and gain (a sample whose steady state does not exist counts as a
        failed design). Needs a scenario.
    feedforward_tau : float, optional
        The model law's time constant (s, > 0). Needs ``feedforward="model"``.
    store : str or Path, optional
        Stream the per-sample results to a Parquet dataset in this directory, one file per
        chunk written where the chunk runs (on the Dask backend by the worker: the directory
        must be on a file system the workers share), instead of holding them in memory; the
        in-memory limit then bounds a chunk, not the sweep (layout:
        :mod:`mares_ea.store`). Needs pyarrow (``pip install 'mares-ea[store]'``). The rows
        are bit-identical to the sweep's without a store. The directory is created (with its
        parents) if it does not exist. Default chunk: at least
        :data:`~mares_ea.montecarlo.STORE_CHUNK_SAMPLES` samples, so a smaller sweep on the
        Dask backend is one task unless ``chunk_size`` splits it.
    overwrite : bool, default False
        Replace the sweep dataset already in ``store``. A store that is a file, or a
        directory holding other files, is refused either way (nothing but a dataset of
        mares-ea's is ever deleted).

    Returns
    -------
    SweepResult, or StoredSweep with ``store``
        The store's :class:`~mares_ea.store.StoredSweep` (as :meth:`SweepResult.open`).

    Notes
    -----
    Ctrl-C stops the sweep within about a second at the default chunk size (with a
    ``store`` on the local backend too: a file's chunk is computed a second's worth at a
    time) and raises ``KeyboardInterrupt``; no worker threads are left running.
    Samples whose parameters are not physical (a mass, inertia or lever arm <= 0, possible
    with normal distributions, or a parameter that is not finite) are flagged
    ``valid = False`` and have NaN metrics; they are excluded from every probability of
    :meth:`SweepResult.summary`. A physical sample whose redesign failed, whose linear closed
    loop is unstable or whose simulation diverged counts there as failing every criterion
    (see :class:`SweepSummary`).
    """
    if not isinstance(design, EigenstructureDesign):
        raise SweepError(f"design must be an EigenstructureDesign, got {type(design).__name__}")
    plant = design.plant
    base = plant.base or plant
    batch = None
    if plants is not None:
        if uncertainty is not None:
            raise SweepError("give either an uncertainty or plants=(A_batch, B_batch), not both")
        batch = _plant_batch(plants, base)
        if n_samples is None:
            n_samples = batch[0].shape[0]
        elif n_samples != batch[0].shape[0]:
            raise SweepError(
                f"n_samples = {n_samples!r} but plants holds {batch[0].shape[0]} plants; "
                "omit n_samples"
            )
        seed = 0 if seed is None else seed
    elif not isinstance(uncertainty, Uncertainty):
        raise SweepError(
            f"uncertainty must be an Uncertainty (or give plants=(A_batch, B_batch)), got "
            f"{type(uncertainty).__name__}"
        )
    if n_samples is None or seed is None:
        raise SweepError("a sweep over an uncertainty needs n_samples and seed")
    if not is_int(n_samples) or not 0 < n_samples < 2**63:
        raise SweepError(f"n_samples must be a positive integer below 2**63, got {n_samples!r}")
    if not is_int(seed) or not 0 <= seed < 2**64:
        raise SweepError(f"seed must be an integer in [0, 2**64), got {seed!r}")
    if mode not in ("fixed", "redesign"):
        raise SweepError(f"mode must be 'fixed' or 'redesign', got {mode!r}")
    if backend not in ("local", "dask"):
        raise SweepError(f"backend must be 'local' or 'dask', got {backend!r}")
    _check_client(backend, client)
    if workers is None:
        workers = os.cpu_count() or 1
    elif not is_int(workers) or not 0 < workers <= MAX_WORKERS:
        raise SweepError(
            f"workers must be positive, an integer of at most {MAX_WORKERS}, got {workers!r}"
        )
    if chunk_size is not None and (not is_int(chunk_size) or chunk_size <= 0):
        raise SweepError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    positive_finite(divergence_limit, "divergence_limit", SweepError)
    keep = None
    if not isinstance(keep_trajectories, (str, bytes)):
        # A list once: an iterator (a generator, say) can be read only once.
        with contextlib.suppress(TypeError):
            keep = list(keep_trajectories)
    if keep is None or not all(is_int(i) for i in keep):
        raise SweepError(
            f"keep_trajectories must be a sequence of sample indices, got {keep_trajectories!r}"
        )
    keep = [int(i) for i in keep]
    if keep and scenario is None:
        raise SweepError("keep_trajectories needs a scenario to simulate")
    if any(not 0 <= i < n_samples for i in keep):
        raise SweepError(f"keep_trajectories indices must be in [0, {n_samples}), got {keep}")
    if uncertainty is not None:
        uncertainty.check_design(design)
    trim = _truth_trim(truth, uncertainty, base)
    if operating_point is None:
        operating_point = "nominal" if mode == "fixed" else "sample"
    elif operating_point not in ("nominal", "sample"):
        raise SweepError(f"operating_point must be 'nominal' or 'sample', got {operating_point!r}")
    elif trim is None:
        raise SweepError(
            "operating_point is for a sweep on a nonlinear vehicle: pass truth= (a linear "
            "plant has no operating point to choose)"
        )
    follows = isinstance(scenario, FollowScenario)
    if follows and keep:
        raise SweepError(
            "keep_trajectories is not available for bottom-following sweeps; fly a sample "
            "again with mares_ea.bottom.follow on SweepResult.plant(i)"
        )
    sc: Any = None
    if follows:
        sc = scenario
    elif scenario is not None:
        try:
            # On a vehicle the slope's depth ramp is the descent rate at the speed it flies.
            named = (scenario,) if trim is None else (scenario, trim.u0)
            sc = paper_scenario(*named) if isinstance(scenario, str) else scenario
        except SimulationError as exc:
            raise SweepError(f"{exc}, or pass a Scenario or a FollowScenario") from None
        if not isinstance(sc, Scenario):
            raise SweepError(
                f"scenario must be 'depth_step', 'slope', a Scenario or a FollowScenario, got "
                f"{scenario!r}"
            )
        missing = set(plant.output_names) - set(sc.reference)
        if missing:
            raise SweepError(f"scenario {sc.name!r} has no reference for {sorted(missing)}")
        # As simulate: a reference for an output the loop does not track would be ignored.
        unknown = set(sc.reference) - set(plant.output_names)
        if unknown:
            raise SweepError(
                f"scenario {sc.name!r} gives references for {sorted(unknown)}, but the "
                f"design's tracked outputs are {list(plant.output_names)}; give a scenario "
                "of the tracked outputs (Scenario)"
            )
    if (Ts is not None or delay) and sc is None:
        raise SweepError("Ts and delay need a scenario to simulate")
    sampling = None if sc is None else sampling_args(Ts, delay, sc.dt, plant, SweepError)
    if not (
        isinstance(feedforward, (bool, np.bool_))
        or (isinstance(feedforward, str) and feedforward in ("ramp", "model"))
    ):
        # A sweep computes its own (the design's, or each redesign's): no given one.
        raise SweepError(f"feedforward must be True, False, 'ramp' or 'model', got {feedforward!r}")
    ff = feedforward_args(
        feedforward,
        plant,
        design.K,
        SweepError,
        tau=feedforward_tau,
        dt=None if sc is None else sc.dt,
    )
    if ff is not None and sc is None:
        raise SweepError("feedforward needs a scenario to simulate")
    aw = anti_windup_args(
        anti_windup,
        anti_windup_gain,
        plant,
        sampling is not None,
        SweepError,
        feedthrough=ff is not None,
    )
    if aw is not None and sc is None:
        raise SweepError("anti_windup needs a scenario to simulate")
    if mode == "fixed":
        gain: dict[str, Any] = {"mode": "fixed", "k": design.K}
    else:
        gain = {
            "mode": "redesign",
            "eigenvalues": design.requested_eigenvalues,
            "desired": design.desired,
            "weights": design.weights,
            "method": design.method,
            "free": design.free,
        }
    run: dict[str, Any] | None = None
    if follows:
        bed, alt, est, gui, channels, timing = sc.core_args(plant)
        run = {
            "kind": "follow",
            "seabed": bed,
            "altimeter": alt,
            "estimator": est,
            "guidance": gui,
            "channels": channels,
            "timing": timing,
            "vary_terrain": bool(sc.vary_terrain),
        }
    elif sc is not None:
        run = {
            "kind": "tracking",
            "references": [list(sc.reference[name].components) for name in plant.output_names],
            "outputs": list(plant.output_names),
            "dt": float(sc.dt),
            "n_steps": sc.n_steps,
        }
    spec: dict[str, Any] = {
        "family": _family(uncertainty, base, batch, trim, operating_point == "nominal"),
        "controller": {"a_aug": plant.A, "g": plant.G, "e": plant.E, "gain": gain},
        "scenario": run,
        "saturation": _saturation(saturation, base.n_inputs),
        "seed": int(seed),
        "divergence_limit": float(divergence_limit),
        "sampling": None if sampling is None else sampling[:2],
        "anti_windup": None if aw is None else aw[:2],
        # The core object is rebuilt from its inputs on each worker (it does not pickle).
        "feedforward": None
        if ff is None
        else (
            plant.A,
            plant.B,
            plant.E,
            np.asarray(design.K, dtype=float),
            ff.measured,
            ff.kind,
            ff.tau,
        ),
    }
    plan = _plan(spec)  # validates before any work starts
    if run is not None and run["kind"] == "tracking":
        # The warnings simulate gives for the same references on the same grid.
        refs = [sc.reference[name] for name in plant.output_names]
        warn_outside_run(refs, plant.output_names, sc.n_steps * sc.dt, sc.dt)
        if plan.snapped:
            warn_snapped(sc.dt)
    width = len(plan.columns)
    # About a second's work: the in-memory chunk, and a store's piece (below). A sample on
    # the nonlinear vehicle or with actuator limits costs 5-8 times a linear one.
    per_thread = 128 if truth is not None or saturation is not None else 1024
    piece = per_thread * workers if sc is not None else 16384 * workers
    if chunk_size is None:
        # With a store, one file per chunk: fewer, larger files read faster and still bound
        # memory.
        chunk_size = piece if store is None else max(piece, STORE_CHUNK_SAMPLES)
    # With a store a process holds one chunk at a time (each Dask worker its own).
    held = int(n_samples) if store is None else min(int(chunk_size), int(n_samples))
    table_bytes = held * width * 8
    if table_bytes > MAX_TABLE_BYTES:
        raise SweepError(
            f"{n_samples} samples need {table_bytes / 2**30:.1f} GiB of results "
            f"(limit {MAX_TABLE_BYTES / 2**30:.0f} GiB); stream them to a Parquet dataset "
            "with store='DIR', split the sweep into runs with different seeds, or take fewer "
            "samples"
            if store is None
            else f"chunk_size = {chunk_size} needs {table_bytes / 2**30:.1f} GiB per chunk "
            f"(limit {MAX_TABLE_BYTES / 2**30:.0f} GiB); give a smaller chunk_size"
        )
    info = _sweep_info(design, uncertainty, sc, mode, int(seed), saturation)
    if trim is not None:
        info.update(
            {
                "vehicle": truth.name,
                "u0": trim.u0,
                "operating_point": operating_point,
                "trim_state": trim.state.tolist(),
                "trim_inputs": trim.inputs.tolist(),
            }
        )
    if run is not None and run["kind"] == "tracking":
        grid = np.arange(run["n_steps"] + 1) * run["dt"]
        info["reference_changes"] = {
            name: bool(np.ptp(np.append(sc.reference[name](grid), sc.reference[name](0.0, "left"))))
            for name in plant.output_names
        }
    n_chunks = -(-int(n_samples) // int(chunk_size))
    if n_chunks > MAX_CHUNKS:
        raise SweepError(
            f"{n_samples} samples in chunks of {chunk_size} are {n_chunks} chunks (with a store, "
            f"files), more than {MAX_CHUNKS}; give a larger chunk_size or take fewer samples"
        )
    chunks = [(s, min(chunk_size, n_samples - s)) for s in range(0, int(n_samples), chunk_size)]
    if not isinstance(overwrite, bool) or (overwrite and store is None):
        raise SweepError(f"overwrite must be True or False and needs a store, got {overwrite!r}")
    if store is not None:
        if not isinstance(store, (str, os.PathLike)) or not os.fspath(store):
            raise SweepError(f"store must be a directory path, got {store!r}")
        if keep:
            raise SweepError(
                "keep_trajectories is not available with store=; fly a sample again with "
                "simulate on its model from the store: SweepResult.open(store).plant(i) (or "
                ".vehicle(i) and .operating_point(i) on a truth model)"
            )
        from . import store as stored

        writer = stored._Writer(store, overwrite, plan, info, int(n_samples), int(chunk_size))
        target = (writer.directory, writer.run)
        _run_chunks(spec, plan, chunks, None, backend, client, workers, progress, target, piece)
        return writer.finish()
    table = np.empty((int(n_samples), width))
    _run_chunks(spec, plan, chunks, table, backend, client, workers, progress, None)
    result = SweepResult._from_table(table, plan, info)
    if run is not None and run["kind"] == "tracking" and sampling is None:
        # Only a linear loop's divergence is told by its eigenvalues (limits can make one
        # diverge at any dt; a vehicle's are those of its linearisation).
        if spec["saturation"] is None and truth is None:
            _warn_if_the_integrator_diverged(result, run["dt"])
    for i in keep:
        sample = (
            result.plant(i)
            if batch is None
            else LinearPlant(batch[0][i], batch[1][i], base.state_names, base.input_names)
        )
        on = None if truth is None else (result.vehicle(i), result.operating_point(i))
        result.trajectories[i] = _resimulate(
            sample, i, plan, design, mode, sc, divergence_limit, on, sampling, aw, ff
        )
    return result


def _truth_trim(
    truth: Vehicle | None, uncertainty: Uncertainty | None, base: LinearPlant
) -> Trim | None:
    """The design's operating point on ``truth`` (its speed is where each sample is
    trimmed), after checking that ``truth`` and ``uncertainty`` belong together; None
    without a truth model."""
    vehicle_uncertainty = uncertainty is not None and uncertainty.model == "vehicle"
    if truth is None:
        if vehicle_uncertainty:
            raise SweepError(
                "an uncertainty over a vehicle's coefficients is swept on that vehicle: pass "
                "truth=vehicle"
            )
        return None
    if uncertainty is None or not vehicle_uncertainty:
        raise SweepError(
            "a sweep on the nonlinear vehicle needs an uncertainty over its coefficients: "
            "pass truth.uncertainty(relative=...)"
        )
    if uncertainty.vehicle != truth.name:
        raise SweepError(
            f"the uncertainty is over the coefficients of {uncertainty.vehicle}, but the "
            f"truth model is {truth.name}"
        )
    return TruthMapping.of(base, truth, error=SweepError).trim


def _resimulate(
    base, i, plan, design, mode, sc, divergence_limit, truth=None, sampling=None, aw=None, ff=None
):
    """Sample ``i``, whose plant is ``base`` (on a truth model its linearisation, and
    ``truth`` its vehicle and operating point), flown again with its recording
    (``sampling``: the sweep's ``(Ts, delay, measured)``; ``aw``: its anti-windup
    ``(law, gain, measured)``; ``ff``: the design's feedforward, recomputed for a
    redesign)."""
    plant = design.plant.with_matrices(base.A, base.B)
    with warnings.catch_warnings():
        # The sweep's own redesign of the sample is silent; its diagnostics are in the row.
        warnings.simplefilter("ignore", EigenstructureWarning)
        K = design.K if mode == "fixed" else design.redesign(plant).K
    limits = plan.sample_saturation(i)
    sat = (
        None
        if limits is None
        else Saturation(tuple(limits["lower"]), tuple(limits["upper"]), limits["allocation"])
    )
    # The sweep has already given this scenario's warnings, and its divergence is in the row.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        warnings.simplefilter("ignore", ReferenceWarning)
        return simulate(
            plant,
            K,
            sc.reference,
            sc.t_final,
            dt=sc.dt,
            saturation=sat,
            divergence_limit=divergence_limit,
            truth=None if truth is None else truth[0],
            trim=None if truth is None else truth[1],
            Ts=None if sampling is None else sampling[0],
            delay=0 if sampling is None else sampling[1],
            anti_windup=None if aw is None else aw[0],
            anti_windup_gain=aw[1] if aw is not None and aw[0] == "back_calculation" else None,
            feedforward=False
            if ff is None
            else ff
            if mode == "fixed"
            else feedforward_of(plant, K, kind=ff.kind, tau=ff.tau, error=SweepError),
        )


def _check_client(backend: str, client: Any) -> None:
    """A SweepError for a ``client`` the backend cannot use, or dask missing; before a store
    is prepared, so that a misconfigured call leaves an existing dataset alone."""
    if backend == "local":
        if client is not None:
            raise SweepError("client is used by backend='dask' only; pass backend='dask'")
        return
    try:
        from dask.distributed import Client
    except ImportError:
        raise SweepError(
            "backend='dask' needs dask.distributed: pip install 'mares-ea[dask]'"
        ) from None
    if client is not None and not isinstance(client, Client):
        raise SweepError(
            f"client must be a dask.distributed.Client (or None for a LocalCluster started "
            f"for the call), got {type(client).__name__}"
        )


def _run_chunks(spec, plan, chunks, table, backend, client, workers, progress, store, piece=None):
    """Run ``chunks`` on ``backend``, each into its rows of ``table`` or, with a ``store``
    ``(directory, run)``, into its own file there (written where the chunk runs; on the
    local backend computed ``piece`` samples at a time, so that Ctrl-C and the progress bar
    need not wait for a whole file's chunk). The local backend runs ``plan``, the sweep's
    own, already built from ``spec``; Dask workers build theirs from ``spec``."""
    from tqdm.auto import tqdm

    bar = tqdm(total=sum(c for _, c in chunks), disable=not progress, unit="sample", desc="sweep")
    try:
        if backend == "local":
            for start, count in chunks:
                if store is None:
                    table[start : start + count] = plan.run(start, count, workers)
                    bar.update(count)
                else:
                    _store_chunk(spec, start, count, workers, store, plan, piece, bar.update)
        else:
            _run_dask(spec, chunks, table, client, workers, bar, store)
    finally:
        bar.close()


def _store_chunk(spec, start, count, workers, store, plan=None, piece=None, done=None) -> int:
    """One index range written to its file in the store ``(directory, run)``, computed
    ``piece`` samples at a time (default: at once), each reported to ``done``; module-level
    so Dask runs it on the worker, which then sends back only the count."""
    from .store import _write_chunk

    plan = _plan(spec) if plan is None else plan
    piece = count if piece is None else piece
    rows = np.empty((count, len(plan.columns)))
    for s in range(0, count, piece):
        n = min(piece, count - s)
        rows[s : s + n] = plan.run(start + s, n, workers)
        if done is not None:
            done(n)
    if not _write_chunk(store[0], plan, start, rows, store[1]):
        raise SweepError(
            f"store {store[0]} was replaced by another sweep while this one ran; its results "
            "are not in it"
        )
    return count


def _quiet_on_interrupt() -> Any:
    """A Dask worker plugin that makes its worker answer SIGINT by going quiet (made on first
    use: dask is optional)."""
    from distributed.diagnostics.plugin import WorkerPlugin

    def go_quiet(signum: int, frame: Any) -> None:
        # The sweep's own process answers Ctrl-C and closes this worker under a running
        # chunk. What the worker would log meanwhile (its cancelled tasks, a heartbeat to a
        # scheduler already gone, sometimes with a traceback) is noise.
        logging.getLogger("distributed").setLevel(logging.CRITICAL)

    class QuietOnInterrupt(WorkerPlugin):
        idempotent = True

        def setup(self, worker: Any) -> None:
            # Only a process's main thread may set it; elsewhere the worker keeps Ctrl-C.
            with contextlib.suppress(ValueError):
                signal.signal(signal.SIGINT, go_quiet)

    return QuietOnInterrupt()


def _warn_if_the_integrator_diverged(result: SweepResult, dt: float) -> None:
    """Say so when samples whose linear loop is stable diverged because RK4 at ``dt`` grows
    their fastest modes: their 'diverged' is the time step's, not the controller's."""
    m = result.metrics
    suspects = np.flatnonzero((m["stable"] == 1) & (m["diverged"] == 1))
    if suspects.size == 0:
        return
    grows = rk4_grows(result.eigenvalues[suspects], dt).any(axis=1)
    if grows.any():
        fast = suspects[grows]
        # The fastest sample: a dt that follows its modes follows the others' too.
        i = int(fast[np.argmax(np.abs(result.eigenvalues[fast]).max(axis=1))])
        warnings.warn(
            f"{fast.size} of the {suspects.size} samples counted as diverged have a stable "
            "linear closed loop whose fastest modes RK4 cannot follow: their divergence is the "
            f"integrator's, not the controller's (the fastest, sample {i}: "
            f"{rk4_hint(result.eigenvalues[i], dt)}); rerun with a Scenario of smaller dt",
            RuntimeWarning,
            stacklevel=3,
        )


def _run_dask(spec, chunks, table, client, workers, bar, store) -> None:
    # Checked by _check_client.
    from dask.distributed import Client, LocalCluster, as_completed

    own = client is None
    cluster = None
    if own:
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0"
        )
        client = Client(cluster)
        # Ctrl-C at a terminal reaches the whole process group: the workers of our own cluster
        # would each print a traceback of their interrupted event loop. They do not stop on
        # it but go quiet, and this process, which gets it too, closes them.
        client.register_plugin(_quiet_on_interrupt())
    futures: dict[Any, tuple[int, int]] = {}
    try:
        if store is None:
            futures = {
                client.submit(_run_chunk, spec, s, c, 1, pure=False): (s, c) for s, c in chunks
            }
        else:
            futures = {
                client.submit(_store_chunk, spec, s, c, 1, store, pure=False): (s, c)
                for s, c in chunks
            }
        for fut in as_completed(futures):
            s, c = futures[fut]
            if store is None:
                table[s : s + c] = fut.result()
            else:
                fut.result()  # raises the worker's error, if any
            bar.update(c)
    finally:
        # After an error or an interrupt, no queued chunk may start. A running one cannot
        # be stopped: if a new sweep replaces the store before it ends, it discards its file
        # (store._write_chunk).
        pending = [f for f in futures if not f.done()]
        if pending and not own:
            # A lost connection must not hide the error that ended the loop.
            with contextlib.suppress(Exception):
                client.cancel(pending, force=True)
        if own:
            client.close()
            assert cluster is not None
            cluster.close()


# -- results --------------------------------------------------------------------------------


def _check_vehicle_info(path: str | Path, info: dict[str, Any], names: tuple[str, ...]) -> None:
    """What :meth:`SweepResult.vehicle` and :meth:`SweepResult.plant` rebuild a truth sweep's
    samples from: a known vehicle, its coefficients as the columns, a positive trim speed."""
    from .vehicle import VehicleParameters

    vehicle, u0 = info.get("vehicle"), info.get("u0")
    try:
        nominal = VehicleParameters.nominal(vehicle) if isinstance(vehicle, str) else None
    except ValueError:
        nominal = None
    if nominal is None:
        raise SweepError(f"{path} is a sweep on the vehicle {vehicle!r}, which mares-ea lacks")
    if names != nominal.names:
        raise SweepError(f"{path}: its parameter columns are not the coefficients of {vehicle}")
    if isinstance(u0, bool) or not isinstance(u0, (int, float)) or not 0 < u0 < math.inf:
        raise SweepError(f"{path}: the trim speed u0 = {u0!r} is not a positive number")


Worse = Literal["higher", "lower", "magnitude"]

METRIC_WORSE: dict[str, Worse] = {
    # spectrum and design
    "spectral_abscissa": "higher",
    "min_damping": "lower",
    "condition_number": "higher",
    "max_residual": "higher",
    "residual": "higher",
    # tracking runs, per output (suffix _<output>) and per input (suffix _<input>)
    "overshoot": "higher",
    "undershoot": "higher",
    "rise_time": "higher",
    "settling_time": "higher",
    "steady_state_error": "magnitude",
    "max_error": "higher",
    "ramp_end_error": "magnitude",
    "peak": "higher",
    "saturated_fraction": "higher",
    # bottom following
    "altitude_error_rms": "higher",
    "altitude_error_max": "higher",
    "min_altitude": "lower",
    "hit_bottom": "higher",
    "strike_time": "lower",
    "pitch_error_rms": "higher",
    "pitch_error_max": "higher",
    "echoes": "lower",
    "accepted": "lower",
    "rejected": "higher",
    "restarts": "higher",
    "dropouts": "higher",
    "outliers": "higher",
    "outliers_rejected": "lower",
    "lost_time": "higher",
    "safety_time": "higher",
    "distance": "lower",
    "off_profile_time": "higher",
}
"""Which direction of each metric is worse: the one table the summary's worst cases,
:meth:`SweepResult.plot_histogram` and :meth:`SweepResult.to_pandas` (``attrs["worse"]``)
use. Keys are metric names without their ``_<output>``/``_<input>``/``_v<k>`` suffix;
``"magnitude"`` means a larger ``|value|`` is worse (signed errors)."""


def worse(metric: str) -> Worse:
    """Which direction of ``metric`` (a sweep column name) is worse, from :data:`METRIC_WORSE`.

    Raises ``KeyError`` for a metric the table does not declare.

    >>> worse("min_altitude"), worse("settling_time_z"), worse("steady_state_error_theta")
    ('lower', 'higher', 'magnitude')
    """
    if metric in METRIC_WORSE:
        return METRIC_WORSE[metric]
    bases = [b for b in METRIC_WORSE if metric.startswith(b + "_")]
    if not bases:
        raise KeyError(f"metric {metric!r} declares no worse direction (see METRIC_WORSE)")
    return METRIC_WORSE[max(bases, key=len)]


def _quantiles(values: NDArray[np.float64], qs: Sequence[float]) -> list[float]:
    """Linear-interpolation quantiles (numpy's default) that treat +/-inf as values.

    ``np.quantile`` interpolates ``a + (inf - a) * 0`` into NaN; here a quantile that falls
    on a finite sample stays finite and one that reaches into the infinite ones is infinite.
    """
    v = np.sort(values)
    out = []
    for q in qs:
        h = (v.size - 1) * q
        lo, hi = math.floor(h), math.ceil(h)
        a, b, frac = v[lo], v[hi], h - lo
        if frac == 0 or a == b:
            out.append(float(a))
        elif math.isinf(a) or math.isinf(b):
            out.append(float(b) if math.isinf(b) else float(a))
        else:
            out.append(float(a + (b - a) * frac))
    return out


@dataclass(frozen=True)
class SweepSummary:
    """What a sweep says about the controller: probabilities, counts and statistics.

    Denominators
        Every probability is over the ``n_physical`` samples whose parameters are physical
        (``valid``); the ``n_invalid`` non-physical ones (a mass, inertia or lever arm <= 0,
        or a bottom-following run the sample cannot fly) are excluded. A physical sample
        whose redesign failed, whose linear closed loop is unstable or whose run diverged
        (``n_failed = n_design_failed + n_unstable + n_diverged``) counts as failing every
        criterion: not stable, not settled, overshooting, and (bottom following) a strike.
    ``probability_stable``
        The closed-loop eigenvalues of the *linear* loop in the open left half-plane (of a
        sampled loop: its poles inside the unit circle) *and* the run not diverged: a run
        that left the divergence limit (of a saturated loop or of the nonlinear vehicle,
        whose linear loop can be stable) did not fly a stable loop. ``n_unstable`` counts
        the linear loops alone. With saturation the loop is nonlinear and
        ``probability_settled`` is the meaningful check.
    ``probability_no_overshoot[overshoot_<o>]``
        Overshoot of output ``o`` below :data:`NO_OVERSHOOT_TOLERANCE` (% of the reference
        change of the final transition) *and* ``o`` settled by the end of the run (a
        response that never reaches its reference, such as a vehicle that ran away, has no
        overshoot but is no overshoot-free response); only for outputs whose reference
        changes.
    ``probability_settled[settling_time_<o>]``
        Output ``o`` inside its 2 % band by the end of the run; only for outputs whose
        reference changes.
    ``probability_strike``
        Bottom-following sweeps: the vehicle reached the bottom (or the run failed).
    ``statistics[metric]``
        Over the ``n_usable`` samples (physical, designed, stable, not diverged; the
        spectral metrics over all physical, designed samples): ``min``, ``q05``, ``median``,
        ``q95``, ``max`` (infinite values, such as a settling time that never came, count as
        values), ``n`` (samples with a defined value; NaN, e.g. the strike time of a run that
        never struck, is left out), ``n_inf`` and ``fraction_inf`` (infinite values among
        them), ``worst`` and ``worst_index`` (the worst sample in the direction
        :func:`worse` declares for the metric).
    """

    n_samples: int
    n_physical: int
    n_usable: int
    n_invalid: int
    n_design_failed: int
    n_unstable: int
    n_diverged: int
    probability_stable: float
    probability_no_overshoot: dict[str, float]
    probability_settled: dict[str, float]
    statistics: dict[str, dict[str, float]]
    probability_strike: float | None = None

    @property
    def n_failed(self) -> int:
        """Physical samples counted as failing every criterion (design, stability, divergence)."""
        return self.n_design_failed + self.n_unstable + self.n_diverged

    def __str__(self) -> str:
        over = f"over {self.n_physical} physical samples"
        lines = [
            f"samples: {self.n_samples}; excluded as non-physical: {self.n_invalid}",
            f"of the {self.n_physical} physical: design failed {self.n_design_failed}, "
            f"unstable {self.n_unstable}, diverged {self.n_diverged} (each counted as failing "
            f"every criterion below); usable {self.n_usable}",
            f"P(stable) = {self.probability_stable:.4f}   ({over}; eigenvalues of the linear "
            "closed loop, and the run not diverged; with saturation see P(settled))",
        ]
        for name, p in self.probability_no_overshoot.items():
            lines.append(
                f"P(no overshoot in {name.removeprefix('overshoot_')}, < "
                f"{NO_OVERSHOOT_TOLERANCE} % and settled) = {p:.4f}   ({over})"
            )
        for name, p in self.probability_settled.items():
            lines.append(
                f"P({name.removeprefix('settling_time_')} settled within 2 % by the end) = "
                f"{p:.4f}   ({over})"
            )
        if self.probability_strike is not None:
            lines.append(
                f"P(bottom strike) = {self.probability_strike:.4f}   ({over}; a failed run "
                "counts as a strike)"
            )
        lines.append("")
        spectral = [m for m in ("spectral_abscissa", "min_damping") if m in self.statistics]
        designed = self.n_physical - self.n_design_failed
        lines.append(
            f"statistics over the {self.n_usable} usable samples"
            + (f" ({' and '.join(spectral)}: over the {designed} designed)" if spectral else "")
            + " (inf = never; worst in the direction each metric declares):"
        )
        lines.append(
            f"{'metric':<28} {'min':>10} {'q05':>10} {'median':>10} {'q95':>10} {'max':>10}"
            f" {'inf':>7} {'worst':>10} {'worst i':>8}"
        )
        for name, st in self.statistics.items():
            lines.append(
                f"{name:<28} {st['min']:10.4g} {st['q05']:10.4g} {st['median']:10.4g} "
                f"{st['q95']:10.4g} {st['max']:10.4g} {int(st['n_inf']):>7} "
                f"{st['worst']:10.4g} {int(st['worst_index']):>8}"
            )
        return "\n".join(lines)


def _table_columns(
    table: NDArray[np.float64], plan: Any
) -> tuple[dict[str, NDArray[np.float64]], NDArray[np.complex128]]:
    """The metrics (derived flags included, next to the columns they come from) and the
    eigenvalues of rows of the core's table: what a :class:`SweepResult` holds and what a
    store writes per chunk."""
    columns = plan.columns
    p, n_eig = len(plan.parameter_names), plan.n_eigenvalues
    e0 = len(columns) - 2 * n_eig
    metrics: dict[str, NDArray[np.float64]] = {}
    for k in range(p, e0):
        name = columns[k]
        metrics[name] = table[:, k].copy()
        if name == "spectral_abscissa":
            metrics["stable"] = (table[:, k] < 0).astype(float)
        elif name == "condition_number":
            r0 = columns.index("residual_v1")
            metrics["max_residual"] = table[:, r0 : r0 + n_eig].max(axis=1)
    eig = table[:, e0 : e0 + 2 * n_eig : 2] + 1j * table[:, e0 + 1 : e0 + 2 * n_eig : 2]
    return metrics, eig


def _sweep_info(design, uncertainty, sc, mode, seed, saturation) -> dict[str, Any]:
    """What a sweep records about itself (:attr:`SweepResult.info`)."""
    base = design.plant.base or design.plant
    return {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "seed": seed,
        "mode": mode,
        "scenario": None if sc is None else sc.name,
        "saturation": saturation if isinstance(saturation, str) or saturation is None else "custom",
        "model": "plants" if uncertainty is None else uncertainty.model,
        "entries": [] if uncertainty is None else [list(e) for e in uncertainty.entries],
        "distributions": {}
        if uncertainty is None
        else {n: list(d.spec()) for n, d in uncertainty.distributions.items()},
        "base_A": base.A.tolist(),
        "base_B": base.B.tolist(),
        "state_names": list(base.state_names),
        "input_names": list(base.input_names),
        "K": design.K.tolist(),
        "requested_eigenvalues": [[z.real, z.imag] for z in design.requested_eigenvalues],
    }


def _reference_changes(
    info: Mapping[str, Any], metrics: Mapping[str, NDArray[np.float64]], metric: str
) -> bool:
    """Whether the reference of ``metric``'s output changes (its relative metrics exist)."""
    output = metric.removeprefix("overshoot_").removeprefix("settling_time_")
    known = info.get("reference_changes", {})
    if output in known:
        return bool(known[output])
    # Files saved before the flag: judge by the values.
    return bool((~np.isnan(metrics[metric])).any())


@dataclass(frozen=True)
class _Masks:
    """The sample classes a summary counts over (see :class:`SweepSummary`)."""

    physical: NDArray[np.bool_]
    designed: NDArray[np.bool_]
    stable: NDArray[np.bool_]
    usable: NDArray[np.bool_]

    @classmethod
    def of(cls, valid, design_ok, stable, diverged) -> _Masks:
        """From the per-sample flag columns (1.0 or 0.0, NaN where not evaluated)."""
        physical = valid == 1
        designed = physical & (design_ok == 1)
        stable_ = designed & (stable == 1)
        return cls(physical, designed, stable_, stable_ & (diverged == 0))


def _summarize(
    masks: _Masks,
    names: Sequence[str],
    read: Any,
    changes: Any,
) -> SweepSummary:
    """The summary of a sweep whose metric columns ``names`` are read one at a time:
    ``read(name, where)`` returns the values of column ``name`` at the samples of the boolean
    mask ``where``, so only the selected values of one column are in memory at once;
    ``changes(name)`` says whether the reference of ``name``'s output changes."""
    physical, designed, stable, usable = masks.physical, masks.designed, masks.stable, masks.usable
    n_physical = int(physical.sum())

    def probability(ok_on_usable: NDArray[np.bool_]) -> float:
        # ok is judged on the usable samples; every other physical sample failed.
        return float(ok_on_usable.sum() / n_physical) if n_physical else math.nan

    stats: dict[str, dict[str, float]] = {}
    no_os: dict[str, float] = {}
    settled: dict[str, float] = {}
    for name in names:
        if name in _FLAGS:
            continue
        over = designed if name in ("spectral_abscissa", "min_damping") else usable
        st = _statistics(read(name, over), np.flatnonzero(over), worse(name))
        if st is not None:
            stats[name] = st
    for name in names:
        if name.startswith("overshoot_") and changes(name):
            # A run that never reaches its reference (one that ran away, say) has no
            # overshoot but is no overshoot-free response.
            settling = "settling_time_" + name[len("overshoot_") :]
            reached = np.isfinite(read(settling if settling in names else name, usable))
            no_os[name] = probability((read(name, usable) < NO_OVERSHOOT_TOLERANCE) & reached)
        if name.startswith("settling_time_") and changes(name):
            settled[name] = probability(np.isfinite(read(name, usable)))
    strike = None
    if "hit_bottom" in names:
        # A failed physical run counts as a strike: it did not stay clear of the bottom.
        strike = 1.0 - probability(read("hit_bottom", usable) == 0)
    n_stable = int(stable.sum())
    return SweepSummary(
        n_samples=int(physical.size),
        n_physical=n_physical,
        n_usable=int(usable.sum()),
        n_invalid=int((~physical).sum()),
        n_design_failed=int((physical & ~designed).sum()),
        n_unstable=int((designed & ~stable).sum()),
        n_diverged=n_stable - int(usable.sum()),
        probability_stable=float(usable.sum() / n_physical) if n_physical else math.nan,
        probability_no_overshoot=no_os,
        probability_settled=settled,
        statistics=stats,
        probability_strike=strike,
    )


def _statistics(values: NDArray[np.float64], index: NDArray[np.intp], direction: Worse):
    """Statistics of one metric over the samples ``index`` (NaN left out), or None."""
    defined = ~np.isnan(values)
    if not defined.any():
        return None
    v, idx = values[defined], index[defined]
    k = {"higher": np.argmax, "lower": np.argmin}.get(direction, lambda a: np.argmax(np.abs(a)))(v)
    q05, median, q95 = _quantiles(v, (0.05, 0.5, 0.95))
    n_inf = int(np.isinf(v).sum())
    return {
        "min": float(v.min()),
        "q05": q05,
        "median": median,
        "q95": q95,
        "max": float(v.max()),
        "n": int(v.size),
        "n_inf": n_inf,
        "fraction_inf": n_inf / v.size,
        "worst": float(v[k]),
        "worst_index": int(idx[k]),
    }


@dataclass(frozen=True, eq=False)
class SweepResult:
    """Per-sample parameters and metrics of a Monte Carlo sweep.

    Attributes
    ----------
    parameters : (n_samples, p) ndarray
        Sampled parameter values, columns ``parameter_names``.
    metrics : dict of str -> (n_samples,) ndarray
        ``spectral_abscissa``, ``stable``, ``min_damping``, ``valid`` (physical parameters),
        ``design_ok``, ``diverged``; in redesign mode ``condition_number``, the residual of
        each eigenvector ``residual_v1..`` and their ``max_residual``; with a scenario
        ``overshoot_<output>``, ``settling_time_<output>``, ``max_error_<output>`` and the
        other trajectory metrics, ``peak_<input>`` and ``saturated_fraction_<input>``. NaN
        where a sample could not be evaluated.
    eigenvalues : (n_samples, n) ndarray of complex
        Closed-loop eigenvalues of each sample.
    info : dict
        Seed, mode, scenario, model and design data (what :meth:`save` writes).
    trajectories : dict of int -> Trajectory
        Time series of the samples asked for with ``keep_trajectories`` (not saved).
    """

    parameters: NDArray[np.float64]
    parameter_names: tuple[str, ...]
    metrics: dict[str, NDArray[np.float64]]
    eigenvalues: NDArray[np.complex128]
    info: dict[str, Any] = field(repr=False)
    trajectories: dict[int, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def _from_table(cls, table: NDArray[np.float64], plan: Any, info: dict[str, Any]):
        p = len(plan.parameter_names)
        metrics, eig = _table_columns(table, plan)
        return cls(table[:, :p].copy(), tuple(plan.parameter_names), metrics, eig, info)

    @property
    def n_samples(self) -> int:
        return int(self.parameters.shape[0])

    def _parameters_of(self, i: int) -> NDArray[np.float64]:
        """Sample ``i``'s parameters (``0 <= i < n_samples``; a stored sweep reads them from
        the sample's chunk)."""
        return self.parameters[i]

    def _row(self, i: int) -> NDArray[np.float64]:
        """Sample ``i``'s parameters, ``i`` an integer index (negative from the end)."""
        if not is_int(i):
            raise SweepError(f"a sample index is an integer, got {i!r}")
        if not -self.n_samples <= i < self.n_samples:
            raise IndexError(f"sample {i} out of range for {self.n_samples} samples")
        return self._parameters_of(int(i) % self.n_samples)

    def plant(self, i: int) -> LinearPlant:
        """The perturbed plant of sample ``i``, before integrator augmentation."""
        row = self._row(i)
        if self.info["model"] == "plants":
            raise SweepError(
                "a sweep over given plants does not keep them: sample i is (A_batch[i], "
                "B_batch[i]) of the plants you passed"
            )
        try:
            if self.info["model"] == "mares":
                A, B = _core.mares_diving_model(list(row))
                return LinearPlant(A, B, _core.MARES_STATE_NAMES, _core.MARES_INPUT_NAMES)
            if self.info["model"] == "vehicle":
                return self.vehicle(i).linearize(self.info["u0"])
        except SimulationError as exc:
            # A non-physical sample (its row's valid flag is 0) has no plant.
            raise SweepError(f"sample {i} has no plant: {exc}") from None
        A = np.array(self.info["base_A"])
        B = np.array(self.info["base_B"])
        for (in_b, r, c), v in zip(self.info["entries"], row, strict=True):
            (B if in_b else A)[r, c] = v
        return LinearPlant(A, B, self.info["state_names"], self.info["input_names"])

    def vehicle(self, i: int) -> Vehicle:
        """The nonlinear vehicle of sample ``i`` of a sweep on a truth model."""
        from .vehicle import Vehicle, VehicleParameters

        if self.info["model"] != "vehicle":
            raise SweepError("only a sweep on a nonlinear vehicle (truth=...) has vehicles")
        name = self.info["vehicle"]
        values = dict(zip(self.parameter_names, self._row(i).tolist(), strict=True))
        return Vehicle(name, VehicleParameters.nominal(name).replace(**values))

    def operating_point(self, i: int) -> Trim:
        """The trim sample ``i`` of a truth sweep was flown about (see ``operating_point``
        of :func:`monte_carlo`): fly ``vehicle(i)`` with ``simulate(..., truth=vehicle(i),
        trim=operating_point(i))`` to reproduce its row."""
        from .vehicle import Trim

        vehicle = self.vehicle(i)
        if self.info.get("operating_point") == "sample":
            return vehicle.trim(self.info["u0"])
        if "trim_state" not in self.info or "trim_inputs" not in self.info:
            raise SweepError("this sweep file does not record the operating point it flew")
        return Trim(
            float(self.info["u0"]),
            np.array(self.info["trim_state"], dtype=float),
            np.array(self.info["trim_inputs"], dtype=float),
        )

    def usable(self) -> NDArray[np.bool_]:
        """Samples that are physical, designed, stable and did not diverge."""
        m = self.metrics
        return (m["valid"] == 1) & (m["design_ok"] == 1) & (m["stable"] == 1) & (m["diverged"] == 0)

    def to_pandas(self) -> Any:
        """A DataFrame: one row per sample, parameter columns then metric columns.

        ``df.attrs["worse"]`` maps each metric column to the direction that is worse
        (:data:`METRIC_WORSE`).
        """
        from ._optional import pandas

        pd = pandas("SweepResult.to_pandas")
        data = {n: self.parameters[:, k] for k, n in enumerate(self.parameter_names)}
        data.update(self.metrics)
        df = pd.DataFrame(data)
        df.attrs["worse"] = {name: worse(name) for name in self.metrics if name not in _FLAGS}
        return df

    def summary(self) -> SweepSummary:
        """Probabilities, counts and per-metric statistics; see :class:`SweepSummary`."""
        m = self.metrics
        return _summarize(
            _Masks.of(m["valid"], m["design_ok"], m["stable"], m["diverged"]),
            list(m),
            lambda name, where: m[name][where],
            lambda name: _reference_changes(self.info, m, name),
        )

    # -- persistence ---------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write a ``.npz`` file: arrays ``parameters``, ``eigenvalues``, ``metric/<name>`` and
        ``info`` (JSON: ``format = "mares-ea-sweep"``, ``version``, seed, mode, scenario,
        distributions, model and design)."""
        arrays = {
            "parameters": self.parameters,
            "eigenvalues": self.eigenvalues,
            "parameter_names": np.array(self.parameter_names),
            "info": np.array(json.dumps(self.info)),
        }
        arrays.update({f"metric/{k}": v for k, v in self.metrics.items()})
        with open(path, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    @classmethod
    def open(cls, path: str | Path) -> StoredSweep:
        """The sweep a ``monte_carlo(..., store=path)`` wrote, read lazily: columns on
        demand, the summary by streaming over the chunks (see
        :class:`~mares_ea.store.StoredSweep`, whose docstring shows pandas, polars and Dask
        reading the dataset directly).

        Raises ``SweepError`` for a directory that is not a complete mares-ea sweep dataset
        of this format version, and when pyarrow is missing (the ``store`` extra). The chunk
        files' contents are checked when they are read (a damaged or foreign file is a
        ``SweepError`` then), so opening a large dataset reads only its side file.
        """
        from .store import StoredSweep, _pyarrow

        if not isinstance(path, (str, os.PathLike)):
            raise SweepError(f"a store is a directory path, got {path!r}")
        _pyarrow()
        return StoredSweep(path)

    @classmethod
    def load(cls, path: str | Path) -> SweepResult:
        """Read a file written by :meth:`save` (checks format, version and contents).

        Raises ``SweepError`` for a file that is not a readable mares-ea sweep (damaged,
        another format, missing or mistyped arrays) and ``OSError`` when it cannot be opened.
        """
        if isinstance(path, (str, os.PathLike)) and Path(path).is_dir():
            raise SweepError(
                f"{path} is a directory, not a sweep file; a sweep dataset (store=) opens "
                "with SweepResult.open"
            )
        try:
            loaded = np.load(path, allow_pickle=False)
            if not hasattr(loaded, "files"):
                raise SweepError(f"{path} is a single .npy array, not a mares-ea sweep file")
            with loaded as z:
                return cls._from_npz(path, z)
        except (OSError, SweepError):
            raise
        except (ValueError, KeyError, TypeError, EOFError, zlib.error, zipfile.BadZipFile,
                NotImplementedError) as exc:  # fmt: skip
            raise SweepError(f"{path} is not a readable mares-ea sweep file: {exc!r}") from None

    @classmethod
    def _from_npz(cls, path: str | Path, z: Any) -> SweepResult:
        info = json.loads(str(z["info"])) if "info" in z.files else None
        if not isinstance(info, dict) or info.get("format") != FORMAT_NAME:
            raise SweepError(f"{path} is not a mares-ea sweep file")
        if info.get("version") != FORMAT_VERSION:
            raise SweepError(
                f"{path} has format version {info.get('version')}; this mares-ea reads "
                f"version {FORMAT_VERSION}"
            )
        metrics = {k.removeprefix("metric/"): z[k] for k in z.files if k.startswith("metric/")}
        parameters, eigenvalues = z["parameters"], z["eigenvalues"]
        missing = (_FLAGS | {"spectral_abscissa", "min_damping"}) - set(metrics)
        if missing:
            raise SweepError(f"{path} lacks the per-sample flags {sorted(missing)}")
        names = tuple(str(s) for s in z["parameter_names"])
        n = parameters.shape[0] if parameters.ndim == 2 else -1
        if n >= 0 and parameters.shape[1] != len(names):
            raise SweepError(
                f"{path} has {parameters.shape[1]} parameter columns for {len(names)} names"
            )
        if (
            parameters.dtype != np.float64
            or n < 0
            or eigenvalues.dtype != np.complex128
            or eigenvalues.shape[:1] != (n,)
            or any(v.dtype != np.float64 or v.shape != (n,) for v in metrics.values())
        ):
            raise SweepError(f"{path} has arrays of the wrong type or length")
        if info.get("model") == "vehicle":
            _check_vehicle_info(path, info, names)
        return cls(parameters, names, metrics, eigenvalues, info)

    # -- plots ---------------------------------------------------------------------------------
    def plot_eigenvalues(self, ax: Any = None) -> Any:
        """Cloud of closed-loop eigenvalues of all samples, nominal request marked."""
        import matplotlib.pyplot as plt

        ax = ax or plt.subplots(figsize=(7, 4))[1]
        ok = self.metrics["design_ok"] == 1
        e = self.eigenvalues[ok].ravel()
        ax.plot(e.real, e.imag, ".", ms=1, alpha=0.3, label="samples")
        req = np.array([complex(*z) for z in self.info["requested_eigenvalues"]])
        ax.plot(req.real, req.imag, "rx", ms=8, label="requested")
        ax.axvline(0, color="k", lw=0.8)
        ax.set_xlabel("Re")
        ax.set_ylabel("Im")
        ax.legend()
        ax.grid(True, alpha=0.3)
        return ax

    def plot_histogram(self, metric: str, ax: Any = None, bins: int = 50) -> Any:
        """Histogram of one metric over the usable samples.

        Infinite values ("never") cannot be binned; their count is given in the title. The
        x label says which direction is worse (:data:`METRIC_WORSE`).
        """
        import matplotlib.pyplot as plt

        if metric not in self.metrics:
            raise KeyError(f"unknown metric {metric!r}; available: {', '.join(self.metrics)}")
        ax = ax or plt.subplots(figsize=(6, 4))[1]
        v = self.metrics[metric][self.usable()]
        v = v[~np.isnan(v)]
        ax.hist(v[np.isfinite(v)], bins=bins)
        arrow = {"higher": "worse ->", "lower": "<- worse", "magnitude": "<- worse ->"}
        ax.set_xlabel(f"{metric}   ({arrow[worse(metric)]})" if metric not in _FLAGS else metric)
        ax.set_ylabel("samples")
        n_inf = int(np.isinf(v).sum())
        ax.set_title(f"{v.size} usable samples" + (f", {n_inf} infinite (never)" if n_inf else ""))
        return ax

    def plot_scatter(self, metric: str, parameter: str, ax: Any = None) -> Any:
        """One metric against one sampled parameter."""
        import matplotlib.pyplot as plt

        if parameter not in self.parameter_names:
            raise KeyError(
                f"unknown parameter {parameter!r}; available: {', '.join(self.parameter_names)}"
            )
        ax = ax or plt.subplots(figsize=(6, 4))[1]
        u = self.usable()
        ax.plot(
            self.parameters[u, self.parameter_names.index(parameter)],
            self.metrics[metric][u],
            ".",
            ms=2,
        )
        ax.set_xlabel(parameter)
        ax.set_ylabel(metric)
        return ax
