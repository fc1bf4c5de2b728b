"""The closed loop: scenarios, the systems around the plant and the controller (sensors,
desired trajectory, FK estimator, model, disturbance, watchdog), the Diagram and running it.
Depends on ``gsp_drake.control`` and below."""

from gsp_drake.simulation.closed_loop import (
    LOOP_GAP_LIMIT_M,
    ClosedLoop,
    Run,
    build_closed_loop,
    simulate,
)
from gsp_drake.simulation.scenarios import ScenarioConfig, load_scenario, scenario_names

__all__ = ["LOOP_GAP_LIMIT_M", "ClosedLoop", "Run", "ScenarioConfig", "build_closed_loop",
           "load_scenario", "scenario_names", "simulate"]
