"""The options ``hardware-sim`` and ``control`` share (the scenario, the bus, the key, the
real-time settings), and the library keywords they stand for."""

import argparse
from typing import Any

from gsp_drake.cli.choices import scenario_choices
from gsp_drake.cli.common import add_key_arguments, positive_float
from gsp_drake.hardware.realtime import WAIT_MODES

# The library's names of the options whose destination differs (the messages' flags).
FLAGS = {"overlay": "--scenario-text", "key_file": "--key", "priority": "--rt-priority",
         "wait": "--wait"}


def add_program_arguments(parser: argparse.ArgumentParser) -> None:
    """The options both programs take (the scenario, the bus, real-time settings)."""
    parser.add_argument("--scenario", required=True, help=scenario_choices())
    parser.add_argument("--scenario-text", metavar="YAML",
                        help="a YAML mapping written over the scenario, e.g. "
                             "'{hardware: {command_expire: 0.01}}' (default: none)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="the folder of the program's files (its JSON, arrays and "
                             "timing.json)")
    parser.add_argument("--lcm-url", default=None, metavar="URL",
                        help="the LCM bus (default: the scenario's lcm_url, "
                             "udpm://239.255.76.67:7667?ttl=0)")
    parser.add_argument("--allow-network", action="store_true",
                        help="allow a URL with ttl > 0 (traffic leaves this host)")
    add_key_arguments(parser)
    parser.add_argument("--duration", type=positive_float, default=None, metavar="T",
                        help="seconds of station time (default: the scenario's); give both "
                             "programs the same")
    parser.add_argument("--cpu", type=int, default=None, metavar="N",
                        help="pin the loop's thread to CPU N (os.sched_setaffinity; "
                             "default: unpinned)")
    parser.add_argument("--helper-cpu", type=int, default=None, metavar="N",
                        help="pin the process's other threads (LCM's socket readers) to CPU "
                             "N, off the loop's CPU (the controller's, where they preempt "
                             "it; default: unpinned)")
    parser.add_argument("--helper-policy", choices=("batch", "normal"), default="batch",
                        help="with --helper-cpu: the other threads under SCHED_BATCH (they "
                             "never preempt the loop when a packet wakes them; default) or "
                             "the normal policy")
    parser.add_argument("--rt-priority", type=int, default=None, metavar="P",
                        help="run under SCHED_FIFO at priority P (1-99), where permitted "
                             "(default: the normal policy)")
    parser.add_argument("--gc", choices=("freeze", "on"), default="freeze",
                        help="freeze: no garbage collection inside the loop (default)")
    parser.add_argument("--wait-mode", choices=WAIT_MODES, default=None,
                        help="how the loop waits between cycles: sleep (the CPU idles, and "
                             "the next cycle runs slower), yield (spins yielding to any other "
                             "thread), spin (a whole CPU); default: yield for hardware-sim, "
                             "sleep for control")
    parser.add_argument("--busy-wait", action="store_true",
                        help="the same as --wait-mode spin (no wake-up latency; takes a whole "
                             "CPU: pin it with --cpu)")


def program_options(args: argparse.Namespace) -> dict[str, Any]:
    """The keywords of ``gsp_drake.hardware.programs.prepare`` the options give (--busy-wait
    is --wait-mode spin)."""
    from gsp_drake.hardware.realtime import RealtimeSettings

    settings = RealtimeSettings(cpu=args.cpu, helper_cpu=args.helper_cpu,
                                priority=args.rt_priority, gc=args.gc,
                                wait="spin" if args.busy_wait else args.wait_mode,
                                helper_batch=args.helper_policy == "batch")
    return {"overlay": args.scenario_text, "duration": args.duration,
            "lcm_url": args.lcm_url, "allow_network": args.allow_network,
            "key_file": args.key, "insecure": args.insecure, "settings": settings}
