"""Wall time of one controller's scorecard battery (30 distinct runs of 2 s) on a local Dask
cluster, from a fresh folder each time (the cluster's start included, as a user meets it).

    python scripts/score_benchmark.py [--controllers pd finite_time_smc] [--repeats 3]
                                      [--workers 2]

Prints the median and the spread per controller; the goal is <= 90 s on 2 workers.
"""

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from gsp_drake.scoring import battery


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controllers", nargs="+", default=["pd", "finite_time_smc"])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    times = {c: [] for c in args.controllers}
    for _ in range(args.repeats):
        for controller in args.controllers:  # interleaved: the machine's noise hits all alike
            with tempfile.TemporaryDirectory() as folder:
                start = time.perf_counter()
                card, = battery.run_battery([controller], Path(folder), workers=args.workers,
                                            log=lambda *_: None)
                times[controller].append(time.perf_counter() - start)
                assert card.row["failed_runs"] == 0, card.failures
    print(f"| controller | battery wall, median of {args.repeats} (s) | min–max (s) |")
    print("|---|---|---|")
    for controller, values in times.items():
        print(f"| {controller} | {statistics.median(values):.1f} | {min(values):.1f}–"
              f"{max(values):.1f} |")


if __name__ == "__main__":
    main()
