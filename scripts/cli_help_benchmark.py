"""How long ``gsp-drake --help``, ``--version`` and every sub-command's ``--help`` take, each
in a fresh process (``python -m gsp_drake.cli ...``): the median of 5 runs per command, as a
table, against the 0.5 s goal (issue 27). Run: ``python scripts/cli_help_benchmark.py``."""

import argparse
import statistics
import subprocess
import sys
import time

from gsp_drake.cli import build_parser

GOAL_S = 0.5


def commands() -> list[list[str]]:
    """Every command line to time: the top level, then each sub-command (and calibrate's)."""
    lines = [["--help"], ["--version"]]
    parser = build_parser()
    for name, sub in parser._subparsers._group_actions[0].choices.items():
        lines.append([name, "--help"])
        if sub._subparsers is not None:
            lines += [[name, inner, "--help"]
                      for inner in sub._subparsers._group_actions[0].choices]
    return lines


def seconds(argv: list[str]) -> float:
    """Wall time of one ``python -m gsp_drake.cli ARGV`` (its output discarded)."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "gsp_drake.cli", *argv], check=True,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    medians = []
    print(f"{'command':<36}{'median s':>10}{'min s':>9}{'max s':>9}")
    for argv in commands():
        times = [seconds(argv) for _ in range(args.repeats)]
        medians.append(statistics.median(times))
        print(f"{'gsp-drake ' + ' '.join(argv):<36}{medians[-1]:>10.3f}{min(times):>9.3f}"
              f"{max(times):>9.3f}")
    worst = max(medians)
    print(f"slowest median {worst:.3f} s: {'within' if worst <= GOAL_S else 'ABOVE'} the "
          f"{GOAL_S:g} s goal")


if __name__ == "__main__":
    main()
