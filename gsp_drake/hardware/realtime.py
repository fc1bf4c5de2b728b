"""What a real-time loop can ask of the operating system: a CPU of its own
(``os.sched_setaffinity``), a real-time scheduling class (``SCHED_FIFO``, where permitted) and
no garbage collection pauses inside the loop (``gc.freeze()`` then ``gc.disable()``).
``scripts/realtime_benchmark.py`` measures what each changes.

The LCM library reads its UDP socket in a thread of its own, which wakes on every packet on the
group, a program's own included (2 kHz here). ``cpu`` pins the calling thread only: pinned
beside a busy loop those threads wait for it to be preempted, and the station applied fewer
answers on time (tracking 1.5-2.1x the in-process run's against 1.1-1.6x left free, four runs
each). Left free, though, they land on the loop's CPU as often as not and preempt it, twice a
cycle: the controller's loop was preempted 1.5 times per status (15,000 involuntary context
switches in 10 s), each in the middle of its work. ``helper_cpu`` pins every other thread
of the process to a CPU of their own choosing: the controller's loop alone on one CPU, the
LCM threads of both programs on the station's (``scripts/realtime_benchmark.py``).
``priority`` puts every thread under SCHED_FIFO, the helpers one above the loop: with only
the loop's thread there, the helpers starved behind the spinning loops on both CPUs
(statuses stalled for tens of ms)."""

import contextlib
import dataclasses
import gc
import os
import threading
from collections.abc import Iterator
from typing import Any

WAIT_MODES = ("sleep", "yield", "spin")


@dataclasses.dataclass
class RealtimeSettings:
    """``cpu``: pin the loop's thread to this CPU (None: leave it); ``helper_cpu``: pin the
    process's other threads (LCM's) to this CPU (None: leave them); ``priority``: SCHED_FIFO
    at this priority, 1-99 (None: the normal class); ``gc``: "freeze" (collect, freeze the
    survivors and disable the collector for the loop), or "on" (Python's default);
    ``wait``: how the loop waits between cycles (the station) or statuses (the controller):
    "sleep" (the CPU idles: here a cycle after a sleep takes ~1.8x its time back to back,
    ``scripts/realtime_benchmark.py``), "yield" (spins calling ``sched_yield``: any other
    runnable thread, LCM's included, gets the CPU, and it never idles), "spin" (spins: no
    wake-up latency, a whole CPU); None: the program's default (the station yields, the
    controller sleeps). ``helper_batch`` (with ``helper_cpu``, outside SCHED_FIFO): the
    other threads run under ``SCHED_BATCH``, which never preempts on wake-up: LCM's receive
    threads, woken by every packet, run when the loop yields instead of in the middle of its
    step (measured: the station's loop was preempted twice a cycle). Not on the CPU of a
    loop of ``wait`` "spin" (it never yields: it would starve them); another program's
    loop that spins there starves them alike, so give the helpers the CPU of a loop that
    yields or sleeps (the station's, by default)."""

    cpu: int | None = None
    helper_cpu: int | None = None
    priority: int | None = None
    gc: str = "freeze"
    wait: str | None = None
    helper_batch: bool = True

    @property
    def busy_wait(self) -> bool:
        """Whether the loop spins without yielding (``wait`` "spin")."""
        return self.wait == "spin"

    def __post_init__(self) -> None:
        for name in ("cpu", "helper_cpu"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                      or value < 0):
                raise ValueError(f"{name} = {value!r}: must be a CPU number >= 0")
        if self.priority is not None and (isinstance(self.priority, bool) or
                                          not isinstance(self.priority, int)
                                          or not 1 <= self.priority <= 99):
            raise ValueError(f"priority = {self.priority!r}: must be an integer in [1, 99]")
        if self.gc not in ("freeze", "on"):
            raise ValueError(f"gc = {self.gc!r}: must be 'freeze' or 'on'")
        if self.wait not in (None, *WAIT_MODES):
            raise ValueError(f"wait = {self.wait!r}: must be one of {', '.join(WAIT_MODES)}")


def _threads() -> list[int]:
    """The IDs of this process's threads (Linux: /proc/self/task)."""
    try:
        return [int(tid) for tid in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def context_switches() -> dict[str, int]:
    """The calling thread's context switches so far (Linux: /proc/thread-self/status):
    ``voluntary`` (it waited) and ``involuntary`` (it was preempted); {} where unknown."""
    keys = {"voluntary_ctxt_switches": "voluntary",
            "nonvoluntary_ctxt_switches": "involuntary"}
    try:
        with open("/proc/thread-self/status") as status:
            return {keys[name]: int(value) for name, _, value in
                    (line.partition(":") for line in status) if name in keys}
    except OSError:
        return {}


@contextlib.contextmanager
def realtime_settings(settings: RealtimeSettings) -> Iterator[dict[str, Any]]:
    """Applies ``settings`` for the block: ``cpu`` to the calling thread, ``helper_cpu`` to
    the others, ``priority`` to every thread of the process (the module's docstring says
    why); yields what was applied (a dict: what the OS refused is said, not raised: a loop
    runs without it). Restores the previous state after, and adds to the dict the loop's
    ``voluntary_switches`` and ``involuntary_switches`` inside the block (``context_switches``:
    how often it waited, how often it was preempted)."""
    applied: dict[str, Any] = {"cpu": None, "helper_cpu": None, "priority": None,
                               "gc": settings.gc}
    me = threading.get_native_id()
    schedule = _saved_schedules(settings)
    affinity = os.sched_getaffinity(0)
    _check_cpus(settings, affinity)
    helpers = _pin_helpers(settings, me)
    policies = _batch_helpers(settings, helpers)
    if settings.helper_cpu is not None:
        applied["helper_cpu"] = settings.helper_cpu
        applied["helper_policy"] = "batch" if policies else "normal"
    if settings.cpu is not None:
        os.sched_setaffinity(0, {settings.cpu})
        applied["cpu"] = settings.cpu
    if settings.priority is not None:
        applied["priority"] = _apply_priority(settings.priority, schedule, me)
    gc_was_enabled = gc.isenabled()
    if settings.gc == "freeze":
        gc.collect()
        gc.freeze()
        gc.disable()
    switches = context_switches()
    try:
        yield applied
    finally:
        after = context_switches()
        for kind, count in after.items():
            applied[f"{kind}_switches"] = count - switches.get(kind, 0)
        if settings.gc == "freeze":
            gc.unfreeze()
            if gc_was_enabled:
                gc.enable()
        _restore(settings, affinity=affinity, schedule=schedule, helpers=helpers,
                 policies=policies)


_Policies = dict[int, tuple[int, "os.sched_param"]]  # a thread's scheduling policy and its param


def _saved_schedules(settings: RealtimeSettings) -> _Policies:
    """Every thread's scheduling policy, to restore (only when ``priority`` changes it)."""
    schedule = {}
    for tid in _threads() if settings.priority is not None else []:
        try:
            schedule[tid] = (os.sched_getscheduler(tid), os.sched_getparam(tid))
        except OSError:  # a thread that ended meanwhile
            pass
    return schedule


def _check_cpus(settings: RealtimeSettings, affinity: set[int]) -> None:
    """ValueError if ``cpu`` or ``helper_cpu`` is a CPU this process may not run on."""
    for name in ("cpu", "helper_cpu"):
        cpu = getattr(settings, name)
        if cpu is not None and cpu not in affinity:
            raise ValueError(f"{name} = {cpu}: this process may run on CPUs "
                             f"{sorted(affinity)} only")


def _pin_helpers(settings: RealtimeSettings, me: int) -> dict[int, set[int]]:
    """Pins every thread but ``me`` to ``helper_cpu``; returns their previous affinities."""
    helpers: dict[int, set[int]] = {}
    cpu = settings.helper_cpu
    if cpu is None:
        return helpers
    for tid in _threads():
        if tid != me:
            try:
                helpers[tid] = os.sched_getaffinity(tid)
                os.sched_setaffinity(tid, {cpu})
            except OSError:  # ended meanwhile
                helpers.pop(tid, None)
    return helpers


def _batch_helpers(settings: RealtimeSettings, helpers: dict[int, set[int]]) -> _Policies:
    """Puts the pinned helper threads under SCHED_BATCH (``helper_batch``, outside
    SCHED_FIFO); returns the policies of those it changed."""
    # Not on the CPU of this loop if it spins without yielding: batch threads would wait for
    # it forever.
    batch = settings.helper_batch and settings.priority is None and \
        not (settings.wait == "spin" and settings.helper_cpu == settings.cpu) and \
        hasattr(os, "SCHED_BATCH")
    policies = {}
    for tid in helpers if batch else []:
        try:
            policies[tid] = (os.sched_getscheduler(tid), os.sched_getparam(tid))
            os.sched_setscheduler(tid, os.SCHED_BATCH, os.sched_param(0))
        except OSError:  # ended meanwhile, or not permitted
            policies.pop(tid, None)
    return policies


def _apply_priority(priority: int, schedule: _Policies, me: int) -> int | str:
    """Every thread of ``schedule`` under SCHED_FIFO, the helpers one above the loop ``me``;
    returns the priority, or why the OS refused it."""
    try:
        for tid in schedule:  # the helper threads above the loop, so they preempt it
            level = priority if tid == me else min(priority + 1, 99)
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(level))
        return priority
    except PermissionError as error:
        return f"refused by the OS ({error.strerror})"


def _restore(settings: RealtimeSettings, *, affinity: set[int], schedule: _Policies,
             helpers: dict[int, set[int]], policies: _Policies) -> None:
    """Puts back the scheduling policies, the loop's affinity and the helpers' affinities
    and policies saved before the block."""
    for tid, (policy, param) in schedule.items():
        try:
            os.sched_setscheduler(tid, policy, param)
        except OSError:  # ended meanwhile
            pass
    if settings.cpu is not None:
        os.sched_setaffinity(0, affinity)
    for tid, mask in helpers.items():
        try:
            os.sched_setaffinity(tid, mask)
        except OSError:  # ended meanwhile
            pass
    for tid, (policy, param) in policies.items():
        try:
            os.sched_setscheduler(tid, policy, param)
        except OSError:  # ended meanwhile
            pass
