"""The direct closed loop's model of the LCM link (``gsp-drake simulate --over-lcm`` equals
it to the last bit): the command computed at t_(k-1) reaches the drives at t_k. The messages
and the station's and controller's ends of the link are in ``gsp_drake.hardware``."""

from collections.abc import Callable
from typing import TYPE_CHECKING

from pydrake.systems.framework import Context, DiagramBuilder, LeafSystem, OutputPort, State

if TYPE_CHECKING:  # a type only: the loop is not imported with the link
    from gsp_drake.simulation.closed_loop import ClosedLoopHandles


class OneStepActuationDelay(LeafSystem):
    """The direct closed loop's model of the bus: the plant at t_k gets the command computed
    at t_(k-1), as the station does over LCM (the command answering status k reaches the
    drives at step k+1). It latches in an unrestricted update, as the discrete plant steps,
    so it reads the command of t_(k-1) before the plant's step changes the legs (a discrete
    ``ZeroOrderHold`` would latch after it, mixing in the legs of t_k). Starts at zero, as
    the station's hold at rest does.

    .. pydrake_system::

        name: OneStepActuationDelay
        input_ports:
        - leg_force_command
        output_ports:
        - delayed_leg_force_command
    """

    def __init__(self, period: float) -> None:
        super().__init__()
        self.DeclareVectorInputPort("leg_force_command", 6)
        self._state = self.DeclareDiscreteState(6)
        self.DeclareStateOutputPort("delayed_leg_force_command", self._state)
        self.DeclarePeriodicUnrestrictedUpdateEvent(float(period), 0.0, self._latch)

    def _latch(self, context: Context, state: State) -> None:
        state.get_mutable_discrete_state(self._state).SetFromVector(
            self.get_input_port().Eval(context))


def with_actuation_delay(period: float
                         ) -> Callable[[DiagramBuilder, "ClosedLoopHandles"], OutputPort]:
    """A ``build_closed_loop(prebuild=...)`` that puts a ``OneStepActuationDelay`` between
    the controller stack and the station: the direct loop that ``simulate --over-lcm`` equals
    to the last bit."""
    def prebuild(builder: DiagramBuilder, handles: "ClosedLoopHandles") -> OutputPort:
        delay = builder.AddNamedSystem("actuation_delay", OneStepActuationDelay(period))
        builder.Connect(handles.stack.port("leg_force_command"), delay.get_input_port())
        return delay.get_output_port()
    return prebuild
