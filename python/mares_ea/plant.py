"""Linear plants ``x' = A x + B u (+ G r)`` and their integrator augmentation."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._core import MaresEaError

__all__ = ["LinearPlant", "augment_integrators"]


def _frozen(a: ArrayLike, name: str, ndim: int = 2) -> NDArray[np.float64]:
    if np.iscomplexobj(a):
        # numpy would drop the imaginary parts with only a warning.
        raise MaresEaError(f"{name} must be real, got complex values")
    try:
        arr = np.array(a, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise MaresEaError(f"{name} must be a real numeric array: {exc}") from None
    if arr.ndim != ndim:
        raise MaresEaError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise MaresEaError(f"{name} contains NaN or Inf; pass finite values")
    arr.flags.writeable = False
    return arr


def _names(names: Sequence[str] | None, count: int, prefix: str, what: str) -> tuple[str, ...]:
    if names is None:
        return tuple(f"{prefix}{i}" for i in range(count))
    out = tuple(str(s) for s in names)
    if len(out) != count:
        raise MaresEaError(f"{what} has {len(out)} names for {count} entries")
    if len(set(out)) != len(out):
        raise MaresEaError(f"{what} must be unique, got {out}")
    return out


class LinearPlant:
    """A validated, immutable linear plant ``x' = A x + B u + G r``.

    Parameters
    ----------
    A : (n, n) array_like
        State matrix.
    B : (n, m) array_like
        Input matrix.
    state_names, input_names : sequence of str, optional
        Labels used in reports, desired-eigenvector dictionaries and error messages.
        Default ``x0..x{n-1}`` and ``u0..u{m-1}``.
    E : (p, n) array_like, optional
        Selects the tracked outputs ``y = E x`` (set by :func:`augment_integrators`).
    G : (n, p) array_like, optional
        Where the references enter the state equation.
    output_names : sequence of str, optional
        Names of the tracked outputs (default derived from ``E``).

    Notes
    -----
    Feedback is ``u = -K x`` and the closed loop ``A - B K`` (scipy, python-control and MATLAB
    convention). Arrays are copied and made read-only.
    """

    __slots__ = (
        "_A",
        "_B",
        "_E",
        "_G",
        "_base",
        "_input_names",
        "_integrators",
        "_output_names",
        "_state_names",
    )

    def __init__(
        self,
        A: ArrayLike,
        B: ArrayLike,
        state_names: Sequence[str] | None = None,
        input_names: Sequence[str] | None = None,
        *,
        E: ArrayLike | None = None,
        G: ArrayLike | None = None,
        output_names: Sequence[str] | None = None,
    ) -> None:
        a = _frozen(A, "A")
        b = _frozen(B, "B")
        if a.shape[0] != a.shape[1]:
            raise MaresEaError(f"A must be square, got shape {a.shape}")
        if b.shape[0] != a.shape[0]:
            raise MaresEaError(f"B must have one row per state ({a.shape[0]}), got shape {b.shape}")
        if a.shape[0] == 0 or b.shape[1] == 0:
            raise MaresEaError("a plant needs at least one state and one input")
        n, m = b.shape
        self._A, self._B = a, b
        self._state_names = _names(state_names, n, "x", "state_names")
        self._input_names = _names(input_names, m, "u", "input_names")
        if (E is None) != (G is None):
            raise MaresEaError("E and G come together: give both (tracked outputs) or neither")
        if E is None:
            e = np.zeros((0, n))
            g = np.zeros((n, 0))
        else:
            e = _frozen(E, "E")
            g = _frozen(G, "G")
            if e.shape[1] != n or g.shape != (n, e.shape[0]):
                raise MaresEaError(
                    f"E must be (p, {n}) and G ({n}, p); got E {e.shape}, G {g.shape}"
                )
        e.flags.writeable = False
        g.flags.writeable = False
        self._E, self._G = e, g
        if output_names is None:
            output_names = [
                self._state_names[int(np.argmax(np.abs(row)))]
                if np.count_nonzero(row) == 1
                else f"y{i}"
                for i, row in enumerate(e)
            ]
        self._output_names = _names(output_names, e.shape[0], "y", "output_names")
        self._base: LinearPlant | None = None
        self._integrators: tuple[tuple[str, int], ...] = ()

    # -- read-only views -------------------------------------------------------------------
    @property
    def A(self) -> NDArray[np.float64]:
        """State matrix, (n, n), read-only."""
        return self._A

    @property
    def B(self) -> NDArray[np.float64]:
        """Input matrix, (n, m), read-only."""
        return self._B

    @property
    def E(self) -> NDArray[np.float64]:
        """Tracked-output selector, (p, n); empty (0, n) when nothing is tracked."""
        return self._E

    @property
    def G(self) -> NDArray[np.float64]:
        """Reference input matrix, (n, p): ``x' = A x + B u + G r``."""
        return self._G

    @property
    def n_states(self) -> int:
        return int(self._A.shape[0])

    @property
    def n_inputs(self) -> int:
        return int(self._B.shape[1])

    @property
    def n_outputs(self) -> int:
        """Number of tracked outputs (references)."""
        return int(self._E.shape[0])

    @property
    def state_names(self) -> tuple[str, ...]:
        return self._state_names

    @property
    def input_names(self) -> tuple[str, ...]:
        return self._input_names

    @property
    def output_names(self) -> tuple[str, ...]:
        return self._output_names

    @property
    def base(self) -> LinearPlant | None:
        """The plant before :func:`augment_integrators`, or None for a plain plant."""
        return self._base

    @property
    def integrators(self) -> tuple[tuple[str, int], ...]:
        """``(output, order)`` of each integrated output, in state order."""
        return self._integrators

    # -- constructors ----------------------------------------------------------------------
    @classmethod
    def from_statespace(cls, sys: Any) -> LinearPlant:
        """Build from a python-control or ``scipy.signal`` ``StateSpace`` (uses ``A``, ``B``
        and python-control's labels); a discrete-time system is refused.

        ``C`` and ``D`` are not used: the designs here are full-state feedback.
        """
        try:
            A, B = np.asarray(sys.A), np.asarray(sys.B)
        except AttributeError:
            raise TypeError(
                f"expected a python-control StateSpace (with .A and .B), got {type(sys).__name__}"
            ) from None
        # python-control says isctime(); scipy.signal's StateSpace has only dt (None when
        # continuous).
        isctime = getattr(sys, "isctime", None)
        continuous = isctime() if callable(isctime) else getattr(sys, "dt", None) in (None, 0)
        if not continuous:
            raise MaresEaError(
                f"only continuous-time systems are supported, got dt = {getattr(sys, 'dt', '?')}"
            )
        states = getattr(sys, "state_labels", None)
        inputs = getattr(sys, "input_labels", None)
        return cls(A, B, list(states) if states else None, list(inputs) if inputs else None)

    @classmethod
    def coerce(cls, plant: Any) -> LinearPlant:
        """Return ``plant`` as a LinearPlant (accepts a python-control StateSpace)."""
        if isinstance(plant, LinearPlant):
            return plant
        if hasattr(plant, "A") and hasattr(plant, "B"):
            return cls.from_statespace(plant)
        raise TypeError(
            f"expected a LinearPlant or python-control StateSpace, got {type(plant).__name__}"
        )

    def index(self, state: str | int) -> int:
        """Index of a state given by name or index."""
        if isinstance(state, (int, np.integer)):
            if not 0 <= int(state) < self.n_states:
                raise MaresEaError(f"state index {state} out of range 0..{self.n_states - 1}")
            return int(state)
        try:
            return self._state_names.index(state)
        except ValueError:
            raise MaresEaError(
                f"unknown state {state!r}; the states are {', '.join(self._state_names)}"
            ) from None

    def with_matrices(self, A: ArrayLike, B: ArrayLike) -> LinearPlant:
        """The same plant structure (names, integrators) with new ``A`` and ``B``.

        For an augmented plant, ``A`` and ``B`` are those of the *base* plant and the
        integrators are re-applied.
        """
        if self._base is not None:
            base = self._base.with_matrices(A, B)
            return augment_integrators(base, dict(self._integrators_by_output()))
        if self.n_outputs:
            return LinearPlant(
                A,
                B,
                self._state_names,
                self._input_names,
                E=self._E,
                G=self._G,
                output_names=self._output_names,
            )
        return LinearPlant(A, B, self._state_names, self._input_names)

    def to_dict(self) -> dict[str, Any]:
        """The plant as plain JSON-ready data (read back by :meth:`from_dict`).

        Keys ``A``, ``B``, ``E``, ``G`` (nested lists), ``state_names``, ``input_names``,
        ``output_names``; for an augmented plant also ``base`` (the base plant's dict) and
        ``integrators`` (``[output, order]`` pairs as given to :func:`augment_integrators`),
        else both None. Floats keep every bit through ``json``.
        """
        return {
            "A": self._A.tolist(),
            "B": self._B.tolist(),
            "E": self._E.tolist(),
            "G": self._G.tolist(),
            "state_names": list(self._state_names),
            "input_names": list(self._input_names),
            "output_names": list(self._output_names),
            "base": None if self._base is None else self._base.to_dict(),
            "integrators": None
            if self._base is None
            else [list(pair) for pair in self._integrators_by_output()],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> LinearPlant:
        """The plant written by :meth:`to_dict`.

        An augmented plant is rebuilt from its base and integrators and must then equal the
        stored matrices and names, so an edited file cannot describe a plant that
        :func:`augment_integrators` would not make.

        Raises
        ------
        ValueError
            Missing keys, malformed matrices or names, or stored matrices inconsistent with
            the base plant and integrators.
        """
        if not isinstance(data, Mapping):
            raise MaresEaError(f"a plant must be a mapping, got {type(data).__name__}")
        missing = {"A", "B", "E", "G", "state_names", "input_names", "output_names"} - set(data)
        if missing:
            raise MaresEaError(f"the plant lacks {sorted(missing)}")
        tracked = bool(data["output_names"])
        plant = cls(
            data["A"],
            data["B"],
            data["state_names"],
            data["input_names"],
            E=data["E"] if tracked else None,
            G=data["G"] if tracked else None,
            output_names=data["output_names"] if tracked else None,
        )
        if data.get("base") is None:
            return plant
        integrators: Any = data.get("integrators")
        try:
            orders = {name: order for name, order in integrators}
        except (TypeError, ValueError):
            orders = {}
        if not orders or not all(
            isinstance(name, str) and type(order) is int for name, order in orders.items()
        ):
            raise MaresEaError(f"integrators must be [output, order] pairs, got {integrators!r}")
        augmented = augment_integrators(cls.from_dict(data["base"]), orders)
        if augmented != plant or augmented.output_names != plant.output_names:
            raise MaresEaError(
                "the stored matrices or names differ from the base plant augmented with "
                f"integrators {orders}"
            )
        return augmented

    def _integrators_by_output(self) -> list[tuple[str, int]]:
        orders: dict[str, int] = {}
        for name, order in self._integrators:
            orders[name] = max(order, orders.get(name, 0))
        return list(orders.items())

    def __repr__(self) -> str:
        return (
            f"LinearPlant(n_states={self.n_states}, n_inputs={self.n_inputs}, "
            f"states={list(self._state_names)}, inputs={list(self._input_names)}"
            + (f", outputs={list(self._output_names)}" if self.n_outputs else "")
            + ")"
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, LinearPlant):
            return NotImplemented
        return (
            np.array_equal(self._A, other._A)
            and np.array_equal(self._B, other._B)
            and np.array_equal(self._E, other._E)
            and np.array_equal(self._G, other._G)
            and self._state_names == other._state_names
            and self._input_names == other._input_names
        )

    __hash__ = None  # type: ignore[assignment]


def augment_integrators(
    plant: LinearPlant | Any,
    outputs: Sequence[str | int] | Mapping[str, int],
    order: int = 1,
) -> LinearPlant:
    """Append integrators of the tracking errors of chosen outputs.

    For each output ``y = x_k`` this appends ``xi_k' = r_k - y`` (state ``xi_<name>``) and,
    for order 2, also ``xi2_k' = xi_k`` (state ``xi2_<name>``), which removes the steady error
    to ramps. The references enter the first-order integrators only (``G``).

    Parameters
    ----------
    plant : LinearPlant or python-control StateSpace
        The plant to augment (must not already be augmented).
    outputs : sequence of state names/indices, or mapping name -> order
        The tracked outputs, in reference order.
    order : {1, 2}, default 1
        Integrator order for every output given as a sequence.

    Returns
    -------
    LinearPlant
        With ``n + sum(orders)`` states, ``.E`` (p, n_aug), ``.G`` (n_aug, p) and ``.base``.

    Examples
    --------
    >>> from mares_ea import mares, augment_integrators
    >>> augment_integrators(mares.diving_model(), ["theta", "z"]).state_names
    ('u', 'w', 'q', 'theta', 'z', 'xi_theta', 'xi_z')
    """
    plant = LinearPlant.coerce(plant)
    if plant.base is not None:
        raise MaresEaError("plant is already augmented; augment its .base instead")
    if isinstance(outputs, Mapping):
        spec = [(str(k), int(v)) for k, v in outputs.items()]
    else:
        spec = [(plant.state_names[plant.index(o)], int(order)) for o in outputs]
    if not spec:
        raise MaresEaError("give at least one output to integrate")
    names = [s for s, _ in spec]
    if len(set(names)) != len(names):
        raise MaresEaError(f"outputs must be distinct, got {names}")
    for name, o in spec:
        if o not in (1, 2):
            raise MaresEaError(f"integrator order for {name!r} must be 1 or 2, got {o}")
    n, m, p = plant.n_states, plant.n_inputs, len(spec)
    extra = sum(o for _, o in spec)
    na = n + extra
    A = np.zeros((na, na))
    A[:n, :n] = plant.A
    B = np.zeros((na, m))
    B[:n] = plant.B
    E = np.zeros((p, na))
    G = np.zeros((na, p))
    state_names = list(plant.state_names)
    integrators: list[tuple[str, int]] = []
    row = n
    first_rows = []
    for out, (name, _) in enumerate(spec):
        k = plant.index(name)
        E[out, k] = 1.0
        A[row, :] = 0.0
        A[row, k] = -1.0
        G[row, out] = 1.0
        state_names.append(f"xi_{name}")
        integrators.append((name, 1))
        first_rows.append(row)
        row += 1
    for out, (name, o) in enumerate(spec):
        if o == 2:
            A[row, first_rows[out]] = 1.0
            state_names.append(f"xi2_{name}")
            integrators.append((name, 2))
            row += 1
    aug = LinearPlant(A, B, state_names, plant.input_names, E=E, G=G, output_names=names)
    aug._base = plant
    aug._integrators = tuple(integrators)
    return aug
