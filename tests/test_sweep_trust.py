"""Results you can trust at scale (issue 14): a sweep folder bound to the study that made it,
one writer, whole rows only, bounded before anything runs, and every failure in one line."""

import csv
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import tracemalloc
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, rule

from gsp_drake.cli import main
from gsp_drake.resources import scenario_dir
from gsp_drake.sweeps.results_file import ResultsFile, whole_rows
from gsp_drake.sweeps.sweep import columns, load_sweep, read_results, run_sweep

SCENARIO = (scenario_dir() / "vertical_lift.yaml").read_text()


def _spec(folder, *, forces="[[0.0, 0.0, 10.0], [0.0, 0.0, 30.0]]", duration=0.05,
          controllers="[pd]", extra=""):
    if not (folder / "scenario.yaml").exists():
        (folder / "scenario.yaml").write_text(SCENARIO)
    spec = folder / "spec.yaml"
    spec.write_text(f"scenario: scenario.yaml\nduration: {duration}\ncontrollers: {controllers}\n"
                    f"grid:\n  uncertainty.mass_scale: [1.0, 1.3]\n"
                    f"  disturbance.force: {forces}\n{extra}")
    return spec


def _one_line(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def _header(path):
    """The first row of a results file (the file closed again)."""
    with path.open(newline="") as file:
        return next(csv.reader(file))


@pytest.fixture(scope="module")
def client(dask_client):
    return dask_client


@pytest.fixture(scope="module")
def clean(tmp_path_factory, client):
    """A clean sweep: 4 runs (PD, 2 masses x 2 forces)."""
    folder = tmp_path_factory.mktemp("clean")
    spec = _spec(folder)
    results = run_sweep(spec, folder / "out", client=client, log=lambda *_: None)
    return folder, spec, {r["run"]: r for r in read_results(results)}


def test_results_carry_the_duration_and_the_full_run_id(clean):
    _, _, rows = clean
    assert len(rows) == 4
    for run, row in rows.items():
        assert re.fullmatch(r"[0-9a-f]{64}", run)
        assert float(row["duration"]) == 0.05 and row["status"] == "ok"


def test_an_edited_scenario_file_is_another_study(tmp_path, client, capsys):
    """The finding: an edited disturbance rerun into the same --out gave "4 runs, 4 already
    in ..., 0 to run". Every run's id is now a hash of its resolved scenario."""
    spec = _spec(tmp_path)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 0
    capsys.readouterr()
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(SCENARIO.replace("duration: 2.0", "duration: 2.0  # edited"))
    assert main(["sweep", str(spec), "--out", str(out)]) == 0  # a comment changes nothing
    assert "4 already in" in capsys.readouterr().out
    # The grid sets disturbance.force: the edit that changes the runs is one it does not set.
    scenario.write_text(SCENARIO.replace("torque: [0.0, 0.0, 0.0]", "torque: [0.0, 0.0, 5.0]"))
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "holds another study: scenario.disturbance.torque differs" in line
    assert "[0.0, 0.0, 0.0]" in line and "[0.0, 0.0, 5.0]" in line and "--new" in line
    old = (out / "results.csv").read_text()
    assert main(["sweep", str(spec), "--out", str(out), "--new", "--workers", "1"]) == 0
    assert "4 of 4 runs: 4 ok" in capsys.readouterr().out
    kept = list(out.glob("previous-*/results.csv"))
    assert len(kept) == 1 and kept[0].read_text() == old
    new_rows = read_results(out / "results.csv")
    assert {r["run"] for r in new_rows}.isdisjoint({r["run"] for r in read_results(kept[0])})


@pytest.mark.parametrize("change, differs", [
    ({"duration": 0.1}, "scenario.duration"),
    ({"forces": "[[0.0, 0.0, 10.0], [0.0, 0.0, 40.0]]"}, "grid.disturbance.force"),
])
def test_other_grid_values_or_duration_are_refused(clean, tmp_path, capsys, change, differs):
    folder, spec, _ = clean
    out = tmp_path / "out"
    shutil.copytree(folder / "out", out)
    (tmp_path / "scenario.yaml").write_text(SCENARIO)
    before = (out / "results.csv").read_text()
    assert main(["sweep", str(_spec(tmp_path, **change)), "--out", str(out)]) == 2
    assert f"holds another study: {differs} differs" in _one_line(capsys.readouterr().err)
    assert (out / "results.csv").read_text() == before  # nothing appended


def test_a_second_sweep_on_a_folder_is_refused_naming_the_holder(clean, tmp_path, capsys):
    folder, spec, _ = clean
    out = tmp_path / "out"
    shutil.copytree(folder / "out", out)
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sys, time
        from gsp_drake.sweeps.results_file import folder_lock
        with folder_lock({str(out)!r}):
            print("locked", flush=True)
            time.sleep(60)
    """)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert main(["sweep", str(spec), "--out", str(out)]) == 2
        line = _one_line(capsys.readouterr().err)
        assert f"in use by another sweep (process {holder.pid})" in line
    finally:
        holder.kill()
        holder.communicate()  # waits for it, and closes its stdout pipe
    assert main(["sweep", str(spec), "--out", str(out)]) == 0  # the lock went with its holder


def test_a_cut_row_is_dropped_rerun_and_not_counted(clean, tmp_path, capsys):
    folder, spec, rows = clean
    out = tmp_path / "out"
    shutil.copytree(folder / "out", out)
    results = out / "results.csv"
    lines = results.read_text().splitlines(keepends=True)
    # The finding: a cut inside the last cell ("...,0.3" -> "...,0") was a complete row;
    # here the cut also keeps every column, so only the checksum can tell.
    last = lines[-1].rstrip("\n")
    cut_cell = last[:-3] + "\n"
    half = lines[2][: len(lines[2]) // 2] + "\n"
    results.write_text("".join([lines[0], lines[1], half, *lines[3:-1], cut_cell]))
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 0
    printed = capsys.readouterr().out
    assert "dropped 2 incomplete or repeated row(s)" in printed
    assert "4 runs, 2 already in" in printed and "4 of 4 runs: 4 ok" in printed
    again = results.read_text().splitlines()
    assert len(again) == 5  # header + each run once: the cut rows are gone from the file
    for row in read_results(results):
        for key in ("average_tracking_error_m", "control_effort_N2s"):
            assert row[key] == rows[row["run"]][key]


class KilledAndTruncated(RuleBasedStateMachine):
    """A results file appended to, killed mid-row and truncated anywhere, then resumed: each
    run ends up exactly once, with the clean sweep's cells."""

    clean_rows: dict = {}
    header: list = []
    folder: Path = Path()

    def __init__(self):
        super().__init__()
        self.path = self.folder / f"results-{time.monotonic_ns()}.csv"
        self._resume()

    def _resume(self):
        self.file = ResultsFile(self.path, self.header)
        self.file.load()
        self.pending = [r for run, r in self.clean_rows.items() if run not in self.file.rows]

    @rule()
    def a_run_finishes(self):
        if self.pending:
            self.file.append(self.pending.pop(0))

    @rule(share=st.floats(0.01, 0.99))
    def killed_while_writing_a_row(self, share):
        if not self.pending:
            return
        self.file.close()
        row = self.pending[0]
        line = ",".join(str(row.get(k, "")) for k in self.header)
        with open(self.path, "a") as handle:
            handle.write(line[: max(1, int(share * len(line)))])
        self._resume()

    @rule(share=st.floats(0.0, 1.0))
    def truncated_anywhere(self, share):
        self.file.close()
        size = self.path.stat().st_size
        os.truncate(self.path, int(share * size))
        self._resume()

    @invariant()
    def each_run_at_most_once_with_its_clean_cells(self):
        rows, dropped = whole_rows(self.path, self.file.header) if \
            self.path.stat().st_size else ({}, 0)
        for run, row in rows.items():
            clean = self.clean_rows[run]
            assert all(row[k] == str(clean[k]) for k in self.header)

    def teardown(self):
        while self.pending:
            self.a_run_finishes()
        self.file.close()
        rows, dropped = whole_rows(self.path, self.file.header)
        lines = self.path.read_text().splitlines()
        assert dropped == 0 and len(lines) == 1 + len(self.clean_rows)
        assert set(rows) == set(self.clean_rows)


def test_killed_and_truncated_at_random_the_file_holds_each_run_once(clean, tmp_path):
    folder, spec, rows = clean
    sweep = load_sweep(spec)
    header = columns(sweep)
    KilledAndTruncated.clean_rows = {run: {k: row[k] for k in header}
                                     for run, row in rows.items()}
    KilledAndTruncated.header = header
    KilledAndTruncated.folder = tmp_path
    test = KilledAndTruncated.TestCase
    test.settings = settings(max_examples=40, stateful_step_count=12, deadline=None,
                             suppress_health_check=[HealthCheck.too_slow])
    test("runTest").runTest()


@settings(max_examples=4, deadline=None, suppress_health_check=[
    HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(cut=st.floats(0.0, 1.0))
def test_a_real_sweep_cut_anywhere_resumes_to_the_clean_results(clean, client, tmp_path_factory,
                                                               cut):
    folder, spec, rows = clean
    out = tmp_path_factory.mktemp("cut") / "out"
    shutil.copytree(folder / "out", out)
    results = out / "results.csv"
    os.truncate(results, int(cut * results.stat().st_size))
    run_sweep(spec, out, client=client, log=lambda *_: None)
    again = {r["run"]: r for r in read_results(results)}
    assert set(again) == set(rows)
    for run, row in again.items():
        assert row["average_tracking_error_m"] == rows[run]["average_tracking_error_m"]
    assert len(results.read_text().splitlines()) == 1 + len(rows)


def test_a_huge_grid_is_counted_and_refused_before_anything_is_expanded(tmp_path, capsys):
    """The finding: a 1e7-point grid grew to 3 GB in 23 s before any run."""
    values = ", ".join(str(1.0 + k / 1000) for k in range(1000))
    spec = _spec(tmp_path, extra=f"  controller.kp: [{values}]\n  controller.kd: [{values}]\n"
                 "  disturbance.torque: [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]\n"
                 "  time_step: [0.001, 0.0005]\n")
    tracemalloc.start()
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    line = _one_line(capsys.readouterr().err)
    assert "16,000,000 runs (pd: 16,000,000) are more than --max-runs 100,000" in line
    assert "--max-runs N" in line and peak < 50e6
    assert not (tmp_path / "out").exists()


def test_a_large_monte_carlo_is_checked_without_building_controllers(tmp_path):
    """The finding: a 1e5-sample Monte Carlo passed 3 GB while its spec was checked (a
    controller built per task). Checking it now builds no system and keeps no task list."""
    spec = tmp_path / "mc.yaml"
    spec.write_text("scenario: vertical_lift\nduration: 0.1\ncontrollers: [pd, finite_time_smc]\n"
                    "random:\n  samples: 50000\n  seed: 1\n  ranges:\n"
                    "    uncertainty.mass_scale: [0.8, 1.5]\n    controller.d0: [10, 100]\n")
    tracemalloc.start()
    sweep = load_sweep(spec)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert sweep.counts == {"pd": 50000, "finite_time_smc": 50000}
    assert peak < 20e6
    first = [t for _, t in zip(range(3), sweep.tasks())]
    assert first[0].controller == "pd" and "controller.d0" not in first[0].values
    assert "controller.d0" in first[1].values
    # Common random numbers: both controllers see the same mass at the same draw.
    assert first[0].values["uncertainty.mass_scale"] == first[1].values["uncertainty.mass_scale"]


def test_too_many_workers_are_capped_with_a_note(clean, tmp_path, capsys):
    folder, spec, _ = clean
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--workers", "1000"]) == 0
    printed = capsys.readouterr().out
    cores = len(os.sched_getaffinity(0))
    assert f"note: --workers 1000 is more than the {cores} cores here: using {cores}" in printed
    assert "4 of 4 runs: 4 ok" in printed


BOMB = "a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\n" \
       "c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]\nd: [*c, *c, *c, *c, *c, *c, *c, *c, *c]\n"


@pytest.mark.parametrize("command, name", [
    (["sweep", "{file}", "--out", "{out}"], "sweep spec"),
    (["simulate", "--scenario", "{file}", "--controller", "pd", "--out", "{out}"],
     "scenario file"),
    (["workspace", "--geometry", "{file}", "--out", "{out}"], "geometry file"),
])
def test_yaml_aliases_are_refused_in_every_file_read(tmp_path, capsys, command, name):
    path = tmp_path / "bomb.yaml"
    path.write_text(BOMB)
    argv = [a.format(file=path, out=tmp_path / "out") for a in command]
    assert main(argv) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"malformed {name} {path}: YAML aliases (*a) are not accepted at line 2" in line


def test_a_huge_value_is_cut_in_the_message(tmp_path, capsys):
    spec = _spec(tmp_path, forces="[" + ", ".join(f"[heavy{k}, 2.0]" for k in range(5000)) + "]")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    line = _one_line(capsys.readouterr().err)
    assert len(line) < 1200 and "characters)" in line


def test_an_unreachable_scheduler_is_one_line_within_its_timeout(clean, tmp_path, capsys):
    _, spec, _ = clean
    start = time.monotonic()
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--scheduler",
                 "tcp://127.0.0.1:9", "--scheduler-timeout", "2"]) == 1
    assert time.monotonic() - start < 15
    line = _one_line(capsys.readouterr().err)
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9 within 2 s" in line


@pytest.mark.parametrize("address", ["nonsense", "tcp://host", "tcp://h:99999", ""])
def test_a_malformed_scheduler_address_is_refused(clean, tmp_path, capsys, address):
    _, spec, _ = clean
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--scheduler",
                 address]) == 2
    assert "not a scheduler address (tcp://HOST:PORT)" in _one_line(capsys.readouterr().err)


def test_sigterm_on_a_sweep_says_what_completed_and_leaves_whole_rows(tmp_path):
    spec = _spec(tmp_path, forces="[" + ", ".join(f"[0.0, 0.0, {f}.0]" for f in range(12)) +
                 "]", duration=0.3)
    out = tmp_path / "out"
    process = subprocess.Popen([sys.executable, "-m", "gsp_drake.cli", "sweep", str(spec),
                                "--out", str(out), "--workers", "1"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    results = out / "results.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (not results.exists() or
                                            len(results.read_text().splitlines()) < 3):
        time.sleep(0.2)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 143
    line = [ln for ln in err.splitlines() if ln.startswith("gsp-drake:")]
    assert len(line) == 1 and re.search(r"terminated \(SIGTERM\): \d+ of 24 runs complete in "
                                        r".*results.csv \(each row whole\); the same command "
                                        "resumes", line[0]), err
    complete = int(re.search(r"(\d+) of 24", line[0]).group(1))
    rows, dropped = whole_rows(results, _header(results))
    assert dropped == 0 and len(rows) == complete >= 2
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == [".lock"]


def test_help_is_plain_text_and_workers_must_be_a_number(capsys):
    for argv in (["--help"], ["sweep", "--help"], ["simulate", "--help"]):
        assert main(argv) == 0
        printed = capsys.readouterr().out
        assert "``" not in printed and ":math:" not in printed and ".. " not in printed
    assert main(["sweep", "robustness", "--out", "x", "--workers", "abc"]) == 2
    assert "--workers: must be a positive integer, got abc" in capsys.readouterr().err


# ----------------------------------------------------------------------------- a full disk
@pytest.fixture
def small_disk(tmp_path):
    """A tmpfs of a few pages at tmp_path/disk (root only: .ci/run runs as root)."""
    disk = tmp_path / "disk"
    disk.mkdir()

    def mount(size):
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs",
                               str(disk)], capture_output=True, text=True)
        if done.returncode:
            pytest.skip(f"cannot mount a tmpfs here (needs root): {done.stderr.strip()}")

    def resize(size):
        subprocess.run(["mount", "-o", f"remount,size={size}", str(disk)], check=True)

    yield disk, mount, resize
    subprocess.run(["umount", str(disk)], capture_output=True)


def test_simulate_on_a_full_disk_leaves_no_metrics_saying_ok(tmp_path, small_disk, capsys):
    disk, mount, _ = small_disk
    mount("8k")
    scenario = tmp_path / "short.yaml"
    scenario.write_text(SCENARIO.replace("duration: 2.0", "duration: 0.2"))
    assert main(["simulate", "--scenario", str(scenario), "--controller", "pd", "--out",
                 str(disk)]) == 1
    line = _one_line(capsys.readouterr().err)
    assert re.search(r"cannot write .*short_pd.npz: No space left on device; it was not "
                     "written", line)
    assert sorted(p.name for p in disk.iterdir()) == []  # no JSON, no temporary file


def test_a_sweep_on_a_full_disk_keeps_whole_rows_and_resumes(tmp_path, small_disk, capsys):
    disk, mount, resize = small_disk
    mount("12k")  # sweep.yaml and results.csv's first page: a few rows, then full
    spec = _spec(tmp_path, forces="[" + ", ".join(f"[0.0, 0.0, {f}.0]" for f in range(8)) +
                 "]", duration=0.02)
    assert main(["sweep", str(spec), "--out", str(disk), "--workers", "1"]) == 1
    line = _one_line(capsys.readouterr().err)
    assert re.search(r"cannot write .*results.csv: No space left on device; nothing partial", line)
    results = disk / "results.csv"
    rows, dropped = whole_rows(results, _header(results))
    assert dropped == 0 and 0 < len(rows) < 16
    assert results.read_bytes().endswith(b"\n")
    resize("1m")
    assert main(["sweep", str(spec), "--out", str(disk), "--workers", "1"]) == 0
    assert "16 of 16 runs: 16 ok" in capsys.readouterr().out
