"""Closed-loop simulation with fixed-step classic RK4 (Rust core).

The loop is ``x' = A x + B u + G r``, ``u = -K x`` over the full (augmented) state, with
optional actuator saturation and a first-order actuator lag. See :func:`simulate`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core, _optional
from ._checks import is_int, positive_finite, time_grid, to_float
from ._core import SimulationError
from .plant import LinearPlant
from .reference import Reference, ReferenceWarning
from .vehicle import TruthMapping

if TYPE_CHECKING:
    from .vehicle import Trim, Vehicle

__all__ = [
    "Feedforward",
    "SampledPoles",
    "Saturation",
    "SimulationError",
    "Trajectory",
    "TrajectoryMetrics",
    "feedforward",
    "sampled_poles",
    "simulate",
]

Feedforward = _core.Feedforward


def _bounds(values: ArrayLike, name: str) -> NDArray[np.float64]:
    """A non-empty 1-D float array of bounds (a scalar is one value)."""
    arr = to_float(values, name, SimulationError, array=True)
    arr = np.atleast_1d(arr)
    if arr.ndim != 1 or arr.size == 0:
        raise SimulationError(f"{name} must be a number or a 1-D list of them, got {arr.shape}")
    return arr


@dataclass(frozen=True)
class Saturation:
    """Actuator limits applied to the commanded input ``u = -K x``.

    Use :meth:`box` for per-input bounds or :meth:`actuators` for bounds on actuators behind
    an allocation ``u = P f`` (the command is allocated with the minimum-norm ``f = P^+ u``,
    each actuator clipped, and ``P f`` applied).
    """

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    allocation: NDArray[np.float64] | None = field(default=None, compare=False)

    @classmethod
    def box(cls, lower: ArrayLike, upper: ArrayLike) -> Saturation:
        """Per-input bounds ``lower <= u <= upper`` (each must contain 0; scalars apply to
        every input)."""
        lo, hi = _bounds(lower, "lower"), _bounds(upper, "upper")
        if lo.shape != hi.shape:
            raise SimulationError(
                f"lower and upper bounds differ in length ({lo.size} and {hi.size})"
            )
        # Checked here, where the bounds are given, as simulate would check them (NaN fails).
        bad = [j for j, (l, h) in enumerate(zip(lo, hi, strict=True)) if not l <= 0.0 <= h]
        if bad:
            j = bad[0]
            raise SimulationError(
                f"input {j}: bounds [{lo[j]}, {hi[j]}] must satisfy lower <= 0 <= upper (no NaN)"
            )
        return cls(tuple(lo.tolist()), tuple(hi.tolist()))

    @classmethod
    def symmetric(cls, limit: ArrayLike) -> Saturation:
        """Per-input bounds ``|u| <= limit``."""
        lim = _bounds(limit, "limit")
        return cls.box(-lim, lim)

    @classmethod
    def actuators(cls, allocation: ArrayLike, limit: ArrayLike) -> Saturation:
        """Bounds ``|f_a| <= limit`` on the actuators of ``u = allocation @ f``."""
        P = np.array(to_float(allocation, "allocation", SimulationError, array=True))
        if P.ndim != 2 or P.size == 0:
            raise SimulationError(
                f"allocation must be a non-empty 2-D array (inputs x actuators), got {P.shape}"
            )
        if not np.all(np.isfinite(P)):
            raise SimulationError("allocation contains NaN or Inf; pass finite values")
        try:
            lim = np.broadcast_to(_bounds(limit, "limit"), (P.shape[1],))
        except ValueError:
            raise SimulationError(
                f"limit must be a number or one value per actuator ({P.shape[1]}), "
                f"got shape {np.shape(limit)}"
            ) from None
        if not np.all(lim >= 0):
            raise SimulationError(f"actuator limits must be >= 0 (no NaN), got {lim.tolist()}")
        return cls(tuple((-lim).tolist()), tuple(lim.tolist()), P)


@dataclass(frozen=True)
class TrajectoryMetrics:
    """Time-domain metrics of a run (see ``mares_ea_core::metrics`` for definitions).

    The transient metrics are those of the reference's *final transition*: its last
    uninterrupted movement toward the final value ``r_final``, which starts at ``t_0`` after
    the last pause (a whole grid step at a constant value) or reversal of the reference, or at
    0 (a step: the step; a ramp then a hold: the ramp from its start); values within 256
    units in the last place (5.7e-14) of the reference's largest magnitude count as equal,
    so rounding noise in a computed reference's hold is no movement. With ``r_0`` the value
    just before ``t_0`` (before ``t = 0``: the left limit at 0) and the change
    ``delta = r_final - r_0``, ``outputs[name]`` has, over ``t >= t_0``, ``overshoot`` (beyond
    ``r_final``) and ``undershoot`` (the wrong way from ``r_0``), both % of ``|delta|``, and
    ``rise_time`` (10-90 % of ``delta``, s); ``settling_time`` (s, from the last change of the
    reference until ``y`` stays within 2 % of ``|delta|`` of ``r_final``; inf if not settled).
    Over the whole run: ``steady_state_error`` (``r - y`` at the end), ``max_error``
    (max ``|r - y|``) and ``ramp_end_error`` (``r - y`` at the first grid point at or after
    the end of the last ramp; NaN without a ramp). Quantities relative to ``delta`` are NaN
    when the reference does not change. ``inputs[name]`` has ``peak`` (max ``|u|`` applied)
    and ``saturated_fraction``. A diverged run's metrics are all NaN, as in a sweep: a run
    cut short has no overshoot or peak to report (its time series are still there).
    """

    outputs: dict[str, dict[str, float]]
    inputs: dict[str, dict[str, float]]
    diverged: bool

    def flat(self) -> dict[str, float]:
        """``{"overshoot_z": ..., "peak_X": ...}``: the names Monte Carlo sweeps use."""
        out = {f"{k}_{o}": v for o, d in self.outputs.items() for k, v in d.items()}
        out.update({f"{k}_{i}": v for i, d in self.inputs.items() for k, v in d.items()})
        return out


def rk4_grows(eigenvalues: ArrayLike, dt: float) -> NDArray[np.bool_]:
    """Which modes RK4 at step ``dt`` amplifies: ``|R(lambda dt)| > 1`` with ``R(z) = 1 + z +
    z^2/2 + z^3/6 + z^4/24``, the method's growth factor per step (on the real axis it holds
    down to ``lambda dt`` of about -2.785). A mode that decays, ``Re lambda < 0``, but grows
    here, makes the simulation diverge where the loop does not (the region's radius is 2.6 to
    2.8 by direction in the left half-plane)."""
    return rk4_growth(eigenvalues, dt) > 1


def rk4_growth(eigenvalues: ArrayLike, dt: float) -> NDArray[np.float64]:
    """``|R(lambda dt)|``, RK4's growth factor per step of each mode (see :func:`rk4_grows`)."""
    z = np.asarray(eigenvalues, dtype=np.complex128) * dt
    return np.abs(1 + z * (1 + z * (1 / 2 + z * (1 / 6 + z / 24))))


def rk4_hint(eigenvalues: ArrayLike, dt: float) -> str:
    """Which of a stable loop's modes RK4 at ``dt`` cannot follow, and a ``dt`` that follows
    them all, for the messages of a divergence that is the integrator's."""
    lams = np.asarray(eigenvalues, dtype=np.complex128)
    worst = lams[np.argmax(rk4_growth(lams, dt))]
    return (
        f"its eigenvalue {worst:.4g} is too fast for RK4 at dt = {dt:g} s (|lambda dt| = "
        f"{abs(worst) * dt:.3g}; the method holds a mode only to 2.6-2.8, by its direction); "
        f"below {2.5 / np.abs(lams).max():.3g} s it holds every mode"
    )


def _metrics(
    raw: Mapping[str, Any], outputs: Sequence[str], inputs: Sequence[str], diverged: bool
) -> TrajectoryMetrics:
    values = [float("nan")] * len(raw["values"]) if diverged else list(raw["values"])
    on, inn = list(raw["output_names"]), list(raw["input_names"])
    out: dict[str, dict[str, float]] = {}
    k = 0
    for name in outputs:
        out[name] = dict(zip(on, values[k : k + len(on)], strict=True))
        k += len(on)
    ins: dict[str, dict[str, float]] = {}
    for name in inputs:
        ins[name] = dict(zip(inn, values[k : k + len(inn)], strict=True))
        k += len(inn)
    return TrajectoryMetrics(out, ins, diverged)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A simulated closed-loop run on the grid ``t_k = k dt``.

    Attributes
    ----------
    t : (N,) ndarray, s
    x : (N, n) ndarray
        States, including integrator states, in ``state_names`` order.
    u, u_commanded : (N, m) ndarray
        Applied (saturated, lagged) and commanded ``-K x`` inputs.
    r, y : (N, p) ndarray
        References (right limits at the grid points) and tracked outputs ``E x``.
    diverged : bool
        True if the run stopped because ``max |x|`` exceeded the divergence limit (or became
        non-finite); the arrays then end at the last finite sample.
    """

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    u: NDArray[np.float64]
    u_commanded: NDArray[np.float64]
    r: NDArray[np.float64]
    y: NDArray[np.float64]
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    diverged: bool
    _metrics: TrajectoryMetrics = field(repr=False)

    def __repr__(self) -> str:
        return (
            f"Trajectory({len(self.t)} samples, t = 0..{self.t[-1]:g} s, "
            f"states={list(self.state_names)}, outputs={list(self.output_names)}, "
            f"diverged={self.diverged})"
        )

    def metrics(self) -> TrajectoryMetrics:
        """Overshoot, rise and settling time, errors per output; peak and saturation per input."""
        return self._metrics

    def state(self, name: str) -> NDArray[np.float64]:
        """The time series of one state by name."""
        return self.x[:, self.state_names.index(name)]

    @property
    def error(self) -> NDArray[np.float64]:
        """Tracking errors ``r - y``, (N, p)."""
        return self.r - self.y

    def to_pandas(self) -> Any:
        """A DataFrame of the run: index ``t`` (s), columns named ``(signal, name)``.

        ``signal`` is the attribute the column comes from: ``"x"`` (one column per state,
        named as in ``state_names``), ``"u"`` and ``"u_commanded"`` (per input), ``"r"`` and
        ``"y"`` (per tracked output), so ``df["x"]`` is the states and ``df["y", "z"]`` one
        output. ``df.attrs["diverged"]`` is :attr:`diverged`.

        Raises
        ------
        ImportError
            pandas is not installed (``pip install 'mares-ea[pandas]'``).
        """
        pd = _optional.pandas("Trajectory.to_pandas")
        blocks = (
            ("x", self.x, self.state_names),
            ("u", self.u, self.input_names),
            ("u_commanded", self.u_commanded, self.input_names),
            ("r", self.r, self.output_names),
            ("y", self.y, self.output_names),
        )
        columns = pd.MultiIndex.from_tuples(
            [(signal, name) for signal, _, names in blocks for name in names],
            names=["signal", "name"],
        )
        df = pd.DataFrame(
            np.hstack([values for _, values, _ in blocks]),
            index=pd.Index(self.t, name="t"),
            columns=columns,
        )
        df.attrs["diverged"] = self.diverged
        return df

    def plot(self, axes: Sequence[Any] | None = None) -> Any:
        """Plot the run: one panel per tracked output (output solid, reference dashed; the
        states instead when nothing is tracked), then one of the inputs (applied solid,
        commanded dotted where saturation or lag makes them differ).

        Parameters
        ----------
        axes : sequence of matplotlib Axes, optional
            Where to draw, one per panel (``max(p, 1) + 1``); default a new figure.

        Returns
        -------
        ndarray of matplotlib Axes
            The panels (``axes[0].figure`` is the figure).
        """
        import matplotlib.pyplot as plt

        panels = max(len(self.output_names), 1) + 1
        if axes is None:
            axes = plt.subplots(panels, 1, sharex=True, figsize=(8, 2.2 * panels))[1]
        panel = np.asarray(axes, dtype=object).reshape(-1)
        if panel.size != panels:
            raise ValueError(f"plot needs {panels} axes (outputs, then inputs), got {panel.size}")
        if self.output_names:
            for k, (ax, name) in enumerate(zip(panel, self.output_names, strict=False)):
                (line,) = ax.plot(self.t, self.y[:, k], label=name)
                ax.plot(self.t, self.r[:, k], "--", color=line.get_color(), label=f"{name} ref")
                ax.set_ylabel(name)
                ax.legend(loc="best")
        else:
            for k, name in enumerate(self.state_names):
                panel[0].plot(self.t, self.x[:, k], label=name)
            panel[0].set_ylabel("states")
            panel[0].legend(loc="best")
        ax = panel[-1]
        for k, name in enumerate(self.input_names):
            (line,) = ax.plot(self.t, self.u[:, k], label=name)
            if not np.array_equal(self.u[:, k], self.u_commanded[:, k]):
                commanded = self.u_commanded[:, k]
                ax.plot(self.t, commanded, ":", color=line.get_color(), label=f"{name} commanded")
        ax.set_ylabel("inputs")
        ax.set_xlabel("t (s)")
        ax.legend(loc="best")
        for a in panel:
            a.grid(True, alpha=0.3)
        return panel


def _references(reference: Any, plant: LinearPlant) -> list[Reference]:
    p = plant.n_outputs
    if reference is None:
        refs: list[Any] = [0.0] * p
    elif isinstance(reference, (Reference, int, float)):
        refs = [reference]
    elif isinstance(reference, Mapping):
        unknown = set(reference) - set(plant.output_names)
        if unknown:
            raise SimulationError(
                f"references given for {sorted(unknown)}, but the tracked outputs are "
                f"{list(plant.output_names)}"
            )
        refs = [reference.get(name, 0.0) for name in plant.output_names]
    else:
        refs = list(reference)
    if len(refs) != p:
        raise SimulationError(
            f"{len(refs)} reference(s) for {p} tracked output(s) {list(plant.output_names)}"
        )
    out = []
    for r in refs:
        if isinstance(r, Reference):
            out.append(r)
        elif isinstance(r, (int, float, np.floating, np.integer)):
            out.append(Reference.constant(float(r)))
        else:
            raise SimulationError(
                f"a reference must be a Reference or a number, got {type(r).__name__}"
            )
    return out


def warn_snapped(dt: float) -> None:
    """Warn (to the caller's caller) that a reference jump between grid points was snapped."""
    warnings.warn(
        f"a reference jump is not on the time grid (dt = {dt}); it acts from the nearest "
        "grid point",
        RuntimeWarning,
        stacklevel=3,
    )


def warn_outside_run(
    refs: Sequence[Reference], names: Sequence[str], t_end: float, dt: float
) -> None:
    """Warn about references a run of ``[0, t_end]`` does not cover as probably meant."""
    for name, ref in zip(names, refs, strict=True):
        late = [t for t in ref.breakpoints if t > t_end]
        if late:
            # A breakpoint after the run matters only if the signal changes there (a ramp
            # held beyond the end, or a repeated final value, does not).
            probe = np.array([*late, late[-1] + 1.0])
            values = np.concatenate([ref(probe), ref(probe, "left")])
            if np.any(values != ref(t_end)):
                warnings.warn(
                    f"the reference for {name!r} changes at t = {late[0]:g} s, after the run "
                    f"ends at t = {t_end:g} s, so that change is never simulated; increase "
                    "t_final or move it earlier",
                    ReferenceWarning,
                    stacklevel=3,
                )
        end = ref.sample_end
        # One step of slack: samples at np.arange(0, t_final, dt) cover the run.
        if end is not None and end + dt < t_end * (1 - 1e-12):
            warnings.warn(
                f"the sampled reference for {name!r} ends at t = {end:g} s, before the run "
                f"ends at t = {t_end:g} s, and holds its last sample from there; sample it "
                "over the whole run or decrease t_final",
                ReferenceWarning,
                stacklevel=3,
            )


def saturation_args(
    saturation: Saturation | None, lag: float | ArrayLike | None, m: int
) -> tuple[Any, Any, Any]:
    """Core arguments ``(bounds, allocation, lag)`` of a saturation and lag for m inputs."""
    bounds = allocation = None
    if saturation is not None and not isinstance(saturation, Saturation):
        raise SimulationError(
            f"saturation must be a Saturation (Saturation.box, .symmetric, .actuators) or "
            f"None, got {type(saturation).__name__}"
        )
    if saturation is not None:
        allocation = saturation.allocation
        lo, hi = np.asarray(saturation.lower), np.asarray(saturation.upper)
        if allocation is None and lo.size == 1:
            lo, hi = np.repeat(lo, m), np.repeat(hi, m)
        bounds = (lo.tolist(), hi.tolist())
    lag_v = None
    if lag is not None:
        lags = to_float(lag, "lag", SimulationError, array=True)
        if lags.size not in (1, m) or lags.ndim > 1:
            raise SimulationError(
                f"lag must be one time constant or one per input ({m}), got shape {lags.shape}"
            )
        lag_v = np.broadcast_to(lags, (m,)).tolist()
    return bounds, allocation, lag_v


#: Longest measurement delay (control periods) of a sampled controller.
MAX_DELAY = _core.MAX_DELAY


def check_delay(delay: Any, error: type[ValueError]) -> None:
    """``delay`` must be a whole number of control periods in ``[0, MAX_DELAY]``."""
    if not is_int(delay) or delay < 0:
        raise error(f"delay must be a whole number of control periods >= 0, got {delay!r}")
    if delay > MAX_DELAY:
        raise error(
            f"a measurement delay of {delay} periods is beyond the {MAX_DELAY} a sampled "
            "controller holds; a longer delay in time takes a larger Ts"
        )


def sampling_args(
    Ts: float | None,
    delay: int,
    dt: float,
    plant: LinearPlant,
    error: type[ValueError] = SimulationError,
) -> tuple[float, int, int] | None:
    """Core arguments ``(Ts, delay, measured states)`` of a sampled controller on ``plant``
    run with step ``dt``, or None for continuous control; bad values raise ``error``."""
    check_delay(delay, error)
    if Ts is None:
        if delay:
            raise error("a measurement delay needs a control period: pass Ts (s)")
        return None
    period = positive_finite(Ts, "the control period Ts", error)
    dt = positive_finite(dt, "dt", error)
    steps = round(period / dt) if period / dt < 2**53 else 0
    if steps < 1 or abs(steps * dt - period) > 1e-9 * period:
        raise error(
            f"dt must divide Ts: dt = {dt!r} s, Ts = {period!r} s (Ts / dt = "
            f"{period / dt:.6g}); choose dt = Ts / N for a whole N"
        )
    measured = _measured(plant)
    return period, int(delay), measured


def feedforward(
    plant: LinearPlant | Any,
    K: ArrayLike | None = None,
    *,
    kind: str = "full",
    tau: float | None = None,
    error: type[ValueError] = SimulationError,
) -> Feedforward:
    """The two-degree-of-freedom ramp feedforward of a tracking design.

    For the plant part ``(A_p, B_p, C_p)`` of ``plant`` (the states of ``plant.base``, the
    tracked outputs ``E`` on them) a ramp reference ``r(t) = r + t v`` is held by the
    steady state ``x_ff = N_x0 r + N_x1 v`` and input ``u_ff = N_u0 r + N_u1 v``, from
    ``[A_p B_p; C_p 0] [N_x0; N_u0] = [0; I]`` and
    ``[A_p B_p; C_p 0] [N_x1; N_u1] = [N_x0; 0]``. With ``feedforward=True`` the controller
    feeds back the deviation from it: ``u = u_ff - K_x (x - x_ff) - K_xi xi``, i.e.
    ``u = -K x + F0 r + F1 r'`` with ``F0 = N_u0 + K_x N_x0`` and ``F1 = N_u1 + K_x N_x1``.
    The error ``x - x_ff`` and the integrators then follow the closed loop ``A - B K``
    unforced on a ramp: ramps are tracked without steady error and the feedback keeps its
    eigenstructure. With more inputs than outputs (MARES: three inputs, pitch and depth
    tracked) the minimum-norm steady state is taken (for MARES it leaves the surge channel
    at rest).

    The price of this full law (``kind="full"``, ``feedforward=True``) is paid on steps:
    ``F0 r`` passes a reference step straight to the command, and a linear loop that tracks
    a ramp in a channel without steady error overshoots a step in that channel (the
    integral of its step error is ``-T'(0) = 0``). With the paper design a 1 m depth step
    overshoots 24.6 % (none without) and asks for about 800 N of heave force (77 N
    without); on the paper's slope scenario pitch overshoots 21.5 %.

    The ramp law (``kind="ramp"``, ``feedforward="ramp"``) commands
    ``u = -K x + F0 r_s + F1 r'`` with ``r_s`` the references' ramp part,
    ``r_s(t) = r(0) + integral_0^t r' dt`` (``r'`` the rate inside each step, so later
    jumps never enter it): steps are left to the integrators and fly exactly as without
    feedforward (the paper's depth step: 0 % overshoot), while on a ramp the integrators
    take up the constant ``F0`` times the steps so far. On the slope scenario (paper
    design, unsaturated) the depth error at the ramp's end is zero for both laws; the
    overshoot is 0.72 % in depth and 2.1 % in pitch with the ramp law, 0.72 % and 21.5 %
    with the full law (``benches/feedforward.py``; variants in
    ``benches/feedforward_variants.py``). Use the full law where references ramp
    smoothly from the start, the ramp law where they also step.

    Neither law can hold a ramp without steady error and also not overshoot its end: the
    ramp's end is a step in rate. The model law (``kind="model"``, ``feedforward="model"``
    with ``feedforward_tau``) gives up the first for the second. It feeds back around a
    reference model of the ramp part whose rate follows the references' with time constant
    ``tau``, ``tau v_f' = r' - v_f``, ``r_m = r(0) + integral v_f dt``:
    ``u = -K x + F0 r_m + F1 v_f + N_u2 v_f'`` with ``B_p N_u2 = N_x1`` (the rate's steady
    state must be an input's direct effect, as MARES's heave velocity and pitch rate are),
    the integrators on ``r - r_s + r_m``. The model's state ``N_x0 r_m + N_x1 v_f`` is then
    exactly a plant trajectory, so on the nominal plant the output is ``r_m``: a ramp with
    its corners rounded, which never overshoots and lags the ramp by ``tau |r'|``. The price
    is a command pulse of about ``N_u2 |dr'| / tau`` when the rate jumps. On the slope scenario
    (continuous, unsaturated) ``tau = 0.02`` s gives 0 % overshoot in depth and pitch and
    a depth lag of 0.0052 m, with a peak heave force of 806 N (ramp law: 103 N, paper
    design: 33 N); ``tau = 0.2`` s, 81 N and 0.052 m. Over ``mares.uncertainty(0.2)`` with
    the nominal gain and feedforward, 95 % of the plants stay within 0.5 % of pitch
    overshoot (all of them in depth; redesigned per sample, all in both). Sampled, the
    command held over a period is not the model's: at ``Ts = 0.1`` s, ``tau = 0.02`` s
    overshoots 0.98 % in depth and 3.4 % in pitch, ``tau = 0.2`` s 0.04 % and 0.15 %
    (``benches/feedforward.py``). Its reference model is not linear inside a step, so a
    continuous loop with it takes the four-stage RK4 step, and a sweep flies it alone, not
    in lanes.
    :meth:`SampledController.of <mares_ea.export.SampledController.of>` exports it: the
    C controller runs the reference model once per period.

    Parameters
    ----------
    plant : EigenstructureDesign or LinearPlant
        A design (its plant and gain), or a plant with the gain ``K``.
    K : (m, n) array_like, optional
        The gain, when ``plant`` is a :class:`~mares_ea.LinearPlant`.
    kind : {"full", "ramp", "model"}, default "full"
        The law: ``F0`` on the references, on their ramp part, or on the reference model.
    tau : float, optional
        The model law's time constant, s (> 0); needed by ``kind="model"`` only.
    error : type, default SimulationError
        The exception raised on failure.

    Returns
    -------
    Feedforward
        Attributes ``N_x0``, ``N_x1`` (plant states x outputs: state per unit reference,
        m per m/s), ``N_u0``, ``N_u1``, ``N_u2`` (inputs x outputs; ``N_u2`` the model law's
        input per unit reference acceleration) and ``F0``, ``F1`` (inputs x outputs, the
        command per unit reference and per unit reference rate), numpy arrays,
        ``measured`` (the plant states), ``kind`` and ``tau`` (None but for the model law).

    Raises
    ------
    SimulationError (or ``error``)
        A tracked output that no steady state can hold at a constant value or rate (the
        steady-state system is singular in it; the message names it), for the model law one
        whose rate's steady state no input reaches directly (named too), outputs that involve
        integrator states, bad shapes, a ``kind`` other than "full", "ramp" and "model", or a
        ``tau`` that is not positive and finite or not for the model law.

    Examples
    --------
    >>> import numpy as np
    >>> from mares_ea import feedforward, mares
    >>> ff = feedforward(mares.paper_design())
    >>> ff.N_x0.shape, ff.F1.shape
    ((5, 2), (3, 2))
    >>> np.round(ff.N_x1[:, 1], 6) + 0.0  # a 1 m/s depth ramp: heave 1 m/s, no pitch, no surge
    array([0., 1., 0., 0., 0.])
    >>> feedforward(mares.paper_design(), kind="ramp").kind
    'ramp'
    >>> model = feedforward(mares.paper_design(), kind="model", tau=0.02)
    >>> np.round(model.N_u2[1, 1], 2)  # heave force per m/s^2 of depth acceleration
    np.float64(62.25)
    """
    plant, Kmat = _plant_and_gain(plant, K, error)
    if kind not in ("full", "ramp", "model"):
        raise error(f"the feedforward kind must be 'full', 'ramp' or 'model', got {kind!r}")
    if (kind == "model") != (tau is not None):
        raise error(
            "the 'model' law needs tau, the reference model's time constant in s"
            if kind == "model"
            else f"tau is the 'model' law's time constant; the {kind!r} law has none"
        )
    if tau is not None:
        tau = positive_finite(tau, "tau", error)
    try:
        return _core.Feedforward(plant.A, plant.B, plant.E, Kmat, _measured(plant), kind, tau)
    except SimulationError as e:
        names = plant.output_names
        message = str(e)
        for i, name in enumerate(names):
            message = message.replace(f"tracked output {i} ", f"tracked output {i} ({name}) ")
        raise error(message) from None


def feedforward_args(
    enabled: bool | str | Feedforward,
    plant: LinearPlant,
    K: ArrayLike,
    error: type[ValueError] = SimulationError,
    tau: float | None = None,
    dt: float | None = None,
) -> Feedforward | None:
    """The core's feedforward for ``plant`` with gain ``K``: computed if ``enabled`` is
    True (the full law), "ramp" (the ramp law) or "model" (the model law with time constant
    ``tau``, the caller's ``feedforward_tau``), None if False, or a given
    :class:`Feedforward` checked against the plant; failures raise ``error``. A model law
    faster than RK4's step ``dt`` can follow warns (:class:`ReferenceWarning`)."""
    ff = _feedforward_of(enabled, plant, K, error, tau)
    if ff is not None and ff.tau is not None and dt is not None and ff.tau < 2.0 * dt:
        warnings.warn(
            f"the reference model's time constant tau = {ff.tau!r} s is below 2 dt = "
            f"{2.0 * dt!r} s: RK4 at this step does not resolve its command pulse (on a "
            "0.3 m/s depth ramp the paper design's state leaves the model's by 1.1e-3 at "
            "tau = dt / 2, by 2.1e-6 at tau = 2 dt); use dt <= tau / 2",
            ReferenceWarning,
            stacklevel=3,
        )
    return ff


def _feedforward_of(
    enabled: bool | str | Feedforward,
    plant: LinearPlant,
    K: ArrayLike,
    error: type[ValueError],
    tau: float | None,
) -> Feedforward | None:
    model = isinstance(enabled, str) and enabled == "model"
    if model != (tau is not None) and not isinstance(enabled, Feedforward):
        raise error(
            "feedforward='model' needs feedforward_tau, the reference model's time constant "
            "in s (it trades the lag tau |r'| behind a ramp against a command pulse ~ 1/tau)"
            if tau is None
            else f"feedforward_tau is the model law's time constant (feedforward='model'), "
            f"not of feedforward={enabled!r}"
        )
    if isinstance(enabled, Feedforward):
        if tau is not None:
            raise error("feedforward_tau is for feedforward='model'; a Feedforward has its own")
        measured = _measured(plant)
        want = (plant.n_inputs, len(plant.output_names))
        if enabled.measured != measured or enabled.F0.shape != want:
            raise error(
                f"the feedforward is for {enabled.measured} plant states and "
                f"{enabled.F0.shape[0]} inputs x {enabled.F0.shape[1]} outputs; this plant "
                f"has {measured} plant states and {want[0]} inputs x {want[1]} outputs"
            )
        return enabled
    if isinstance(enabled, str) and enabled in ("ramp", "model"):
        return feedforward(plant, K, kind=enabled, tau=tau, error=error)
    if not isinstance(enabled, (bool, np.bool_)):
        raise error(
            f"feedforward must be True, False, 'ramp', 'model' or a Feedforward, got {enabled!r}"
        )
    return feedforward(plant, K, error=error) if enabled else None


#: Default back-calculation gain ``Kb`` (1/s) of ``anti_windup="back_calculation"``: a
#: tracking time constant of 0.5 s (see :func:`simulate`).
ANTI_WINDUP_GAIN = _core.ANTI_WINDUP_GAIN

ANTI_WINDUP_LAWS = ("back_calculation", "conditioning")


def anti_windup_args(
    anti_windup: str | None,
    gain: float | None,
    plant: LinearPlant,
    sampled: bool,
    error: type[ValueError] = SimulationError,
    feedthrough: bool = False,
) -> tuple[str, float, int] | None:
    """Core arguments ``(law, back-calculation gain, plant states)`` of anti-windup on
    ``plant`` (``sampled``: whether the controller has a period ``Ts``; ``feedthrough``:
    whether it has a feedforward), or None without anti-windup; bad values raise
    ``error``."""
    if anti_windup is None:
        if gain is not None:
            raise error(
                "anti_windup_gain needs an anti-windup law: pass anti_windup='back_calculation'"
            )
        return None
    if anti_windup not in ANTI_WINDUP_LAWS:
        raise error(
            f"anti_windup must be None, 'back_calculation' or 'conditioning', got {anti_windup!r}"
        )
    measured = _measured(plant)
    if anti_windup == "conditioning":
        if gain is not None:
            raise error(
                "anti_windup='conditioning' has no gain (the realisable reference fixes it); "
                "drop anti_windup_gain or use anti_windup='back_calculation'"
            )
        if not (sampled or feedthrough):
            raise error(
                "anti_windup='conditioning' needs a sampled controller or a feedforward: pass "
                "Ts= or feedforward= (without a feedforward the reference has no direct "
                "feedthrough to the command, so the realisable reference exists only per "
                "sample); a continuous controller without one can use "
                "anti_windup='back_calculation'"
            )
        return "conditioning", 0.0, measured
    if gain is None:
        kb = float(ANTI_WINDUP_GAIN)
    else:
        if isinstance(gain, bool) or not isinstance(gain, (int, float, np.floating, np.integer)):
            raise error(f"anti_windup_gain must be a number (1/s) or None, got {gain!r}")
        kb = to_float(gain, "anti_windup_gain", error)
        if not (math.isfinite(kb) and kb >= 0):
            raise error(f"anti_windup_gain must be finite and >= 0 (1/s), got {gain!r}")
    return "back_calculation", kb, measured


def _plant_and_gain(
    plant: LinearPlant | Any, K: ArrayLike | None, error: type[ValueError] = SimulationError
) -> tuple[LinearPlant, NDArray[np.float64]]:
    """The plant and ``(m, n)`` gain of ``simulate(plant, K, ...)``: a design gives both
    unless ``K`` overrides its gain; bad values raise ``error``."""
    from .eigenstructure import EigenstructureDesign

    if isinstance(plant, EigenstructureDesign):
        if K is None:
            K = plant.K
        plant = plant.plant
    plant = LinearPlant.coerce(plant)
    if K is None:
        raise error("give the gain K (or pass an EigenstructureDesign as plant)")
    Kmat = np.array(to_float(K, "K", error, array=True), dtype=float)
    if Kmat.shape != (plant.n_inputs, plant.n_states):
        raise error(
            f"K must be ({plant.n_inputs}, {plant.n_states}) for this plant, got {Kmat.shape}"
        )
    return plant, Kmat


def _measured(plant: LinearPlant) -> int:
    """The plant states of a (possibly integrator-augmented) plant, which a controller
    measures; the rest are its integrators."""
    return plant.n_states if plant.base is None else plant.base.n_states


@dataclass(frozen=True)
class SampledPoles:
    """The poles of a sampled closed loop (see :func:`sampled_poles`).

    Attributes
    ----------
    z : (N,) ndarray of complex
        Eigenvalues of the one-period transition (z-plane), sorted by magnitude, largest
        first. ``N = n + delay * n_plant``.
    s : (N,) ndarray of complex
        The same as ``log(z) / Ts`` (1/s, principal branch ``|Im| <= pi / Ts``), to compare
        with the continuous design's eigenvalues. Deadbeat poles (``|z| <=``
        ``_core.DEADBEAT_POLE``, 1e-9, such as a delay line's, which the eigensolver returns as
        rounding noise) are ``z = 0``, ``s = -inf``.
    Ts : float
        Control period, s.
    """

    z: NDArray[np.complex128]
    s: NDArray[np.complex128]
    Ts: float

    @property
    def spectral_radius(self) -> float:
        """``max |z|``; the sampled loop is asymptotically stable iff it is below 1."""
        return float(np.max(np.abs(self.z))) if self.z.size else 0.0

    @property
    def stable(self) -> bool:
        """Whether every pole lies inside the unit circle (asymptotic stability)."""
        return self.spectral_radius < 1.0


def sampled_poles(
    plant: LinearPlant | Any, K: ArrayLike | None = None, *, Ts: float, delay: int = 0
) -> SampledPoles:
    """Poles of the loop that :func:`simulate` runs with ``Ts`` and ``delay``, unsaturated.

    At the samples the loop is linear: the plant, discretised exactly with a zero-order hold
    over ``Ts`` (matrix exponential), the integrators by forward Euler, the command from
    measurements ``delay`` periods old, so its state holds the last ``delay`` plant
    measurements too. :func:`monte_carlo` with ``Ts`` reports these poles (as ``s``) in its
    spectrum columns.

    Parameters
    ----------
    plant : LinearPlant or EigenstructureDesign
        As in :func:`simulate`.
    K : (m, n) array_like, optional
        The gain; default the design's.
    Ts : float
        Control period, s.
    delay : int, default 0
        Measurement delay in whole periods.

    Raises
    ------
    SimulationError
        A bad gain, ``Ts`` or ``delay``.

    Examples
    --------
    The paper design stays stable sampled at 0.2 s, not with one period of delay:

    >>> from mares_ea import mares, sampled_poles
    >>> d = mares.paper_design()
    >>> [sampled_poles(d, Ts=0.2, delay=k).stable for k in (0, 1)]
    [True, False]
    """
    plant, Kmat = _plant_and_gain(plant, K)
    spec = None if Ts is None else sampling_args(Ts, delay, Ts, plant)
    if spec is None:
        raise SimulationError("sampled_poles needs the control period Ts (s)")
    period, delay, measured = spec
    phi = _core.sampled_transition(plant.A, plant.B, Kmat, (period, delay, measured))
    z = np.linalg.eigvals(phi).astype(np.complex128)
    # The delay line's zero poles come out as rounding noise: deadbeat, as the sweep says.
    z[np.abs(z) <= _core.DEADBEAT_POLE] = 0.0
    z = z[np.argsort(-np.abs(z), kind="stable")]
    s = np.full(z.shape, -np.inf + 0j)
    s[z != 0] = np.log(z[z != 0]) / period
    return SampledPoles(z=z, s=s, Ts=period)


def simulate(
    plant: LinearPlant | Any,
    K: ArrayLike | None,
    reference: Reference | Sequence[Reference | float] | Mapping[str, Reference | float] | None,
    t_final: float,
    *,
    dt: float = 0.01,
    x0: ArrayLike | None = None,
    saturation: Saturation | None = None,
    lag: float | ArrayLike | None = None,
    divergence_limit: float = 1e10,
    truth: Vehicle | None = None,
    trim: Trim | None = None,
    Ts: float | None = None,
    delay: int = 0,
    anti_windup: str | None = None,
    anti_windup_gain: float | None = None,
    feedforward: bool | str | Feedforward = False,
    feedforward_tau: float | None = None,
) -> Trajectory:
    """Simulate the closed loop ``x' = A x + B u + G r``, ``u = -K x`` with classic RK4, or
    the same controller on a nonlinear vehicle (``truth``), continuous or sampled (``Ts``).

    Parameters
    ----------
    plant : LinearPlant or EigenstructureDesign
        The plant (with integrators, if it tracks references). Given a design, ``K`` may be
        None and the design's gain and plant are used.
    K : (m, n) array_like
        State-feedback gain (``u = -K x``).
    reference : Reference, number, sequence, or mapping output name -> Reference
        One reference per tracked output (``plant.output_names``); a number is a constant.
    t_final : float
        Duration, s. The grid is ``t_k = k dt`` for ``k = 0..ceil(t_final / dt)``.
    dt : float, default 0.01
        RK4 step, s.
    x0 : (n,) array_like, optional
        Initial state (default zeros: at rest at the linearisation point).
    saturation : Saturation, optional
        Actuator limits; without them the loop is linear and the exact collapsed form of RK4
        is used (one matrix-vector product per step).
    lag : float or (m,) array_like, optional
        First-order actuator time constants (s): ``T u' = sat(u_cmd) - u``.
    divergence_limit : float, default 1e10
        The run stops (and is flagged ``diverged``) when ``max |x|`` exceeds this (with
        ``truth``: ``max |x - x_trim|`` over the controller's states, and every state finite).
    truth : Vehicle, optional
        Fly the controller on this nonlinear vehicle instead of on ``plant``: ``u = tau0 -
        K x_dev`` with ``x_dev`` the deviation of the vehicle's state from ``trim`` (matched
        to the plant's states by name, e.g. ``u, w, q, theta, z``) and the integrators, the
        same saturation and lag acting on the absolute command, the vehicle's dynamics
        integrated by the four-stage RK4 (a nonlinear loop does not collapse). The plant's
        input names must be the vehicle's. The trajectory then holds the vehicle's states
        (absolute, ``vehicle.state_names``, with the along-track position ``x``) and the
        integrators; ``u`` and ``u_commanded`` are absolute (trim included), ``y`` are the
        deviations the controller tracks.
    trim : Trim, optional
        The operating point with ``truth``. Default: the trim the plant was linearised at
        (``plant.trim``, set by :meth:`Vehicle.linearize`), else ``truth.trim()`` at the
        vehicle's nominal speed.
    Ts : float, optional
        Control period (s); default None: continuous feedback. The controller then acts at
        ``t_k = k Ts`` only: it reads the plant state, commands ``u_k = -K x_k`` (with
        ``truth``: ``tau0 - K x_dev``), which the saturation limits and a zero-order hold
        applies until ``t_{k+1}``, and advances its integrators by forward Euler,
        ``xi_{k+1} = xi_k + Ts (r(t_k) - y(t_k))`` (generally: forward Euler of the
        integrator rows of ``(A, B, G)``). The recorded integrators are those the controller
        holds, constant over each period. The plant (and lag) is integrated by RK4 with
        ``dt``, which must divide ``Ts``. The metrics are of the continuous plant outputs on
        the ``dt`` grid.
    delay : int, default 0
        Measurement delay in whole control periods (needs ``Ts``): the command at ``t_k``
        uses the plant state measured at ``t_{k-delay}`` (before the start: the initial
        state) and the controller's current integrators.
    anti_windup : {None, "back_calculation", "conditioning"}, optional
        Keep the integrators (the plant states after ``plant.base``'s) from winding up while
        the saturation clips the command. ``"back_calculation"`` adds
        ``-Kb pinv(K_xi) (u_sat - u_cmd)`` to the integrator rates, ``K_xi`` being the
        integrators' columns of ``K``: the least-squares change of the integrators that
        moves the command onto what is applied, so the clipped part decays with time
        constant ``1 / Kb`` and the correction acts only where the integrators act. It is
        zero whenever nothing is clipped, so a run without saturation (or that never
        saturates) is the same as without anti-windup, bit for bit; it is allowed there. A
        sampled controller applies it at each sample by the forward Euler of its
        integrators. ``"conditioning"`` (needs ``Ts`` or ``feedforward``; no gain) uses
        the realisable reference. Sampled: the reference reaches the next command through
        the integrators, the first Markov parameter from ``r`` to ``u``,
        ``-K_xi G_i Ts``; at each sample the integrators move by
        ``-G_i pinv(K_xi G_i) (u_sat - u_cmd)``, so that (with ``K_xi G_i`` invertible) they
        command exactly what is applied, and the period's update continues from them. It
        moves the integrators only along ``G_i``, the way the reference enters; for the
        usual integrators (``G_i = I``) it equals sampled back-calculation with
        ``Kb = 1 / Ts`` (up to rounding). A recording shows a period's integrators before
        its sample's correction. Continuous, the feedforward's ``F0`` is the direct
        feedthrough (Hanus' form): the integrators integrate the realisable reference
        ``r + pinv(F0) (u_sat - u_cmd)``, a rate correction ``G_i pinv(F0) (u_sat - u_cmd)``
        with no gain. With the paper design it is weaker than back-calculation: the 10 N
        depth step overshoots 8.7 % (ramp law; 0.10 % with back-calculation; without
        anti-windup 58.6 %, and it does not settle) and settles in 8.0 s. A continuous
        controller without a feedforward has no realisable reference (its limit is
        back-calculation with infinite gain): that raises.
    anti_windup_gain : float, optional
        ``Kb`` (1/s, >= 0; default :data:`ANTI_WINDUP_GAIN` = 2: a 0.5 s tracking time
        constant, of the order of the paper design's slowest eigenvalue, -1.5 1/s; the
        fastest settling of the 10 N depth step among 1, 2, 5 and 20). Needs
        ``anti_windup="back_calculation"``.
    feedforward : bool, "ramp", "model" or Feedforward, default False
        Two-degree-of-freedom ramp feedforward (True: the full law of :func:`feedforward`
        of ``plant`` and ``K``; "ramp": its ramp law; "model": its model law with time
        constant ``feedforward_tau``; or a given :class:`Feedforward`, e.g. a nominal
        design's): the command becomes ``u = -K x + F0 r + F1 r'`` (with ``truth``: plus
        ``tau0``), ``r'`` the references' rate over each RK4 step (they are linear inside a
        step), ``r`` replaced by its ramp part ``r_s = r(0) + integral r' dt`` under the
        ramp law; a sampled controller adds ``F0 r(t_k) + F1 r'`` (``F0 r_s(t_k)``) of the
        step starting at ``t_k`` (the model law: its command at ``t_k``, the integrators
        updated with ``r(t_k) - l(t_k)``). Ramps are then tracked without steady error and the
        feedback keeps its eigenstructure. The collapsed linear form of RK4 includes both
        exactly. With the full law a reference step overshoots; the ramp law flies steps as
        without feedforward. The model law follows a reference model of the ramp part
        (``u = -K x + F0 r_m + F1 v_f + N_u2 a``, the integrators on ``r - r_s + r_m``): no
        overshoot on the nominal plant and a lag ``tau |r'|`` behind a ramp; a continuous
        loop with it takes the four-stage RK4 step (measured trade-offs in
        :func:`feedforward`).
    feedforward_tau : float, optional
        The model law's time constant ``tau`` (s, > 0). Needs ``feedforward="model"``.

    Returns
    -------
    Trajectory

    Raises
    ------
    SimulationError
        Bad shapes or values, ``dt <= 0``, a grid too large to record (over 2 GiB), bounds
        that exclude 0; with ``truth``, a plant state or input the vehicle does not have;
        a ``trim`` without ``truth``; ``Ts <= 0``, ``dt`` not dividing ``Ts`` (to 1e-9
        relative), a negative or non-integer ``delay``, or a delay without ``Ts``; an
        unknown ``anti_windup``, a negative or non-finite ``anti_windup_gain``, a gain
        without back-calculation, or conditioning without ``Ts`` or ``feedforward``;
        ``feedforward`` on a
        plant whose steady state cannot hold an output (named), or not a bool, "ramp",
        "model" or a Feedforward; ``feedforward="model"`` without a positive finite
        ``feedforward_tau``, a ``feedforward_tau`` without it, or a plant whose rate steady
        state no input reaches directly (named).

    Warns
    -----
    ReferenceWarning
        A reference that changes after the run or ends before it; a model law whose
        ``feedforward_tau`` is below ``2 dt``, which RK4 does not resolve.

    Examples
    --------
    The paper design with a 0.1 s control period: the integrators change at the samples
    only.

    >>> import numpy as np
    >>> from mares_ea import Reference, mares, simulate
    >>> step = {"theta": 0.0, "z": Reference.step(0.0, 1.0)}
    >>> tr = simulate(mares.paper_design(), None, step, 5.0, Ts=0.1)
    >>> periods = tr.x[:500, -1].reshape(50, 10)  # the depth integrator, period by period
    >>> bool(np.all(periods == periods[:, :1])), bool(np.ptp(periods) > 0)
    (True, True)

    The 1 m depth step with MARES's 10 N thrusters: without anti-windup the integrators wind
    up, the depth overshoots 58.6 % and has not settled at the scenario's 20 s (it is 1.26 m
    off, and a longer run drifts away: no overshoot figure describes it); with
    back-calculation it overshoots 0.1 % and settles in 5.6 s.

    >>> sat, sc = mares.thruster_saturation(), mares.scenario("depth_step")
    >>> runs = [
    ...     simulate(mares.paper_design(), None, sc.reference, sc.t_final, saturation=sat, **kw)
    ...     for kw in ({}, {"anti_windup": "back_calculation"})
    ... ]
    >>> z = [tr.metrics().outputs["z"] for tr in runs]
    >>> [(round(m["overshoot"], 1), round(m["settling_time"], 1)) for m in z]
    [(58.6, inf), (0.1, 5.6)]

    The slope scenario's depth ramp: the paper design lags it, with either feedforward law
    the depth error at the ramp's end is gone; the ramp law leaves the pitch step to the
    integrators (pitch overshoot %).

    >>> sc = mares.scenario("slope")
    >>> runs = [
    ...     simulate(mares.paper_design(), None, sc.reference, sc.t_final, feedforward=ff)
    ...     for ff in (False, True, "ramp")
    ... ]
    >>> [bool(abs(tr.error[2000, 1]) < 0.01) for tr in runs]  # depth error at t = 20 s
    [False, True, True]
    >>> [round(tr.metrics().outputs["theta"]["overshoot"], 1) for tr in runs]
    [0.0, 21.5, 2.1]
    """
    plant, Kmat = _plant_and_gain(plant, K)
    n, m = plant.n_states, plant.n_inputs
    n_steps = time_grid(t_final, dt, SimulationError)
    positive_finite(divergence_limit, "divergence_limit", SimulationError)
    x0v = (
        np.zeros(n)
        if x0 is None
        else np.array(to_float(x0, "x0", SimulationError, array=True)).reshape(-1)
    )
    if x0v.shape != (n,) or not np.all(np.isfinite(x0v)):
        raise SimulationError(f"x0 must be {n} finite values")
    refs = _references(reference, plant)
    warn_outside_run(refs, plant.output_names, n_steps * dt, dt)
    bounds, allocation, lag_v = saturation_args(saturation, lag, m)
    sampling = sampling_args(Ts, delay, float(dt), plant)
    ff = feedforward_args(feedforward, plant, Kmat, tau=feedforward_tau, dt=float(dt))
    aw = anti_windup_args(
        anti_windup, anti_windup_gain, plant, sampling is not None, feedthrough=ff is not None
    )
    on_truth = TruthMapping.of(plant, truth, trim)
    raw = _core.simulate(
        plant.A,
        plant.B,
        plant.G,
        plant.E,
        Kmat,
        [list(r.components) for r in refs],
        float(dt),
        int(n_steps),
        x0v.tolist(),
        bounds,
        allocation,
        lag_v,
        float(divergence_limit),
        None if on_truth is None else on_truth.binding(),
        sampling,
        aw,
        ff,
    )
    if raw["snapped"]:
        warn_snapped(dt)
    if raw["diverged"]:
        why = ""
        # Only a linear loop's divergence is told by its eigenvalues: limits and lags
        # can make one diverge at any dt.
        if sampling is None and on_truth is None and bounds is None and lag_v is None:
            lams = np.linalg.eigvals(plant.A - plant.B @ Kmat)
            if np.all(lams.real < 0) and rk4_grows(lams, float(dt)).any():
                why = (
                    "; the integrator diverged, not the loop: the linear closed loop is "
                    f"stable, but {rk4_hint(lams, float(dt))}"
                )
        warnings.warn(
            f"the trajectory diverged (max |x| > {divergence_limit:g}) at t = "
            f"{raw['t'][-1] + dt:.4g} s; arrays end at the last finite sample{why}",
            RuntimeWarning,
            stacklevel=2,
        )
    x = raw["x"]
    controller_x = x if on_truth is None else on_truth.controller_state(x)
    return Trajectory(
        t=raw["t"],
        x=x,
        u=raw["u"],
        u_commanded=raw["u_commanded"],
        r=raw["r"],
        y=controller_x @ plant.E.T,
        state_names=plant.state_names if on_truth is None else on_truth.state_names,
        input_names=plant.input_names,
        output_names=plant.output_names,
        diverged=bool(raw["diverged"]),
        _metrics=_metrics(
            raw["metrics"], plant.output_names, plant.input_names, bool(raw["diverged"])
        ),
    )
