"""Per-cycle timing of a link's loop, as ``DIR/timing.json`` reports it."""

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

TIMING_KEYS = ("latency_p50_s", "latency_p99_s", "latency_max_s", "cycles", "late", "missed",
               "on_time_share")


@dataclasses.dataclass
class Timing:
    """``cycles``: the cycles the loop spanned; ``late``: answered, but not within the period;
    ``missed``: never answered (or, for a station, run behind real time); ``on_time_share``:
    the share of ``cycles`` answered within the period; latencies in seconds (None: none
    measured)."""

    latency_p50_s: float | None
    latency_p99_s: float | None
    latency_max_s: float | None
    cycles: int
    late: int
    missed: int
    on_time_share: float
    notes: dict[str, Any] = dataclasses.field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The fields as timing.json holds them, ``notes`` merged in at the top level."""
        data = dataclasses.asdict(self)
        data.update(data.pop("notes"))
        return data


def timing_from(latencies: ArrayLike, *, period: float, cycles: int, missed: int,
                late: int | None = None, notes: dict[str, Any] | None = None) -> Timing:
    """A ``Timing`` of the answered cycles' ``latencies`` (s) in a loop of ``cycles`` cycles of
    ``period`` (s), ``missed`` of them unanswered; ``late`` default: the latencies above the
    period."""
    latencies = np.asarray(latencies, dtype=float)
    if late is None:
        late = int(np.count_nonzero(latencies > period))
    on_time = int(np.count_nonzero(latencies <= period))
    share = on_time / cycles if cycles else 0.0
    p50: float | None
    p99: float | None
    top: float | None
    if latencies.size:
        p50, p99, top = (float(np.percentile(latencies, 50)), float(np.percentile(latencies, 99)),
                         float(latencies.max()))
    else:
        p50 = p99 = top = None
    return Timing(p50, p99, top, int(cycles), int(late), int(missed), float(share), notes or {})
