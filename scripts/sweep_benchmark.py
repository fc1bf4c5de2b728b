"""Sweep throughput and worker memory on Dask (medians are not needed: each figure is one
whole sweep, measured in the same process one after the other).

- throughput: the same 40-run sweep (Case 2 with PD, 0.5 s each, over 40 mass scales) with 1
  and with 2 local workers: wall time and the speed-up;
- memory: a 500-run sweep (0.05 s each) on 2 workers, each worker's resident memory after a
  10-run warm-up of the same sweep (imports, compiled kernels, the worker's one Diagram) and
  after the 500 runs (a Context per run); and, for scale, the memory of the warm-up itself.

    python scripts/sweep_benchmark.py
"""

import tempfile
import time
from pathlib import Path

from dask.distributed import Client, LocalCluster

from gsp_drake.sweeps import sweep


def _spec(folder, runs, duration):
    scales = ", ".join(f"{1.0 + 0.5 * k / runs:.6f}" for k in range(runs))
    path = Path(folder) / f"spec_{runs}.yaml"
    path.write_text(f"scenario: complex_trajectory\nduration: {duration}\ncontrollers: [pd]\n"
                    f"grid:\n  uncertainty.mass_scale: [{scales}]\n")
    return path


def _rss(client):
    import psutil

    return client.run(lambda: psutil.Process().memory_info().rss)


def timed(spec, workers, out):
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        client.run(lambda: __import__("gsp_drake.sweeps.sweep"))  # imports, before timing
        start = time.perf_counter()
        sweep.run_sweep(spec, out, scheduler=cluster.scheduler_address, log=lambda *_: None)
        return time.perf_counter() - start


def memory(warm_up, spec, out):
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        client.run(lambda: __import__("gsp_drake.sweeps.sweep"))
        start = _rss(client)
        sweep.run_sweep(warm_up, Path(out) / "warm", scheduler=cluster.scheduler_address,
                        log=lambda *_: None)
        before = _rss(client)
        sweep.run_sweep(spec, out, scheduler=cluster.scheduler_address, log=lambda *_: None)
        after = _rss(client)
    return {w: (start[w], before[w], after[w]) for w in before}


def main():
    with tempfile.TemporaryDirectory() as folder:
        spec = _spec(folder, 40, 0.5)
        one = timed(spec, 1, Path(folder) / "one")
        two = timed(spec, 2, Path(folder) / "two")
        print(f"40-run sweep: 1 worker {one:.1f} s, 2 workers {two:.1f} s: {one / two:.2f}x")
        used = memory(_spec(folder, 10, 0.05), _spec(folder, 500, 0.05),
                      Path(folder) / "memory")
        for worker, (start, before, after) in used.items():
            print(f"500-run sweep, worker {worker}: {before / 2**20:.0f} MB after the warm-up "
                  f"(+{(before - start) / 2**20:.0f} MB from a fresh worker), "
                  f"{after / 2**20:.0f} MB after the 500 runs: "
                  f"+{(after - before) / 2**20:.0f} MB")


if __name__ == "__main__":
    main()
