"""The sampled controller of a design, exported for a vehicle's computer: as data (JSON) and
as a dependency-free C99 source/header pair.

The exported law is the one :func:`mares_ea.simulate` runs with ``Ts`` (see
``rust/core/src/sampled.rs``). Once per period ``Ts``, at ``t_k = k Ts``, the controller

1. takes the measured plant states ``x(t_k)`` (absolute, in the design's state order) and
   forms the deviations ``x_dev = x - x_trim``; with a measurement delay of ``d`` periods
   it uses ``x_dev(t_{k-d})`` (before the start: the first measurement);
2. commands ``tau_k = tau0 - K m_k`` with ``m_k = [x_dev; xi_k]`` and its integrators
   ``xi_k``; with the two-degree-of-freedom feedforward (:func:`mares_ea.feedforward`)
   ``tau_k = tau0 - K m_k + F0 r_k + F1 r'_k``, ``r'_k`` the references' rate over the
   coming interval (for a ramp its slope; the simulation takes it over its integration
   step ``[t_k, t_k + dt]``, ``(r(t_k + dt) - r(t_k)) / dt`` without the jumps); with its
   ramp law ``F0 r_s,k`` for ``F0 r_k``, the references' ramp part, which the controller
   integrates itself from the rates it is given: ``r_s,0 = r_0``,
   ``r_s,k+1 = r_s,k + Ts r'_k`` (the simulation's ``r_s(t_k)``, the integral of its
   in-step rates, up to rounding when the rates are constant over each period; a rate
   that changes inside a period reaches the exported controller only at the samples);
   with its model law ``F0 r_m,k + F1 v_f,k + N_u2 a_k`` of the reference model
   (``v_f,0 = 0``, ``l_0 = 0``; ``d = r'_k - v_f,k``, ``a_k = d / tau``,
   ``r_m,k = r_s,k - l_k``; after the sample ``v_f,k+1 = r'_k - d e``,
   ``l_k+1 = l_k + d tau (1 - e)`` with ``e = exp(-Ts / tau)``, the simulation's closed
   form over the period, up to rounding), and the integrators integrate ``r_k - l_k``;
3. limits it: per-input bounds (box), or through the allocation ``tau = P f``: ``f = P^+
   tau`` (minimum norm), each actuator clipped to its bounds and, if any was clipped,
   ``u_k = P f`` applied (else ``u_k = tau_k``); the vehicle holds ``u_k`` until ``t_{k+1}``;
4. with conditioning anti-windup, moves its integrators first by ``W (u_k - tau_k)``,
   ``W = -G_i pinv(K_xi G_i)`` (``m_k`` then holds the moved ones; see
   ``rust/core/src/antiwindup.rs``);
5. advances its integrators by forward Euler of their rows of the design's augmented model:
   ``xi_{k+1} = xi_k + Ts (A_i m_k + B_i (u_k - tau0) + G_i r_k)``, for the usual integrator
   ``xi' = r - y`` exactly ``xi_k + Ts (r_k - y_k)``; with back-calculation anti-windup the
   rate gains ``W (u_k - tau_k)``, ``W = -Kb pinv(K_xi)``.

Every sum is formed left to right in the order of the design's states, inputs, outputs and
actuators, as the Rust core forms it, and the feedforward gains and anti-windup map are the
core's own numbers (its SVD pseudo-inverses, not numpy's), so the C controller's commands
are the simulation's bit for bit (for an allocation other than MARES's, see
:func:`_minimum_norm_inverse`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from . import _core
from ._checks import positive_finite, read_format
from ._core import MaresEaError
from .plant import LinearPlant
from .simulate import (
    Feedforward,
    Saturation,
    anti_windup_args,
    check_delay,
    feedforward_args,
    saturation_args,
)
from .vehicle import STATE_NAMES, Trim

if TYPE_CHECKING:
    from .eigenstructure import EigenstructureDesign

__all__ = ["ExportError", "SampledController", "export"]

FORMAT_NAME = "mares-ea-controller"
FORMAT_VERSION = 4
"""Version 2 added the anti-windup law and the feedforward (its kind ``"ramp"`` was the full
law); version 3 names the feedforward laws ``"full"`` and ``"ramp"`` (``F0`` on the ramp
part); version 4 adds the law ``"model"`` (with ``N_u2`` and ``tau``); version 1 files have
neither."""
Format = Literal["json", "c"]
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


class ExportError(MaresEaError):
    """A controller cannot be exported as asked (no control period, bad limits, an unknown
    format or name) or an export file cannot be read back."""


@dataclass(frozen=True, eq=False)
class SampledController:
    """The sampled controller of a design, everything a vehicle's computer needs to run it
    (the law is in the module docstring). Build it with :meth:`of`; :meth:`save` and
    :meth:`load` write and read its JSON form, :meth:`c_sources` its C99 form.

    Attributes
    ----------
    Ts : float
        Control period, s.
    delay : int
        Measurement delay in whole periods.
    K : (m, n) ndarray
        The design's gain over the measured states then the integrators (``tau = tau0 - K m``).
    tau0 : (m,) ndarray
        Trim input (zero for a linear design); ``tau`` is absolute.
    x_trim : (nb,) ndarray
        Trim of the measured plant states (zero for a linear design); measurements are
        absolute.
    A_int, B_int, G_int : (n - nb, n), (n - nb, m), (n - nb, p) ndarray
        The integrator rows of the design's augmented ``A``, ``B`` and ``G``.
    lower, upper : (m,) or (q,) ndarray or None
        Bounds of the inputs (box) or of the ``q`` actuators (allocation); None: unlimited.
    allocation, pinv : (m, q) and (q, m) ndarray or None
        ``P`` of ``tau = P f`` and its minimum-norm inverse ``P^T (P P^T)^-1``, formed with
        the simulation's operations (see :func:`_minimum_norm_inverse`).
    anti_windup : {None, "back_calculation", "conditioning"}
        The anti-windup law.
    anti_windup_gain : float or None
        Back-calculation's gain ``Kb``, 1/s (None for the other laws).
    windup : (n - nb, m) ndarray or None
        The anti-windup map ``W`` per unit of ``u_k - tau_k``: back-calculation's rate
        ``-Kb pinv(K_xi)`` or conditioning's jump ``-G_i pinv(K_xi G_i)``, as the core
        computes it.
    F0, F1 : (m, p) ndarray or None
        The feedforward's command per unit reference and per unit reference rate (None
        without feedforward).
    feedforward_kind : {None, "full", "ramp", "model"}
        The feedforward's law: ``F0`` on the references, on their ramp part, or on the
        reference model.
    N_u2 : (m, p) ndarray or None
        The model law's command per unit reference acceleration (None for the others).
    feedforward_tau : float or None
        The model law's time constant, s (None for the others).
    plant : LinearPlant
        The model the design was made on.
    eigenvalues, requested_eigenvalues : (n,) ndarray of complex
        The design's continuous closed-loop eigenvalues (achieved, requested).
    """

    Ts: float
    delay: int
    K: NDArray[np.float64]
    tau0: NDArray[np.float64]
    x_trim: NDArray[np.float64]
    A_int: NDArray[np.float64]
    B_int: NDArray[np.float64]
    G_int: NDArray[np.float64]
    lower: NDArray[np.float64] | None
    upper: NDArray[np.float64] | None
    allocation: NDArray[np.float64] | None
    pinv: NDArray[np.float64] | None
    anti_windup: str | None
    anti_windup_gain: float | None
    windup: NDArray[np.float64] | None
    F0: NDArray[np.float64] | None
    F1: NDArray[np.float64] | None
    feedforward_kind: str | None
    N_u2: NDArray[np.float64] | None
    feedforward_tau: float | None
    plant: LinearPlant
    eigenvalues: NDArray[np.complex128]
    requested_eigenvalues: NDArray[np.complex128]

    @property
    def state_names(self) -> tuple[str, ...]:
        """The measured plant states, in the order ``step`` reads them."""
        return self.plant.state_names[: self.x_trim.size]

    @property
    def integrator_names(self) -> tuple[str, ...]:
        return self.plant.state_names[self.x_trim.size :]

    @property
    def n_reference_inputs(self) -> int:
        """Values of ``step``'s ``reference``: the references, then (with feedforward) their
        rates."""
        return self.plant.n_outputs * (1 if self.F0 is None else 2)

    @property
    def n_actuators(self) -> int:
        """Actuators behind the allocation (0 without one)."""
        return 0 if self.allocation is None else self.allocation.shape[1]

    @classmethod
    def of(
        cls,
        design: EigenstructureDesign,
        *,
        Ts: float | None,
        saturation: Saturation | None = None,
        trim: Trim | None = None,
        delay: int = 0,
        anti_windup: str | None = None,
        anti_windup_gain: float | None = None,
        feedforward: bool | str | Feedforward = False,
        feedforward_tau: float | None = None,
    ) -> SampledController:
        """The sampled controller of ``design`` with period ``Ts`` (s).

        Parameters
        ----------
        design : EigenstructureDesign
        Ts : float
            Control period, s (required: a design alone is a continuous controller).
        saturation : Saturation, optional
            The limits the controller applies (as ``simulate(..., saturation=)``).
        trim : Trim, optional
            The operating point of the vehicle it flies (as ``simulate(..., trim=)``);
            default the trim of a plant linearised by :meth:`Vehicle.linearize`, else zero
            (a linear design, whose states and inputs are the measured ones). For a linear
            design flown on a vehicle (``simulate(..., truth=v)``) pass ``v.trim()``.
        delay : int, default 0
            Measurement delay in whole periods.
        anti_windup : {None, "back_calculation", "conditioning"}, optional
            The anti-windup law (as ``simulate(..., anti_windup=)``).
        anti_windup_gain : float, optional
            Back-calculation's gain ``Kb``, 1/s; default
            :data:`mares_ea.simulate.ANTI_WINDUP_GAIN`.
        feedforward : bool, "ramp" or Feedforward, default False
            The two-degree-of-freedom ramp feedforward (as ``simulate(..., feedforward=)``:
            True the full law, "ramp" the ramp law). With it the controller also reads the
            references' rates; with the ramp law it integrates them into the references'
            ramp part; with the model law ("model", time constant ``feedforward_tau``) it
            runs the reference model from them.
        feedforward_tau : float, optional
            The model law's time constant, s. Needs ``feedforward="model"``.

        Raises
        ------
        ExportError
            ``Ts`` missing, not positive or not finite; a negative or non-integer ``delay``;
            limits that do not fit the design's inputs, exclude zero, or an allocation
            without full row rank; a trim for a plant whose states are not a vehicle's; an
            unknown anti-windup law, a bad gain or a gain without back-calculation; a
            feedforward that is not a bool, "ramp", "model" or a Feedforward of this plant,
            or that the plant cannot hold (the message names the output).

        Examples
        --------
        >>> from mares_ea import mares
        >>> from mares_ea.export import SampledController
        >>> c = SampledController.of(
        ...     mares.paper_design(),
        ...     Ts=0.1,
        ...     saturation=mares.thruster_saturation(),
        ...     anti_windup="conditioning",
        ...     feedforward=True,
        ... )
        >>> c.windup.shape, c.F1.shape, c.n_reference_inputs
        ((2, 3), (3, 2), 4)
        """
        if Ts is None:
            raise ExportError(
                "export needs a sampled controller: pass the control period Ts (s) the "
                "vehicle's computer runs it at, e.g. Ts=0.1"
            )
        period = positive_finite(Ts, "the control period Ts", ExportError)
        check_delay(delay, ExportError)
        plant = design.plant
        base = plant.base if plant.base is not None else plant
        nb, m = base.n_states, plant.n_inputs
        if trim is None:
            trim = getattr(base, "trim", None)
        if trim is None:
            x_trim, tau0 = np.zeros(nb), np.zeros(m)
        else:
            missing = [s for s in base.state_names if s not in STATE_NAMES]
            if missing or np.shape(trim.inputs) != (m,):
                raise ExportError(
                    f"the trim is a vehicle's ({', '.join(STATE_NAMES)}; {np.size(trim.inputs)} "
                    f"inputs) but the design's plant has states {list(base.state_names)} and "
                    f"{m} inputs; drop trim or design on the vehicle's linearisation"
                )
            x_trim = np.array([trim.state[STATE_NAMES.index(s)] for s in base.state_names])
            tau0 = np.array(trim.inputs, dtype=np.float64)
        lower = upper = allocation = pinv = None
        try:
            bounds, allocation, _ = saturation_args(saturation, None, m)
        except ValueError as exc:
            raise ExportError(str(exc)) from None
        if bounds is not None:
            lower, upper = (np.array(b, dtype=np.float64) for b in bounds)
            width = m if allocation is None else allocation.shape[1]
            if allocation is not None and allocation.shape[0] != m:
                raise ExportError(
                    f"the allocation has {allocation.shape[0]} rows for the design's {m} "
                    f"inputs {list(plant.input_names)}"
                )
            if lower.size != width:
                raise ExportError(f"{lower.size} bounds for {width} inputs of the box")
            if not np.all((lower <= 0) & (upper >= 0)):
                raise ExportError("every bound interval must contain 0 (no NaN)")
        if allocation is not None:
            allocation = np.array(allocation, dtype=np.float64)
            pinv = _minimum_norm_inverse(allocation)
            if pinv is None or np.abs(allocation @ pinv - np.eye(m)).max() > 1e-9:
                raise ExportError(
                    "the allocation matrix must have full row rank (every input reachable by "
                    "the actuators)"
                )
        K = np.array(design.K, dtype=np.float64)
        aw = anti_windup_args(anti_windup, anti_windup_gain, plant, True, ExportError)
        ff = feedforward_args(feedforward, plant, K, ExportError, tau=feedforward_tau)
        windup = (
            None
            if aw is None
            else _core.anti_windup_map(
                plant.A, plant.B, plant.G, plant.E, K, (period, int(delay), nb), aw
            )
        )
        return cls(
            Ts=period,
            delay=int(delay),
            K=K,
            tau0=tau0,
            x_trim=x_trim,
            A_int=plant.A[nb:].copy(),
            B_int=plant.B[nb:].copy(),
            G_int=plant.G[nb:].copy(),
            lower=lower,
            upper=upper,
            allocation=allocation,
            pinv=pinv,
            anti_windup=None if aw is None else aw[0],
            anti_windup_gain=aw[1] if aw is not None and aw[0] == "back_calculation" else None,
            windup=windup,
            F0=None if ff is None else np.array(ff.F0, dtype=np.float64),
            F1=None if ff is None else np.array(ff.F1, dtype=np.float64),
            feedforward_kind=None if ff is None else ff.kind,
            N_u2=None if ff is None or ff.tau is None else np.array(ff.N_u2, dtype=np.float64),
            feedforward_tau=None if ff is None else ff.tau,
            plant=plant,
            eigenvalues=np.array(design.eigenvalues, dtype=np.complex128),
            requested_eigenvalues=np.array(design.requested_eigenvalues, dtype=np.complex128),
        )

    # -- JSON ----------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The controller as JSON-ready data; see :meth:`save`."""
        from .eigenstructure import _encode

        kind = "none" if self.lower is None else "box" if self.allocation is None else "allocation"
        limits: dict[str, Any] = {"kind": kind}
        if self.lower is not None and self.upper is not None:
            limits |= {"lower": _encode(self.lower), "upper": _encode(self.upper)}
        if self.allocation is not None and self.pinv is not None:
            limits |= {"allocation": _encode(self.allocation), "pinv": _encode(self.pinv)}
        windup: dict[str, Any] = {"law": self.anti_windup or "none"}
        if self.anti_windup_gain is not None:
            windup["gain"] = self.anti_windup_gain
        if self.windup is not None:
            windup["map"] = _encode(self.windup)
        feedforward: dict[str, Any] = {"kind": "none"}
        if self.F0 is not None and self.F1 is not None:
            feedforward = {
                "kind": self.feedforward_kind,
                "F0": _encode(self.F0),
                "F1": _encode(self.F1),
            }
            if self.N_u2 is not None:
                feedforward |= {"N_u2": _encode(self.N_u2), "tau": self.feedforward_tau}
        return {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "law": self.law,
            "Ts": self.Ts,
            "delay": self.delay,
            "state_names": list(self.state_names),
            "integrator_names": list(self.integrator_names),
            "input_names": list(self.plant.input_names),
            "reference_names": list(self.plant.output_names),
            "K": _encode(self.K),
            "tau0": _encode(self.tau0),
            "x_trim": _encode(self.x_trim),
            "integrator": {
                "law": "forward_euler",
                "A": _encode(self.A_int),
                "B": _encode(self.B_int),
                "G": _encode(self.G_int),
            },
            "limits": limits,
            "anti_windup": windup,
            "feedforward": feedforward,
            "model": {
                "plant": self.plant.to_dict(),
                "eigenvalues": _encode(self.eigenvalues),
                "requested_eigenvalues": _encode(self.requested_eigenvalues),
            },
        }

    @property
    def law(self) -> str:
        """The control law in words (``m_k = [x_k - x_trim; xi_k]``), as the JSON form
        states it."""
        ff = {
            None: "",
            "full": " + F0 r_k + F1 r'_k",
            "ramp": " + F0 r_s,k + F1 r'_k (r_s,0 = r_0, r_s,k+1 = r_s,k + Ts r'_k)",
            "model": " + F0 (r_s,k - l_k) + F1 v_f,k + N_u2 a_k (the reference model of the "
            "ramp part: d = r'_k - v_f,k, a_k = d / tau, v_f,k+1 = r'_k - d e, l_k+1 = l_k + "
            "d tau (1 - e), e = exp(-Ts / tau), v_f,0 = l_0 = 0)",
        }[self.feedforward_kind]
        jump = (
            "xi_k += map (u_k - tau_k) (conditioning); "
            if self.anti_windup == "conditioning"
            else ""
        )
        rate = " + map (u_k - tau_k)" if self.anti_windup == "back_calculation" else ""
        r_k = "(r_k - l_k)" if self.feedforward_kind == "model" else "r_k"
        return (
            f"tau_k = tau0 - K m_k{ff}; u_k = limits(tau_k), held over [t_k, t_k + Ts); "
            f"{jump}xi_{{k+1}} = xi_k + Ts (A_int m_k + B_int (u_k - tau0) + G_int {r_k}{rate})"
        )

    def save(self, path: str | Path) -> None:
        """Write the controller as JSON (read back by :meth:`load`).

        One object: ``format = "mares-ea-controller"``, ``version`` (4), ``law`` (the text
        of the law), ``Ts`` (s), ``delay`` (periods), the names (``state_names`` measured,
        ``integrator_names``, ``input_names``, ``reference_names``), ``K``, ``tau0``,
        ``x_trim``, ``integrator`` (``law = "forward_euler"``, its rows ``A``, ``B``, ``G``),
        ``limits`` (``kind`` ``"none"``, ``"box"`` with ``lower``/``upper`` per input, or
        ``"allocation"`` with ``lower``/``upper`` per actuator, ``allocation`` ``P`` and
        ``pinv``), ``anti_windup`` (``law`` ``"none"``, ``"back_calculation"`` with its
        ``gain`` ``Kb`` (1/s) and ``map``, or ``"conditioning"`` with its ``map``; the map
        is integrators x inputs), ``feedforward`` (``kind`` ``"none"``, or ``"full"``,
        ``"ramp"`` or ``"model"`` (the laws of :func:`mares_ea.feedforward`) with ``F0`` and
        ``F1``, inputs x references, and for ``"model"`` its ``N_u2`` and ``tau`` (s)) and
        ``model`` (the design's ``plant`` as
        :meth:`LinearPlant.to_dict`, its achieved and ``requested_eigenvalues`` as
        ``[re, im]`` pairs). Matrices are lists of rows; every float is written exactly.
        Version 1 files (without ``anti_windup`` and ``feedforward``) load as a controller
        with neither; version 2 files' feedforward kind ``"ramp"`` was the full law and
        loads as ``"full"``.
        """
        from .eigenstructure import _layout

        Path(path).write_text(_layout(self.to_dict()) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> SampledController:
        """Read a controller written by :meth:`save` (or ``export(..., format="json")``).

        Raises
        ------
        ExportError
            The file is not a mares-ea controller of version 1 to 4, or is malformed.
        OSError
            The file cannot be read.
        """
        from .eigenstructure import _decode

        data = read_format(path, FORMAT_NAME, (1, 2, 3, FORMAT_VERSION), "controller", ExportError)
        try:
            plant = LinearPlant.from_dict(data["model"]["plant"])
            base = plant.base if plant.base is not None else plant
            n, nb, m, p = plant.n_states, base.n_states, plant.n_inputs, plant.n_outputs
            ni = n - nb
            limits, integ = data["limits"], data["integrator"]
            real, cplx = np.float64, np.complex128
            lower = upper = allocation = pinv = None
            if limits["kind"] == "allocation":
                allocation = np.asarray(limits["allocation"], dtype=np.float64)
                q = allocation.shape[1] if allocation.ndim == 2 else -1
                allocation = _decode(limits, "allocation", real, (m, q))
                pinv = _decode(limits, "pinv", real, (q, m))
            elif limits["kind"] != "box" and limits["kind"] != "none":
                raise ValueError(f"unknown limits kind {limits['kind']!r}")
            if limits["kind"] != "none":
                width = m if allocation is None else allocation.shape[1]
                lower = _decode(limits, "lower", real, (width,))
                upper = _decode(limits, "upper", real, (width,))
            delay = data["delay"]
            if type(delay) is not int or delay < 0 or integ["law"] != "forward_euler":
                raise ValueError("delay must be a whole number >= 0 and the law forward_euler")
            # Version 1 had neither anti-windup nor feedforward.
            v1 = data["version"] == 1
            aw: dict[str, Any] = {"law": "none"} if v1 else data["anti_windup"]
            ffd: dict[str, Any] = {"kind": "none"} if v1 else data["feedforward"]
            law, gain, windup = aw["law"], None, None
            if law == "back_calculation":
                raw = aw["gain"]
                if isinstance(raw, bool) or not isinstance(raw, (int, float)):
                    raise ValueError(f"the anti-windup gain must be a number, got {raw!r}")
                if not (math.isfinite(raw) and raw >= 0):
                    raise ValueError(f"the anti-windup gain must be finite and >= 0, got {raw}")
                gain = float(raw)
            elif law not in ("none", "conditioning"):
                raise ValueError(f"unknown anti-windup law {law!r}")
            if law != "none":
                windup = _decode(aw, "map", real, (ni, m))
            F0 = F1 = N_u2 = ff_tau = None
            # Version 2 had the full law only, and called it "ramp"; version 4 added "model".
            kinds = {
                2: {"ramp": "full"},
                3: {"full": "full", "ramp": "ramp"},
            }.get(data["version"], {"full": "full", "ramp": "ramp", "model": "model"})
            ff_kind = kinds.get(ffd["kind"])
            if ff_kind is not None:
                F0, F1 = _decode(ffd, "F0", real, (m, p)), _decode(ffd, "F1", real, (m, p))
            elif ffd["kind"] != "none":
                raise ValueError(f"unknown feedforward kind {ffd['kind']!r}")
            if ff_kind == "model":
                N_u2 = _decode(ffd, "N_u2", real, (m, p))
                ff_tau = positive_finite(ffd["tau"], "the model law's tau", ValueError)
            return cls(
                Ts=positive_finite(data["Ts"], "Ts", ExportError),
                delay=delay,
                K=_decode(data, "K", real, (m, n)),
                tau0=_decode(data, "tau0", real, (m,)),
                x_trim=_decode(data, "x_trim", real, (nb,)),
                A_int=_decode(integ, "A", real, (ni, n)),
                B_int=_decode(integ, "B", real, (ni, m)),
                G_int=_decode(integ, "G", real, (ni, p)),
                lower=lower,
                upper=upper,
                allocation=allocation,
                pinv=pinv,
                anti_windup=None if law == "none" else law,
                anti_windup_gain=gain,
                windup=windup,
                F0=F0,
                F1=F1,
                feedforward_kind=ff_kind,
                N_u2=N_u2,
                feedforward_tau=ff_tau,
                plant=plant,
                eigenvalues=_decode(data["model"], "eigenvalues", cplx, (n,)),
                requested_eigenvalues=_decode(data["model"], "requested_eigenvalues", cplx, (n,)),
            )
        except (KeyError, TypeError, ValueError) as exc:
            detail = f"missing {exc}" if isinstance(exc, KeyError) else str(exc)
            raise ExportError(f"{path} is a malformed mares-ea controller: {detail}") from None

    # -- C99 -----------------------------------------------------------------------------------
    def c_sources(self, name: str = "mares_ea_controller") -> tuple[str, str]:
        """The C99 header and source (``name.h``, ``name.c``) of the controller.

        The header declares ``void name_init(const double *integrators)`` (reset; the
        integrators' initial values, or zeros for NULL) and ``void name_step(const double
        *state, const double *reference, double *out)``, called once per period at ``t_k``:
        ``state`` holds the ``NAME_N_STATES`` measured plant states (absolute, in
        ``state_names`` order), ``reference`` the ``NAME_N_REFERENCE_INPUTS`` values: the
        ``NAME_N_REFERENCES`` references and, with feedforward, their rates over the coming
        interval (per second, same order; for a ramp its slope; the ramp law integrates
        them, ``r_s,k+1 = r_s,k + Ts r'_k`` from the first call's references, so pass
        each period's rate), and
        ``out`` receives the ``NAME_N_INPUTS`` inputs to apply and hold, followed by the
        ``NAME_N_ACTUATORS`` actuator commands (allocation only; 0 otherwise). The storage
        is static (one controller per program, not reentrant); no malloc and no libm.
        Compile without fused multiply-add contraction (``-std=c99`` does so in GCC, else
        ``-ffp-contract=off``), so the products and sums round as in the simulation.

        Raises
        ------
        ExportError
            ``name`` is not a C identifier.
        """
        if not isinstance(name, str) or not _IDENTIFIER.match(name):
            raise ExportError(
                f"the C name must be a C identifier (letters, digits, _), got {name!r}"
            )
        return _c_header(self, name), _c_source(self, name)


def _minimum_norm_inverse(P: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """``P^+ = P^T (P P^T)^-1`` as the core forms it (``Saturation::allocation``: nalgebra's
    Cholesky of ``P P^T``, inverted by forward then backward substitution), operation by
    operation, or None when ``P P^T`` is not positive definite.

    The last bit of ``P^+`` matters: ``f = P^+ tau`` cancels commands of hundreds of newtons
    down to a few, so an inverse one bit off (0.5 against the core's 0.49999999999999994 for
    MARES) moves the applied inputs by up to 1.7e-13 N on the depth step. The core's two
    matrix products (matrixmultiply kernels, possibly with fused multiply-add) may round
    differently from these sequential sums where a sum has more than one inexact term; on
    the MARES allocation they agree (tested: the C controller's commands equal the
    simulation's bit for bit).
    """
    m, q = P.shape
    L = [[sum((P[i, a] * P[j, a] for a in range(q)), 0.0) for j in range(m)] for i in range(m)]
    for j in range(m):
        for k in range(j):
            factor = -L[j][k]
            for i in range(j, m):
                L[i][j] = factor * L[i][k] + L[i][j]
        if not L[j][j] > 0 or not math.isfinite(L[j][j]):
            return None
        L[j][j] = math.sqrt(L[j][j])
        for i in range(j + 1, m):
            L[i][j] /= L[j][j]
    inv = np.eye(m)
    for c in range(m):
        b = inv[:, c].tolist()
        for i in range(m):
            b[i] /= L[i][i]
            for r in range(i + 1, m):
                b[r] = -b[i] * L[r][i] + b[r]
        for i in reversed(range(m)):
            dot = sum((L[r][i] * b[r] for r in range(i + 1, m)), 0.0)
            b[i] = (b[i] - dot) / L[i][i]
        inv[:, c] = b
    return np.array(
        [[sum((P[k, a] * inv[k, j] for k in range(m)), 0.0) for j in range(m)] for a in range(q)]
    )


def _c_number(x: float) -> str:
    # The shortest repr reads back to the same double (C compilers round decimal literals
    # correctly), and stays readable.
    text = repr(float(x))
    return text if ("e" in text or "." in text) else text + ".0"


def _c_array(name: str, values: NDArray[np.float64], dims: tuple[int, ...]) -> str:
    """A static const array (matrices row by row). C99 has no empty arrays: an empty one is
    one zero per dimension, never read."""
    if values.size == 0:
        shape = "".join("[1]" for _ in dims)
        zero = "{" * len(dims) + "0.0" + "}" * len(dims)
        return f"static const double {name}{shape} = {zero}; /* empty: never read */"
    if len(dims) == 1:
        body = ", ".join(_c_number(v) for v in values)
        return f"static const double {name}[{dims[0]}] = {{{body}}};"
    rows = ",\n    ".join("{" + ", ".join(_c_number(v) for v in row) + "}" for row in values)
    return f"static const double {name}[{dims[0]}][{dims[1]}] = {{\n    {rows}\n}};"


def _c_header(c: SampledController, name: str) -> str:
    up = name.upper()
    guard = f"{up}_H"
    states = ", ".join(c.state_names)
    inputs = ", ".join(c.plant.input_names)
    refs = ", ".join(c.plant.output_names)
    if c.F0 is not None:
        refs += ", then their rates (per s) over the coming interval"
    if c.feedforward_kind == "ramp":
        refs += (
            ";\n *              F0 acts on their ramp part r_s: the first call's references,"
            "\n *              then + TS * rate after each call"
        )
    if c.feedforward_kind == "model":
        refs += (
            ";\n *              F0 acts on the reference model of their ramp part, run from"
            f"\n *              the rates (time constant {c.feedforward_tau!r} s)"
        )
    windup = {
        None: "none",
        "back_calculation": f"back-calculation, Kb = {c.anti_windup_gain!r} 1/s",
        "conditioning": "conditioning (realisable reference)",
    }[c.anti_windup]
    feedforward = {
        None: "none",
        "full": "two-degree-of-freedom ramp feedforward, F0 r + F1 r'",
        "ramp": "two-degree-of-freedom ramp feedforward, ramp law F0 r_s + F1 r'",
        "model": "two-degree-of-freedom ramp feedforward, model law F0 r_m + F1 v_f + N_u2 a",
    }[c.feedforward_kind]
    return f"""\
/* {name}: sampled eigenstructure-assignment controller exported by mares-ea
 * ({FORMAT_NAME} version {FORMAT_VERSION}). Dependency-free C99, static storage only.
 *
 * Call {name}_init once, then {name}_step once per control period {up}_TS, at the
 * sample instant, and apply out[0 .. {up}_N_INPUTS) until the next call.
 *   state:     {up}_N_STATES measured plant states, absolute: {states}
 *   reference: {up}_N_REFERENCE_INPUTS values: {refs}
 *   out:       {up}_N_INPUTS inputs ({inputs}), then {up}_N_ACTUATORS actuator commands
 * Anti-windup: {windup}. Feedforward: {feedforward}.
 * Compile without floating-point contraction (GCC/Clang: -std=c99 or -ffp-contract=off).
 */
#ifndef {guard}
#define {guard}

#define {up}_TS {_c_number(c.Ts)}
#define {up}_DELAY {c.delay}
#define {up}_N_STATES {c.x_trim.size}
#define {up}_N_INTEGRATORS {len(c.integrator_names)}
#define {up}_N_REFERENCES {c.plant.n_outputs}
#define {up}_N_REFERENCE_INPUTS {c.n_reference_inputs}
#define {up}_N_INPUTS {c.plant.n_inputs}
#define {up}_N_ACTUATORS {c.n_actuators}
#define {up}_N_OUT ({up}_N_INPUTS + {up}_N_ACTUATORS)

/* Reset: integrators from `integrators` ({up}_N_INTEGRATORS values), or zero for NULL. */
void {name}_init(const double *integrators);

/* One sample: state[{up}_N_STATES], reference[{up}_N_REFERENCE_INPUTS] -> out[{up}_N_OUT]. */
void {name}_step(const double *state, const double *reference, double *out);

#endif /* {guard} */
"""


def _c_source(c: SampledController, name: str) -> str:
    up = name.upper()
    nb, n, m = c.x_trim.size, c.plant.n_states, c.plant.n_inputs
    p, ni, q = c.plant.n_outputs, n - nb, c.n_actuators
    tables = [
        _c_array("K", c.K, (m, n)),
        _c_array("TAU0", c.tau0, (m,)),
        _c_array("X_TRIM", c.x_trim, (nb,)),
        _c_array("A_INT", c.A_int, (ni, n)),
        _c_array("B_INT", c.B_int, (ni, m)),
        _c_array("G_INT", c.G_int, (ni, p)),
    ]
    if c.lower is not None and c.upper is not None:
        tables += [
            _c_array("LOWER", c.lower, c.lower.shape),
            _c_array("UPPER", c.upper, c.upper.shape),
        ]
    if c.allocation is not None and c.pinv is not None:
        tables += [_c_array("ALLOC", c.allocation, (m, q)), _c_array("PINV", c.pinv, (q, m))]
    if c.windup is not None:
        tables.append(_c_array("WINDUP", c.windup, (ni, m)))
    if c.F0 is not None and c.F1 is not None:
        tables += [_c_array("F0", c.F0, (m, p)), _c_array("F1", c.F1, (m, p))]
    model = c.feedforward_kind == "model"
    if model and c.N_u2 is not None and c.feedforward_tau is not None:
        tables += [
            _c_array("N_U2", c.N_u2, (m, p)),
            f"/* The reference model's time constant (s), its decay over a period,"
            f" exp(-TS / TAU),\n * and 1 - exp(-TS / TAU) (by expm1, as the simulation forms "
            f"it). */\nstatic const double TAU = {_c_number(c.feedforward_tau)};"
            f"\nstatic const double DECAY = {_c_number(math.exp(-c.Ts / c.feedforward_tau))};"
            f"\nstatic const double REST = "
            f"{_c_number(-math.expm1(-c.Ts / c.feedforward_tau))};",
        ]
    ramp = c.feedforward_kind in ("ramp", "model")
    label, values, rate = {
        "ramp": ("r_s", "ramp", "reference[N_REF + j]"),
        "model": ("r_m", "rm", "vfs[j]"),
    }.get(c.feedforward_kind or "", ("r", "reference", "reference[N_REF + j]"))
    model_stage = (
        """
    /* The reference model at the sample, as the simulation evaluates its closed form there
     * (at s = 0: e = 1). */
    for (j = 0; j < N_REF; ++j) {
        double v = reference[N_REF + j], d = v - vf[j];
        vfs[j] = v - d * 1.0;
        acc[j] = d * 1.0 / TAU;
        lags[j] = lag[j] + d * TAU * 0.0;
        rm[j] = ramp[j] + 0.0 * v;
        rm[j] -= lags[j];
    }"""
        if model
        else ""
    )
    acceleration = (
        """    for (r = 0; r < N_IN; ++r)
        for (j = 0; j < N_REF; ++j) tau[r] += N_U2[r][j] * acc[j];
"""
        if model
        else ""
    )
    feedforward = (
        ""
        if c.F0 is None
        else f"""{model_stage}
    /* Feedforward F0 {label} + F1 {"v_f" if model else "r'"}, added per reference as the
     * simulation adds it. */
    for (r = 0; r < N_IN; ++r)
        for (j = 0; j < N_REF; ++j)
            tau[r] += F0[r][j] * {values}[j] + F1[r][j] * {rate};
{acceleration}"""
    )
    ramp_state, ramp_start, ramp_advance = "", "", ""
    if ramp:
        ramp_state = (
            "/* The references' ramp part r_s: the first sample's references, then advanced by"
            "\n * TS times each sample's rates. */\nstatic double ramp[N_REF];\n"
        )
        ramp_start = "        for (j = 0; j < N_REF; ++j) ramp[j] = reference[j];\n"
        ramp_advance = (
            f"    for (j = 0; j < N_REF; ++j) ramp[j] += {up}_TS * reference[N_REF + j];\n"
        )
    model_decl, model_lag = "", ""
    if model:
        ramp_state += (
            "/* The reference model: its rate v_f and its lag l behind r_s, at rest at the "
            "start. */\nstatic double vf[N_REF], lag[N_REF];\n"
        )
        ramp_start += "        for (j = 0; j < N_REF; ++j) vf[j] = lag[j] = 0.0;\n"
        ramp_advance += """    /* The model over the period (the rate constant over it). */
    for (j = 0; j < N_REF; ++j) {
        double v = reference[N_REF + j], d = v - vf[j];
        vf[j] = v - d * DECAY;
        lag[j] += d * TAU * REST;
    }
"""
        model_decl = "    double rm[N_REF], vfs[N_REF], acc[N_REF], lags[N_REF];\n"
        model_lag = "\n        for (r = 0; r < N_REF; ++r) v -= G_INT[i][r] * lags[r];"
    # Both laws act on what the limits removed, u - tau; an unclipped input adds nothing
    # (skipped, as in the simulation, so no -0.0 or NaN product can enter).
    correct = """\
    for (r = 0; r < N_IN; ++r) {{
        double d = u[r] - tau[r];
        if (d != 0.0)
            for (i = 0; i < N_INT; ++i) {target} += WINDUP[i][r] * d;
    }}
"""
    rate0, rate_decl, windup = "0.0", "", ""
    if c.anti_windup == "back_calculation":
        rate0, rate_decl = "rate[i]", "    double rate[N_INT > 0 ? N_INT : 1];\n"
        windup = (
            "\n    /* Back-calculation: the integrators' rates start at W (u - tau). */\n"
            "    for (i = 0; i < N_INT; ++i) rate[i] = 0.0;\n" + correct.format(target="rate[i]")
        )
    elif c.anti_windup == "conditioning":
        windup = (
            "\n    /* Conditioning: the integrators jump by W (u - tau) before their update. */\n"
            + correct.format(target="meas[N_MEAS + i]")
        )
    if q:
        limit = """\
    {
        int clipped = 0;
        for (a = 0; a < N_ACT; ++a) {
            double f = 0.0;
            for (j = 0; j < N_IN; ++j) f += PINV[a][j] * tau[j];
            act[a] = clamp(f, LOWER[a], UPPER[a]);
            clipped |= act[a] != f;
        }
        /* Unclipped, the command is applied as it is (P P^+ tau = tau up to rounding). */
        for (j = 0; j < N_IN; ++j) {
            double v = 0.0;
            for (a = 0; a < N_ACT; ++a) v += ALLOC[j][a] * act[a];
            u[j] = clipped ? v : tau[j];
        }
    }"""
    elif c.lower is not None:
        limit = "    for (j = 0; j < N_IN; ++j) u[j] = clamp(tau[j], LOWER[j], UPPER[j]);"
    else:
        limit = "    for (j = 0; j < N_IN; ++j) u[j] = tau[j];"
    clamp = (
        ""
        if c.lower is None
        else """
/* As Rust's f64::clamp, which the simulation uses: a NaN command stays NaN. */
static double clamp(double v, double lo, double hi)
{
    return v < lo ? lo : (v > hi ? hi : v);
}
"""
    )
    act = "    double *act = out + N_IN;\n    int a;\n" if q else ""
    nl = "\n"
    return f"""\
/* {name}: see {name}.h. Generated by mares-ea from a design on the plant with states
 * {", ".join(c.plant.state_names)}; export again rather than edit. Every sum runs left to
 * right in the order of the arrays, as the mares-ea simulation forms it.
 */
#include "{name}.h"

#include <stddef.h>

#define N_MEAS {up}_N_STATES
#define N_INT {up}_N_INTEGRATORS
#define N_ALL (N_MEAS + N_INT)
#define N_IN {up}_N_INPUTS
#define N_REF {up}_N_REFERENCES
#define N_ACT {up}_N_ACTUATORS
#define SLOTS ({up}_DELAY + 1)

{nl.join(tables)}

/* The deviations measured at the last SLOTS samples (a ring), the integrators xi_k, and
 * the number of samples taken. */
static double history[SLOTS][N_MEAS];
static double xi[N_INT > 0 ? N_INT : 1];
static unsigned long samples;
{ramp_state}{clamp}
void {name}_init(const double *integrators)
{{
    int i;
    for (i = 0; i < N_INT; ++i) xi[i] = integrators == NULL ? 0.0 : integrators[i];
    samples = 0;
}}

void {name}_step(const double *state, const double *reference, double *out)
{{
    double meas[N_ALL], tau[N_IN];
{rate_decl}{model_decl}    double *u = out;
{act}    int i, j, r, s;
    unsigned long now = samples % SLOTS, old = (samples + 1) % SLOTS;

    for (i = 0; i < N_MEAS; ++i) history[now][i] = state[i] - X_TRIM[i];
    if (samples == 0) {{
        /* Before the start the delayed measurement is the first one. */
        for (s = 1; s < SLOTS; ++s)
            for (i = 0; i < N_MEAS; ++i) history[s][i] = history[0][i];
{ramp_start}    }}
    for (i = 0; i < N_MEAS; ++i) meas[i] = history[old][i];
    for (i = 0; i < N_INT; ++i) meas[N_MEAS + i] = xi[i];
    ++samples;

    for (r = 0; r < N_IN; ++r) {{
        double v = 0.0;
        for (j = 0; j < N_ALL; ++j) v += K[r][j] * meas[j];
        tau[r] = TAU0[r] - v;
    }}
{feedforward}
{limit}
{windup}
    /* Forward Euler of the integrator rows, driven by the applied inputs. */
    for (i = 0; i < N_INT; ++i) {{
        double v = {rate0};
        for (j = 0; j < N_ALL; ++j) v += A_INT[i][j] * meas[j];
        for (r = 0; r < N_IN; ++r) v += B_INT[i][r] * (u[r] - TAU0[r]);
        for (r = 0; r < N_REF; ++r) v += G_INT[i][r] * reference[r];{model_lag}
        xi[i] = meas[N_MEAS + i] + {up}_TS * v;
    }}
{ramp_advance}}}
"""


def export(
    design: EigenstructureDesign,
    path: str | Path,
    format: Format = "json",
    *,
    Ts: float | None = None,
    saturation: Saturation | None = None,
    trim: Trim | None = None,
    delay: int = 0,
    anti_windup: str | None = None,
    anti_windup_gain: float | None = None,
    feedforward: bool | str | Feedforward = False,
    feedforward_tau: float | None = None,
) -> list[Path]:
    """Write the sampled controller of ``design``; see :meth:`EigenstructureDesign.export`."""
    if format not in ("json", "c"):
        raise ExportError(f"unknown export format {format!r}: use 'json' or 'c'")
    controller = SampledController.of(
        design,
        Ts=Ts,
        saturation=saturation,
        trim=trim,
        delay=delay,
        anti_windup=anti_windup,
        anti_windup_gain=anti_windup_gain,
        feedforward=feedforward,
        feedforward_tau=feedforward_tau,
    )
    out = Path(path)
    if format == "json":
        controller.save(out)
        return [out]
    stem = out.with_suffix("") if out.suffix in (".c", ".h") else out
    header, source = controller.c_sources(stem.name)
    written = [stem.with_name(stem.name + ".h"), stem.with_name(stem.name + ".c")]
    for file, text in zip(written, (header, source), strict=True):
        file.write_text(text)
    return written
