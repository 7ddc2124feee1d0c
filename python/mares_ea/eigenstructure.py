"""Eigenstructure assignment: eigenvalues *and* eigenvectors by state feedback.

The numerics run in the Rust core (``mares_ea._core``); this module validates the request,
builds the desired-eigenvector matrix and wraps the result.
"""

from __future__ import annotations

import json
import math
import warnings as _warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._checks import read_format
from ._core import EigenstructureError
from .plant import LinearPlant

__all__ = [
    "EigenstructureDesign",
    "EigenstructureError",
    "EigenstructureWarning",
    "assign_eigenstructure",
]

Method = Literal["cls", "projection"]
Free = Literal["robust", "min_norm"]
DesiredSpec = ArrayLike | Mapping[int, Mapping[str | int, complex | float]] | None

FORMAT_NAME = "mares-ea-design"
FORMAT_VERSION = 1


class EigenstructureWarning(UserWarning):
    """A design was produced but does not meet its specification exactly (see the message)."""


@dataclass(frozen=True, eq=False)
class EigenstructureDesign:
    """Result of :func:`assign_eigenstructure` (compare scipy's ``place_poles`` result).

    Attributes
    ----------
    K : (m, n) ndarray of float64
        State-feedback gain, ``u = -K x``; the closed loop is ``A - B K``. (The reference
        paper writes ``u = K x``; its gain is the negative of this one.)
    eigenvalues : (n,) ndarray of complex128
        Eigenvalues of ``A - B K``, in the order requested.
    requested_eigenvalues : (n,) ndarray of complex128
    eigenvectors : (n, n) ndarray of complex128
        Achieved eigenvectors (column ``j`` for eigenvalue ``j``), scaled as fitted so their
        specified entries compare directly with ``desired``; free columns have unit norm.
    residuals : (n,) ndarray of float64
        Per column, the 2-norm of achieved minus desired over the specified entries: the
        least-squares optimum (with weights, the weighted problem's minimiser).
    condition_number : float
        2-norm condition number of the eigenvector matrix with unit columns (1 is ideal;
        large values mean a fragile design).
    eigenvalue_condition_numbers : (n,) ndarray of float64
        ``||y_i|| ||x_i|| / |y_i^H x_i|`` per eigenvalue (sensitivity to perturbations of A).
    method : {'cls', 'projection'}
    free : {'robust', 'min_norm'}
        How the freedom left after the fit was used (see :func:`assign_eigenstructure`).
    initial_condition_number : float
        ``condition_number`` of the minimum-norm choice, before the conditioning sweeps
        (equal to ``condition_number`` for ``free='min_norm'``).
    iterations : int
        Conditioning sweeps done (0 for ``free='min_norm'``).
    converged : bool
        Whether the sweeps stopped because a sweep raised ``|det|`` of the unit-column
        eigenvector matrix (what each step maximises) by less than 1e-5 relative, rather
        than at their limit of 100 (always True for ``free='min_norm'``).
    warnings : list of str
        Every way the result falls short of the specification.
    plant : LinearPlant
        The plant it was designed for.
    desired : (n, n) ndarray of complex128 or None
        The desired eigenvectors as used (NaN parts free).
    weights : (n, n) ndarray of float64 or None
    """

    K: NDArray[np.float64]
    eigenvalues: NDArray[np.complex128]
    requested_eigenvalues: NDArray[np.complex128]
    eigenvectors: NDArray[np.complex128]
    residuals: NDArray[np.float64]
    condition_number: float
    eigenvalue_condition_numbers: NDArray[np.float64]
    method: str
    warnings: list[str]
    plant: LinearPlant
    free: str = "robust"
    initial_condition_number: float = float("nan")
    iterations: int = 0
    converged: bool = True
    desired: NDArray[np.complex128] | None = None
    weights: NDArray[np.float64] | None = None
    warning_kinds: list[tuple[str, int | None]] = field(default_factory=list, repr=False)

    @property
    def closed_loop(self) -> NDArray[np.float64]:
        """The closed-loop state matrix ``A - B K``."""
        return self.plant.A - self.plant.B @ self.K

    def redesign(self, plant: LinearPlant | Any) -> EigenstructureDesign:
        """The same specification (eigenvalues, eigenvectors, weights, method, free) on
        ``plant``, which must have the design plant's states (its number: the specification
        is per state)."""
        other = _as_plant(plant, None)
        if other.n_states != self.plant.n_states:
            raise EigenstructureError(
                f"the plant has {other.n_states} states and the design {self.plant.n_states}; "
                "a redesign takes a plant of the same states (augment it with the design's "
                "integrators, say)"
            )
        return assign_eigenstructure(
            other,
            eigenvalues=self.requested_eigenvalues,
            desired=self.desired,
            method=self.method,  # type: ignore[arg-type]
            weights=self.weights,
            free=self.free,  # type: ignore[arg-type]
        )

    # -- persistence ---------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write the design as a JSON file (read back by :meth:`load`).

        The file is one object: ``format = "mares-ea-design"``, ``version`` (1), the ``plant``
        (:meth:`LinearPlant.to_dict`: matrices, names, integrators), ``K``, the achieved and
        requested ``eigenvalues`` and the ``eigenvectors`` (complex numbers as ``[re, im]``
        pairs), ``desired`` and ``weights`` (or null), the diagnostics (``residuals``,
        condition numbers, ``iterations``, ``converged``), ``method``, ``free`` and the
        ``warnings`` with their kinds. Non-finite floats are the strings ``"nan"``, ``"inf"``
        and ``"-inf"`` (strict JSON has none); every finite float is written exactly, so
        the loaded design's gain, and any simulation or sweep of it, is bit-identical.
        """
        data = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "plant": self.plant.to_dict(),
            "method": self.method,
            "free": self.free,
            "K": _encode(self.K),
            "eigenvalues": _encode(self.eigenvalues),
            "requested_eigenvalues": _encode(self.requested_eigenvalues),
            "eigenvectors": _encode(self.eigenvectors),
            "residuals": _encode(self.residuals),
            "condition_number": _encode(self.condition_number),
            "eigenvalue_condition_numbers": _encode(self.eigenvalue_condition_numbers),
            "initial_condition_number": _encode(self.initial_condition_number),
            "iterations": self.iterations,
            "converged": self.converged,
            "desired": None if self.desired is None else _encode(self.desired),
            "weights": None if self.weights is None else _encode(self.weights),
            "warnings": [
                {"kind": kind, "column": column, "message": message}
                for (kind, column), message in zip(self.warning_kinds, self.warnings, strict=True)
            ],
        }
        Path(path).write_text(_layout(data) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> EigenstructureDesign:
        """Read a design written by :meth:`save`.

        The design is restored as saved (nothing is recomputed); ``redesign`` then works as
        on the original.

        Raises
        ------
        EigenstructureError
            The file is not a mares-ea design (not JSON, another format, another version) or
            its contents are malformed or inconsistent (shapes, types, a plant whose matrices
            differ from its base plant with the integrators).
        OSError
            The file cannot be read.
        """
        data = read_format(path, FORMAT_NAME, FORMAT_VERSION, "design", EigenstructureError)
        try:
            return cls._from_dict(data)
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, EigenstructureError):
                raise EigenstructureError(f"{path}: {exc}") from None
            detail = f"missing {exc}" if isinstance(exc, KeyError) else str(exc)
            raise EigenstructureError(f"{path} is a malformed mares-ea design: {detail}") from None

    @classmethod
    def _from_dict(cls, data: dict[str, Any]) -> EigenstructureDesign:
        plant = LinearPlant.from_dict(data["plant"])
        n, m = plant.n_states, plant.n_inputs
        real, cplx = np.float64, np.complex128
        desired = None if data["desired"] is None else _decode(data, "desired", cplx, (n, n))
        weights = None if data["weights"] is None else _decode(data, "weights", real, (n, n))
        requested = _decode(data, "requested_eigenvalues", cplx, (n,))
        for frozen in (desired, weights, requested):
            if frozen is not None:
                frozen.flags.writeable = False
        method, free = data["method"], data["free"]
        if method not in ("cls", "projection") or free not in ("robust", "min_norm"):
            raise ValueError(f"unknown method {method!r} or free {free!r}")
        iterations, converged = data["iterations"], data["converged"]
        if type(iterations) is not int or type(converged) is not bool:
            raise ValueError("iterations must be an integer and converged a boolean")
        messages, kinds = [], []
        for w in data["warnings"]:
            kind, column, message = w["kind"], w["column"], w["message"]
            if not (isinstance(kind, str) and isinstance(message, str)) or not (
                column is None or type(column) is int
            ):
                raise ValueError(f"a warning must have a kind, a column or null and a text: {w}")
            messages.append(message)
            kinds.append((kind, column))
        K = _decode(data, "K", real, (m, n))
        if not np.all(np.isfinite(K)):
            raise ValueError("K must be finite")
        return cls(
            K=K,
            eigenvalues=_decode(data, "eigenvalues", cplx, (n,)),
            requested_eigenvalues=requested,
            eigenvectors=_decode(data, "eigenvectors", cplx, (n, n)),
            residuals=_decode(data, "residuals", real, (n,)),
            condition_number=float(_decode(data, "condition_number", real, ())),
            eigenvalue_condition_numbers=_decode(data, "eigenvalue_condition_numbers", real, (n,)),
            method=method,
            warnings=messages,
            plant=plant,
            free=free,
            initial_condition_number=float(_decode(data, "initial_condition_number", real, ())),
            iterations=iterations,
            converged=converged,
            desired=desired,
            weights=weights,
            warning_kinds=kinds,
        )

    def export(
        self,
        path: str | Path,
        format: Literal["json", "c"] = "json",
        *,
        Ts: float | None = None,
        saturation: Any = None,
        trim: Any = None,
        delay: int = 0,
        anti_windup: str | None = None,
        anti_windup_gain: float | None = None,
        feedforward: Any = False,
        feedforward_tau: float | None = None,
    ) -> list[Path]:
        """Write the sampled controller of this design for a vehicle's computer.

        The controller is the one ``simulate(design, ..., Ts=Ts, delay=delay,
        saturation=saturation, anti_windup=anti_windup, anti_windup_gain=anti_windup_gain,
        feedforward=feedforward, feedforward_tau=feedforward_tau)`` runs (with
        ``truth=vehicle``: pass
        ``trim=vehicle.trim()``); its law is in :mod:`mares_ea.export`.

        Parameters
        ----------
        path : str or Path
            ``format="json"``: the file. ``format="c"``: ``DIR/NAME`` (or ``DIR/NAME.c``),
            which writes ``NAME.h`` and ``NAME.c`` with functions ``NAME_init`` and
            ``NAME_step``; ``NAME`` must be a C identifier.
        format : {'json', 'c'}, default 'json'
            ``'json'``: the controller as data (:meth:`SampledController.save
            <mares_ea.export.SampledController.save>`, read back by ``load``). ``'c'``: a
            dependency-free C99 header and source (:meth:`SampledController.c_sources
            <mares_ea.export.SampledController.c_sources>`).
        Ts : float
            Control period, s (required: the design alone is a continuous controller).
        saturation : Saturation, optional
            The input box or the actuators behind an allocation the controller limits to.
        trim : Trim, optional
            The vehicle's operating point: the ``C`` controller reads absolute states and
            commands absolute inputs around it. Default: the trim of a plant from
            :meth:`Vehicle.linearize <mares_ea.vehicle.Vehicle.linearize>`, else zero.
        delay : int, default 0
            Measurement delay in whole control periods.
        anti_windup : {None, "back_calculation", "conditioning"}, optional
            The anti-windup law, with ``anti_windup_gain`` (``Kb``, 1/s) for
            back-calculation (as in :func:`~mares_ea.simulate`).
        anti_windup_gain : float, optional
            Back-calculation's gain, 1/s.
        feedforward : bool, "ramp", "model" or Feedforward, default False
            The two-degree-of-freedom ramp feedforward (True the full law, "ramp" the ramp
            law, "model" the model law); the C ``step`` then reads the references followed
            by their rates (the ramp law integrates them into the references' ramp part,
            the model law runs its reference model from them).
        feedforward_tau : float, optional
            The model law's time constant, s. Needs ``feedforward="model"``.

        Returns
        -------
        list of Path
            The files written.

        Raises
        ------
        ExportError
            (a :class:`MaresEaError`) No ``Ts`` (no sampled controller to export), a ``Ts``
            not positive and finite, an unknown ``format``, a bad ``delay``, limits that do
            not fit the design, a trim that does not, a bad anti-windup law or gain, a
            feedforward the plant cannot hold, or a C name that is not an identifier.

        Examples
        --------
        >>> import tempfile, pathlib
        >>> from mares_ea import mares
        >>> from mares_ea.export import SampledController
        >>> d = mares.paper_design()
        >>> out = pathlib.Path(tempfile.mkdtemp())
        >>> [p.name for p in d.export(out / "pitch_depth", "c", Ts=0.1)]
        ['pitch_depth.h', 'pitch_depth.c']
        >>> d.export(out / "pitch_depth.json", Ts=0.1, saturation=mares.thruster_saturation())
        [...]
        >>> SampledController.load(out / "pitch_depth.json").n_actuators
        4
        """
        from .export import export

        return export(
            self,
            path,
            format,
            Ts=Ts,
            saturation=saturation,
            trim=trim,
            delay=delay,
            anti_windup=anti_windup,
            anti_windup_gain=anti_windup_gain,
            feedforward=feedforward,
            feedforward_tau=feedforward_tau,
        )

    def report(self) -> str:
        """A plain-text table of the design: eigenvalues, residuals, conditioning, warnings."""
        names = self.plant.state_names
        lines = [
            f"Eigenstructure design ({self.method}, free={self.free}), {self.plant.n_states} "
            "states, "
            f"{self.plant.n_inputs} inputs",
            "",
            f"{'':>4} {'requested':>16} {'achieved':>22} {'|error|':>9} {'residual':>9} "
            f"{'kappa':>9}",
        ]
        for j, (r, a) in enumerate(zip(self.requested_eigenvalues, self.eigenvalues, strict=True)):
            lines.append(
                f"{j:>4} {_fmt_complex(r):>16} {_fmt_complex(a, 12):>22} {abs(a - r):9.1e} "
                f"{self.residuals[j]:9.3g} {self.eigenvalue_condition_numbers[j]:9.3g}"
            )
        lines += ["", f"eigenvector condition number: {self.condition_number:.4g}"]
        if self.free == "robust":
            lines.append(
                f"  (minimum-norm choice {self.initial_condition_number:.4g}; "
                f"{self.iterations} conditioning sweeps, "
                f"{'converged' if self.converged else 'not converged'})"
            )
        lines.append("")
        lines.append("gain K (u = -K x):")
        header = " " * 8 + "".join(f"{s:>11}" for s in names)
        lines.append(header)
        for i, row in enumerate(self.K):
            lines.append(f"{self.plant.input_names[i]:>8}" + "".join(f"{v:11.4g}" for v in row))
        if self.warnings:
            lines += ["", "warnings:"] + [f"  - {w}" for w in self.warnings]
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (
            f"EigenstructureDesign(method={self.method!r}, eigenvalues={self.eigenvalues!r}, "
            f"condition_number={self.condition_number:.4g}, warnings={len(self.warnings)})"
        )


_NON_FINITE = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}


def _encode(values: Any) -> Any:
    """An array (or scalar) as nested lists for JSON: complex numbers as ``[re, im]``,
    non-finite floats as the strings of :data:`_NON_FINITE`."""
    arr = np.asarray(values)
    if np.iscomplexobj(arr):
        arr = np.stack([arr.real, arr.imag], axis=-1)

    def put(x: Any) -> Any:
        if isinstance(x, list):
            return [put(v) for v in x]
        return x if math.isfinite(x) else str(x)

    return put(arr.astype(np.float64).tolist())


def _layout(value: Any, pad: str = "") -> str:
    """``value`` as JSON with objects spread over lines and one row of each nested list (a
    matrix row, a complex pair, a warning) per line, so a file reads like the matrices."""
    inner = pad + "  "
    if isinstance(value, dict) and value:
        items = [f"{inner}{json.dumps(k)}: {_layout(v, inner)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + f"\n{pad}}}"
    if isinstance(value, list) and any(isinstance(v, dict) or v for v in value):
        rows = [
            inner + (_layout(v, inner) if isinstance(v, dict) else json.dumps(v)) for v in value
        ]
        return "[\n" + ",\n".join(rows) + f"\n{pad}]"
    return json.dumps(value)


def _decode(data: Mapping[str, Any], key: str, dtype: Any, shape: tuple[int, ...]) -> Any:
    """The array ``data[key]`` written by :func:`_encode`, checked to be ``shape``."""

    def get(x: Any) -> Any:
        if isinstance(x, list):
            return [get(v) for v in x]
        if isinstance(x, str) and x in _NON_FINITE:
            return _NON_FINITE[x]
        if type(x) not in (int, float):
            raise ValueError(f"{key} holds {x!r}, not a number")
        try:
            return float(x)
        except OverflowError:
            raise ValueError(f"{key} holds an integer too large for a float") from None

    arr = np.array(get(data[key]), dtype=np.float64)
    if dtype is np.complex128:
        if arr.shape[-1:] != (2,):
            raise ValueError(f"{key} must hold [re, im] pairs, got shape {arr.shape}")
        pairs = arr
        # Set the parts directly: re + 1j * im would turn -0.0 into 0.0 and inf into NaN.
        arr = np.empty(pairs.shape[:-1], dtype=np.complex128)
        arr.real, arr.imag = pairs[..., 0], pairs[..., 1]
    if arr.shape != shape:
        raise ValueError(f"{key} must have shape {shape}, got {arr.shape}")
    return arr


def _fmt_complex(z: complex, digits: int = 6) -> str:
    z = complex(z)
    if z.imag == 0:
        return f"{z.real:.{digits}g}"
    return f"{z.real:.{digits}g}{z.imag:+.{digits}g}j"


def _desired_matrix(spec: DesiredSpec, plant: LinearPlant) -> NDArray[np.complex128] | None:
    n = plant.n_states
    if spec is None:
        return None
    if isinstance(spec, Mapping):
        out = np.full((n, n), complex(np.nan, 0.0))
        for col, entries in spec.items():
            if not isinstance(col, (int, np.integer)) or not 0 <= int(col) < n:
                raise EigenstructureError(
                    f"desired column {col!r} is not an eigenvalue index in 0..{n - 1}"
                )
            if not isinstance(entries, Mapping):
                raise EigenstructureError(
                    f"desired[{col}] must map state names to values, got {type(entries).__name__}"
                )
            for state, value in entries.items():
                try:
                    i = plant.index(state)
                except ValueError as exc:
                    raise EigenstructureError(f"desired[{col}]: {exc}") from None
                try:
                    out[i, int(col)] = complex(value)
                except (TypeError, ValueError, OverflowError) as exc:
                    raise EigenstructureError(
                        f"desired[{col}][{state!r}] must be a number: {exc}"
                    ) from None
        return out
    try:
        arr = np.array(spec, dtype=np.complex128)
    except (TypeError, ValueError, OverflowError) as exc:
        raise EigenstructureError(f"desired must be numeric (NaN = free): {exc}") from None
    if arr.shape != (n, n):
        raise EigenstructureError(
            f"desired must be ({n}, {n}), one column per eigenvalue; got shape {arr.shape}"
        )
    # Inf (here or from a dict) is refused by the core, with the same error type.
    return arr


def assign_eigenstructure(
    plant_or_A: LinearPlant | ArrayLike | Any,
    B: ArrayLike | None = None,
    *,
    eigenvalues: ArrayLike,
    desired: DesiredSpec = None,
    method: Method = "cls",
    weights: ArrayLike | None = None,
    free: Free = "robust",
) -> EigenstructureDesign:
    """Assign closed-loop eigenvalues and (approximately) eigenvectors by state feedback.

    For each requested eigenvalue ``lambda_i`` the achievable eigenvectors form the subspace
    ``{v : [(lambda_i I - A) | B] [v; w] = 0}``; the one closest (in least squares) to the
    specified entries of the desired vector is chosen, and ``K`` solves ``K V = W``.

    Parameters
    ----------
    plant_or_A : LinearPlant, python-control StateSpace, or (n, n) array_like
        The plant, or its ``A`` matrix (then ``B`` is required).
    B : (n, m) array_like, optional
        Input matrix when ``plant_or_A`` is a matrix.
    eigenvalues : (n,) array_like of complex
        Desired closed-loop eigenvalues; complex ones in conjugate pairs, in any order: the
        same (eigenvalue, desired column) pairs in another order give the same ``K`` (to
        rounding) and the same diagnostics, reported in the order given. An eigenvalue may
        repeat up to ``rank(B)`` times (more at an uncontrollable mode, by the number of its
        independent eigenvectors). Every uncontrollable mode of ``(A, B)`` must be among them
        (as often as its multiplicity): no feedback moves it.
    desired : (n, n) array_like or dict, optional
        Desired eigenvectors, column ``j`` for eigenvalue ``j``. NaN marks a free entry. As a
        dict: ``{column: {state_name: value}}``, other entries free. For a complex pair the
        column of the member with positive imaginary part governs; the other column must be
        free or its conjugate. Real and imaginary parts can be specified separately: NaN in
        one part frees only that part, and ``NaN + 0j`` (what ``np.full(n, np.nan,
        dtype=complex)`` gives) is entirely free. Note that ``1 + 1j*np.nan`` is NaN in both
        parts in numpy; write ``complex(1, np.nan)`` for "real part 1, imaginary part free".
        A real value in a complex column is one entry whose imaginary part is fixed to 0
        (two real conditions); messages count entries as written.
    method : {'cls', 'projection'}, default 'cls'
        ``'cls'``: orthonormal null-space basis (constrained least squares); works when an
        eigenvalue equals an open-loop one. ``'projection'``: ``(lambda I - A)^-1 B`` (Andry
        et al. 1983, the paper's eqs. 14-16); fails where ``lambda I - A`` is singular.
    weights : (n, n) array_like, optional
        Non-negative weight of each desired entry in the fit (0 frees it): the fit minimises
        ``sum w_ij^2 (v_ij - d_ij)^2``, so a weight of 10 makes an entry 100 times as costly.
    free : {'robust', 'min_norm'}, default 'robust'
        Use of the freedom the fit leaves (a free column keeps its whole achievable subspace;
        a column specifying fewer entries than it has dimensions, the set of least-squares
        optimal vectors). ``'min_norm'``: the minimum-norm fit, and for free columns the unit
        vector farthest from the columns already chosen (the paper's method). One exception:
        a specified column at a requested uncontrollable mode needs a part outside the
        controllable subspace (beyond what earlier columns at the same value have there), or
        the eigenvector matrix is singular; where its fit's part is below a tenth of its
        norm, the fit moves along the directions that keep its fitted entries until it is a
        tenth. ``'robust'``:
        start there, then sweep the columns in the manner of Kautsky, Nichols & Van Dooren's
        method 0, turning each inside its allowed set towards the normal of the others, to
        make the eigenvector matrix well conditioned; the residuals stay the least-squares
        optimum, a specified column's eigenvector grows at most 10 times over its
        ``'min_norm'`` fit, and ``condition_number`` is never above the ``'min_norm'`` one
        (``initial_condition_number``).

    Returns
    -------
    EigenstructureDesign

    Raises
    ------
    EigenstructureError
        Wrong shapes or counts, NaN/Inf in A or B, unpaired complex eigenvalues, an eigenvalue
        repeated more often than it can have independent eigenvectors, an uncontrollable mode
        missing from ``eigenvalues`` (the message names its value and the states that carry
        it, e.g. "the mode at 0 (xi_theta, z) cannot be moved by any input"), a defective
        uncontrollable mode (a Jordan block no feedback splits), a desired column whose
        specified entries are all zero, a singular ``lambda I - A`` for the projection
        method, or a singular achieved eigenvector matrix. Controllability is checked first
        (orthogonal staircase, rank tolerance 1e-10 relative), so these do not depend on the
        order of ``eigenvalues``.

    Warns
    -----
    EigenstructureWarning
        When the specified entries of a column are not met (residual above 1e-8 relative;
        kind ``over_specified`` if it specifies more than its achievable subspace has
        dimensions, else ``not_met``), specified entries are tied by a row no input drives,
        the eigenvector matrix is ill-conditioned, or an achieved eigenvalue is not the
        requested one (kind ``not_placed``: 1e-6 relative beyond its rounding-level
        sensitivity; the placement failed numerically). A
        column that specifies more entries than inputs but is met (the plant's own rows imply
        the extra ones) does not warn.
        The same texts are in ``design.warnings``.

    Notes
    -----
    What does not change the design, in exact arithmetic: the order of the (eigenvalue,
    column) pairs, the order of the states (with ``desired`` permuted alike, ``K``
    permutes), the order of the inputs, the scale of a desired column (its eigenvector and
    residual scale with it; by a power of two the design is the same to the bit), and a time
    scale (``s A``, ``s B`` and ``s`` times the eigenvalues give the same ``K``). In floating
    point each holds to rounding, except where the choice for a free column is not unique:
    with ``free='min_norm'`` and two or more inputs, the direction farthest from the columns
    already chosen is often a tie that rounding decides, and any of these changes can move
    ``K`` far. Call a column *free to move* where it leaves freedom after its fit (a free
    column, or one specifying fewer entries than it has dimensions). ``'robust'`` narrows
    this, but wherever a column is free to move its sweeps can end at another optimum of
    about the same condition number, with another ``K``. What changes the design: the units
    of the inputs, wherever a column is free to move. The minimum-norm fit minimises the norm
    of ``[v; w]``, eigenvector and input direction together, so scaling ``B`` by 3 moves the
    paper's ``method='cls'`` gain by 0.6 % (``free='min_norm'``) or 0.3 % (``free='robust'``,
    which starts from it) beyond ``K / 3``; ``method='projection'`` with ``free='min_norm'`` is
    unchanged by a common scale of ``B`` but not by a per-input one. Give ``B`` in the units
    whose balance the design should reflect. Placement accuracy does not depend on the scale
    of ``B``: ``method='cls'`` takes the achievable ``v`` from the null space of
    ``U2^T (lambda I - A)`` (``U2`` the complement of the range of ``B``), which does not
    involve ``B``, and each one's ``w`` from ``B w = -(lambda I - A) v``. On 200 random
    systems with ``B`` scaled by 1e-12 to 1e8, the eigenvalue error divided by its condition
    number and by ``max(|lambda|, 1)`` was at most 5e-13 for either method.

    Examples
    --------
    >>> import numpy as np
    >>> from mares_ea import assign_eigenstructure
    >>> A = np.array([[0.0, 1.0], [0.0, 0.0]]); B = np.array([[0.0], [1.0]])
    >>> d = assign_eigenstructure(A, B, eigenvalues=[-1 + 1j, -1 - 1j])
    >>> np.round(d.K, 12)
    array([[2., 2.]])
    """
    plant = _as_plant(plant_or_A, B)
    if free not in ("robust", "min_norm"):
        raise EigenstructureError(
            f"unknown free {free!r}: use 'robust' (conditioning) or 'min_norm' (the paper's choice)"
        )
    if method not in ("cls", "projection"):
        raise EigenstructureError(
            f"unknown method {method!r}: use 'cls' (constrained least squares) or 'projection'"
        )
    if eigenvalues is None:
        raise EigenstructureError("eigenvalues are required: one per state")
    try:
        lams = np.array(eigenvalues, dtype=np.complex128)
    except (TypeError, ValueError, OverflowError) as exc:
        raise EigenstructureError(f"eigenvalues must be numbers: {exc}") from None
    if lams.ndim == 0:
        lams = lams.reshape(1)
    if lams.ndim != 1:
        raise EigenstructureError(
            f"eigenvalues must be a 1-D sequence of numbers, got shape {lams.shape}"
        )
    D = _desired_matrix(desired, plant)
    W = None
    if weights is not None:
        try:
            if np.iscomplexobj(weights):
                raise TypeError("got complex values")
            W = np.array(weights, dtype=np.float64)
        except (TypeError, ValueError, OverflowError) as exc:
            raise EigenstructureError(f"weights must be real numbers: {exc}") from None
        if W.shape != (plant.n_states, plant.n_states):
            raise EigenstructureError(
                f"weights must be ({plant.n_states}, {plant.n_states}), got {W.shape}"
            )
    raw = _core.assign_eigenstructure(
        plant.A, plant.B, lams, D, W, method, list(plant.state_names), free
    )
    messages = [msg for _, _, msg in raw["warnings"]]
    for msg in messages:
        _warnings.warn(msg, EigenstructureWarning, stacklevel=2)
    # setflags, not flags.writeable = ...: a third of the time (each flags access builds an
    # object), on a call that takes tens of microseconds.
    for frozen in (D, W, lams):
        if frozen is not None:
            frozen.setflags(write=False)
    # The frozen dataclass's __init__ sets its 17 fields one object.__setattr__ at a time, a
    # large share of this call's overhead; filling the instance dict at once is the same
    # object (every field is given: tests/test_eigenstructure.py checks it).
    design = object.__new__(EigenstructureDesign)
    design.__dict__.update(
        {
            "K": raw["K"],
            "eigenvalues": raw["eigenvalues"],
            "requested_eigenvalues": lams,
            "eigenvectors": raw["eigenvectors"],
            "residuals": raw["residuals"],
            "condition_number": float(raw["condition_number"]),
            "eigenvalue_condition_numbers": raw["eigenvalue_condition_numbers"],
            "method": method,
            "warnings": messages,
            "plant": plant,
            "free": free,
            "initial_condition_number": float(raw["initial_condition_number"]),
            "iterations": int(raw["iterations"]),
            "converged": bool(raw["converged"]),
            "desired": D,
            "weights": W,
            "warning_kinds": [(kind, col) for kind, col, _ in raw["warnings"]],
        }
    )
    return design


def _as_plant(plant_or_A: Any, B: ArrayLike | None) -> LinearPlant:
    try:
        if B is not None:
            if isinstance(plant_or_A, LinearPlant):
                raise EigenstructureError("give either a plant or (A, B), not a plant and B")
            return LinearPlant(plant_or_A, B)
        if isinstance(plant_or_A, LinearPlant):
            return plant_or_A
        if hasattr(plant_or_A, "A") and hasattr(plant_or_A, "B"):
            return LinearPlant.from_statespace(plant_or_A)
    except (ValueError, TypeError) as exc:
        if isinstance(exc, EigenstructureError):
            raise
        raise EigenstructureError(str(exc)) from None
    raise EigenstructureError(
        "give a LinearPlant, a python-control StateSpace, or the matrices A and B"
    )
