"""The systems of the closed loop besides the controllers: leg sensors, the desired leg
trajectory, the FK estimator, the leg-space dynamics model and the platform disturbance."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import DiagramBuilder, LeafSystem, ValueProducer
from pydrake.systems.primitives import Adder, ConstantVectorSource, MatrixGain

from gsp_drake.dynamics import LegSpaceDynamics
from gsp_drake.kinematics import ForwardKinematics


def pack_dynamics(terms):
    return np.concatenate([terms.A.ravel(), terms.B_rdot, terms.C])


def unpack_dynamics(vector):
    """(A0 (6, 6), B0 ṙ (6,), C0 (6,)) from the 48-vector of ``leg_space_dynamics``."""
    return vector[:36].reshape(6, 6), vector[36:42], vector[42:]


def make_leg_sensors(gsp):
    """What leg encoders measure: r = r_home + q_prismatic and ṙ, from the plant state, as a
    Diagram of Drake primitives (so the 1 kHz loop spends no Python on it).

    .. pydrake_system::

        name: leg_sensors
        input_ports:
        - plant_state
        output_ports:
        - leg_lengths
        - leg_velocities
    """
    plant = gsp.plant
    nq, nv = plant.num_positions(), plant.num_velocities()
    select_q = np.zeros((6, nq + nv))
    select_q[np.arange(6), gsp.prismatic_position_indices()] = 1.0
    select_v = np.zeros((6, nq + nv))
    select_v[np.arange(6), nq + gsp.prismatic_velocity_indices()] = 1.0
    builder = DiagramBuilder()
    extension = builder.AddNamedSystem("prismatic_positions", MatrixGain(select_q))
    velocity = builder.AddNamedSystem("prismatic_velocities", MatrixGain(select_v))
    home = builder.AddNamedSystem("home_leg_lengths",
                                  ConstantVectorSource(gsp.home_leg_lengths.copy()))
    lengths = builder.AddNamedSystem("add_home", Adder(2, 6))
    builder.Connect(extension.get_output_port(), lengths.get_input_port(0))
    builder.Connect(home.get_output_port(), lengths.get_input_port(1))
    builder.ExportInput(extension.get_input_port(), "plant_state")
    builder.ConnectInput("plant_state", velocity.get_input_port())
    builder.ExportOutput(lengths.get_output_port(), "leg_lengths")
    builder.ExportOutput(velocity.get_output_port(), "leg_velocities")
    diagram = builder.Build()
    diagram.set_name("leg_sensors")
    return diagram


class DesiredLegTrajectory(LeafSystem):
    """A ``PoseTrajectory`` through inverse kinematics: r_g, ṙ_g, r̈_g with exact derivatives.

    .. pydrake_system::

        name: DesiredLegTrajectory
        output_ports:
        - desired_leg_lengths
        - desired_leg_velocities
        - desired_leg_accelerations
        - desired_pose
    """

    def __init__(self, trajectory):
        super().__init__()
        self.trajectory = trajectory
        self._time, self._value = None, None
        for k, name in enumerate(("desired_leg_lengths", "desired_leg_velocities",
                                  "desired_leg_accelerations")):
            self.DeclareVectorOutputPort(name, 6, self._make_calc(k),
                                         prerequisites_of_calc={self.time_ticket()})
        self.DeclareVectorOutputPort("desired_pose", 7, self._calc_pose,
                                     prerequisites_of_calc={self.time_ticket()})

    def _legs(self, t):
        # A pure function of time, memoised: the four ports share one evaluation.
        if t != self._time:
            self._time, self._value = t, self.trajectory.evaluate(t)
        return self._value

    def _make_calc(self, k):
        def calc(context, output):
            output.SetFromVector(self._legs(context.get_time())[k])
        return calc

    def _calc_pose(self, context, output):
        _, _, _, p, q = self._legs(context.get_time())
        output.SetFromVector(np.concatenate([p, q]))


class FkEstimator(LeafSystem):
    """Measured leg lengths -> estimated platform pose, by ``ForwardKinematics``.

    ``mode="svr"`` is the paper's (a fresh SVR guess every step); ``mode="warm"`` starts from
    the last estimate and falls back to the SVR guess when that does not converge. The warm
    start is only a guess: every estimate is the converged solution for the current leg
    lengths (residual <= 1e-10 m), so the output is a function of the input alone and the
    guess is kept outside the Context (reset at initialization). ``pose_estimate`` is
    (p, quaternion w-x-y-z); ``fk_status`` is (converged, iterations, residual, used_fallback).
    A solve that does not converge raises RuntimeError naming the time: no pose is made up.

    .. pydrake_system::

        name: FkEstimator
        input_ports:
        - leg_lengths
        output_ports:
        - pose_estimate
        - fk_status
    """

    def __init__(self, geometry, mode="warm", initializer="svr"):
        super().__init__()
        if mode not in ("svr", "warm"):
            raise ValueError(f"FK estimator mode must be 'svr' or 'warm', got {mode!r}")
        self.mode = mode
        self.fk = ForwardKinematics(geometry, initializer)
        self._guess = None
        self._r = self.DeclareVectorInputPort("leg_lengths", 6)
        self._solution = self.DeclareCacheEntry(
            "fk_solution", ValueProducer(allocate=lambda: AbstractValue.Make((None, 0.0)),
                                         calc=self._solve),
            prerequisites_of_calc={self._r.ticket()})
        self.DeclareVectorOutputPort("pose_estimate", 7, self._calc_pose,
                                     prerequisites_of_calc={self._solution.ticket()})
        self.DeclareVectorOutputPort("fk_status", 4, self._calc_status,
                                     prerequisites_of_calc={self._solution.ticket()})
        self.DeclareInitializationPublishEvent(self._reset)

    def _reset(self, context):
        self._guess = None

    def _solve(self, context, value):
        r = self._r.Eval(context)
        fallback = 0.0
        result = None
        if self.mode == "warm" and self._guess is not None:
            result = self.fk.solve(r, initial_guess=self._guess)
            if not result.converged:
                result, fallback = None, 1.0
        if result is None:
            result = self.fk.solve(r)
        if not result.converged:
            raise RuntimeError(
                f"FK estimator: no pose for the measured leg lengths {np.round(r, 6)} m at "
                f"t = {context.get_time():.4f} s (residual {result.residual:.3g} m)")
        self._guess = result.dual_quaternion
        value.set_value((result, fallback))

    def _calc_pose(self, context, output):
        result, _ = self._solution.Eval(context)
        output.SetFromVector(np.concatenate([result.position, result.quaternion]))

    def _calc_status(self, context, output):
        result, fallback = self._solution.Eval(context)
        output.SetFromVector([1.0, float(result.iterations), float(result.residual), fallback])


class LegSpaceDynamicsSystem(LeafSystem):
    """The controllers' nominal model A0, B0 ṙ, C0 at the estimated pose and measured leg
    velocities, from a control-model plant of the nominal ``geometry``.

    .. pydrake_system::

        name: LegSpaceDynamicsSystem
        input_ports:
        - pose_estimate
        - leg_velocities
        output_ports:
        - leg_space_dynamics
    """

    def __init__(self, geometry):
        super().__init__()
        self.model = LegSpaceDynamics(geometry)
        self._pose = self.DeclareVectorInputPort("pose_estimate", 7)
        self._r_dot = self.DeclareVectorInputPort("leg_velocities", 6)
        self.DeclareVectorOutputPort("leg_space_dynamics", 48, self._calc)

    def _calc(self, context, output):
        pose = self._pose.Eval(context)
        output.SetFromVector(pack_dynamics(self.model.evaluate(pose[:3], pose[3:],
                                                               self._r_dot.Eval(context))))


class PlatformDisturbance(LeafSystem):
    """An external force/torque on the platform (at its origin, world frame): ``force`` and
    ``torque`` until ``step_time``, then ``step_force`` and ``step_torque``.

    .. pydrake_system::

        name: PlatformDisturbance
        output_ports:
        - spatial_forces
        - disturbance
    """

    def __init__(self, gsp, force, torque, step_time=None, step_force=None, step_torque=None):
        super().__init__()
        self._body = gsp.platform.index()
        self._before = np.concatenate([torque, force]).astype(float)
        self._after = (np.concatenate([step_torque, step_force]).astype(float)
                       if step_time is not None else self._before)
        self._step_time = np.inf if step_time is None else float(step_time)
        self._applied_before = self._applied(self._before)
        self._applied_after = self._applied(self._after)
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_forces, prerequisites_of_calc={self.time_ticket()})
        self.DeclareVectorOutputPort("disturbance", 6, self._calc_vector,
                                     prerequisites_of_calc={self.time_ticket()})

    def value(self, t):
        """(torque, force) on the platform at t, world frame."""
        return self._after if t >= self._step_time else self._before

    def _applied(self, wrench):
        applied = ExternallyAppliedSpatialForce()
        applied.body_index = self._body
        applied.p_BoBq_B = np.zeros(3)
        applied.F_Bq_W = SpatialForce(wrench[:3], wrench[3:])
        return [applied]

    def _calc_forces(self, context, output):
        t = context.get_time()
        output.set_value(self._applied_after if t >= self._step_time else
                         self._applied_before)

    def _calc_vector(self, context, output):
        output.SetFromVector(self.value(context.get_time()))


class LoopClosureWatchdog(LeafSystem):
    """Stops a run whose loop-closure gap exceeds ``limit`` (m), checked every ``period`` s from
    the plant's body poses: a diverging simulation raises RuntimeError naming the time.

    .. pydrake_system::

        name: LoopClosureWatchdog
        input_ports:
        - body_poses
    """

    def __init__(self, gsp, limit=1e-3, period=0.01):
        super().__init__()
        self.limit = float(limit)
        self._gsp = gsp
        self._poses = self.DeclareAbstractInputPort("body_poses",
                                                    gsp.plant.get_body_poses_output_port()
                                                    .Allocate())
        self.DeclarePeriodicPublishEvent(period, 0.0, self._check)

    def _check(self, context):
        gap = self._gsp.loop_closure_gaps(None, self._poses.Eval(context)).max()
        if not gap <= self.limit:
            raise RuntimeError(f"the loop-closure gap reached {gap:.3g} m at t = "
                               f"{context.get_time():.4f} s: the simulation diverged")
