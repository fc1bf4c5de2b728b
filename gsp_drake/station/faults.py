"""The systems of a scenario's sensor and actuator faults, and what a kind of fault is to
them: a sensor fault (``SensorFault``) changes what the leg encoders report, inside one
discrete-time system (``LegSensorFaults``); an actuation fault (``ActuationFault``) is a
system of its own between the command and the drives (``FailedLeg``, or a Drake primitive).
The kinds themselves, one dataclass each with its checks, and the ``faults:`` section they
come from are ``gsp_drake.station.faults_config``. Only a scenario with faults gets them: the
fault-free loop is unchanged."""

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import numpy as np
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiagramBuilder,
    InputPort,
    LeafSystem,
    OutputPort,
)
from pydrake.systems.primitives import RandomSource


class LegSensorFaults(LeafSystem):
    """What faulty leg encoders report: the true leg lengths with each of ``faults`` (sensor
    faults, their ``measure`` in order: seeded Gaussian noise, quantization, one leg stuck or
    dropped (NaN) from a time on), and the lengths and velocities delayed by whole steps (the
    faults' ``delay_steps``).

    A discrete-time system: every step its update pushes the step's measurement into a buffer
    of ``sensor_delay_steps + 1`` entries (state), and its outputs are the oldest entry (state
    output ports). The update at t_k reads the plant at t_(k+1), so with no delay the outputs
    at t_k are the measurement of t_k. The noise is ``sensor_noise_std`` times the ``noise``
    input: standard normal samples of Drake's ``RandomSource``, one per step, drawn from the
    Diagram's random Context (``ClosedLoop.default_context`` seeds it with the scenario's
    ``random_seed``); ``DiscreteTimeDelay`` starts from zeros, which are no leg lengths, hence
    the buffer here.

    .. pydrake_system::

        name: LegSensorFaults
        input_ports:
        - leg_lengths
        - leg_velocities
        - noise
        output_ports:
        - measured_leg_lengths
        - measured_leg_velocities
    """

    def __init__(self, faults: Sequence["SensorFault"], time_step: float,
                 initial_lengths: np.ndarray) -> None:
        super().__init__()
        self.faults = list(faults)
        self._h = float(time_step)
        self._depth = 1 + sum(f.delay_steps for f in self.faults)
        self.leg_lengths_input = self.DeclareVectorInputPort("leg_lengths", 6)
        self.leg_velocities_input = self.DeclareVectorInputPort("leg_velocities", 6)
        # Standard normal samples, one per step (Drake's RandomSource, seeded by the Diagram's
        # random Context); zeros without noise.
        self.noise_input = self.DeclareVectorInputPort("noise", 6)
        initial = np.tile(np.concatenate([initial_lengths, np.zeros(6)]), self._depth)
        self._buffer = self.DeclareDiscreteState(BasicVector(initial))
        self._oldest_lengths = self.DeclareDiscreteState(BasicVector(initial_lengths.copy()))
        self._oldest_velocities = self.DeclareDiscreteState(BasicVector(np.zeros(6)))
        self._stuck = self.DeclareDiscreteState(BasicVector(np.full(6, np.nan)))
        self.measured_leg_lengths_output = self.DeclareStateOutputPort(
            "measured_leg_lengths", self._oldest_lengths)
        self.measured_leg_velocities_output = self.DeclareStateOutputPort(
            "measured_leg_velocities", self._oldest_velocities)
        self.DeclareInitializationDiscreteUpdateEvent(self._first)
        self.DeclarePeriodicDiscreteUpdateEvent(self._h, 0.0, self._update)

    def _measure(self, context: Context, step: int, stuck: np.ndarray) -> np.ndarray:
        r = self.leg_lengths_input.Eval(context)
        reading = SensorStep(t=step * self._h, h=self._h,
                             noise=lambda: self.noise_input.Eval(context), stuck=stuck)
        for fault in self.faults:
            r = fault.measure(r, reading)
        return np.concatenate([r, self.leg_velocities_input.Eval(context)])

    def _push(self, context: Context, discrete_state: Any, step: int) -> None:
        buffer = context.get_discrete_state(self._buffer).get_value().reshape(self._depth, 12)
        stuck = discrete_state.get_mutable_vector(self._stuck).get_mutable_value()
        new = np.roll(buffer, 1, axis=0)
        new[0] = self._measure(context, step, stuck)
        discrete_state.get_mutable_vector(self._buffer).SetFromVector(new.ravel())
        discrete_state.get_mutable_vector(self._oldest_lengths).SetFromVector(new[-1, :6])
        discrete_state.get_mutable_vector(self._oldest_velocities).SetFromVector(new[-1, 6:])

    def _first(self, context: Context, discrete_state: Any) -> None:
        # Before t = 0 the platform rested where it starts: every earlier measurement is the
        # one of t = 0.
        stuck = discrete_state.get_mutable_vector(self._stuck).get_mutable_value()
        buffer = np.tile(self._measure(context, 0, stuck), (self._depth, 1))
        discrete_state.get_mutable_vector(self._buffer).SetFromVector(buffer.ravel())
        discrete_state.get_mutable_vector(self._oldest_lengths).SetFromVector(buffer[-1, :6])
        discrete_state.get_mutable_vector(self._oldest_velocities).SetFromVector(buffer[-1, 6:])

    def _update(self, context: Context, discrete_state: Any) -> None:
        self._push(context, discrete_state, int(round(context.get_time() / self._h)) + 1)


class FailedLeg(LeafSystem):
    """Passes the leg forces through, but a failed leg's force is zero from ``failed_time``
    on (the amplifier or the actuator died).

    .. pydrake_system::

        name: FailedLeg
        input_ports:
        - leg_forces
        output_ports:
        - applied_leg_forces
    """

    def __init__(self, leg: int, failed_time: float) -> None:
        super().__init__()
        self._leg = leg - 1
        self._time = float(failed_time)
        self.leg_forces_input = self.DeclareVectorInputPort("leg_forces", 6)
        self.applied_leg_forces_output = self.DeclareVectorOutputPort(
            "applied_leg_forces", 6, self._calc, prerequisites_of_calc={
                self.time_ticket(), self.leg_forces_input.ticket()})

    def _calc(self, context: Context, output: BasicVector) -> None:
        f = self.leg_forces_input.Eval(context).copy()
        if context.get_time() >= self._time - 1e-12:
            f[self._leg] = 0.0
        output.SetFromVector(f)


# --- The kinds of fault ------------------------------------------------------------------------

@dataclasses.dataclass
class SensorStep:
    """What a sensor fault's ``measure`` may read at a step of ``LegSensorFaults``: its time
    t_k = k h (s), the step h (s), the noise input's standard normal samples (read when
    called) and the values a stuck leg keeps (NaN until it sticks; state, written in place)."""

    t: float
    h: float
    noise: Callable[[], np.ndarray]
    stuck: np.ndarray


class SensorFault:
    """A fault of the leg encoders: ``measure`` changes the step's measured leg lengths; it
    may add a noise source (``noise_source``) or delay the measurements (``delay_steps``)."""

    fields: ClassVar[tuple[str, ...]] = ()  # its fields of ``faults:``

    @property
    def delay_steps(self) -> int:
        """How many steps it delays what the controller sees."""
        return 0

    def measure(self, r: np.ndarray, step: SensorStep) -> np.ndarray:
        """The measured leg lengths ``r`` with this fault (these unchanged)."""
        return r

    def noise_source(self, builder: DiagramBuilder, *, time_step: float
                     ) -> RandomSource | None:
        """The source of the ``noise`` input it adds to ``builder`` (none)."""
        return None


class ActuationFault:
    """A fault between the command and the drives: a system of its own (``add``)."""

    fields: ClassVar[tuple[str, ...]] = ()  # its fields of ``faults:``

    def add(self, builder: DiagramBuilder) -> tuple[InputPort, OutputPort]:
        """Adds its system to ``builder``: (the leg forces' input, the forces passed on)."""
        raise NotImplementedError
