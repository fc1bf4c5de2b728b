"""``gsp-drake simulate --over-lcm``: the station program and the controller program in one
process over ``memq://``, in lockstep (the controller answers each status before the station
steps again), through the same code as the two programs. The run equals the direct closed
loop with one step of actuation delay (the command answering status k reaches the drives at
step k+1) to round-off: ``tests/test_over_lcm.py`` checks it."""

import dataclasses
from collections.abc import Callable

from pydrake.lcm import DrakeLcm

from gsp_drake.control.base import LegController
from gsp_drake.hardware.bus import Bus
from gsp_drake.hardware.controller_program import ControllerNode
from gsp_drake.hardware.station_program import StationRun, build_hardware_station
from gsp_drake.hardware.timing import Timing
from gsp_drake.simulation.closed_loop import Run, run_steps
from gsp_drake.simulation.scenarios import ScenarioConfig


@dataclasses.dataclass
class OverLcmRun:
    """The station's run (signals and status, as ``simulate``'s), both programs' timing, and
    the controller node (its record and counts)."""

    run: Run
    station_timing: Timing
    controller_timing: Timing
    node: ControllerNode


def simulate_over_lcm(scenario: ScenarioConfig, controller: LegController, *,
                      controller_name: str = "",
                      between_steps: Callable[[int, DrakeLcm], None] | None = None
                      ) -> OverLcmRun:
    """Runs ``scenario`` with ``controller`` over an in-process LCM bus. ``between_steps(k,
    lcm)`` is called before the station's step to k (a test publishes its own messages)."""
    lcm = DrakeLcm("memq://")
    station = StationRun(build_hardware_station(scenario, lcm=lcm))
    station.watch_for_stop()
    node = ControllerNode(scenario, controller, lcm=Bus(drake_lcm=lcm),
                          controller_name=controller_name,
                          realtime=False)

    def pump():
        node.poll(0)  # one bus: delivers the station's commands and the controller's statuses

    if not station.start(wait=5.0, pump=pump):
        raise RuntimeError("the in-process controller did not answer the station's status 0")
    h = scenario.time_step
    for k in range(1, run_steps(scenario) + 1):
        if between_steps is not None:
            between_steps(k, lcm)
        if not station.advance_to(k * h):
            break
        node.poll(0)
    run, station_timing = station.finish()
    node.poll(0)
    run.loop.controller_name = node.controller_name
    return OverLcmRun(run, station_timing, node.timing(), node)
