"""What a real-time loop can ask of the operating system: a CPU of its own
(``os.sched_setaffinity``), a real-time scheduling class (``SCHED_FIFO``, where permitted) and
no garbage collection pauses inside the loop (``gc.freeze()`` then ``gc.disable()``).
``scripts/realtime_benchmark.py`` measures what each changes.

Both apply to every thread of the process, not only the calling one: the LCM library reads
its UDP socket in a thread of its own, which wakes on every packet (2 kHz here). Left free, it
ran on the other program's CPU and preempted it there (the station's cycle took 2.3 times its
lockstep time); under SCHED_FIFO it starved behind the spinning main thread. Pinned with its
process, and one priority above the loop under SCHED_FIFO, it preempts only its own."""

import contextlib
import dataclasses
import gc
import os
import threading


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


def _threads() -> list[int]:
    """The IDs of this process's threads (Linux: /proc/self/task)."""
    try:
        return [int(tid) for tid in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


@contextlib.contextmanager
def realtime_settings(settings: RealtimeSettings):
    """Applies ``settings`` for the block, to every thread of the process (the module's
    docstring says why); yields what was applied (a dict: what the OS refused is said, not
    raised: a loop runs without it). Restores the previous state after."""
    applied = {"cpu": None, "priority": None, "gc": settings.gc}
    me = threading.get_native_id()
    threads = _threads()
    before = {}
    for tid in threads:
        try:
            before[tid] = (os.sched_getaffinity(tid), os.sched_getscheduler(tid),
                           os.sched_getparam(tid))
        except OSError:  # a thread that ended meanwhile
            pass
    affinity = os.sched_getaffinity(0)
    if settings.cpu is not None:
        if settings.cpu not in affinity:
            raise ValueError(f"cpu = {settings.cpu}: this process may run on CPUs "
                             f"{sorted(affinity)} only")
        for tid in before:
            os.sched_setaffinity(tid, {settings.cpu})
        applied["cpu"] = settings.cpu
    if settings.priority is not None:
        try:
            for tid in before:  # the helper threads above the loop, so they preempt it
                priority = settings.priority if tid == me else min(settings.priority + 1, 99)
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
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
        for tid, (cpus, policy, param) in before.items():
            try:
                if settings.priority is not None:
                    os.sched_setscheduler(tid, policy, param)
                if settings.cpu is not None:
                    os.sched_setaffinity(tid, cpus)
            except OSError:  # ended meanwhile
                pass
