"""What a real-time loop can ask of the operating system: a CPU of its own
(``os.sched_setaffinity``), a real-time scheduling class (``SCHED_FIFO``, where permitted) and
no garbage collection pauses inside the loop (``gc.freeze()`` then ``gc.disable()``).
``scripts/realtime_benchmark.py`` measures what each changes."""

import contextlib
import dataclasses
import gc
import os


@dataclasses.dataclass
class RealtimeSettings:
    """``cpu``: pin the process to this CPU (None: leave it); ``priority``: SCHED_FIFO at this
    priority, 1-99 (None: the normal class); ``gc``: "freeze" (collect, freeze the survivors
    and disable the collector for the loop), or "on" (Python's default); ``busy_wait``: spin
    instead of sleeping between cycles (the station) or between statuses (the controller): no
    wake-up latency, a whole CPU used."""

    cpu: int | None = None
    priority: int | None = None
    gc: str = "freeze"
    busy_wait: bool = False

    def __post_init__(self):
        if self.cpu is not None and (isinstance(self.cpu, bool) or not isinstance(self.cpu, int)
                                     or self.cpu < 0):
            raise ValueError(f"cpu = {self.cpu!r}: must be a CPU number >= 0")
        if self.priority is not None and (isinstance(self.priority, bool) or
                                          not isinstance(self.priority, int)
                                          or not 1 <= self.priority <= 99):
            raise ValueError(f"priority = {self.priority!r}: must be an integer in [1, 99]")
        if self.gc not in ("freeze", "on"):
            raise ValueError(f"gc = {self.gc!r}: must be 'freeze' or 'on'")


@contextlib.contextmanager
def realtime_settings(settings: RealtimeSettings):
    """Applies ``settings`` for the block; yields what was applied (a dict: what the OS refused
    is said, not raised: a loop runs without it). Restores the previous state after."""
    applied = {"cpu": None, "priority": None, "gc": settings.gc}
    affinity = os.sched_getaffinity(0)
    policy = os.sched_getscheduler(0)
    param = os.sched_getparam(0)
    if settings.cpu is not None:
        if settings.cpu not in affinity:
            raise ValueError(f"cpu = {settings.cpu}: this process may run on CPUs "
                             f"{sorted(affinity)} only")
        os.sched_setaffinity(0, {settings.cpu})
        applied["cpu"] = settings.cpu
    if settings.priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(settings.priority))
            applied["priority"] = settings.priority
        except PermissionError as error:
            applied["priority"] = f"refused by the OS ({error.strerror})"
    gc_was_enabled = gc.isenabled()
    if settings.gc == "freeze":
        gc.collect()
        gc.freeze()
        gc.disable()
    try:
        yield applied
    finally:
        if settings.gc == "freeze":
            gc.unfreeze()
            if gc_was_enabled:
                gc.enable()
        if settings.priority is not None and isinstance(applied["priority"], int):
            os.sched_setscheduler(0, policy, param)
        if settings.cpu is not None:
            os.sched_setaffinity(0, affinity)
