"""Nonlinear longitudinal AUV models: the truth model a linear design is checked against.

A :class:`Vehicle` is the 3-DOF surge-heave-pitch rigid body of Fossen's matrix form,
``M nu' + C(nu) nu + D(nu) nu + g(eta) = tau``, with rigid-body and added mass (and their
couplings), rigid-body and added-mass Coriolis (the Munk moment included), linear, quadratic
and Prestero's speed-dependent cross-term damping, restoring forces from weight, buoyancy and
the centre of gravity, and the exact NED kinematics
``x' = u cos(theta) + w sin(theta)``, ``z' = -u sin(theta) + w cos(theta)``, ``theta' = q``.
An optional constant ocean current (parameters ``V_cx``, ``V_cz``: NED north and down, m/s)
acts through the hydrodynamic terms, which see the velocity relative to the water, while the
states keep the velocity over ground. The numerics (dynamics, analytic Jacobian, trim, and
linearisation) are in the Rust core; see ``rust/core/src/vehicle.rs`` for every term.

States ``[u, w, q, theta, z, x]``: surge and heave velocity (m/s, body frame), pitch rate
(rad/s), pitch (rad, positive nose up), depth (m, positive down) and along-track position
(m). Inputs depend on the vehicle: MARES takes the generalised forces ``X, Z, M`` (N, N,
N m), its thrusters sit behind :func:`mares_ea.mares.allocation_matrix`; REMUS 100 takes
``thrust`` (N) and the stern-plane angle ``delta_s`` (rad).

The linearisation about level flight keeps Fossen's kinematic row ``z' = w - u0 theta``; the
MARES paper prints ``z' = w + theta`` (see :mod:`mares_ea.mares`).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._checks import to_float
from ._core import SimulationError
from .plant import LinearPlant

if TYPE_CHECKING:
    from .montecarlo import Distribution, Uncertainty

__all__ = [
    "HYDRODYNAMIC_PARAMETERS",
    "LINEAR_STATE_NAMES",
    "STATE_NAMES",
    "Trim",
    "TruthMapping",
    "Vehicle",
    "VehicleParameters",
    "VehiclePlant",
]

HYDRODYNAMIC_PARAMETERS: tuple[str, ...] = (
    *("X_udot", "Z_wdot", "Z_qdot", "M_wdot", "M_qdot"),
    *("X_u", "X_uu", "X_q", "X_wq", "X_qq"),
    *("Z_w", "Z_ww", "Z_q", "Z_qq", "Z_uw", "Z_uq", "Z_theta"),
    *("M_u", "M_w", "M_ww", "M_q", "M_qq", "M_uw", "M_uq"),
)
"""The added-mass, damping, lift and cross-term coefficients every vehicle has: what
:meth:`Vehicle.uncertainty` perturbs by default (the rigid body, restoring and actuator
coefficients are known far better)."""

STATE_NAMES: tuple[str, ...] = tuple(_core.VEHICLE_STATE_NAMES)
"""``("u", "w", "q", "theta", "z", "x")``."""
LINEAR_STATE_NAMES: tuple[str, ...] = STATE_NAMES[:5]
"""States of :meth:`Vehicle.linearize` (``x`` dropped: nothing depends on it)."""


class VehicleParameters(Mapping[str, float]):
    """The named, immutable parameter vector of a vehicle (SI units, radians).

    A read-only mapping ``name -> value`` in the core's order, with attribute access
    (``p.Z_ww``) and a provenance string per coefficient. Build one with
    :meth:`VehicleParameters.nominal` and change it with :meth:`replace`.

    Examples
    --------
    >>> from mares_ea.vehicle import VehicleParameters
    >>> p = VehicleParameters.nominal("remus100")
    >>> p.Z_uu_ds, p.provenance["Z_uu_ds"]
    (-9.64, 'Prestero: Z_uu_ds = -9.64 kg/(m rad) (stern-plane lift)')
    >>> p.replace(Z_uu_ds=-8.0).Z_uu_ds
    -8.0
    """

    __slots__ = ("_model", "_provenance", "_values")

    def __init__(self, model: str, values: Mapping[str, float], provenance: Mapping[str, str]):
        self._model = model
        self._values = dict(values)
        self._provenance = dict(provenance)

    @classmethod
    def nominal(cls, model: str) -> VehicleParameters:
        """The published or estimated values of ``model`` (``"mares"`` or ``"remus100"``)."""
        model = str(model)
        names, values, provenance, _, _ = _core.vehicle_model(model)
        return cls(
            model, dict(zip(names, values, strict=True)), dict(zip(names, provenance, strict=True))
        )

    @property
    def model(self) -> str:
        """The vehicle these parameters belong to."""
        return self._model

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names in the core's order (the order of :meth:`as_array`)."""
        return tuple(self._values)

    @property
    def provenance(self) -> dict[str, str]:
        """Where each value comes from (a copy)."""
        return dict(self._provenance)

    def as_array(self) -> NDArray[np.float64]:
        """Values in :attr:`names` order."""
        return np.array(list(self._values.values()), dtype=np.float64)

    def as_dict(self) -> dict[str, float]:
        return dict(self._values)

    def replace(self, **overrides: float) -> VehicleParameters:
        """A copy with some coefficients changed (SI units); their provenance becomes
        ``"override"``.

        Raises
        ------
        SimulationError
            If a name is not a parameter of this vehicle or a value is not a real number.
        """
        values = dict(self._values)
        provenance = dict(self._provenance)
        for name, value in overrides.items():
            if name not in values:
                raise SimulationError(
                    f"{name!r} is not a {self._model} parameter; the parameters are "
                    + ", ".join(values)
                )
            try:
                values[name] = to_float(value, name, SimulationError)
            except (TypeError, ValueError) as exc:
                if isinstance(exc, SimulationError):
                    raise
                raise SimulationError(f"parameter {name} must be a real number: {exc}") from None
            provenance[name] = f"override (nominal {self._values[name]!r})"
        return VehicleParameters(self._model, values, provenance)

    def __getattr__(self, name: str) -> float:
        # Slots are looked up before this; a private name here means an unset slot (e.g.
        # during unpickling), which must not recurse into ``_values``.
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(name) from None

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, VehicleParameters):
            return NotImplemented
        return self._model == other._model and self._values == other._values

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"VehicleParameters({self._model!r}, {self._values})"


@dataclass(frozen=True, eq=False)
class Trim:
    """A level-flight equilibrium at surge speed ``u0``: ``q = 0`` and ``z' = 0``.

    Attributes
    ----------
    u0 : float
        Surge speed, m/s.
    state : (6,) ndarray
        ``[u0, w, 0, theta, 0, 0]`` (depth and along-track position set to 0), read-only.
    inputs : (m,) ndarray
        The inputs that hold it, in the vehicle's input order, read-only.
    """

    u0: float
    state: NDArray[np.float64]
    inputs: NDArray[np.float64]


class VehiclePlant(LinearPlant):
    """A :class:`~mares_ea.LinearPlant` linearised about a trim: states ``u, w, q, theta,
    z`` are deviations from :attr:`trim`, inputs are deviations from ``trim.inputs``."""

    __slots__ = ("_trim",)

    def __init__(self, A: ArrayLike, B: ArrayLike, input_names: tuple[str, ...], trim: Trim):
        super().__init__(A, B, LINEAR_STATE_NAMES, input_names)
        self._trim = trim

    @property
    def trim(self) -> Trim:
        """The equilibrium the plant is linearised about."""
        return self._trim


def _vector(value: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        arr = np.ascontiguousarray(to_float(value, name, SimulationError, array=True))
    except (TypeError, ValueError) as exc:
        if isinstance(exc, SimulationError):
            raise
        raise SimulationError(f"{name} must be a real numeric vector: {exc}") from None
    if arr.ndim != 1:
        raise SimulationError(f"{name} must be 1-D, got shape {arr.shape}")
    return arr


def _readonly(values: Any) -> NDArray[np.float64]:
    arr = np.array(values, dtype=np.float64)
    arr.flags.writeable = False
    return arr


class Vehicle:
    """A nonlinear longitudinal AUV model.

    Parameters
    ----------
    model : {"mares", "remus100"}
        Which vehicle (see :mod:`mares_ea.vehicles`).
    parameters : VehicleParameters, optional
        Its coefficients; nominal by default.

    Raises
    ------
    SimulationError
        For an unknown model, parameters of another vehicle, or parameters the core refuses
        (non-finite, a non-positive mass, inertia or limit, a mass matrix that is not
        positive definite).

    Examples
    --------
    >>> from mares_ea import vehicles
    >>> remus = vehicles.remus100()
    >>> remus.input_names
    ('thrust', 'delta_s')
    >>> trim = remus.trim()
    >>> bool(abs(remus.dynamics(trim.state, trim.inputs)[:5]).max() < 1e-10)
    True
    >>> remus.linearize().state_names
    ('u', 'w', 'q', 'theta', 'z')
    """

    __slots__ = ("_core", "_input_names", "_nominal_speed", "_parameters")

    def __init__(self, model: str, parameters: VehicleParameters | None = None) -> None:
        if not isinstance(model, str):
            raise SimulationError(f"model must be a vehicle name, got {type(model).__name__}")
        if parameters is None:
            parameters = VehicleParameters.nominal(model)
        elif not isinstance(parameters, VehicleParameters):
            raise SimulationError(
                f"parameters must be VehicleParameters, got {type(parameters).__name__}"
            )
        elif parameters.model != model:
            raise SimulationError(
                f"these are {parameters.model} parameters; a {model} vehicle needs its own "
                f"(VehicleParameters.nominal({model!r}))"
            )
        _, _, _, input_names, speed = _core.vehicle_model(model)
        self._core = _core.Vehicle(model, list(parameters.as_array()))
        self._parameters = parameters
        self._input_names = tuple(input_names)
        self._nominal_speed = speed

    @property
    def name(self) -> str:
        return self._core.name

    @property
    def state_names(self) -> tuple[str, ...]:
        """``("u", "w", "q", "theta", "z", "x")``."""
        return STATE_NAMES

    @property
    def input_names(self) -> tuple[str, ...]:
        """MARES ``("X", "Z", "M")``; REMUS 100 ``("thrust", "delta_s")``."""
        return self._input_names

    @property
    def parameters(self) -> VehicleParameters:
        return self._parameters

    @property
    def nominal_speed(self) -> float:
        """Default trim speed, m/s (MARES 1.0, the paper's ``u0``; REMUS 100 1.54)."""
        return self._nominal_speed

    @property
    def input_limits(self) -> NDArray[np.float64]:
        """Symmetric bounds ``|input_j| <= limit_j`` (MARES: the generalised-force box of the
        four 10 N thrusters; the thruster allocation itself is tighter)."""
        return _readonly(self._core.input_limits)

    def with_parameters(self, **overrides: float) -> Vehicle:
        """The same vehicle with some coefficients changed (see
        :meth:`VehicleParameters.replace`)."""
        return Vehicle(self.name, self._parameters.replace(**overrides))

    def dynamics(self, state: ArrayLike, inputs: ArrayLike) -> NDArray[np.float64]:
        """The time derivative ``f(x, u)`` of the 6 states.

        Parameters
        ----------
        state : (6,) array_like
            ``[u, w, q, theta, z, x]`` (m/s, m/s, rad/s, rad, m, m).
        inputs : (m,) array_like
            In :attr:`input_names` order.

        Raises
        ------
        SimulationError
            On a wrong length or a non-finite entry.
        """
        return self._core.dynamics(_vector(state, "state"), _vector(inputs, "inputs"))

    def jacobian(
        self, state: ArrayLike, inputs: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The analytic Jacobian ``(df/dx (6, 6), df/du (6, m))`` at ``(state, inputs)``."""
        return self._core.jacobian(_vector(state, "state"), _vector(inputs, "inputs"))

    def _speed(self, u0: float | None) -> float:
        return self._nominal_speed if u0 is None else to_float(u0, "u0", SimulationError)

    def trim(self, u0: float | None = None) -> Trim:
        """Level flight at surge speed ``u0`` (m/s; default :attr:`nominal_speed`).

        MARES holds any attitude with its thrusters and trims level (``w = theta = 0``);
        REMUS 100 solves for ``thrust``, ``delta_s``, ``w`` and ``theta``.

        Raises
        ------
        SimulationError
            When no trim is found, or it needs an input beyond :attr:`input_limits` (the
            message names it).
        """
        state, inputs = self._core.trim(self._speed(u0))
        return Trim(float(state[0]), _readonly(state), _readonly(inputs))

    def linearize(self, u0: float | None = None) -> VehiclePlant:
        """The linearisation about :meth:`trim` at ``u0`` (m/s; default
        :attr:`nominal_speed`): states ``u, w, q, theta, z`` and the vehicle's inputs, all
        deviations from the trim (attached as ``.trim``).

        Its kinematic row is ``z' = w - u0 theta`` (Fossen's sign, NED).
        """
        speed = self._speed(u0)
        A, B = self._core.linearize(speed)
        return VehiclePlant(A, B, self._input_names, self.trim(speed))

    def uncertainty(
        self,
        relative: float = 0.2,
        parameters: Sequence[str] | None = None,
        **distributions: Distribution | float,
    ) -> Uncertainty:
        """Uncertainty over this vehicle's coefficients, for
        ``monte_carlo(design, ..., truth=vehicle)``.

        Parameters
        ----------
        relative : float, default 0.2
            Uniform ``+/- relative`` (0 to 1) on each of ``parameters``.
        parameters : sequence of str, optional
            The coefficients so perturbed; default :data:`HYDRODYNAMIC_PARAMETERS` (added
            mass, damping, lift and cross terms; not the rigid body, restoring or actuator
            ones). Coefficients that are zero stay zero.
        **distributions : Distribution or float
            Any coefficient's own distribution (or relative spread), overriding the above.

        Examples
        --------
        >>> from mares_ea import vehicles
        >>> unc = vehicles.mares().uncertainty(0.2, Z_ww=0.5)
        >>> unc.distributions["Z_ww"], unc.distributions["m"]
        (Uniform(low=-253.6875, high=-84.5625), Fixed(value=32.0))
        """
        from .montecarlo import Uncertainty, relative_spread

        names = HYDRODYNAMIC_PARAMETERS if parameters is None else tuple(parameters)
        spread = relative_spread(relative)
        given: dict[str, Distribution | float] = dict.fromkeys(names, spread)
        given.update(distributions)
        return Uncertainty(
            given,
            model="vehicle",
            names=self._parameters.names,
            nominal=self._parameters.as_array(),
            vehicle=self.name,
        )

    def __repr__(self) -> str:
        return f"Vehicle({self.name!r})"


@dataclass(frozen=True)
class TruthMapping:
    """A controller designed on a linear plant, mapped onto a vehicle's states and trim: how
    :func:`mares_ea.simulate` and :func:`mares_ea.bottom.follow` fly a design with
    ``truth=vehicle``. Build it with :meth:`of`.

    Attributes
    ----------
    vehicle : Vehicle
    trim : Trim
        The operating point the controller's deviations are taken from.
    states : tuple of int
        The vehicle state index of each of the plant's own (non-integrator) states.
    integrators : tuple of str
        Names of the controller's integrator states, which follow the plant's.
    """

    vehicle: Vehicle
    trim: Trim
    states: tuple[int, ...]
    integrators: tuple[str, ...]

    @classmethod
    def of(
        cls,
        plant: LinearPlant,
        vehicle: Vehicle | None,
        trim: Trim | None = None,
        *,
        error: type[ValueError] = SimulationError,
    ) -> TruthMapping | None:
        """Match ``plant``'s states (those of its base plant, before integrators) to
        ``vehicle``'s by name; None without a vehicle (the run is on the linear plant).

        ``trim`` defaults to the one the plant was linearised at (``plant.trim``, set by
        :meth:`Vehicle.linearize`), else ``vehicle.trim()`` at its nominal speed.

        Raises
        ------
        error
            (``SimulationError`` unless given) When a plant state is not a vehicle state,
            the plant's inputs are not the vehicle's, or a ``trim`` is given without a
            vehicle (a linear run has no operating point to take it from).
        """
        if vehicle is None:
            if trim is not None:
                raise error(
                    "trim is the operating point of a truth model and needs truth=vehicle; "
                    "a run on the linear plant starts from its linearisation point (drop trim, "
                    "or pass truth)"
                )
            return None
        if not isinstance(vehicle, Vehicle):
            raise error(
                f"truth must be a Vehicle (mares_ea.vehicles.mares(), say), got "
                f"{type(vehicle).__name__}"
            )
        base = plant.base if plant.base is not None else plant
        names = vehicle.state_names
        missing = [s for s in base.state_names if s not in names]
        if missing:
            raise error(
                f"the plant's states {missing} are not states of the truth model "
                f"({', '.join(names)}); name the plant's states after the vehicle's"
            )
        if tuple(plant.input_names) != tuple(vehicle.input_names):
            raise error(
                f"the plant's inputs {list(plant.input_names)} are not the truth model's "
                f"{list(vehicle.input_names)}"
            )
        if trim is None:
            trim = getattr(base, "trim", None) or vehicle.trim()
        states = tuple(names.index(s) for s in base.state_names)
        return cls(vehicle, trim, states, tuple(plant.state_names[len(states) :]))

    def binding(self) -> tuple[Any, list[float], list[float], list[int]]:
        """The core's truth description ``(vehicle, trim state, trim inputs, states)``."""
        return (
            self.vehicle._core,
            self.trim.state.tolist(),
            self.trim.inputs.tolist(),
            list(self.states),
        )

    @property
    def state_names(self) -> tuple[str, ...]:
        """The recorded states: the vehicle's, then the integrators."""
        return tuple(self.vehicle.state_names) + self.integrators

    def controller_state(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """The controller's states (deviations, integrators) from recorded vehicle states."""
        nt = len(self.vehicle.state_names)
        idx = list(self.states)
        return np.hstack([x[:, idx] - self.trim.state[idx], x[:, nt:]])
