"""The controller interface (paper Sec. 3.2 and 4): every leg-force controller is a
``LegController`` with the same named ports, so that any of them, or a user's own, swaps into
the same closed-loop Diagram.

Errors: e1 = r - r_g, e2 = ṙ - ṙ_g. Forces f (N) extend the legs when positive.
"""

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from gsp_drake.errors import DivergenceError
from gsp_drake.model.dynamics import LegSpaceTerms


def per_leg(default):
    """A controller parameter with one value per leg (a number is given to all six)."""
    return dataclasses.field(default=default, metadata={"per_leg": True})


def fixed(default):
    """A controller setting fixed when the controller is built (not a Context parameter)."""
    return dataclasses.field(default=default, metadata={"fixed": True})


def check_nonnegative(**values):
    for name, value in values.items():
        value = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(value)) or np.any(value < 0):
            raise ValueError(f"{name} must be finite and >= 0, got {value}")


def check_positive(**values):
    for name, value in values.items():
        value = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(value)) or np.any(value <= 0):
            raise ValueError(f"{name} must be finite and > 0, got {value}")


class ControllerParameters:
    """Base of a controller's parameter dataclass: numeric fields become one numeric parameter
    vector in the Context (``per_leg`` fields take six slots), ``fixed`` fields stay with the
    system. Subclasses are dataclasses and implement ``validate`` (ValueError naming the
    field)."""

    def validate(self):
        pass

    @classmethod
    def numeric_fields(cls):
        return [f for f in dataclasses.fields(cls) if not f.metadata.get("fixed")]

    @classmethod
    def names(cls):
        return [f.name for f in cls.numeric_fields()]

    def to_vector(self):
        values = []
        for f in self.numeric_fields():
            value = getattr(self, f.name)
            if f.metadata.get("per_leg"):
                array = np.broadcast_to(np.asarray(value, dtype=float), (6,)) \
                    if np.ndim(value) == 0 else np.asarray(value, dtype=float)
                if array.shape != (6,):
                    raise ValueError(f"{f.name} must be one value or six, got {value}")
                values.extend(array.tolist())
            else:
                values.append(float(value))
        return np.array(values)

    def from_vector(self, vector):
        """A copy of these parameters with the numeric fields read from ``vector``."""
        changes, k = {}, 0
        for f in self.numeric_fields():
            if f.metadata.get("per_leg"):
                changes[f.name] = [float(v) for v in vector[k:k + 6]]
                k += 6
            else:
                kind = type(getattr(self, f.name))
                changes[f.name] = kind(vector[k]) if kind in (int, float) else float(vector[k])
                k += 1
        return dataclasses.replace(self, **changes)


class LegController(LeafSystem):
    """Base class of the leg-force controllers: declares the shared ports; a subclass
    implements ``forces(context, e1, e2)`` and returns six forces (N).

    In ``forces``, ``self.dynamics(context)`` gives the nominal model (``LegSpaceTerms``: A0,
    B0 ṙ, C0) for a controller with ``uses_model = True``; the input ports are attributes
    (``self.desired_leg_accelerations_input`` ...). A controller with a ``parameters`` dataclass
    (a ``ControllerParameters``) keeps it in the Context: ``parameter_vector(context)`` in
    ``forces``, ``set_parameters(context, kp=...)`` between runs, so that one Diagram serves runs
    with other gains.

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

    def __init__(self, parameters=None):
        super().__init__()
        self.parameters = parameters
        self._parameter_index = None
        if parameters is not None:
            parameters.validate()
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

    def bind_time_step(self, time_step):
        """Called by ``build_closed_loop`` with the loop's time step before the Diagram is
        built (a controller with periodic updates declares them here)."""

    def errors(self, context):
        e1 = self.leg_lengths_input.Eval(context) - self.desired_leg_lengths_input.Eval(context)
        e2 = self.leg_velocities_input.Eval(context) - \
            self.desired_leg_velocities_input.Eval(context)
        return e1, e2

    def dynamics(self, context):
        """The nominal model at the estimated state (``LegSpaceTerms``)."""
        return self.leg_space_dynamics_input.Eval(context)

    def parameter_vector(self, context):
        """The numeric parameters in ``context``, in the order of ``parameters``' fields."""
        return context.get_numeric_parameter(self._parameter_index).value()

    def get_parameters(self, root_context):
        """The parameters dataclass as held in the Diagram's ``root_context``."""
        self._require_parameters()
        own = self.GetMyContextFromRoot(root_context)
        return self.parameters.from_vector(self.parameter_vector(own))

    def set_parameters(self, root_context, **changes):
        """Changes parameters in the Diagram's ``root_context`` (e.g.
        ``set_parameters(context, kp=800.0)``) after validating them; ValueError names an
        unknown or bad one."""
        self._require_parameters()
        known = type(self.parameters).names()
        unknown = sorted(set(changes) - set(known))
        if unknown:
            raise ValueError(f"{type(self).__name__} has no parameter {unknown[0]!r}: its "
                             f"parameters are {known}")
        new = dataclasses.replace(self.get_parameters(root_context), **changes)
        new.validate()
        own = self.GetMyMutableContextFromRoot(root_context)
        own.get_mutable_numeric_parameter(self._parameter_index).SetFromVector(
            new.to_vector())

    def _require_parameters(self):
        if self._parameter_index is None:
            raise ValueError(f"{type(self).__name__} has no Context parameters")

    def _calc_forces(self, context, output):
        e1, e2 = self.errors(context)
        f = self.forces(context, e1, e2)
        if not math.isfinite(f.sum()):
            raise DivergenceError(f"{type(self).__name__}: the controller's leg_forces are not "
                           f"finite at t = {context.get_time():.4f} s: {f}",
                           context.get_time(), "leg_forces")
        output.SetFromVector(f)

    def forces(self, context, e1, e2):
        raise NotImplementedError
