"""Eigenstructure assignment: eigenvalues *and* eigenvectors by state feedback.

The numerics run in the Rust core (``mares_ea._core``); this module validates the request,
builds the desired-eigenvector matrix and wraps the result.
"""

from __future__ import annotations

import warnings as _warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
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
        Whether the sweeps stopped because the condition number settled (always True for
        ``free='min_norm'``) rather than at their limit.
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
        ``plant``."""
        return assign_eigenstructure(
            plant,
            eigenvalues=self.requested_eigenvalues,
            desired=self.desired,
            method=self.method,  # type: ignore[arg-type]
            weights=self.weights,
            free=self.free,  # type: ignore[arg-type]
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
    if np.any(np.isinf(arr.real) | np.isinf(arr.imag)):
        raise EigenstructureError("desired contains Inf; use NaN for free entries")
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
        vector farthest from the columns already chosen (the paper's method). ``'robust'``:
        start there, then sweep the columns in the manner of Kautsky, Nichols & Van Dooren's
        method 0, turning each inside its allowed set towards the normal of the others, to
        make the eigenvector matrix well conditioned; the residuals stay the least-squares
        optimum, a specified column's eigenvector grows at most 10 times over its
        minimum-norm fit, and ``condition_number`` is never above the minimum-norm one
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
        or the eigenvector matrix is ill-conditioned. A column that specifies more entries
        than inputs but is met (the plant's own rows imply the extra ones) does not warn.
        The same texts are in ``design.warnings``.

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
    try:
        lams = np.array(eigenvalues, dtype=np.complex128).reshape(-1)
    except (TypeError, ValueError, OverflowError) as exc:
        raise EigenstructureError(f"eigenvalues must be numbers: {exc}") from None
    D = _desired_matrix(desired, plant)
    W = None
    if weights is not None:
        try:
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
    if D is not None:
        D.flags.writeable = False
    if W is not None:
        W.flags.writeable = False
    lams.flags.writeable = False
    return EigenstructureDesign(
        K=raw["K"],
        eigenvalues=raw["eigenvalues"],
        requested_eigenvalues=lams,
        eigenvectors=raw["eigenvectors"],
        residuals=raw["residuals"],
        condition_number=float(raw["condition_number"]),
        eigenvalue_condition_numbers=raw["eigenvalue_condition_numbers"],
        method=method,
        warnings=messages,
        plant=plant,
        desired=D,
        weights=W,
        warning_kinds=[(kind, col) for kind, col, _ in raw["warnings"]],
        free=free,
        initial_condition_number=float(raw["initial_condition_number"]),
        iterations=int(raw["iterations"]),
        converged=bool(raw["converged"]),
    )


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
