"""The FK estimator of the closed loop: measured leg lengths (readings) -> platform pose."""

from collections.abc import Callable
from typing import Any

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from gsp_drake.errors import DivergenceError
from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics.forward import ForwardKinematics
from gsp_drake.kinematics.initializers import stderr_line
from gsp_drake.kinematics.poses import dual_quaternion

FK_MODES = ("svr", "warm")


class FkEstimator(LeafSystem):
    """Measured leg lengths -> estimated platform pose, by ``ForwardKinematics`` (paper
    Sec. 3.1), as a discrete-time system: every ``period`` (and at initialization) it solves FK
    for the leg lengths at its input and holds the solution as state, which its outputs are
    (Drake state output ports: no Python when they are read).

    In the closed loop the discrete plant advances its state before the discrete updates of the
    same time, so the update at t_n reads the leg lengths of t_(n+1): the estimate held at t_k
    is the pose of the leg lengths measured at t_k, with no delay (a test checks it on every
    logged step).

    ``mode="svr"`` is the paper's (a fresh guess of the ``initializer``, SVR by default, every
    step); ``mode="warm"`` starts from the held solution and falls back to the initializer's
    guess when that does not converge. The initialization event always starts from the
    initializer's guess. The input is the legs' readings: the solves add the geometry's
    ``leg_reading_offsets`` (``LevenbergMarquardt``), and the initializer is given the true
    lengths it was trained on. Every estimate is the converged solution (residual <= the
    solver's tolerance, 1e-10 m), so the guess changes how fast, never what, it estimates.
    ``pose_estimate`` is (p, quaternion w-x-y-z); ``fk_status`` is (converged, iterations,
    residual, used_fallback, condition_number, ill_conditioned): the leg Jacobian's
    (Frobenius) condition number at the estimate, and 1 where it is above the solver's
    ``condition_limit`` (near a singularity, see ``FkResult``). Leg lengths that are not
    finite and positive, or a solve that does not converge, raise ``DivergenceError`` (signal
    "pose_estimate") naming the time: no pose is made up. A geometry with no trained
    initializer trains one first (~40 s, cached after): ``log`` says so (default: a line on
    stderr; None: silent).

    .. pydrake_system::

        name: FkEstimator
        input_ports:
        - leg_lengths
        output_ports:
        - pose_estimate
        - fk_status
    """

    def __init__(self, geometry: GspGeometry, period: float, mode: str = "warm",
                 initializer: str = "svr",
                 log: Callable[[str], object] | None = stderr_line) -> None:
        super().__init__()
        if mode not in FK_MODES:
            raise ValueError(f"FK estimator mode must be one of {FK_MODES}, got {mode!r}")
        self.mode = mode
        # A geometry with no trained guess trains one (~40 s, once): ``log`` says so.
        self.fk = ForwardKinematics(geometry, initializer, log=log)
        self.leg_lengths_input = self.DeclareVectorInputPort("leg_lengths", 6)
        home = np.concatenate([geometry.home_position, geometry.home_quaternion])
        self._pose = self.DeclareDiscreteState(BasicVector(home))
        self._status = self.DeclareDiscreteState(BasicVector(np.zeros(6)))
        self._guess = self.DeclareDiscreteState(BasicVector(
            dual_quaternion(geometry.home_position, geometry.home_quaternion)))
        self.pose_estimate_output = self.DeclareStateOutputPort("pose_estimate", self._pose)
        self.fk_status_output = self.DeclareStateOutputPort("fk_status", self._status)
        self.DeclareInitializationDiscreteUpdateEvent(self._cold_start)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _cold_start(self, context: Context, discrete_state: Any) -> None:
        self._store(context, discrete_state, warm=False)

    def _update(self, context: Context, discrete_state: Any) -> None:
        self._store(context, discrete_state, warm=self.mode == "warm")

    def _store(self, context: Context, discrete_state: Any, warm: bool) -> None:
        r = self.leg_lengths_input.Eval(context)
        pose = discrete_state.get_mutable_value(self._pose)
        status = discrete_state.get_mutable_value(self._status)
        rho = discrete_state.get_mutable_value(self._guess)
        fk = self.fk
        status[3] = 0.0
        solved: bool | np.bool_ = warm and fk.estimate_into(
            r, context.get_discrete_state(self._guess).get_value(), pose, status, rho)
        if not solved:
            status[3] = 1.0 if warm else 0.0
            true = fk.lm.true_lengths(r)
            solved = np.all(np.isfinite(true)) and np.all(true > 0) and \
                fk.estimate_into(r, fk.initializer.guess(true), pose, status, rho)
        if solved:
            return
        raise DivergenceError(
            f"FK estimator: no pose for the measured leg lengths {np.round(r, 6)} m at "
            f"t = {context.get_time():.4f} s (residual {status[2]:.3g} m)",
            context.get_time(), "pose_estimate")
