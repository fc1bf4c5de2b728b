"""The FK estimator of the closed loop: measured leg lengths -> platform pose."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics.forward import ForwardKinematics
from gsp_drake.kinematics.poses import dual_quaternion

FK_MODES = ("svr", "warm")


class FkEstimator(LeafSystem):
    """Measured leg lengths -> estimated platform pose, by ``ForwardKinematics`` (paper
    Sec. 3.1).

    ``mode="svr"`` is the paper's (a fresh SVR guess every step); ``mode="warm"`` starts from
    the previous step's solution and falls back to the SVR guess when that does not converge.
    The warm start is discrete state (the solution's dual quaternion and a valid flag), stored
    once per ``period`` by a periodic update that reuses the step's solve. Every estimate is
    the converged solution for the current leg lengths (residual <= 1e-10 m), so the guess
    changes how fast, never what, it estimates: the solve is cached on the leg lengths alone.
    ``pose_estimate`` is (p, quaternion w-x-y-z); ``fk_status`` is (converged, iterations,
    residual, used_fallback). A solve that does not converge raises RuntimeError naming the
    time: no pose is made up.

    .. pydrake_system::

        name: FkEstimator
        input_ports:
        - leg_lengths
        output_ports:
        - pose_estimate
        - fk_status
    """

    def __init__(self, geometry: GspGeometry, period: float, mode: str = "warm",
                 initializer: str = "svr"):
        super().__init__()
        if mode not in FK_MODES:
            raise ValueError(f"FK estimator mode must be one of {FK_MODES}, got {mode!r}")
        self.mode = mode
        self.fk = ForwardKinematics(geometry, initializer)
        self.leg_lengths_input = self.DeclareVectorInputPort("leg_lengths", 6)
        home = dual_quaternion(geometry.home_position, geometry.home_quaternion)
        self._guess = self.DeclareDiscreteState(BasicVector(np.concatenate([home, [0.0]])))
        self._solution = self.DeclareCacheEntry(
            "fk_solution", ValueProducer(allocate=lambda: AbstractValue.Make((None, 0.0)),
                                         calc=self._solve),
            # Not on the guess (state): the estimate is the converged pose of these leg lengths
            # whatever the guess, and depending on it would solve twice a step (the plant's
            # state moves before the guess is stored, see AdaptivePidController).
            prerequisites_of_calc={self.leg_lengths_input.ticket()})
        self.pose_estimate_output = self.DeclareVectorOutputPort(
            "pose_estimate", 7, self._calc_pose,
            prerequisites_of_calc={self._solution.ticket()})
        self.fk_status_output = self.DeclareVectorOutputPort(
            "fk_status", 4, self._calc_status, prerequisites_of_calc={self._solution.ticket()})
        if mode == "warm":
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._store_guess)

    def _solve(self, context, value):
        r = self.leg_lengths_input.Eval(context)
        guess = context.get_discrete_state(self._guess).get_value()
        fallback = 0.0
        result = None
        if self.mode == "warm" and guess[8] > 0.0:
            result = self.fk.solve(r, initial_guess=guess[:8])
            if not result.converged:
                result, fallback = None, 1.0
        if result is None:
            result = self.fk.solve(r)
        if not result.converged:
            raise RuntimeError(
                f"FK estimator: no pose for the measured leg lengths {np.round(r, 6)} m at "
                f"t = {context.get_time():.4f} s (residual {result.residual:.3g} m)")
        value.set_value((result, fallback))

    def _store_guess(self, context, discrete_state):
        result, _ = self._solution.Eval(context)
        discrete_state.get_mutable_vector(self._guess).SetFromVector(
            np.concatenate([result.dual_quaternion, [1.0]]))

    def _calc_pose(self, context, output):
        result, _ = self._solution.Eval(context)
        output.SetFromVector(np.concatenate([result.position, result.quaternion]))

    def _calc_status(self, context, output):
        result, fallback = self._solution.Eval(context)
        output.SetFromVector([1.0, float(result.iterations), float(result.residual), fallback])
