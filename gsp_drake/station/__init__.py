"""The station: the platform plant and what a real machine has around it (the leg drives,
sensors, faults, the external disturbance, the watchdog), its loggers and its Context. The same
ports whether a controller stack runs beside it in one Diagram or over LCM. Depends on
``gsp_drake.model`` and below."""
