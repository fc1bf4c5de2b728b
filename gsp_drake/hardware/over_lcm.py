"""``gsp-drake simulate --over-lcm``: the station program and the controller program in one
process over ``memq://`` (or a ``udpm://`` bus: the messages cross the host's sockets), in
lockstep (the controller answers each status before the station steps again), through the
same code as the two programs. The run equals the direct closed loop with one step of
actuation delay (the command answering status k reaches the drives at step k+1) to the last
bit: ``tests/test_over_lcm.py`` checks it."""

import dataclasses
import time
from collections.abc import Callable

from pydrake.lcm import DrakeLcm

from gsp_drake.control.base import LegController
from gsp_drake.hardware.bus import Bus
from gsp_drake.hardware.controller_program import ControllerNode, ControllerStoppedError
from gsp_drake.hardware.station_program import StationRun, build_hardware_station
from gsp_drake.hardware.timing import Timing
from gsp_drake.simulation.closed_loop import Run
from gsp_drake.simulation.scenarios import ScenarioConfig, run_steps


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
                      before_answer: Callable[[int, DrakeLcm], bool | None] | None = None,
                      after_answer: Callable[[int, DrakeLcm], None] | None = None,
                      key: bytes | None = None, session: int | None = None,
                      controller_id: int | None = None, lcm_url: str = "memq://",
                      timeout: float = 5.0) -> OverLcmRun:
    """Runs ``scenario`` with ``controller`` over an in-process LCM bus. ``before_answer(k,
    lcm)`` is called after the station has published status k and before the controller
    answers it (False: the controller does not answer, it is gone); ``after_answer(k, lcm)``
    after the answer. A test publishes its own messages there: the station's next step
    receives them in that order, and checks each. ``key``: sign and check the messages (as
    the two programs over UDP do); ``session``, ``controller_id``: fixed ones (default
    random). ``lcm_url``: memq:// (default), or a udpm:// bus on which each end has its own
    sockets, as the two programs do, each message waited for (up to ``timeout`` s: a lost
    one is a ``RuntimeError``); the hooks need memq://."""
    udp = not lcm_url.startswith("memq")
    if udp and (before_answer is not None or after_answer is not None):
        raise ValueError("before_answer and after_answer need lcm_url memq://")
    lcm = None if udp else DrakeLcm(lcm_url)
    station_bus = Bus(lcm_url) if udp else Bus(drake_lcm=lcm)
    node_bus = Bus(lcm_url) if udp else station_bus
    station = StationRun(build_hardware_station(scenario, lcm=lcm, key=key), bus=station_bus,
                         session=session)
    node = ControllerNode(scenario, controller, lcm=node_bus, controller_name=controller_name,
                          realtime=False, key=key, controller_id=controller_id)

    def pump() -> None:
        # memq: one bus delivers the station's commands and the controller's statuses; UDP:
        # the controller's own sockets, and the station's are read by its start.
        node.poll(5 if udp else 0)

    def exchange(k: int) -> None:
        """Over UDP: waits for the status k to reach the controller and its answer to reach
        the station's socket (each end has its own)."""
        deadline = time.monotonic() + timeout
        answered = len(node.rows().time)
        while len(node.rows().time) == answered and not node.station_stopping:
            node.poll(10)
            if time.monotonic() > deadline:
                raise RuntimeError(f"over {lcm_url}: status {k} got no answer within "
                                   f"{timeout:g} s (is the multicast route there?)")
        received = station.reader.received
        while station.reader.received == received:
            station.bus.handle(10)
            if time.monotonic() > deadline:
                raise RuntimeError(f"over {lcm_url}: the answer to status {k} never reached "
                                   f"the station within {timeout:g} s")

    try:
        if not station.start(wait=timeout, pump=pump):
            raise RuntimeError("the in-process controller did not answer the station's "
                               "status 0")
        for k in range(1, run_steps(scenario) + 1):
            if not station.cycle(k):
                break
            if udp:
                exchange(k)
                continue
            if before_answer is None or before_answer(k, lcm) is not False:
                node.poll(0)
            if after_answer is not None:
                after_answer(k, lcm)
        run, station_timing = station.finish()
        node.poll(0)
    except ControllerStoppedError as stopped:  # the controller's own code failed: one line
        raise stopped.failure from None
    run.loop.controller_name = node.controller_name
    return OverLcmRun(run, station_timing, node.timing(), node)
