"""Sensor and actuator faults of a scenario (``FaultsConfig``) as systems of the loop. Only a
scenario with faults gets them: the fault-free loop is unchanged."""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from gsp_drake.station.faults_config import FaultsConfig


class LegSensorFaults(LeafSystem):
    """What faulty leg encoders report: the true leg lengths plus seeded Gaussian noise,
    quantized, one leg stuck or dropped (NaN) from a time on, and the lengths and velocities
    delayed by whole steps.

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

    def __init__(self, faults: FaultsConfig, time_step: float, initial_lengths: np.ndarray):
        super().__init__()
        self.faults = faults
        self._h = float(time_step)
        self._depth = faults.sensor_delay_steps + 1
        self._noise_std = float(faults.sensor_noise_std)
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

    def _measure(self, context, step, stuck):
        r = self.leg_lengths_input.Eval(context)
        if self._noise_std:
            r = r + self._noise_std * self.noise_input.Eval(context)
        f = self.faults
        if f.sensor_resolution:
            r = f.sensor_resolution * np.round(r / f.sensor_resolution)
        t = step * self._h
        if f.stuck_leg is not None and t >= f.stuck_time - 1e-9 * self._h:
            leg = f.stuck_leg - 1
            if np.isnan(stuck[leg]):
                stuck[leg] = r[leg]
            r[leg] = stuck[leg]
        if f.dropped_leg is not None and t >= f.dropped_time - 1e-9 * self._h:
            r[f.dropped_leg - 1] = np.nan
        return np.concatenate([r, self.leg_velocities_input.Eval(context)])

    def _push(self, context, discrete_state, step):
        buffer = context.get_discrete_state(self._buffer).get_value().reshape(self._depth, 12)
        stuck = discrete_state.get_mutable_vector(self._stuck).get_mutable_value()
        new = np.roll(buffer, 1, axis=0)
        new[0] = self._measure(context, step, stuck)
        discrete_state.get_mutable_vector(self._buffer).SetFromVector(new.ravel())
        discrete_state.get_mutable_vector(self._oldest_lengths).SetFromVector(new[-1, :6])
        discrete_state.get_mutable_vector(self._oldest_velocities).SetFromVector(new[-1, 6:])

    def _first(self, context, discrete_state):
        # Before t = 0 the platform rested where it starts: every earlier measurement is the
        # one of t = 0.
        stuck = discrete_state.get_mutable_vector(self._stuck).get_mutable_value()
        buffer = np.tile(self._measure(context, 0, stuck), (self._depth, 1))
        discrete_state.get_mutable_vector(self._buffer).SetFromVector(buffer.ravel())
        discrete_state.get_mutable_vector(self._oldest_lengths).SetFromVector(buffer[-1, :6])
        discrete_state.get_mutable_vector(self._oldest_velocities).SetFromVector(buffer[-1, 6:])

    def _update(self, context, discrete_state):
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

    def __init__(self, leg: int, failed_time: float):
        super().__init__()
        self._leg = leg - 1
        self._time = float(failed_time)
        self.leg_forces_input = self.DeclareVectorInputPort("leg_forces", 6)
        self.applied_leg_forces_output = self.DeclareVectorOutputPort(
            "applied_leg_forces", 6, self._calc, prerequisites_of_calc={
                self.time_ticket(), self.leg_forces_input.ticket()})

    def _calc(self, context, output):
        f = self.leg_forces_input.Eval(context).copy()
        if context.get_time() >= self._time - 1e-12:
            f[self._leg] = 0.0
        output.SetFromVector(f)
