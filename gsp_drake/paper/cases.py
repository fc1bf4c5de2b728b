"""Cases 1-3: one scenario run with one controller, its metrics and its files (``gsp-drake
simulate``, and each run of ``gsp-drake reproduce``)."""

from pathlib import Path
from typing import Any

import numpy as np
from pydrake.geometry import Meshcat

from gsp_drake import files
from gsp_drake.metrics import run_metrics
from gsp_drake.simulation.closed_loop import Run, build_closed_loop, simulate
from gsp_drake.simulation.scenarios import ScenarioConfig, load_scenario


def run_case(scenario: str | ScenarioConfig, controller: str
             ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Simulates; returns (metrics dict, signals dict)."""
    return run_metrics(run_scenario(scenario, controller))


def run_scenario(scenario: str | ScenarioConfig, controller: str, meshcat: Meshcat | None = None,
                 realtime_rate: float | None = None) -> Run:
    """The ``Run`` of ``scenario`` (a name, a path or a ``ScenarioConfig``) with
    ``controller``; with a ``meshcat``, shown live."""
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    return simulate(build_closed_loop(scenario, controller, meshcat=meshcat),
                    realtime_rate=realtime_rate)


def save_run(out_dir: str | Path, name: str, metrics: dict[str, Any],
             signals: dict[str, np.ndarray]) -> None:
    """NAME.json (metrics) and NAME.npz (signals) in ``out_dir``, each written atomically."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files.write_json(out_dir / f"{name}.json", metrics)
    files.save_npz(out_dir / f"{name}.npz", **signals)


