"""Bottom following in closed loop: seabed, altimeter, bottom estimator, reference generator.

The paper's controller exists to fly MARES at a fixed altitude over an unknown seabed, with
depth and pitch references built from an estimate of the bottom (Melo & Matos 2012). This
module makes that loop a simulation (numerics in the Rust core):

* :class:`Seabed` -- the bottom depth ``h(x)`` (m, positive down) against along-track ``x``.
* :class:`Altimeter` -- beams fixed to the body returning the first echo in their cone, with
  range limits, noise, dropouts and multipath outliers (seeded).
* :class:`BottomEstimator` -- a Kalman filter on the bottom depth and slope with innovation
  gating (outliers rejected, restart after a run of rejections, "lost" after a silence).
* :class:`ReferenceGenerator` -- depth reference = estimated bottom (optionally ahead) minus
  the altitude, pitch reference = the estimated slope angle, smoothed and rate limited, with a
  safety climb when the altitude is too small or the bottom is lost.
* :func:`follow` -- the loop: the plant with RK4 at ``dt``, the sensor, estimator and
  references at their own rates (sample-and-hold).

Conventions
-----------
The package's frame is NED: ``x`` forward along track, depth ``z`` positive down, pitch
positive nose up. A positive seabed slope angle is a bottom rising ahead (depth decreasing
with ``x``), so the pitch reference on a rising bottom is positive, as in the paper's +15
degree scenario. Beam tilts are from the body's downward axis, positive forward; a nose-up
pitch turns that axis forward, so a beam's axis is at ``tilt + pitch`` from the vertical
(positive forward) and, pitched to the slope, a zero-tilt beam is perpendicular to the
bottom. (The paper's kinematic row ``z' = w + u0 theta``, kept verbatim in the plant, reads
the other way; see docs/bottom-following.md.) Configuration
angles are in degrees (``*_deg``); arrays of results are in radians. The linear plant is
flown about the depth where it starts, at rest at ``initial_altitude`` above the bottom;
along track ``x' = u0 + u``. With ``truth=vehicle`` the design's controller flies the
nonlinear vehicle instead, from its trim at that depth: depth, pitch and the along-track
position are the vehicle's own states (exact kinematics).
"""

from __future__ import annotations

import csv
import functools
import math
import warnings
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._checks import is_int, to_float
from ._core import BottomFollowingError

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from .eigenstructure import EigenstructureDesign
    from .plant import LinearPlant
    from .simulate import Saturation
    from .vehicle import Trim, Vehicle

__all__ = [
    "Altimeter",
    "BottomEstimator",
    "BottomFollowingError",
    "FollowMetrics",
    "FollowResult",
    "FollowScenario",
    "ReferenceGenerator",
    "Seabed",
    "follow",
]


_real = functools.partial(to_float, error=BottomFollowingError)


def _seed(seed: Any) -> int:
    """``seed`` as a Python int, checked to be an integer in ``[0, 2**64)``."""
    if not (is_int(seed) and 0 <= seed < 2**64):
        raise BottomFollowingError(f"seed must be an integer in [0, 2**64), got {seed!r}")
    return int(seed)


@dataclass(frozen=True)
class Seabed:
    """A seabed profile. Build one with the class methods; :meth:`parse` reads the CLI form.

    Generated profiles are built over the along-track range a run needs; a sampled profile is
    flat beyond its first and last points (a run that leaves it warns).
    """

    kind: str
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _core.check_config("seabed", self._config())

    def _config(self) -> dict[str, Any]:
        return {"kind": self.kind, **self.params}

    @classmethod
    def flat(cls, depth: float = 20.0) -> Seabed:
        """A level bottom at ``depth`` (m)."""
        return cls("flat", {"depth": _real(depth, "depth")})

    @classmethod
    def slope(cls, angle_deg: float, *, depth: float = 20.0, start: float = 10.0) -> Seabed:
        """Level at ``depth`` until ``x = start`` (m), then a constant slope of ``angle_deg``
        (> 0 rises ahead; within +/-80 degrees)."""
        return cls(
            "slope",
            {
                "depth": _real(depth, "depth"),
                "angle": math.radians(_real(angle_deg, "angle_deg")),
                "start": _real(start, "start"),
            },
        )

    @classmethod
    def step(
        cls, height: float, *, at: float = 20.0, depth: float = 20.0, width: float = 0.1
    ) -> Seabed:
        """A cliff: the bottom rises by ``height`` (m, < 0 drops) over ``width`` (m) from
        ``x = at``."""
        return cls(
            "step",
            {
                "depth": _real(depth, "depth"),
                "height": _real(height, "height"),
                "at": _real(at, "at"),
                "width": _real(width, "width"),
            },
        )

    @classmethod
    def sinusoid(
        cls, amplitude: float, wavelength: float, *, depth: float = 20.0, phase_deg: float = 0.0
    ) -> Seabed:
        """``depth + amplitude sin(2 pi x / wavelength + phase)``."""
        return cls(
            "sinusoid",
            {
                "depth": _real(depth, "depth"),
                "amplitude": _real(amplitude, "amplitude"),
                "wavelength": _real(wavelength, "wavelength"),
                "phase": math.radians(_real(phase_deg, "phase_deg")),
            },
        )

    @classmethod
    def random(
        cls,
        rms: float = 0.5,
        *,
        wavelength_min: float = 5.0,
        wavelength_max: float = 50.0,
        seed: int = 0,
        depth: float = 20.0,
    ) -> Seabed:
        """Band-limited random terrain of RMS height ``rms`` (m): 64 sinusoids with
        wavelengths uniform in ``[wavelength_min, wavelength_max]`` and random phases, drawn
        from the terrain stream of ``seed`` (an integer in ``[0, 2**64)``), which is
        independent of the sensor stream of the same seed in :func:`follow` (key scheme:
        :mod:`mares_ea.montecarlo`)."""
        return cls(
            "random",
            {
                "depth": _real(depth, "depth"),
                "rms": _real(rms, "rms"),
                "wavelength_min": _real(wavelength_min, "wavelength_min"),
                "wavelength_max": _real(wavelength_max, "wavelength_max"),
                "seed": _seed(seed),
            },
        )

    @classmethod
    def sampled(cls, x: ArrayLike, depth: ArrayLike) -> Seabed:
        """A measured profile: depths (m) at strictly increasing ``x`` (m), linear between."""
        xs = _real(x, "x", array=True)
        hs = _real(depth, "depth", array=True)
        if xs.ndim != 1 or hs.ndim != 1:
            raise BottomFollowingError(
                f"x and depth must be 1-D arrays, got shapes {xs.shape} and {hs.shape}"
            )
        return cls("sampled", {"x": xs.tolist(), "depths": hs.tolist()})

    @classmethod
    def from_csv(cls, path: str | Path) -> Seabed:
        """A sampled profile from a CSV of ``x, depth`` rows (a non-numeric header is
        skipped)."""
        rows: list[tuple[float, float]] = []
        with open(path, newline="") as f:
            for i, row in enumerate(csv.reader(f)):
                if not row or row[0].lstrip().startswith("#"):
                    continue
                try:
                    rows.append((float(row[0]), float(row[1])))
                except (ValueError, IndexError):
                    if i == 0:
                        continue
                    raise BottomFollowingError(
                        f"{path}, line {i + 1}: expected two numbers 'x, depth', got {row}"
                    ) from None
        if not rows:
            raise BottomFollowingError(f"{path}: no 'x, depth' rows")
        x, h = zip(*rows, strict=True)
        return cls.sampled(x, h)

    @classmethod
    def parse(cls, text: str) -> Seabed:
        """The CLI form: ``flat[:depth]``, ``slope:angle_deg``, ``step:height[@x]``,
        ``sinusoid:amplitude,wavelength``, ``random:rms[,seed]`` or ``csv:path``."""
        kind, _, arg = text.partition(":")
        if kind == "csv" and arg:
            return cls.from_csv(arg)
        sep = "@" if kind == "step" else ","
        try:
            nums = [float(v) for v in arg.split(sep)] if arg else []
        except ValueError:
            nums = None
        if nums is not None:
            if kind == "flat" and len(nums) <= 1:
                return cls.flat(*nums)
            if kind == "slope" and len(nums) == 1:
                return cls.slope(nums[0])
            if kind == "step" and len(nums) in (1, 2):
                return cls.step(nums[0], at=nums[1] if len(nums) == 2 else 20.0)
            if kind == "sinusoid" and len(nums) == 2:
                return cls.sinusoid(nums[0], nums[1])
            if kind == "random" and (len(nums) == 1 or (len(nums) == 2 and nums[1].is_integer())):
                return cls.random(nums[0], seed=int(nums[1]) if len(nums) == 2 else 0)
        raise BottomFollowingError(
            f"cannot read the seabed {text!r}; use flat[:depth], slope:DEG, step:HEIGHT[@X], "
            "sinusoid:AMPLITUDE,WAVELENGTH, random:RMS[,SEED] or csv:PATH"
        )

    def with_seed(self, seed: int) -> Seabed:
        """The same terrain statistics with another seed (random terrain only)."""
        if self.kind != "random":
            raise BottomFollowingError(f"a {self.kind} seabed has no seed")
        return Seabed(self.kind, {**self.params, "seed": _seed(seed)})

    def points(self, x_min: float, x_max: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The profile's polyline ``(x, depth)`` over ``[x_min, x_max]`` (a sampled profile
        returns its own points)."""
        x, h = _core.seabed_points(self._config(), _real(x_min, "x_min"), _real(x_max, "x_max"))
        return np.asarray(x), np.asarray(h)

    def depth(self, x: ArrayLike) -> NDArray[np.float64]:
        """Bottom depth (m) at along-track positions ``x`` (m)."""
        xs = _real(x, "x", array=True)
        if xs.size == 0 or not np.all(np.isfinite(xs)):
            raise BottomFollowingError("x must be a non-empty array of finite positions")
        lo, hi = float(np.min(xs)), float(np.max(xs))
        px, ph = self.points(lo - 1.0, hi + 1.0)
        return np.interp(xs, px, ph)


@dataclass(frozen=True)
class Altimeter:
    """Down-looking acoustic altimeter (defaults: one 6 degree beam, 0.3-30 m, 3 cm, 10 Hz).

    Parameters
    ----------
    tilts_deg : tuple of float
        Beam tilts from the body's downward axis (degrees, > 0 forward); e.g. ``(0, 30)`` adds
        a forward-looking beam.
    beam_width_deg : float
        Full cone width (degrees). The echo is the nearest bottom point inside the cone.
    range_min, range_max : float
        Range window (m); nothing outside it is reported (blanking, reach).
    noise_std : float
        Gaussian range noise (m).
    rate : float
        Ping rate (Hz), at most the simulation rate ``1 / dt``.
    dropout, outlier : float
        Per-ping probabilities of no echo and of a multipath outlier (uniform over the
        window).
    """

    tilts_deg: tuple[float, ...] = (0.0,)
    beam_width_deg: float = 6.0
    range_min: float = 0.3
    range_max: float = 30.0
    noise_std: float = 0.03
    rate: float = 10.0
    dropout: float = 0.0
    outlier: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "tilts_deg", tuple(_real(t, "tilts_deg") for t in self.tilts_deg))
        # Checked where it is set; `follow` checks the whole run again in the core.
        _core.check_config("altimeter", self._config())

    def _config(self) -> dict[str, Any]:
        return {
            "tilts": [math.radians(t) for t in self.tilts_deg],
            "beam_width": math.radians(_real(self.beam_width_deg, "beam_width_deg")),
            "range_min": _real(self.range_min, "range_min"),
            "range_max": _real(self.range_max, "range_max"),
            "noise_std": _real(self.noise_std, "noise_std"),
            "rate": _real(self.rate, "rate"),
            "dropout": _real(self.dropout, "dropout"),
            "outlier": _real(self.outlier, "outlier"),
        }


@dataclass(frozen=True)
class BottomEstimator:
    """Kalman filter on the bottom depth ``h`` below the vehicle and its slope ``dh/dx``.

    Each echo is modelled as the nearest point of the locally planar bottom inside the beam
    cone (exact for a plane at any pitch and tilt), so without range noise a constant slope is
    estimated exactly. With noise and one beam the slope is biased towards deeper ahead along
    the travel (a 15 degree descent reads about 4.5 degrees steeper in closed loop with the
    defaults, 3 degrees for the estimator alone on a parallel track); a
    second, tilted beam or a smaller ``slope_walk`` removes most of it (see
    docs/bottom-following.md, "The slope bias of one beam").

    Parameters
    ----------
    range_std : float, optional
        Range noise assumed (m); default the altimeter's ``noise_std`` (at least 1 cm).
    depth_walk, slope_walk : float
        Random-walk intensities of the depth (m per sqrt(m) travelled) and the slope (per
        sqrt(m)): how fast the filter expects the terrain to change.
    initial_slope_std : float
        Slope standard deviation when the filter starts or restarts.
    gate : float
        Echoes whose innovation exceeds ``gate`` standard deviations are rejected.
    reset_after : int
        After this many consecutive rejections the filter restarts from the latest echo (a
        cliff, not outliers).
    lost_after : float
        Seconds without an accepted echo after which the bottom is lost.
    """

    range_std: float | None = None
    depth_walk: float = 0.05
    slope_walk: float = 0.2
    initial_slope_std: float = 0.5
    gate: float = 3.0
    reset_after: int = 10
    lost_after: float = 1.0

    def __post_init__(self) -> None:
        _core.check_config("estimator", self._config(Altimeter()))

    def _config(self, altimeter: Altimeter) -> dict[str, Any]:
        cfg = asdict(self)
        if self.range_std is None:
            cfg["range_std"] = max(altimeter.noise_std, 0.01)
        return cfg


@dataclass(frozen=True)
class ReferenceGenerator:
    """Depth and pitch references from the bottom estimate.

    Each reference moves toward its target through a first-order model, a rate limit and,
    if set, an acceleration limit (second-order shaping: the reference's rate changes by at
    most ``acceleration / rate`` per update and brakes in time to stop exactly at a fixed
    target). The limits hold at every update, except where the surface stops the depth
    reference. :meth:`from_limits` derives the limits from the vehicle's force limits.

    Parameters
    ----------
    min_altitude : float
        Altitude (m) below which the safety climb starts; it ends when the estimated
        altitude is back above halfway to the desired one and the bottom is seen.
    look_ahead : float
        Distance ahead (m) at which the estimated bottom sets the depth reference.
    max_pitch_deg, max_pitch_rate_deg : float
        Pitch reference limit (degrees) and rate limit (degrees/s).
    max_depth_rate : float
        Depth reference rate limit (m/s), also the safety climb rate.
    time_constant : float
        First-order reference model (s) smoothing both references; 0 disables it.
    rate : float
        Update rate (Hz), at most the simulation rate.
    max_pitch_acceleration_deg : float
        Pitch reference acceleration limit (degrees/s^2); ``inf`` (default): none.
    max_depth_acceleration : float
        Depth reference acceleration limit (m/s^2), also on the safety climb; ``inf``
        (default): none.

    Raises
    ------
    BottomFollowingError
        A limit that is not positive (the acceleration limits may be ``inf``), a negative
        ``look_ahead`` or ``time_constant``, ``max_pitch_deg`` outside (0, 90).

    Examples
    --------
    >>> from mares_ea.bottom import ReferenceGenerator
    >>> ReferenceGenerator(max_depth_acceleration=0.1).max_depth_acceleration
    0.1
    >>> from mares_ea import BottomFollowingError
    >>> try:
    ...     ReferenceGenerator(max_depth_acceleration=0.0)
    ... except BottomFollowingError as e:
    ...     print(e)
    guidance max_depth_acceleration must be positive (inf for no limit), got 0
    """

    min_altitude: float = 1.0
    look_ahead: float = 0.0
    max_pitch_deg: float = 30.0
    max_pitch_rate_deg: float = 10.0
    max_depth_rate: float = 0.5
    time_constant: float = 1.0
    rate: float = 10.0
    max_pitch_acceleration_deg: float = math.inf
    max_depth_acceleration: float = math.inf

    def __post_init__(self) -> None:
        _core.check_config("guidance", self._config(_real(self.min_altitude, "min_altitude") + 1))

    def _config(self, altitude: float) -> dict[str, Any]:
        return {
            "altitude": _real(altitude, "altitude"),
            "min_altitude": _real(self.min_altitude, "min_altitude"),
            "look_ahead": _real(self.look_ahead, "look_ahead"),
            "max_pitch": math.radians(_real(self.max_pitch_deg, "max_pitch_deg")),
            "max_pitch_rate": math.radians(_real(self.max_pitch_rate_deg, "max_pitch_rate_deg")),
            "max_depth_rate": _real(self.max_depth_rate, "max_depth_rate"),
            "time_constant": _real(self.time_constant, "time_constant"),
            "rate": _real(self.rate, "rate"),
            "max_pitch_acceleration": math.radians(
                _real(self.max_pitch_acceleration_deg, "max_pitch_acceleration_deg")
            ),
            "max_depth_acceleration": _real(self.max_depth_acceleration, "max_depth_acceleration"),
        }

    @classmethod
    def from_limits(
        cls,
        plant: LinearPlant,
        saturation: Saturation,
        *,
        margin: float = 0.9,
        speed: float | None = None,
        **fields: Any,
    ) -> ReferenceGenerator:
        """A generator whose rate and acceleration limits keep the forces they ask for within
        ``margin`` of what ``saturation`` lets the actuators realise.

        Every limit is a generalised force ``tau`` the linear ``plant`` needs for a unit of
        the manoeuvre, scaled to the largest multiple ``s tau`` the saturation passes
        unclipped (its *reach*), times ``margin``. With ``B_d`` the rows of ``B`` of the
        dynamic states (those the inputs drive: ``u, w, q`` for MARES; ``B_d`` is the inverse
        of the mass and inertia matrix including added mass), a state ``x`` held with state
        derivative ``d`` needs ``tau = B_d^-1 (d - A_d x)``:

        * depth acceleration: ``d = e_w`` at rest, i.e. the heave force of a vertical
          acceleration, ``Z / (m - Z_wdot)`` for a decoupled mass matrix, times the depth
          row's ``dz'/dw``;
        * pitch acceleration: ``d = e_q``, the moment ``M / (I_yy - M_qdot)``, times
          ``dtheta'/dq``;
        * pitch rate: a steady pitch rate ``q`` (``d = 0``), whose force is the pitch
          damping's;
        * depth rate: the steady state of a depth ramp ``z' = v`` with the pitch following
          the slope, ``theta = -v / speed`` (the generator's ``atan(-dh/dx)``, small angle)
          and ``w`` from the depth row: the heave force holding that attitude and the moment
          of its restoring terms. It is a bound on the steady state only: the acceleration
          limits are what keeps the transient of a slope change within the margin. A depth
          rate below ``speed * tan(slope)`` cannot follow that slope: the vehicle falls
          behind it and the safety climb (at the same rate) may not save it, so check the
          derived ``max_depth_rate`` against the terrain (a larger ``margin``, or
          ``dataclasses.replace``).

        The reach of a direction ``tau``: with :meth:`Saturation.box` the smallest
        ``bound_i / |tau_i|``; with :meth:`Saturation.actuators` the simulation's
        minimum-norm allocation ``f = P^+ tau``, so ``1 / max_i |f_i| / limit_i`` (for MARES
        the largest ``Z`` with zero ``M`` is both vertical thrusters at their limit, and the
        largest ``M`` with zero ``Z`` is ``2 l_v`` times the limit). Both signs count, so
        the smaller applies. The trim forces of a nonlinear vehicle (buoyancy, the surge
        thrust) also use the actuators: leave room for them in ``margin``. A limit the
        saturation does not bound (a force no actuator limits) keeps its default.

        Parameters
        ----------
        plant : LinearPlant
            The model the limits are computed on (e.g. ``design.plant``), with states
            ``w``, ``q``, ``theta`` and ``z``, and as many driven states as inputs.
        saturation : Saturation
            The actuator limits, e.g. :func:`mares_ea.mares.thruster_saturation`.
        margin : float, default 0.9
            Fraction of the reach (0, 1] a limit may ask for. The default is the round
            value just above what the paper's 15 degree slope at 1 m/s needs: with the 10 N
            thrusters the vehicle's linearisation holds that ramp (0.268 m/s) with 82 % of
            the heave reach, so ``margin = 0.5`` (0.164 m/s) cannot follow it.
        speed : float, optional
            Forward speed ``u0`` (m/s) that turns a depth rate into a slope angle; default
            the plant's own, ``|A[z, theta]|`` (its depth row holds ``+/- u0``).
        **fields
            The other :class:`ReferenceGenerator` fields (``look_ahead``, ...).

        Returns
        -------
        ReferenceGenerator
            With ``max_depth_rate``, ``max_depth_acceleration``, ``max_pitch_rate_deg`` and
            ``max_pitch_acceleration_deg`` derived.

        Raises
        ------
        BottomFollowingError
            A plant without the states named above or whose driven rows of ``B`` are not
            square and invertible, a saturation of another length or type, ``margin``
            outside (0, 1], a non-positive ``speed`` (or none given for a plant whose depth
            row has no ``theta`` term), a saturation that leaves no force for a manoeuvre,
            or a derived field also passed in ``fields``.

        Examples
        --------
        The paper's MARES with its 10 N thrusters:

        >>> from mares_ea import mares
        >>> from mares_ea.bottom import ReferenceGenerator
        >>> g = ReferenceGenerator.from_limits(mares.paper_plant(), mares.thruster_saturation())
        >>> round(g.max_depth_acceleration, 4), round(g.max_pitch_acceleration_deg, 1)
        (0.2892, 69.5)
        >>> twice = ReferenceGenerator.from_limits(mares.paper_plant(),
        ...                                        mares.thruster_saturation(20.0))
        >>> bool(abs(twice.max_depth_acceleration - 2 * g.max_depth_acceleration) < 1e-12)
        True
        """
        from .plant import LinearPlant
        from .simulate import Saturation

        if not isinstance(plant, LinearPlant):
            raise BottomFollowingError(
                f"plant must be a LinearPlant (e.g. design.plant), got {type(plant).__name__}"
            )
        if not isinstance(saturation, Saturation):
            raise BottomFollowingError(
                "saturation must be a Saturation (e.g. mares.thruster_saturation()), got "
                f"{type(saturation).__name__}"
            )
        margin = _real(margin, "margin")
        if not 0 < margin <= 1:
            raise BottomFollowingError(f"margin must be in (0, 1], got {margin!r}")
        derived = {
            "max_depth_rate",
            "max_depth_acceleration",
            "max_pitch_rate_deg",
            "max_pitch_acceleration_deg",
        }
        if clash := sorted(derived & set(fields)):
            raise BottomFollowingError(
                f"{', '.join(clash)} are derived by from_limits; construct ReferenceGenerator "
                "directly to set them, or change margin"
            )
        w, q, theta, z = (_index(plant.state_names, n, "state") for n in ("w", "q", "theta", "z"))
        A, B = plant.A, plant.B
        driven = np.flatnonzero(np.any(B != 0, axis=1))
        Bd = B[driven]
        if Bd.shape[0] != Bd.shape[1] or not np.linalg.cond(Bd) < 1e12:
            raise BottomFollowingError(
                f"the plant's inputs drive the states {[plant.state_names[i] for i in driven]}: "
                "from_limits needs as many driven states as inputs and an invertible B on them"
            )
        n = plant.n_states

        def force(held: dict[int, float], rate_of: int | None) -> NDArray[np.float64]:
            x = np.zeros(n)
            for i, v in held.items():
                x[i] = v
            d = np.zeros(n)
            if rate_of is not None:
                d[rate_of] = 1.0
            return np.asarray(np.linalg.solve(Bd, d[driven] - A[driven] @ x))

        if speed is None:
            speed = abs(float(A[z, theta]))
            if speed == 0:
                raise BottomFollowingError(
                    "the plant's depth row has no theta term to read the speed from: pass "
                    "speed (m/s)"
                )
        speed = _real(speed, "speed")
        if not (math.isfinite(speed) and speed > 0):
            raise BottomFollowingError(f"speed must be positive and finite (m/s), got {speed!r}")
        reach = _reach(saturation, plant.n_inputs)
        dz_dw, dth_dq = A[z, w], A[theta, q]
        slope_theta = -1.0 / speed
        ramp_w = (1.0 - A[z, theta] * slope_theta) / dz_dw
        limits = {
            "max_depth_acceleration": margin * reach(force({}, w)) * abs(dz_dw),
            "max_pitch_acceleration_deg": math.degrees(margin * reach(force({}, q)) * abs(dth_dq)),
            "max_pitch_rate_deg": math.degrees(margin * reach(force({q: 1.0 / dth_dq}, None))),
            "max_depth_rate": margin * reach(force({theta: slope_theta, w: ramp_w}, None)),
        }
        if none := sorted(k for k, v in limits.items() if v == 0):
            raise BottomFollowingError(
                f"the saturation leaves no force for {', '.join(none)}: every actuator bound "
                "it needs is 0"
            )
        return cls(**{k: float(v) for k, v in limits.items() if math.isfinite(v)}, **fields)


def _reach(saturation: Saturation, n_inputs: int) -> Callable[[NDArray[np.float64]], float]:
    """``reach(tau)``: the largest ``s >= 0`` for which ``+/- s tau`` passes ``saturation``
    unclipped (``inf`` for ``tau = 0`` or directions no bound limits)."""
    from .simulate import saturation_args

    # As the simulation reads it: a scalar box bound applies to every input.
    (lo_list, hi_list), P, _ = saturation_args(saturation, None, n_inputs)
    lo, hi = np.asarray(lo_list), np.asarray(hi_list)
    inputs = n_inputs if P is None else P.shape[0]
    if inputs != n_inputs or (P is None and lo.size != n_inputs):
        raise BottomFollowingError(
            f"the saturation limits {lo.size if P is None else P.shape[0]} inputs, the plant "
            f"has {n_inputs}"
        )
    # The limited quantities: the inputs themselves, or the actuators' minimum-norm share.
    to_limited = np.eye(n_inputs) if P is None else np.linalg.pinv(P)

    def reach(tau: NDArray[np.float64]) -> float:
        f = to_limited @ tau
        with np.errstate(divide="ignore", invalid="ignore"):
            # Both signs of the manoeuvre: the tighter side of each bound.
            use = np.maximum(np.abs(f) / hi, np.abs(f) / -lo)
        use = np.where(f == 0, 0.0, use)
        worst = float(np.max(use))
        return math.inf if worst == 0 else 1.0 / worst

    return reach


@dataclass(frozen=True)
class FollowMetrics:
    """Metrics of a bottom-following run (over the whole run, every simulation step).

    Attributes
    ----------
    altitude_error_rms, altitude_error_max : float
        RMS and maximum ``|altitude - desired|`` of the true altitude (m).
    min_altitude : float
        Smallest true altitude (m); ``hit_bottom`` if it reached 0, first at ``strike_time``
        (s, NaN if never).
    pitch_error_rms, pitch_error_max : float
        Pitch minus the true seabed slope angle below the vehicle (rad).
    echoes, accepted, rejected, restarts, dropouts, outliers, outliers_rejected : int
        Beam pings and what became of them (``dropouts`` = no echo; ``outliers`` injected
        and how many of them the gate rejected).
    lost_time, safety_time : float
        Time (s) the bottom was lost and the safety climb was active.
    distance : float
        Along-track distance flown (m).
    off_profile_time : float
        Time (s) the vehicle was beyond the seabed profile's range, where the bottom is taken
        as flat (a sampled profile's ends; generated profiles cover ``[-u0 T, 4 u0 T]`` plus
        the altimeter's reach).
    diverged : bool
    inputs : dict
        Per plant input: ``peak`` (max ``|u|``) and ``saturated_fraction``.
    """

    altitude_error_rms: float
    altitude_error_max: float
    min_altitude: float
    hit_bottom: bool
    strike_time: float
    pitch_error_rms: float
    pitch_error_max: float
    echoes: int
    accepted: int
    rejected: int
    restarts: int
    dropouts: int
    outliers: int
    outliers_rejected: int
    lost_time: float
    safety_time: float
    distance: float
    off_profile_time: float
    diverged: bool
    inputs: dict[str, dict[str, float]]

    @classmethod
    def _from_values(cls, values: list[float], input_names: tuple[str, ...]) -> FollowMetrics:
        names = list(_core.FOLLOW_METRIC_NAMES)
        scalars: dict[str, Any] = dict(zip(names, values[: len(names)], strict=True))
        for k in ("echoes", "accepted", "rejected", "restarts", "dropouts", "outliers"):
            scalars[k] = int(scalars[k])
        scalars["outliers_rejected"] = int(scalars["outliers_rejected"])
        scalars["hit_bottom"] = bool(scalars["hit_bottom"])
        scalars["diverged"] = bool(scalars["diverged"])
        m = len(input_names)
        rest = values[len(names) :]
        inputs = {
            name: {"peak": rest[j], "saturated_fraction": rest[m + j]}
            for j, name in enumerate(input_names)
        }
        return cls(**scalars, inputs=inputs)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (NaN and inf become None)."""

        def clean(v: Any) -> Any:
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            if isinstance(v, float) and not math.isfinite(v):
                return None
            return v

        return {k: clean(v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class FollowResult:
    """A bottom-following run, one row per simulation step (``t_k = k dt``).

    Attributes
    ----------
    t, x : (N,) ndarray
        Time (s) and along-track position (m).
    depth, pitch : (N,) ndarray
        Vehicle depth (m) and pitch (rad).
    bottom, altitude : (N,) ndarray
        True bottom depth below the vehicle and true altitude (m).
    bottom_estimate, slope_estimate, altitude_estimate : (N,) ndarray
        Estimator outputs at the vehicle (m, dh/dx, m; NaN before the first echo), with
        ``bottom_variance`` (m^2), ``slope_variance`` and ``bottom_slope_covariance`` (m):
        the filter's covariance of ``[h, dh/dx]``.
    depth_reference, pitch_reference : (N,) ndarray
        References held by the controller (m, rad).
    lost, safety : (N,) bool ndarray
        Bottom lost; safety climb active.
    u : (N, m) ndarray
        Applied plant inputs (``input_names``).
    echoes : dict of (M,) ndarrays
        One entry per beam per ping: ``t``, ``beam``, ``axis`` (rad from the vertical,
        > 0 forward: the beam's tilt plus the pitch),
        ``range`` (NaN: no echo), ``true_range``, ``outlier``, ``verdict`` (0 none,
        1 accepted, 2 rejected, 3 (re)start), ``hit_x``, ``hit_depth`` (echo on the beam
        axis).
    metrics : FollowMetrics
    seabed : Seabed
    """

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    depth: NDArray[np.float64]
    pitch: NDArray[np.float64]
    bottom: NDArray[np.float64]
    bottom_estimate: NDArray[np.float64]
    slope_estimate: NDArray[np.float64]
    bottom_variance: NDArray[np.float64]
    slope_variance: NDArray[np.float64]
    bottom_slope_covariance: NDArray[np.float64]
    altitude: NDArray[np.float64]
    altitude_estimate: NDArray[np.float64]
    depth_reference: NDArray[np.float64]
    pitch_reference: NDArray[np.float64]
    lost: NDArray[np.bool_]
    safety: NDArray[np.bool_]
    u: NDArray[np.float64]
    echoes: dict[str, NDArray[np.float64]]
    metrics: FollowMetrics
    seabed: Seabed
    altitude_setpoint: float
    input_names: tuple[str, ...]

    def plot_path(self, ax: Axes | None = None) -> Axes:
        """Vehicle path over the true and estimated seabed, with accepted and rejected
        echoes (depth axis pointing down)."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(9, 4))
        ax.plot(self.x, self.bottom, color="saddlebrown", lw=2, label="seabed (true)")
        ax.plot(self.x, self.bottom_estimate, "--", color="tab:orange", label="seabed (estimate)")
        ax.plot(self.x, self.depth, color="tab:blue", label="vehicle")
        ax.plot(
            self.x, self.depth_reference, ":", color="tab:blue", alpha=0.7, label="depth reference"
        )
        v = self.echoes["verdict"]
        for code, style, label in ((1, ".", "echo accepted"), (2, "x", "echo rejected")):
            sel = v == code
            if sel.any():
                ax.plot(
                    self.echoes["hit_x"][sel],
                    self.echoes["hit_depth"][sel],
                    style,
                    ms=2 if code == 1 else 5,
                    alpha=0.5,
                    label=label,
                )
        # Outliers can land far below; keep the view on the seabed and the vehicle.
        ax.set_ylim(float(np.nanmax(self.bottom)) + 2.0, float(np.nanmin(self.depth)) - 1.0)
        ax.set_xlabel("along-track x [m]")
        ax.set_ylabel("depth [m]")
        ax.legend(fontsize=8, loc="best")
        return ax

    def plot_altitude(self, ax: Axes | None = None) -> Axes:
        """True and estimated altitude against time, with the set point."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(9, 3))
        ax.plot(self.t, self.altitude, label="altitude (true)")
        ax.plot(self.t, self.altitude_estimate, "--", label="altitude (estimate)")
        ax.axhline(self.altitude_setpoint, color="k", lw=0.8, ls=":", label="set point")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("altitude [m]")
        ax.legend(fontsize=8, loc="best")
        return ax


@dataclass(frozen=True)
class FollowScenario:
    """A bottom-following run as a Monte Carlo scenario (see :func:`follow` for the fields).

    Passed as ``scenario=`` to :func:`mares_ea.monte_carlo`, every sample flies it on its
    perturbed plant with its own sensor noise, its own terrain when ``vary_terrain`` and the
    seabed is random (sample ``i`` of a sweep with seed ``s`` uses the sensor and terrain
    streams ``(s, i)``; the seabed's own seed then does not matter), and, with the MARES
    model, its own forward speed ``u0`` (``speed`` then only sizes the seabed checked before
    the sweep starts). A sample that cannot fly the run (``u0 <= 0``, or a speed whose seabed
    would exceed the point limit) is flagged ``valid = 0`` and left out of the statistics.
    The sweep's metrics are :class:`FollowMetrics` per sample; its summary gives
    ``P(strike)``.
    """

    seabed: Seabed
    altitude: float
    duration: float
    altimeter: Altimeter = field(default_factory=Altimeter)
    estimator: BottomEstimator = field(default_factory=BottomEstimator)
    guidance: ReferenceGenerator = field(default_factory=ReferenceGenerator)
    speed: float = 1.0
    dt: float = 0.01
    initial_altitude: float | None = None
    vary_terrain: bool = True

    @property
    def name(self) -> str:
        return f"follow:{self.seabed.kind}"

    def core_args(self, plant: LinearPlant) -> tuple[Any, ...]:
        """The core's ``(seabed, altimeter, estimator, guidance, channels, timing)``."""
        surge = plant.state_names.index("u") if "u" in plant.state_names else None
        channels = (
            surge,
            _index(plant.state_names, "theta", "state"),
            _index(plant.state_names, "z", "state"),
            _index(plant.output_names, "theta", "tracked output"),
            _index(plant.output_names, "z", "tracked output"),
        )
        init = self.altitude if self.initial_altitude is None else self.initial_altitude
        timing = (
            _real(self.speed, "speed"),
            _real(self.dt, "dt"),
            _real(self.duration, "duration"),
            _real(init, "initial_altitude"),
        )
        return (
            self.seabed._config(),
            self.altimeter._config(),
            self.estimator._config(self.altimeter),
            self.guidance._config(self.altitude),
            channels,
            timing,
        )


def _index(names: tuple[str, ...], name: str, what: str) -> int:
    if name not in names:
        raise BottomFollowingError(
            f"the design's plant has no {what} {name!r} (it has {list(names)}); bottom "
            "following needs the pitch 'theta' and depth 'z' states and tracked outputs"
        )
    return names.index(name)


def follow(
    design: EigenstructureDesign,
    seabed: Seabed,
    *,
    altitude: float,
    duration: float,
    altimeter: Altimeter | None = None,
    estimator: BottomEstimator | None = None,
    guidance: ReferenceGenerator | None = None,
    speed: float | None = None,
    dt: float = 0.01,
    initial_altitude: float | None = None,
    saturation: Saturation | None = None,
    lag: float | ArrayLike | None = None,
    seed: int = 0,
    divergence_limit: float = 1e6,
    truth: Vehicle | None = None,
    trim: Trim | None = None,
    Ts: float | None = None,
    delay: int = 0,
    anti_windup: str | None = None,
    anti_windup_gain: float | None = None,
    feedforward: bool | str = False,
    feedforward_tau: float | None = None,
) -> FollowResult:
    """Fly ``design`` over ``seabed`` at ``altitude`` for ``duration`` seconds.

    Parameters
    ----------
    design : EigenstructureDesign
        A tracking design whose plant has states ``theta`` (pitch) and ``z`` (depth) and
        tracks them (e.g. :func:`mares_ea.mares.paper_design`); a ``u`` (surge) state, if
        present, adds to the forward speed.
    seabed : Seabed
    altitude : float
        Desired altitude (m), above ``guidance.min_altitude``.
    duration : float
        Run length (s).
    altimeter, estimator, guidance : optional
        Sensor, bottom estimator and reference generator settings (defaults: see each).
    speed : float, optional
        Forward speed ``u0`` (m/s) of the design's linearisation; default 1.0 (MARES). With
        ``truth`` it defaults to the trim's ``u0``, which the vehicle then flies at, and a
        different value is an error (trim the vehicle at that speed instead).
    dt : float, default 0.01
        RK4 step (s); the sensor and reference rates must not exceed ``1 / dt``.
    initial_altitude : float, optional
        Starting altitude above the bottom at ``x = 0`` (default ``altitude``).
    saturation, lag : optional
        Actuator limits and lag, as in :func:`mares_ea.simulate` (e.g.
        :func:`mares_ea.mares.thruster_saturation`).
    seed : int
        Seed of the sensor's noise, dropouts and outliers (its own stream: a random seabed
        with the same seed draws unrelated numbers; key scheme: :mod:`mares_ea.montecarlo`).
    divergence_limit : float
        The run stops, flagged ``diverged``, if ``max |x|`` exceeds this (with ``truth``:
        ``max |x - x_trim|`` over the controller's states, and every state finite).
    truth : Vehicle, optional
        Fly the design's controller on this nonlinear vehicle, as :func:`mares_ea.simulate`
        does (states matched by name, ``u = tau0 - K x_dev``, saturation and lag on the
        absolute command), starting in trim at ``initial_altitude``. ``depth`` is the start
        depth plus the vehicle's depth change, ``pitch`` its absolute pitch (the beams'
        attitude), ``x`` its along-track state. The pitch reference is flown relative to the
        trim attitude (a vehicle that trims nose-down keeps that angle of attack over a level
        bottom), so ``pitch_reference`` is a deviation and ``pitch_error_*`` include the
        trim pitch. ``u`` and the input peaks are absolute (trim included).
    trim : Trim, optional
        The operating point with ``truth`` (default as in :func:`mares_ea.simulate`: the
        plant's own trim, else ``truth.trim()``).
    Ts : float, optional
        Control period (s) of a sampled controller (default None: continuous), as in
        :func:`mares_ea.simulate`: the command is computed at ``t_k = k Ts`` from the
        state and the references of that instant and held until the next sample; ``dt``
        must divide ``Ts``. The sensor, estimator and reference generator keep their own
        rates.
    delay : int, default 0
        Measurement delay in whole control periods (needs ``Ts``), as in
        :func:`mares_ea.simulate`.
    anti_windup : {None, "back_calculation", "conditioning"}, optional
        Anti-windup of the integrators while the saturation clips the command, as in
        :func:`mares_ea.simulate` (continuous or sampled, linear plant or ``truth``;
        ``"conditioning"`` needs ``Ts`` or ``feedforward``).
    anti_windup_gain : float, optional
        The back-calculation gain ``Kb`` (1/s, >= 0; default
        :data:`mares_ea.simulate.ANTI_WINDUP_GAIN`). Needs ``anti_windup="back_calculation"``.
    feedforward : bool, "ramp" or "model", default False
        Two-degree-of-freedom ramp feedforward (:func:`mares_ea.feedforward`; True: the
        full law, "ramp": the ramp law, "model": the model law with time constant
        ``feedforward_tau``), as in :func:`mares_ea.simulate`. The references are held
        between the generator's updates, so their rate is the generator's: its change over
        its last update per second; the ramp law's ramp part (and the model law's reference
        model) integrates these rates from the first reference (the held references'
        staircase never enters it).
    feedforward_tau : float, optional
        The model law's time constant (s, > 0). Needs ``feedforward="model"``.

    Returns
    -------
    FollowResult

    Raises
    ------
    BottomFollowingError
        Invalid settings: altitude not above the minimum, beams outside +/-80 degrees,
        sensor or guidance rates above the simulation rate, a plant without pitch/depth;
        with ``truth``, a plant state or input the vehicle does not have, or a ``speed``
        other than the trim's; a ``trim`` without ``truth``; ``Ts <= 0``, ``dt`` not
        dividing ``Ts``, a negative or non-integer ``delay``, or a delay without ``Ts``; an
        unknown or unimplemented ``anti_windup``, a negative or non-finite
        ``anti_windup_gain``, or a gain without ``anti_windup``; ``feedforward`` on a plant
        whose steady state cannot hold pitch or depth. A lost bottom is not an
        error: it shows in ``lost`` and ``metrics.lost_time``.

    Examples
    --------
    The paper's design over a level bottom at its altitude, on the nonlinear MARES:

    >>> from mares_ea import mares, vehicles
    >>> from mares_ea.bottom import Altimeter, Seabed, follow
    >>> quiet = Altimeter(noise_std=0.0)
    >>> r = follow(mares.paper_design(), Seabed.flat(), altitude=2.0, duration=10.0,
    ...            altimeter=quiet, truth=vehicles.mares())
    >>> bool(abs(r.altitude - 2.0).max() < 1e-9), round(float(r.x[-1]), 6)
    (True, 10.0)
    """
    from .plant import LinearPlant
    from .simulate import anti_windup_args, feedforward_args, sampling_args, saturation_args
    from .vehicle import TruthMapping

    # What follow reads of a design: its plant and gain (a stand-in with both will do).
    if not isinstance(getattr(design, "plant", None), LinearPlant) or not hasattr(design, "K"):
        raise BottomFollowingError(
            f"design must be an EigenstructureDesign (assign_eigenstructure's result), got "
            f"{type(design).__name__}"
        )
    seed = _seed(seed)
    plant = design.plant
    mapping = TruthMapping.of(plant, truth, trim, error=BottomFollowingError)
    if speed is None:
        speed = 1.0 if mapping is None else mapping.trim.u0
    elif mapping is not None and not math.isclose(
        _real(speed, "speed"), mapping.trim.u0, rel_tol=1e-9
    ):
        raise BottomFollowingError(
            f"speed = {speed!r} m/s contradicts the trim the vehicle flies at (u0 = "
            f"{mapping.trim.u0!r} m/s); leave speed out, or pass trim=truth.trim({speed!r})"
        )
    scenario = FollowScenario(
        seabed,
        altitude,
        duration,
        altimeter or Altimeter(),
        estimator or BottomEstimator(),
        guidance or ReferenceGenerator(),
        speed=speed,
        dt=dt,
        initial_altitude=initial_altitude,
    )
    bounds, allocation, lag_v = saturation_args(saturation, lag, plant.n_inputs)
    sampling = sampling_args(Ts, delay, scenario.dt, plant, BottomFollowingError)
    ff = feedforward_args(
        feedforward, plant, design.K, BottomFollowingError, tau=feedforward_tau, dt=scenario.dt
    )
    aw = anti_windup_args(
        anti_windup,
        anti_windup_gain,
        plant,
        sampling is not None,
        BottomFollowingError,
        feedthrough=ff is not None,
    )
    bed, alt, est, gui, channels, timing = scenario.core_args(plant)
    raw = _core.follow(
        plant.A,
        plant.B,
        plant.G,
        plant.E,
        np.asarray(design.K, dtype=float),
        bed,
        alt,
        est,
        gui,
        channels,
        timing,
        seed,
        bounds,
        allocation,
        lag_v,
        _real(divergence_limit, "divergence_limit"),
        None if mapping is None else mapping.binding(),
        sampling,
        aw,
        ff,
    )
    steps = raw["steps"]
    cols: dict[str, Any] = {name: steps[:, j] for j, name in enumerate(_core.FOLLOW_COLUMNS)}
    echoes = {name: raw["echoes"][:, j] for j, name in enumerate(_core.ECHO_COLUMNS)}
    metrics = FollowMetrics._from_values(raw["metrics"], plant.input_names)
    if metrics.diverged:
        warnings.warn(
            f"the run diverged (max |x| > {divergence_limit:g}); arrays end at the last sample",
            RuntimeWarning,
            stacklevel=2,
        )
    if metrics.off_profile_time > 0:
        warnings.warn(
            f"the vehicle spent {metrics.off_profile_time:.3g} s beyond the seabed profile "
            f"(x from {cols['x'].min():.4g} to {cols['x'].max():.4g} m); the bottom was taken as "
            "flat beyond its ends",
            RuntimeWarning,
            stacklevel=2,
        )
    shallowest = float(np.min(cols["bottom"]))
    if shallowest < altitude:
        warnings.warn(
            f"the seabed rises to {shallowest:.3g} m depth on the path, shallower than the "
            f"{altitude:g} m altitude: the depth reference stops at the surface there",
            RuntimeWarning,
            stacklevel=2,
        )
    flags = {"lost", "safety"}
    return FollowResult(
        **{k: (v.astype(bool) if k in flags else v) for k, v in cols.items()},
        u=steps[:, len(_core.FOLLOW_COLUMNS) :],
        echoes=echoes,
        metrics=metrics,
        seabed=seabed,
        altitude_setpoint=float(altitude),
        input_names=plant.input_names,
    )
