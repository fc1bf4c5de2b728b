"""Real-time benchmark of the LCM link: ``gsp-drake hardware-sim`` and ``gsp-drake control`` as
two processes over UDP multicast at 1 kHz, in a network namespace of this script's own (root:
``ip netns``; traffic stays on its loopback).

    sudo python scripts/realtime_benchmark.py                # 60 s each, then the variants
    sudo python scripts/realtime_benchmark.py --duration 20 --variant-duration 10 --repeats 1
    sudo python scripts/realtime_benchmark.py --duration 0 --variant-duration 0 --link-runs 9

For the proposed controller (finite_time_smc) and PD it reports the controller's latency
from a status received to its command published (p50, p99, max), the share of statuses it
answered within the period, its compute per status (p50), and the station's side (the share
of steps that applied the answer to the status before, its cycle's wall time (p50) and the
cycles it ran late), medians over ``--repeats`` runs, interleaved round by round.
Then, for the proposed controller, what each real-time setting changes, one at a time over a
baseline measured in the same run: CPU pinning (os.sched_setaffinity) of each loop, then of
LCM's threads off the controller's CPU (``--helper-cpu``), gc.freeze() and gc.disable() in the
loop, busy-waiting instead of sleeping (the controller), LCM's threads under SCHED_BATCH, the
station yielding (its default) or spinning instead of sleeping, and SCHED_FIFO (where
permitted), with how often the controller's loop was preempted. Every run signs and checks
its messages with a key of the benchmark's own.
First, the two-process check (``link_check``): ``--link-runs`` runs of 10 s, each
against the in-process run measured in the same run. Writes
``--out``/realtime_benchmark.json and prints markdown tables.
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path

GOAL_P99_S = 500e-6
GOAL_ON_TIME = 0.999
GOAL_STATION_LATE = 0.001  # at most 0.1 % of the station's cycles late

VARIANTS = {  # name: (station arguments, controller arguments)
    "baseline (no pinning, both sleep, gc on)": (["--gc", "on", "--wait-mode", "sleep"],
                                                 ["--gc", "on"]),
    "+ gc frozen": (["--wait-mode", "sleep"], []),
    "+ gc frozen, pinned": (["--cpu", "0", "--wait-mode", "sleep"], ["--cpu", "1"]),
    "+ gc frozen, pinned, controller busy-waits": (["--cpu", "0", "--wait-mode", "sleep"],
                                                   ["--cpu", "1", "--busy-wait"]),
    "+ gc frozen, pinned, controller busy-waits, LCM threads on CPU 0 (normal policy)": (
        ["--cpu", "0", "--helper-cpu", "0", "--wait-mode", "sleep", "--helper-policy",
         "normal"],
        ["--cpu", "1", "--helper-cpu", "0", "--busy-wait", "--helper-policy", "normal"]),
    "+ gc frozen, pinned, controller busy-waits, LCM threads on CPU 0 (batch)": (
        ["--cpu", "0", "--helper-cpu", "0", "--wait-mode", "sleep"],
        ["--cpu", "1", "--helper-cpu", "0", "--busy-wait"]),
    "+ gc frozen, pinned, controller busy-waits, LCM threads on CPU 0 (batch), station "
    "yields": (["--cpu", "0", "--helper-cpu", "0"],
               ["--cpu", "1", "--helper-cpu", "0", "--busy-wait"]),
    "the same, LCM threads of the normal policy": (
        ["--cpu", "0", "--helper-cpu", "0", "--helper-policy", "normal"],
        ["--cpu", "1", "--helper-cpu", "0", "--busy-wait", "--helper-policy", "normal"]),
    "the same, LCM threads on CPU 1, the controller yields": (
        ["--cpu", "0", "--helper-cpu", "1"],
        ["--cpu", "1", "--helper-cpu", "1", "--wait-mode", "yield"]),
    "the same, the station spins (LCM threads on CPU 0, normal policy)": (
        ["--cpu", "0", "--helper-cpu", "0", "--busy-wait"],
        ["--cpu", "1", "--helper-cpu", "0", "--busy-wait", "--helper-policy", "normal"]),
    "the same, the controller under SCHED_FIFO 50": (
        ["--cpu", "0", "--helper-cpu", "0"],
        ["--cpu", "1", "--helper-cpu", "0", "--busy-wait", "--rt-priority", "50"]),
}
BEST = ("+ gc frozen, pinned, controller busy-waits, LCM threads on CPU 0 (batch), station "
        "yields")


def _netns():
    name = f"gsp-bench-{uuid.uuid4().hex[:8]}"
    subprocess.run(["ip", "netns", "add", name], check=True)
    for command in (["ip", "link", "set", "lo", "up"],
                    ["ip", "link", "set", "lo", "multicast", "on"],
                    ["ip", "route", "add", "224.0.0.0/4", "dev", "lo"]):
        subprocess.run(["ip", "netns", "exec", name, *command], check=True)
    return name


def _key(folder):
    """The link's key for this benchmark's runs (``gsp-drake lcm-key``): the programs sign
    and check every message, as a lab's would, so its cost is in every figure."""
    from gsp_drake.hardware.auth import write_key

    path = Path(folder) / "link.key"
    return str(path if path.exists() else write_key(path))


def run_pair(netns, controller, duration, station_args, controller_args, folder):
    """One run of the two programs (with the benchmark's key); (the controller's timing, the
    station's timing, its metrics)."""
    common = ["--scenario", "complex_trajectory", "--duration", str(duration), "--key",
              _key(folder.parent)]
    gsp = ["ip", "netns", "exec", netns, sys.executable, "-m", "gsp_drake.cli"]
    with open(folder / "station.log", "w") as station_log, \
            open(folder / "control.log", "w") as control_log:
        station = subprocess.Popen([*gsp, "hardware-sim", *common, "--out",
                                    str(folder / "station"), *station_args],
                                   stdout=station_log, stderr=subprocess.STDOUT)
        control = subprocess.Popen([*gsp, "control", *common, "--controller", controller,
                                    "--out", str(folder / "control"), *controller_args],
                                   stdout=control_log, stderr=subprocess.STDOUT)
        control_status = control.wait(timeout=duration + 120)
        station_status = station.wait(timeout=120)
    if station_status not in (0, 1) or not (folder / "station" / "timing.json").exists() or \
            not (folder / "control" / "timing.json").exists():
        raise RuntimeError(f"a run failed (station {station_status}, controller "
                           f"{control_status}): see {folder}")
    read = lambda path: json.loads(path.read_text())  # noqa: E731
    return (read(folder / "control" / "timing.json"), read(folder / "station" / "timing.json"),
            read(folder / "station" / "station.json"), control_status)


LINK_DURATION = 10.0


def link_check(netns, runs, scratch):
    """The two-process check, measured (a timing target, so here and not in a test):
    ``runs`` runs of LINK_DURATION s of Case 2 with the proposed controller at the tests'
    settings, each against the in-process run over memq measured in the same run (the
    direct loop with one step of actuation delay, to the last bit): the share of statuses
    answered within the period (>= 99 % asked) and the worst leg's tracking error over the
    in-process run's (< 2x asked), per run and their medians."""
    import numpy as np

    from gsp_drake.control.registry import make_controller
    from gsp_drake.hardware.over_lcm import simulate_over_lcm
    from gsp_drake.metrics import run_metrics
    from gsp_drake.simulation.scenarios import load_scenario

    scenario = load_scenario("complex_trajectory", overlay=f"{{duration: {LINK_DURATION}}}")
    in_process = simulate_over_lcm(scenario, make_controller("finite_time_smc"))
    reference = np.array(run_metrics(in_process.run)[0]["average_tracking_error_m"])
    rows = []
    for _ in range(runs):
        folder = Path(tempfile.mkdtemp(dir=scratch))
        timing, _, metrics, _ = run_pair(netns, "finite_time_smc", LINK_DURATION,
                                         *VARIANTS[BEST], folder)
        ratio = np.array(metrics["average_tracking_error_m"]) / reference
        rows.append({"on_time_share": timing["on_time_share"],
                     "worst_tracking_ratio": float(ratio.max()),
                     "compute_p50_s": timing["compute_p50_s"]})
        print(f"link check: {rows[-1]}", flush=True)
    share = statistics.median(r["on_time_share"] for r in rows)
    worst = statistics.median(r["worst_tracking_ratio"] for r in rows)
    return {"duration_s": LINK_DURATION, "runs": rows,
            "reference_worst_tracking_m": float(reference.max()),
            "baseline_compute_p50_s": in_process.controller_timing.notes["compute_p50_s"],
            "median_on_time_share": share, "median_worst_tracking_ratio": worst,
            "met": share >= 0.99 and worst < 2.0,
            "runs_meeting_both": sum(r["on_time_share"] >= 0.99 and
                                     r["worst_tracking_ratio"] < 2.0 for r in rows)}


def summary(runs):
    """Medians over repeats of what the table shows."""
    def median(values):
        values = [v for v in values if v is not None]
        return statistics.median(values) if values else None

    return {
        "latency_p50_s": median(c["latency_p50_s"] for c, *_ in runs),
        "latency_p99_s": median(c["latency_p99_s"] for c, *_ in runs),
        "latency_max_s": median(c["latency_max_s"] for c, *_ in runs),
        "on_time_share": median(c["on_time_share"] for c, *_ in runs),
        "compute_p50_s": median(c.get("compute_p50_s") for c, *_ in runs),
        # How often the controller's loop was preempted (involuntary context switches).
        "controller_preemptions_per_status": median(
            c["loop_involuntary_switches"] / max(c["cycles"], 1)
            if "loop_involuntary_switches" in c else None for c, *_ in runs),
        "station_cycle_p50_s": median(s.get("station_cycle_p50_s") for _, s, *_ in runs),
        "station_on_time_share": median(s["on_time_share"] for _, s, *_ in runs),
        "station_late_cycles": median(s["station_missed_realtime_cycles"] for _, s, *_ in runs),
        # The station's cycles over the period, and of those the ones alone (host stalls).
        "station_cycles_over_period": median(s.get("station_cycles_over_period")
                                             for _, s, *_ in runs),
        "station_cycles_over_period_alone": median(s.get("station_cycles_over_period_alone")
                                                   for _, s, *_ in runs),
        "station_cycle_p999_s": median(s.get("station_cycle_p999_s") for _, s, *_ in runs),
        "tracking_error_m": median(max(m.get("average_tracking_error_m") or [float("nan")])
                                   for *_, m, _ in runs),
        "controller_exit": [status for *_, status in runs],
        "repeats": len(runs),
    }


def late_ok(result, duration):
    """Whether the station ran at most GOAL_STATION_LATE of its cycles late."""
    return result["station_late_cycles"] <= GOAL_STATION_LATE * duration * 1000


def _us(seconds):
    return "-" if seconds is None else f"{seconds * 1e6:.0f}"


def _per(result):
    value = result.get("controller_preemptions_per_status")
    return "-" if value is None else f"{value:.2f}"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=60.0,
                        help="seconds of each controller's run at the best settings")
    parser.add_argument("--variant-duration", type=float, default=20.0,
                        help="seconds of each real-time variant's run (0: skip them)")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--link-runs", type=int, default=5,
                        help="10 s runs of the two-process check (0: skip it)")
    parser.add_argument("--out", default="realtime_benchmark")
    args = parser.parse_args(argv)
    if os.geteuid() != 0 or shutil.which("ip") is None:
        sys.exit("realtime_benchmark: needs root and iproute2 (it makes a network namespace)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    netns = _netns()
    results = {"duration_s": args.duration, "variant_duration_s": args.variant_duration,
               "cpus": len(os.sched_getaffinity(0)), "controllers": {}, "variants": {}}
    try:
        with tempfile.TemporaryDirectory() as scratch:
            scratch = Path(scratch)

            def measure(jobs, duration):
                """Each job's repeats, interleaved (round by round over the jobs), so that
                a change in the host's pace hits every job alike; the jobs' summaries."""
                runs = {name: [] for name in jobs}
                for round_ in range(args.repeats):
                    for name, (controller, station_args, controller_args) in jobs.items():
                        folder = Path(tempfile.mkdtemp(dir=scratch))
                        runs[name].append(run_pair(netns, controller, duration, station_args,
                                                   controller_args, folder))
                        print(f"{name} (round {round_ + 1}): {runs[name][-1][0]}", flush=True)
                return {name: summary(done) for name, done in runs.items()}

            if args.link_runs > 0:
                results["link_check"] = link_check(netns, args.link_runs, scratch)
            if args.duration > 0:
                results["controllers"] = measure(
                    {name: (name, *VARIANTS[BEST]) for name in ("finite_time_smc", "pd")},
                    args.duration)
            if args.variant_duration > 0:
                results["variants"] = measure(
                    {name: ("finite_time_smc", *settings) for name, settings in VARIANTS.items()},
                    args.variant_duration)
    finally:
        subprocess.run(["ip", "netns", "del", netns], check=False)
    (out / "realtime_benchmark.json").write_text(json.dumps(results, indent=1) + "\n")
    if "link_check" in results:
        check = results["link_check"]
        print(f"\nThe two-process check: {LINK_DURATION:g} s of Case 2, the proposed "
              f"controller, the tests' settings; against the in-process run measured here "
              f"(tracking {check['reference_worst_tracking_m'] * 1e6:.1f} um, compute p50 "
              f"{check['baseline_compute_p50_s'] * 1e6:.0f} us):\n")
        print("| run | answered within the period | worst leg's tracking / in-process | "
              "controller compute p50 (us) |")
        print("|---|---|---|---|")
        for n, run in enumerate(check["runs"], 1):
            print(f"| {n} | {run['on_time_share']:.2%} | {run['worst_tracking_ratio']:.2f} | "
                  f"{run['compute_p50_s'] * 1e6:.0f} |")
        print(f"| median | {check['median_on_time_share']:.2%} | "
              f"{check['median_worst_tracking_ratio']:.2f} | |")
        print(f"\nthe two-process bounds (>= 99 %, < 2x) on the medians: "
              f"{'met' if check['met'] else 'not met'}; runs meeting both: "
              f"{check['runs_meeting_both']} of {len(check['runs'])}")
    if results["controllers"]:
        print(f"\n{args.duration:g} s at 1 kHz, two processes over UDP multicast "
              f"({results['cpus']} CPUs), settings '{BEST}', medians of {args.repeats}:\n")
        print("| controller | latency p50 (us) | p99 (us) | max (us) | answered within 1 ms | "
              "compute p50 (us) | controller preempted / status | station cycles on the "
              "previous answer | station cycle p50 (us) | station cycles late | goal p99 <= "
              "500 us, >= 99.9 % | station goal <= 0.1 % late |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|")
        for controller, r in results["controllers"].items():
            met = (r["latency_p99_s"] or 1) <= GOAL_P99_S and r["on_time_share"] >= GOAL_ON_TIME
            print(f"| {controller} | {_us(r['latency_p50_s'])} | {_us(r['latency_p99_s'])} | "
                  f"{_us(r['latency_max_s'])} | {r['on_time_share']:.2%} | "
                  f"{_us(r['compute_p50_s'])} | {_per(r)} | "
                  f"{r['station_on_time_share']:.2%} | {_us(r['station_cycle_p50_s'])} | "
                  f"{r['station_late_cycles']} "
                  f"({r['station_late_cycles'] / (args.duration * 1000):.2%}) | "
                  f"{'met' if met else 'not met'} | "
                  f"{'met' if late_ok(r, args.duration) else 'not met'} |")
        print("\nthe station's cycles over the period (medians): "
              + "; ".join(f"{c}: {r['station_cycles_over_period']}, of which alone "
                          f"{r['station_cycles_over_period_alone']}, cycle p99.9 "
                          f"{_us(r['station_cycle_p999_s'])} us"
                          for c, r in results["controllers"].items()))
    if results["variants"]:
        print(f"\nfinite_time_smc, {args.variant_duration:g} s each, one setting added at a "
              "time:\n")
        print("| settings | latency p50 (us) | p99 (us) | max (us) | answered within 1 ms | "
              "controller preempted / status | station cycles on the previous answer | "
              "station cycle p50 (us) | station cycles late |")
        print("|---|---|---|---|---|---|---|---|---|")
        for name, r in results["variants"].items():
            print(f"| {name} | {_us(r['latency_p50_s'])} | {_us(r['latency_p99_s'])} | "
                  f"{_us(r['latency_max_s'])} | {r['on_time_share']:.2%} | {_per(r)} | "
                  f"{r['station_on_time_share']:.2%} | {_us(r['station_cycle_p50_s'])} | "
                  f"{r['station_late_cycles']} |")
    print(f"\nwrote {out / 'realtime_benchmark.json'}")


if __name__ == "__main__":
    main()
