"""The station's loggers: a logger per signal the run's signals and metrics read."""

import numpy as np
from pydrake.systems.framework import DiagramBuilder, OutputPort, TriggerType
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink

from gsp_drake.station.builder import Station


def add_station_loggers(builder: DiagramBuilder, station: Station, *, time_step: float,
                        leg_forces: OutputPort, extra: dict[str, OutputPort] | None = None,
                        forced: bool = False) -> dict[str, VectorLogSink]:
    """A logger per signal of the station that ``collect_signals`` and the run's metrics
    read (``leg_forces``: the port of the commanded forces), plus ``extra`` (name: port), each
    sampled every step; ``forced``: sampled when its ``ForcedPublish`` is called instead (a
    station over LCM samples after it has read the bus, so that a sample shows what its next
    step applies)."""
    logged = {
        "plant_state": station.port("plant_state"),
        "leg_forces": leg_forces,
        "loop_closure_gaps": station.port("loop_closure_gaps"),
    }
    if station.sensor_faults is not None or np.any(station.geometry.leg_reading_offsets):
        logged["measured_leg_lengths"] = station.port("leg_lengths")
    if not station.commanded_is_applied:
        logged["applied_leg_forces"] = station.port("applied_leg_forces")
    for name in station.drive.logged_ports:  # an electric drive's currents and status
        logged[name] = station.port(name)
    logged.update(extra or {})
    h = time_step
    if forced:
        return {key: LogVectorOutput(port, builder, publish_triggers={TriggerType.kForced})
                for key, port in logged.items()}
    return {key: LogVectorOutput(port, builder, publish_period=h)
            for key, port in logged.items()}
