"""The controller interface (paper Sec. 3.2 and 4): every leg-force controller is a
``LegController`` with the same named ports, so that any of them, or a user's own, swaps into
the same closed-loop Diagram.

Errors: e1 = r - r_g, e2 = ṙ - ṙ_g. Forces f (N) extend the legs when positive.
"""

import dataclasses
import math
import types
from collections.abc import Callable, Iterable, Mapping
from typing import Any, ClassVar

import numpy as np
from numba import njit
from numpy.typing import ArrayLike
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiscreteStateIndex,
    DiscreteValues,
    EventStatus,
    LeafSystem,
)

from gsp_drake.errors import ControllerFailure, DivergenceError, described, shorten
from gsp_drake.model.dynamics import LegSpaceTerms


@njit(cache=True)
def next_sample_errors(r: np.ndarray, r_dot: np.ndarray, r_g: np.ndarray, r_dot_g: np.ndarray,
                       r_ddot_g: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """(e1, e2) of the legs ``r``, ``r_dot`` against the desired sample advanced by ``period``
    (its Taylor polynomial), compiled: ``LegController.next_errors``."""
    half_h2 = 0.5 * period * period
    e1 = np.empty(6)
    e2 = np.empty(6)
    for i in range(6):
        e1[i] = r[i] - (r_g[i] + period * r_dot_g[i] + half_h2 * r_ddot_g[i])
        e2[i] = r_dot[i] - (r_dot_g[i] + period * r_ddot_g[i])
    return e1, e2


def per_leg(default: Any) -> Any:
    """A controller parameter with one value per leg (a number is given to all six)."""
    return dataclasses.field(default=default, metadata={"per_leg": True})


def fixed(default: Any) -> Any:
    """A controller setting fixed when the controller is built (not a Context parameter)."""
    return dataclasses.field(default=default, metadata={"fixed": True})


def as_numbers(name: str, value: Any) -> np.ndarray:
    """``value`` as a float array; ValueError naming ``name`` for text, None or booleans
    (``True`` is not a gain)."""
    flat = value if isinstance(value, (list, tuple, np.ndarray)) else [value]
    if any(isinstance(v, (bool, np.bool_)) for v in np.ravel(np.asarray(flat, dtype=object))):
        raise ValueError(f"{name} must be a number, got {shorten(value)}")
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {shorten(value)}") from None


def check_nonnegative(**values: Any) -> None:
    """ValueError naming the first of ``values`` (name=value) that is not finite and >= 0."""
    for name, value in values.items():
        value = as_numbers(name, value)
        if not np.all(np.isfinite(value)) or np.any(value < 0):
            raise ValueError(f"{name} must be finite and >= 0, got {value}")


def check_positive(**values: Any) -> None:
    """ValueError naming the first of ``values`` (name=value) that is not finite and > 0."""
    for name, value in values.items():
        value = as_numbers(name, value)
        if not np.all(np.isfinite(value)) or np.any(value <= 0):
            raise ValueError(f"{name} must be finite and > 0, got {value}")


class ControllerParameters:
    """Base of a controller's parameter dataclass: numeric fields become one numeric parameter
    vector in the Context (``per_leg`` fields take six slots), ``fixed`` fields stay with the
    system. Subclasses are dataclasses and implement ``validate`` (ValueError naming the
    field).

    A law reads the vector by name, never by position: ``slots()`` maps each numeric field to
    its place in the vector, derived from the fields once per class, so a field added anywhere
    moves no other parameter; ``slot_index`` gives a compiled kernel the places it needs."""

    # What a subclass's @dataclass sets: the type checker then takes every subclass for a
    # dataclass (dataclasses.fields, dataclasses.replace).
    __dataclass_fields__: ClassVar[dict[str, dataclasses.Field[Any]]]

    def validate(self) -> None:
        """Checks the values (a subclass does; the base accepts anything).

        Raises:
            ValueError: naming the field and its value.
        """

    @classmethod
    def numeric_fields(cls) -> list[dataclasses.Field[Any]]:
        """The dataclass fields held in the Context (every field not marked ``fixed``).

        Returns:
            The fields, in declaration order.
        """
        return [f for f in dataclasses.fields(cls) if not f.metadata.get("fixed")]

    @classmethod
    def names(cls) -> list[str]:
        """The names of ``numeric_fields``.

        Returns:
            Field names, in declaration order.
        """
        return [f.name for f in cls.numeric_fields()]

    @classmethod
    def slots(cls) -> Mapping[str, int | slice]:
        """Each numeric field's place in the parameter vector.

        Computed from the fields once per class.

        Returns:
            A read-only mapping of field name to an index, or to a slice of six for a
            ``per_leg`` field.
        """
        slots = _SLOTS.get(cls)
        if slots is None:
            found: dict[str, int | slice] = {}
            k = 0
            for f in cls.numeric_fields():
                if f.metadata.get("per_leg"):
                    found[f.name] = slice(k, k + 6)
                    k += 6
                else:
                    found[f.name] = k
                    k += 1
            slots = _SLOTS[cls] = types.MappingProxyType(found)
        return slots

    @classmethod
    def slot_index(cls, *names: str, per_leg: Iterable[str] = ()) -> np.ndarray:
        """The places of ``names`` in the vector, for a compiled law.

        Args:
            *names: numeric fields, in the order the law reads them.
            per_leg: the fields among ``names`` the law reads six values of.

        Returns:
            An int64 array: each name's index (a per-leg field: its first of six), so the law
            reads ``parameters[index[i]]``.

        Raises:
            ValueError: a name is not a numeric field of ``cls``, or is per-leg where the law
                reads one value (or the reverse).
        """
        slots, per_leg = cls.slots(), set(per_leg)
        index = []
        for name in names:
            if name not in slots:
                raise ValueError(f"{cls.__name__} has no numeric parameter {name!r}: its "
                                 f"numeric parameters are {list(slots)}")
            slot = slots[name]
            if isinstance(slot, slice) != (name in per_leg):
                kind = "six values (per_leg)" if name in per_leg else "one value"
                raise ValueError(f"{cls.__name__}.{name}: the law reads {kind} there")
            index.append(slot.start if isinstance(slot, slice) else slot)
        return np.array(index, dtype=np.int64)

    def to_vector(self) -> np.ndarray:
        """The numeric fields as the Context's parameter vector (``slots`` says where).

        Returns:
            A float array; a ``per_leg`` field given as one number takes six equal slots.

        Raises:
            ValueError: a per-leg field is neither one value nor six, or a field is not a
                number.
        """
        values: list[float] = []
        for f in self.numeric_fields():
            value = getattr(self, f.name)
            if f.metadata.get("per_leg"):
                array = np.broadcast_to(np.asarray(value, dtype=float), (6,)) \
                    if np.ndim(value) == 0 else np.asarray(value, dtype=float)
                if array.shape != (6,):
                    raise ValueError(f"{f.name} must be one value or six, got {value}")
                values.extend(array.tolist())
            else:
                number = as_numbers(f.name, value)
                if number.ndim:
                    raise ValueError(f"{f.name} must be one number, got {shorten(value)}")
                values.append(float(number))
        return np.array(values)

    def from_vector(self, vector: np.ndarray) -> "ControllerParameters":
        """A copy of these parameters with the numeric fields read from ``vector``.

        Args:
            vector: a parameter vector, as ``to_vector`` makes it.

        Returns:
            A new dataclass of the same type (the ``fixed`` fields kept).
        """
        changes: dict[str, Any] = {}
        slots = self.slots()
        for f in self.numeric_fields():
            slot = slots[f.name]
            if isinstance(slot, slice):
                changes[f.name] = [float(v) for v in vector[slot]]
            else:
                kind = type(getattr(self, f.name))
                changes[f.name] = kind(vector[slot]) if kind in (int, float) \
                    else float(vector[slot])
        return dataclasses.replace(self, **changes)


_SLOTS: dict[type, Mapping[str, int | slice]] = {}  # ControllerParameters.slots, per class


def _one_line(array: ArrayLike) -> str:
    """Six forces on one line, as a list (numpy's print wraps and pads)."""
    return f"[{', '.join(f'{v:.6g}' for v in np.ravel(array))}]"


_FLOAT64 = np.dtype(float)  # the dtype of a law's forces that need no conversion
_SIX = (6,)


class LegController(LeafSystem):
    """Base class of the leg-force controllers: declares the shared ports; a subclass
    implements ``forces(context, e1, e2)`` and returns six forces (N).

    In ``forces``, ``self.dynamics(context)`` gives the nominal model (``LegSpaceTerms``: A0,
    B0 ṙ, C0) for a controller with ``uses_model = True``; the input ports are attributes
    (``self.desired_leg_accelerations_input`` ...). A controller with a ``parameters`` dataclass
    (a ``ControllerParameters``) keeps it in the Context: ``parameter_vector(context)`` in
    ``forces``, read by name through ``self.slots`` (``p[self.slots["kp"]]``; a compiled law
    takes ``slot_index``'s places), ``set_parameters(context, kp=...)`` between runs, so that
    one Diagram serves runs with other gains.

    Args:
        parameters: the controller's parameters dataclass, held in the Context; None: no
            Context parameters.

    Raises:
        ValueError: ``parameters.validate`` refuses them.

    .. pydrake_system::

        name: LegController
        input_ports:
        - leg_lengths
        - leg_velocities
        - desired_leg_lengths
        - desired_leg_velocities
        - desired_leg_accelerations
        - leg_space_dynamics
        output_ports:
        - leg_forces
    """

    uses_model = True  # False: the closed loop leaves out the FK estimator and the model
    registry_name: str | None = None  # the reference the registry built it by (failures say)
    _status_period: float | None = None  # the loop's time step (bind_loop): failures' status

    def __init__(self, parameters: ControllerParameters | None = None) -> None:
        super().__init__()
        self.parameters = parameters
        self._parameter_index: int | None = None
        # name -> place in parameter_vector
        self.slots: Mapping[str, int | slice] = types.MappingProxyType({})
        if parameters is not None:
            parameters.validate()
            self.slots = type(parameters).slots()
            self._parameter_index = self.DeclareNumericParameter(
                BasicVector(parameters.to_vector()))
        self.leg_lengths_input = self.DeclareVectorInputPort("leg_lengths", 6)
        self.leg_velocities_input = self.DeclareVectorInputPort("leg_velocities", 6)
        self.desired_leg_lengths_input = self.DeclareVectorInputPort("desired_leg_lengths", 6)
        self.desired_leg_velocities_input = self.DeclareVectorInputPort(
            "desired_leg_velocities", 6)
        self.desired_leg_accelerations_input = self.DeclareVectorInputPort(
            "desired_leg_accelerations", 6)
        self.leg_space_dynamics_input = self.DeclareAbstractInputPort(
            "leg_space_dynamics", AbstractValue.Make(LegSpaceTerms(
                A=np.eye(6), B_rdot=np.zeros(6), C=np.zeros(6))))
        self.leg_forces_output = self.DeclareVectorOutputPort(
            "leg_forces", 6, self._calc_forces, prerequisites_of_calc={self.all_sources_ticket()})

    def bind_loop(self, time_step: float) -> None:
        """What the closed loop calls when it adds the controller to its controller stack.

        Notes the time step (a ``ControllerFailure`` names the status, round(t / time_step)),
        then calls ``bind_time_step``, which a subclass overrides.

        Args:
            time_step: the loop's period (s).
        """
        self._status_period = float(time_step)
        self.bind_time_step(time_step)

    def bind_time_step(self, time_step: float) -> None:
        """Called with the loop's time step before the Diagram is built.

        The closed loop calls it when it adds the controller to its controller stack; a
        controller with periodic updates declares them here.

        Args:
            time_step: the loop's period (s).
        """

    def errors(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """The leg errors at ``context``'s time.

        Args:
            context: the controller's own Context.

        Returns:
            (e1, e2) = (r - r_g, ṙ - ṙ_g), six each (m, m/s).
        """
        e1 = self.leg_lengths_input.Eval(context) - self.desired_leg_lengths_input.Eval(context)
        e2 = self.leg_velocities_input.Eval(context) - \
            self.desired_leg_velocities_input.Eval(context)
        return e1, e2

    def next_errors(self, context: Context, period: float) -> tuple[np.ndarray, np.ndarray]:
        """The errors of the next sample, as a periodic update at t_n needs them.

        In the closed loop Drake advances the discrete plant (an unrestricted update) before
        the other discrete updates of the same t_n, so an update reads the legs of t_(n+1)
        against the desired sample of t_n. Here that sample is advanced by ``period`` through
        its Taylor polynomial (error <= jerk h³/6, ~1e-9 m in the shipped cases); an integral
        of ``errors`` instead would hold the legs one step behind the trajectory
        (e1 = -h ṙ_g).

        Args:
            context: the controller's own Context.
            period: how far to advance the desired sample (s): the update's period.

        Returns:
            (e1, e2), six each (m, m/s).
        """
        return next_sample_errors(
            self.leg_lengths_input.Eval(context), self.leg_velocities_input.Eval(context),
            self.desired_leg_lengths_input.Eval(context),
            self.desired_leg_velocities_input.Eval(context),
            self.desired_leg_accelerations_input.Eval(context), period)

    def dynamics(self, context: Context) -> LegSpaceTerms:
        """The nominal model at the estimated state.

        Args:
            context: the controller's own Context.

        Returns:
            A0, B0 ṙ and C0 of the leg-space model (from the ``leg_space_dynamics`` port).
        """
        return self.leg_space_dynamics_input.Eval(context)

    def parameter_vector(self, context: Context) -> np.ndarray:
        """The numeric parameters held in ``context``.

        Args:
            context: the controller's own Context.

        Returns:
            The parameter vector; read it through ``self.slots``, never by position.
        """
        return context.get_numeric_parameter(self._parameter_index).value()

    def get_parameters(self, root_context: Context) -> ControllerParameters:
        """The parameters dataclass as held in the Diagram's ``root_context``.

        Args:
            root_context: the Context of the Diagram that holds this controller.

        Returns:
            A new parameters dataclass with the Context's values.

        Raises:
            ValueError: the controller has no Context parameters.
        """
        parameters = self._require_parameters()
        own = self.GetMyContextFromRoot(root_context)
        return parameters.from_vector(self.parameter_vector(own))

    def set_parameters(self, root_context: Context, **changes: float | list[float]) -> None:
        """Changes parameters in the Diagram's ``root_context``, after validating them.

        Example: ``controller.set_parameters(context, kp=800.0)``.

        Args:
            root_context: the Context of the Diagram that holds this controller.
            **changes: parameter name -> its new value (six values for a per-leg one).

        Raises:
            ValueError: naming an unknown parameter or a bad value.
        """
        known = type(self._require_parameters()).names()
        unknown = sorted(set(changes) - set(known))
        if unknown:
            raise ValueError(f"{type(self).__name__} has no parameter {unknown[0]!r}: its "
                             f"parameters are {known}")
        new = dataclasses.replace(self.get_parameters(root_context), **changes)
        new.validate()
        own = self.GetMyMutableContextFromRoot(root_context)
        own.get_mutable_numeric_parameter(self._parameter_index).SetFromVector(
            new.to_vector())

    def _require_parameters(self) -> ControllerParameters:
        """The parameters dataclass; ValueError if the controller has none."""
        if self._parameter_index is None or self.parameters is None:
            raise ValueError(f"{type(self).__name__} has no Context parameters")
        return self.parameters

    def _calc_forces(self, context: Context, output: BasicVector) -> None:
        e1, e2 = self.errors(context)
        try:
            f = self.forces(context, e1, e2)
        except (DivergenceError, ControllerFailure):  # an input's (the estimator's), or ours
            raise
        except Exception as error:
            raise self._failure(context, described(error)) from error
        # Every step: a float64 array of six (the shipped laws' forces) goes straight on;
        # anything else is converted or refused (_six_forces). One sum checks finiteness.
        if f.__class__ is not np.ndarray or f.shape != _SIX or f.dtype != _FLOAT64:
            f = self._six_forces(context, f)
        if not math.isfinite(f.sum()):
            self._non_finite(context, f, e1, e2)
        output.SetFromVector(f)

    def _failure(self, context: Context, problem: str) -> ControllerFailure:
        """The ``ControllerFailure`` of ``problem`` at ``context``'s time."""
        t = context.get_time()
        period = self._status_period
        return ControllerFailure(self.registry_name or type(self).__name__,
                                 None if period is None else round(t / period), t, problem)

    def _six_forces(self, context: Context, f: Any) -> np.ndarray:
        """``forces``' result as a float array of six, or a ``ControllerFailure`` saying what
        it was instead."""
        try:
            raw = np.asarray(f)
        except Exception:  # a sequence numpy cannot make an array of (ragged, ...)
            raw = None
        if raw is None or raw.dtype.kind not in "iuf":
            raise self._failure(context, f"returned {shorten(f)}, expected 6 forces (numbers)")
        if raw.shape != _SIX:
            got = f"{raw.shape[0]} forces" if raw.ndim == 1 else \
                f"one number ({shorten(f)})" if raw.ndim == 0 else \
                f"forces of shape {raw.shape}"
            raise self._failure(context, f"returned {got}, expected 6")
        return raw.astype(float, copy=False)

    def _non_finite(self, context: Context, f: np.ndarray, e1: np.ndarray, e2: np.ndarray) -> None:
        """Forces whose sum is not finite: a divergence if the inputs were not finite either
        (a dropped sensor's NaN passed through), else the controller's failure. (A sum that
        overflowed of six finite forces passes.)"""
        if np.isfinite(f).all():
            return
        inputs = [e1, e2]
        if self.desired_leg_accelerations_input.HasValue(context):
            inputs.append(self.desired_leg_accelerations_input.Eval(context))
        if self.leg_space_dynamics_input.HasValue(context):
            terms = self.dynamics(context)
            inputs += [terms.A, terms.B_rdot, terms.C]
        if all(np.isfinite(np.asarray(v, dtype=float)).all() for v in inputs):
            raise self._failure(context, f"returned non-finite forces {_one_line(f)}")
        raise DivergenceError(f"{type(self).__name__}: the controller's leg_forces are not "
                              f"finite at t = {context.get_time():.4f} s: {_one_line(f)}",
                              context.get_time(), "leg_forces")

    def forces(self, context: Context, e1: np.ndarray, e2: np.ndarray) -> np.ndarray:
        """The control law: what a subclass implements.

        Args:
            context: the controller's own Context (its ports, parameters and state).
            e1: r - r_g, the six leg-length errors (m).
            e2: ṙ - ṙ_g, the six leg-velocity errors (m/s).

        Returns:
            The six leg forces (N, positive extends the leg): six finite numbers (an array,
            or a list). Anything else, or an exception here, raises ``ControllerFailure``
            naming the controller and the step; a non-finite force from non-finite inputs (a
            dropped sensor's NaN) stops the run as diverged instead.
        """
        raise NotImplementedError


class PeriodicLegController(LegController):
    """A ``LegController`` with discrete state (integrals, adapted gains) updated every
    ``period`` s by ``_update`` and set at initialization by ``_initialize`` (every run starts
    from the Context's values); ``period=None`` takes the closed loop's time step
    (``bind_time_step``)."""

    def _declare_periodic_state(self, initial: np.ndarray, period: float | None
                                ) -> DiscreteStateIndex:
        """Declares the state (``initial``) and its events; returns the state's index."""
        if period is not None:
            check_positive(period=period)
        self.period: float | None = None  # set when the update is declared
        self._state = self.DeclareDiscreteState(BasicVector(initial))
        self.DeclareInitializationDiscreteUpdateEvent(self._guarded_initialize)
        if period is not None:
            self._declare_update(float(period))
        return self._state

    def bind_time_step(self, time_step: float) -> None:
        """Declares the update at the loop's time step if no ``period`` was given."""
        if self.period is None:
            self._declare_update(float(time_step))

    def _declare_update(self, period: float) -> None:
        self.period = period
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._guarded_update)

    def _guarded_update(self, context: Context, discrete_state: DiscreteValues
                        ) -> EventStatus | None:
        return self._guarded(self._update, "update", context, discrete_state)

    def _guarded_initialize(self, context: Context, discrete_state: DiscreteValues
                            ) -> EventStatus | None:
        return self._guarded(self._initialize, "initialization", context, discrete_state)

    def _guarded(self, method: Callable[[Context, DiscreteValues], EventStatus | None], what: str,
                 context: Context, discrete_state: DiscreteValues) -> EventStatus | None:
        """``method`` (the subclass's update or initialization), its errors a
        ``ControllerFailure`` naming ``what`` (an input's divergence passes)."""
        try:
            return method(context, discrete_state)
        except (DivergenceError, ControllerFailure):
            raise
        except Exception as error:
            raise self._failure(context, f"in its {what}: {described(error)}") from error

    def _initialize(self, context: Context, discrete_state: DiscreteValues) -> EventStatus | None:
        raise NotImplementedError

    def _update(self, context: Context, discrete_state: DiscreteValues) -> EventStatus | None:
        raise NotImplementedError
