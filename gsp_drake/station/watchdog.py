"""The loop-closure watchdog: logs the compliant ball constraints' gaps and stops a diverging
run at the step it diverges."""

from pydrake.systems.framework import BasicVector, Context, LeafSystem

from gsp_drake.errors import DivergenceError
from gsp_drake.model.plant import GspPlant, loop_closure_gaps_from_positions, worst_gap


class LoopClosureWatchdog(LeafSystem):
    """``loop_closure_gaps`` (6,), m, the ball constraints' gaps from the plant state (the
    compiled kernel of ``GspPlant.loop_closure_gaps_from_positions``); the loop's logger reads
    it every step, and a gap above ``limit`` (m), or a NaN one, raises ``DivergenceError``
    (signal "loop_closure_gaps") naming the time and the gap.

    .. pydrake_system::

        name: LoopClosureWatchdog
        input_ports:
        - plant_state
        output_ports:
        - loop_closure_gaps
    """

    def __init__(self, gsp: GspPlant, limit: float = 1e-3) -> None:
        super().__init__()
        self.limit = float(limit)
        self._nq = gsp.plant.num_positions()
        self._kernel_arguments = gsp.gap_kernel_arguments()
        self.plant_state_input = self.DeclareVectorInputPort(
            "plant_state", gsp.plant.num_multibody_states())
        self.loop_closure_gaps_output = self.DeclareVectorOutputPort(
            "loop_closure_gaps", 6, self._calc_gaps,
            prerequisites_of_calc={self.plant_state_input.ticket()})

    def _calc_gaps(self, context: Context, output: BasicVector) -> None:
        x = self.plant_state_input.Eval(context)
        gaps = loop_closure_gaps_from_positions(x[:self._nq], *self._kernel_arguments)
        worst = worst_gap(gaps)
        if not worst <= self.limit:
            raise DivergenceError(f"the loop-closure gap reached {worst:.3g} m (limit "
                                  f"{self.limit:g} m) at t = {context.get_time():.4f} s: the "
                                  "simulation diverged", context.get_time(), "loop_closure_gaps")
        output.SetFromVector(gaps)
