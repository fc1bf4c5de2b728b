"""Sweeps on Dask distributed: a small sweep through a local cluster, its resume, a diverging
run recorded among good ones, a row equal to a direct run, a sweep on a scheduler started
separately, and refused specs."""

import csv
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gsp_drake.cli import main
from gsp_drake.metrics import run_metrics
from gsp_drake.simulation import build_closed_loop, load_scenario, simulate
from gsp_drake.sweeps.sweep import load_sweep, read_results, run_sweep

SPEC = """scenario: vertical_lift
duration: 0.2
controllers: [pd, finite_time_smc]
grid:
  uncertainty.mass_scale: [1.0, 1.6]
  disturbance.force: [[0.0, 0.0, 10.0], [0.0, 0.0, 1.0e6]]
  controller.d0: [24.0, 48.0]
"""


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep")
    (folder / "spec.yaml").write_text(SPEC)
    results = run_sweep(folder / "spec.yaml", folder / "out", workers=2, log=lambda *_: None)
    return folder, results


def test_a_sweep_records_every_run_and_its_divergence(swept):
    folder, results = swept
    rows = _rows(results)
    # PD: 2 masses x 2 forces; the proposed controller: x 2 values of d0.
    assert sorted(r["controller"] for r in rows) == ["finite_time_smc"] * 8 + ["pd"] * 4
    assert len({r["run"] for r in rows}) == 12
    pushed = [r for r in rows if "1000000" in r["disturbance.force"]]
    assert pushed and all(r["status"] == "diverged" for r in pushed)
    assert all("loop-closure gap" in r["message"] and r["average_tracking_error_m"] == ""
               for r in pushed)
    calm = [r for r in rows if r not in pushed]
    assert all(r["status"] == "ok" and float(r["average_tracking_error_m"]) > 0 for r in calm)
    assert all(r["controller.d0"] == "" for r in rows if r["controller"] == "pd")
    assert (folder / "out" / "sweep_heatmap.png").exists()  # two numeric keys: a heatmap


def test_a_sweep_row_is_the_direct_run_of_its_values(swept):
    _, results = swept
    row = next(r for r in _rows(results) if r["controller"] == "finite_time_smc"
               and r["uncertainty.mass_scale"] == "1.6" and r["controller.d0"] == "24.0"
               and r["status"] == "ok")
    scenario = load_scenario("vertical_lift")
    scenario.duration = 0.2
    scenario.uncertainty.mass_scale = 1.6
    loop = build_closed_loop(scenario, "finite_time_smc")
    context = loop.default_context()
    loop.controller.set_parameters(context, d0=24.0)
    metrics, _ = run_metrics(simulate(loop, context))
    for key in ("average_tracking_error_m", "control_effort_N2s", "force_total_variation_N"):
        assert float(row[key]) == pytest.approx(np.mean(metrics[key]), rel=1e-12), key


def test_the_same_command_resumes(swept, capsys):
    folder, results = swept
    before = results.read_text()
    lines = before.splitlines(keepends=True)
    # A sweep killed while writing its last row: that row is cut short.
    results.write_text("".join(lines[:-3]) + lines[-3][:20])
    assert main(["sweep", str(folder / "spec.yaml"), "--out", str(folder / "out"),
                 "--workers", "1"]) == 0
    assert "12 runs, 9 already in" in capsys.readouterr().out
    rows = _rows(results)
    complete = [r for r in rows if r["status"] in ("ok", "diverged", "failed")]
    assert len({r["run"] for r in complete}) == 12
    assert main(["sweep", str(folder / "spec.yaml"), "--out", str(folder / "out")]) == 0
    assert "12 already in" in capsys.readouterr().out  # nothing left to run


@pytest.mark.parametrize("spec, message", [
    (SPEC.replace("uncertainty.mass_scale", "uncertainty.mass"),
     "unknown key 'uncertainty.mass'"),
    (SPEC.replace("[1.0, 1.6]", "[1.0, heavy]"), "uncertainty.mass_scale = \\[1.0, 'heavy'\\]"),
    (SPEC.replace("controller.d0", "controller.kq"),
     "no chosen controller .* has the parameter 'kq'"),
    (SPEC.replace("[pd, finite_time_smc]", "[pd, mpc]"), "unknown controller 'mpc'"),
    ("scenario: vertical_lift\ncontrollers: [pd]\ngrid: {}\n", "the grid is empty"),
    (SPEC.replace("[1.0, 1.6]", "[1.0, -2.0]"), "mass_scale = -2.0: must be in"),
    (SPEC + "colour: red\n", "unknown field 'colour'"),
])
def test_bad_specs_are_refused_before_anything_runs(tmp_path, capsys, spec, message):
    import re

    (tmp_path / "spec.yaml").write_text(spec)
    with pytest.raises(ValueError, match=message):
        load_sweep(tmp_path / "spec.yaml")
    assert main(["sweep", str(tmp_path / "spec.yaml"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(message, err)
    assert not (tmp_path / "out").exists()


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_sweep_on_a_scheduler_started_separately(tmp_path):
    dask = shutil.which("dask", path=str(Path(sys.executable).parent))
    assert dask, "the dask command line comes with dask[distributed]"
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    scheduler = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port",
                                  str(port), "--no-dashboard"], stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
    worker = subprocess.Popen([dask, "worker", address, "--nworkers", "1", "--nthreads", "1",
                               "--no-dashboard"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    try:
        time.sleep(3.0)
        spec = SPEC.replace("[pd, finite_time_smc]", "[pd]").replace(
            ", [0.0, 0.0, 1.0e6]", "").replace("  controller.d0: [24.0, 48.0]\n", "")
        (tmp_path / "spec.yaml").write_text(spec)
        assert main(["sweep", str(tmp_path / "spec.yaml"), "--out", str(tmp_path / "out"),
                     "--scheduler", address]) == 0
        rows = read_results(tmp_path / "out" / "results.csv")
        assert len(rows) == 2 and all(r["status"] == "ok" for r in rows)
    finally:
        worker.terminate()
        scheduler.terminate()
        worker.wait(timeout=30)
        scheduler.wait(timeout=30)


def test_monte_carlo_samples_are_seeded_and_within_their_ranges(tmp_path):
    spec = tmp_path / "mc.yaml"
    spec.write_text("scenario: vertical_lift\nduration: 0.1\ncontrollers: [pd, linear_smc]\n"
                    "grid:\n  disturbance.force: [[0.0, 0.0, 10.0], [0.0, 0.0, 30.0]]\n"
                    "random:\n  samples: 5\n  seed: 4\n  ranges:\n"
                    "    uncertainty.mass_scale: [0.8, 1.5]\n")
    first, again = load_sweep(spec), load_sweep(spec)
    # controllers x grid points x samples
    assert first.run_count == len(list(first.tasks())) == 2 * 2 * 5
    assert [t.run for t in first.tasks()] == [t.run for t in again.tasks()]
    scales = [t.values["uncertainty.mass_scale"] for t in first.tasks()]
    assert all(0.8 <= s <= 1.5 for s in scales) and len(set(scales)) == 10
    assert first.keys == ["disturbance.force", "uncertainty.mass_scale"]
    spec.write_text(spec.read_text().replace("seed: 4", "seed: 5"))
    assert [t.run for t in load_sweep(spec).tasks()] != [t.run for t in first.tasks()]
