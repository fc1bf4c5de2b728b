"""What a long run keeps: the replay and the run plot are decimated (bounded whatever the
duration), the scenario check refuses a run by its measured memory rate, and ``simulate
--html`` prints no Meshcat URL (it serves none)."""

import logging
import re

import matplotlib.lines
import numpy as np
import pytest
from pydrake.geometry import Meshcat

from gsp_drake.cli import main
from gsp_drake.plotting import PLOT_BUCKETS
from gsp_drake.simulation import build_closed_loop, load_scenario, plots, simulate
from gsp_drake.simulation.closed_loop import Run
from gsp_drake.simulation.replay import (
    MAX_REPLAY_BYTES,
    MAX_REPLAY_FRAMES,
    REPLAY_FRAMES_PER_SECOND,
    quiet_drake_log,
    replay_frames,
    write_replay,
)
from gsp_drake.simulation.scenarios import (
    MAX_RUN_BYTES,
    MAX_TIME_STEP,
    RUN_BYTES_PER_STEP,
    RUN_FIXED_BYTES,
    ScenarioConfig,
    _bytes,
)

from .conftest import load_script


def longest_accepted_steps():
    """The most steps the scenario check accepts (at any time step)."""
    return int((MAX_RUN_BYTES - RUN_FIXED_BYTES) // RUN_BYTES_PER_STEP)


@pytest.fixture(scope="module")
def short_run():
    """A real 0.2 s run with the FK estimator (its replay has the most paths a frame)."""
    scenario = load_scenario("complex_trajectory")
    scenario.duration = 0.2
    return simulate(build_closed_loop(scenario, "finite_time_smc"))


def test_replay_frames_are_30_a_second_and_bounded_for_any_accepted_run():
    rate, frames = replay_frames(np.arange(2001) * 1e-3)  # 2 s at 1 ms
    assert rate == REPLAY_FRAMES_PER_SECOND and len(frames) == 61
    assert frames[0] == 0 and frames[-1] == 2000 and np.all(np.diff(frames) > 0)
    assert np.allclose(frames[:-1] * 1e-3, np.arange(60) / 30.0, atol=0.5e-3)
    # The longest run the check accepts, at the largest time step: the most simulated time.
    steps = longest_accepted_steps()
    times = np.arange(steps + 1) * MAX_TIME_STEP
    rate, frames = replay_frames(times)
    assert len(frames) == MAX_REPLAY_FRAMES and np.all(np.diff(frames) > 0)
    assert frames[-1] == steps and rate < REPLAY_FRAMES_PER_SECOND
    assert rate * times[-1] == pytest.approx(MAX_REPLAY_FRAMES - 1)
    with pytest.raises(ValueError, match="max_frames = 1"):
        replay_frames(times, max_frames=1)


def test_the_replay_of_any_accepted_run_stays_under_its_bound(short_run, tmp_path):
    """Bytes a frame measured on a real run's replay (201 frames vs 2), then the replay of
    a run as long as the check accepts (its states held: a frame's bytes do not depend on
    the values) has MAX_REPLAY_FRAMES frames, plays at the run's pace and stays under
    MAX_REPLAY_BYTES."""
    many = write_replay(short_run, tmp_path / "many.html", frames_per_second=1000.0)
    two = write_replay(short_run, tmp_path / "two.html", max_frames=2)
    per_frame = (many.stat().st_size - two.stat().st_size) / 199
    fixed = two.stat().st_size - 2 * per_frame
    assert 1000 < per_frame < 3000 and fixed < 5e6, (per_frame, fixed)
    assert fixed + MAX_REPLAY_FRAMES * per_frame < MAX_REPLAY_BYTES

    steps = longest_accepted_steps()
    s = short_run.signals
    held = {key: np.broadcast_to(s[key][-1], (steps + 1, s[key].shape[1]))
            for key in ("plant_state", "desired_pose", "pose_estimate")}
    held["time"] = np.arange(steps + 1) * MAX_TIME_STEP
    long_run = Run(loop=short_run.loop, signals=held, wall_time_s=0.0)
    meshcat = Meshcat()
    path = write_replay(long_run, tmp_path / "long.html", meshcat=meshcat)
    size = path.stat().st_size
    assert size < MAX_REPLAY_BYTES
    # Linear in the frames (frame numbers past 255 and 65535 take a byte or two more).
    assert size == pytest.approx(fixed + MAX_REPLAY_FRAMES * per_frame, rel=0.05)
    rate = meshcat.get_mutable_recording().frames_per_second()
    assert rate * held["time"][-1] == pytest.approx(MAX_REPLAY_FRAMES - 1)


def test_run_metrics_margins_of_a_long_run_are_those_computed_at_once(short_run):
    """run_metrics computes the design margins a block of steps at a time: over a run longer
    than a block (the real run's samples repeated, with one pose made extreme) they equal
    design_margins over all of it."""
    from gsp_drake.metrics import design_margins, run_metrics

    s, n = short_run.signals, 45_001
    long = {key: np.resize(value, (n, *value.shape[1:])) for key, value in s.items()}
    long["time"] = np.arange(n) * 1e-3
    worst = long["plant_state"].copy()
    worst[30_000, short_run.loop.gsp.platform_position_indices[6]] += 0.05  # 5 cm higher
    long["plant_state"] = worst
    metrics, _ = run_metrics(Run(loop=short_run.loop, signals=long, wall_time_s=0.0))
    expected = design_margins(short_run.loop.gsp, long["plant_state"], long["leg_lengths"])
    assert metrics["margins"] == expected
    first_block = design_margins(short_run.loop.gsp, long["plant_state"][:20_000],
                                 long["leg_lengths"][:20_000])
    assert expected["max_condition_number"] > first_block["max_condition_number"]


def _captured_figures(monkeypatch):
    figures, save = [], plots.files.save_figure

    def keep(figure, path, **options):
        figures.append(figure)
        save(figure, path, **options)

    monkeypatch.setattr(plots.files, "save_figure", keep)
    return figures


def _signals(duration, h=1e-3, seed=0):
    """Signals of a long run: slow motion plus 1 ms chattering, one spike of e1 and one of
    force."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration / h)) + 1) * h
    desired = 1.2 + 0.02 * np.sin(np.outer(t, np.arange(1, 7)))
    lengths = desired + 1e-4 * rng.standard_normal(desired.shape)
    lengths[len(t) // 3, 0] += 0.05  # a 50 mm spike on leg 1
    forces = 20.0 + 50.0 * np.sign(rng.standard_normal(desired.shape))
    forces[len(t) // 2, 2] = 5000.0
    return {"time": t, "leg_lengths": lengths, "desired_leg_lengths": desired,
            "leg_velocities": rng.standard_normal(desired.shape) * 1e-3,
            "desired_leg_velocities": np.zeros_like(desired), "leg_forces": forces}


def test_plot_run_decimates_long_signals_and_keeps_their_extremes(tmp_path, monkeypatch):
    figures = _captured_figures(monkeypatch)
    s = _signals(300.0)  # 300 001 samples of each signal
    plots.plot_run(s, tmp_path / "long.png", "300 s")
    assert (tmp_path / "long.png").stat().st_size > 10_000
    (figure,) = figures
    lines = [line for ax in figure.axes for line in ax.get_lines()
             if isinstance(line, matplotlib.lines.Line2D)]
    assert len(lines) == 24  # e1, e2 raw and mean, force mean: six legs each
    assert max(len(line.get_xdata()) for line in lines) <= 2 * PLOT_BUCKETS
    e1_leg1 = figure.axes[0].get_lines()[0].get_ydata()
    assert e1_leg1.max() == pytest.approx(1e3 * (s["leg_lengths"] - s["desired_leg_lengths"])
                                          [:, 0].max())
    band = figure.axes[2].collections[0].get_paths()[0].vertices
    assert len(band) <= 4 * PLOT_BUCKETS + 10 and band[:, 1].max() == 5000.0


def test_plot_run_draws_a_short_run_as_it_is(tmp_path, monkeypatch):
    figures = _captured_figures(monkeypatch)
    s = _signals(2.0)
    plots.plot_run(s, tmp_path / "short.png", "2 s")
    lengths = {len(line.get_xdata()) for line in figures[0].axes[0].get_lines()}
    assert lengths == {len(s["time"])}


def test_the_scenario_check_refuses_by_the_measured_rate(tmp_path):
    h = 1e-3
    steps = longest_accepted_steps()
    ScenarioConfig(duration=steps * h, time_step=h, name="longest").validate()
    estimate = RUN_FIXED_BYTES + (steps + 1) * RUN_BYTES_PER_STEP
    with pytest.raises(ValueError) as refused:
        ScenarioConfig(duration=(steps + 1) * h, time_step=h, name="longer").validate()
    message = str(refused.value)
    assert f"duration = {(steps + 1) * h!r}" in message
    assert f"{steps + 1:.3g} steps of 0.001 s would log {_bytes(estimate)}" in message
    assert "more than the 2 GiB a run may use" in message
    # The user's 600 s run at 1 ms: accepted only if its estimate is within the limit.
    path = tmp_path / "ten_minutes.yaml"
    path.write_text("duration: 600.0\n")
    estimate = RUN_FIXED_BYTES + 600_000 * RUN_BYTES_PER_STEP
    if estimate > MAX_RUN_BYTES:
        with pytest.raises(ValueError, match=rf"duration = 600.0: 6e\+05 steps of 0.001 s "
                                             rf"would log {re.escape(_bytes(estimate))}"):
            load_scenario(path)
    else:
        assert load_scenario(path).duration == 600.0


def test_simulate_html_prints_no_meshcat_url(tmp_path, capfd, caplog):
    scenario = tmp_path / "short.yaml"
    scenario.write_text("duration: 0.1\n")
    with caplog.at_level(logging.INFO, logger="drake"):
        assert main(["simulate", "--scenario", str(scenario), "--controller", "pd",
                     "--out", str(tmp_path / "out"), "--html"]) == 0
    printed = capfd.readouterr()
    assert (tmp_path / "out" / "replay.html").stat().st_size > 1e6
    assert "replay.html" in printed.out
    assert "http://" not in printed.out + printed.err
    assert not [r for r in caplog.records if "http://" in r.getMessage()]


def test_drake_logs_again_after_the_replays_meshcat(caplog):
    """The replay silences Drake's log only while it makes its Meshcat: the level comes back,
    and a Meshcat made afterwards still says where it listens."""
    drake = logging.getLogger("drake")
    before = drake.level
    with caplog.at_level(logging.INFO, logger="drake"):
        with quiet_drake_log():
            assert drake.getEffectiveLevel() >= logging.WARNING
            Meshcat()
        assert drake.level == logging.INFO
        Meshcat()
    said = [r.getMessage() for r in caplog.records if "http://" in r.getMessage()]
    assert len(said) == 1 and "Meshcat listening" in said[0]
    assert drake.level == before


def test_a_real_run_stays_within_the_checks_estimate(tmp_path):
    """The benchmark's own measurement (a fresh ``gsp-drake simulate --html`` process, its
    peak RSS) of a 0.5 s run is within what the check estimates for it."""
    benchmark = load_script("run_memory_benchmark")
    scenario = benchmark.scenario_file(tmp_path, "complex_trajectory", 0.5)
    result = benchmark.measure(scenario, "finite_time_smc", True, tmp_path / "out")
    estimate = RUN_FIXED_BYTES + 500 * RUN_BYTES_PER_STEP
    assert 100 * 1024 ** 2 < result["peak"] <= estimate, (result, estimate)
    assert 0 < result["replay"] < MAX_REPLAY_BYTES


def test_the_benchmark_fits_a_fixed_cost_and_a_rate():
    benchmark = load_script("run_memory_benchmark")
    fixed, rate, residual = benchmark.fit([5.0, 20.0, 60.0], [3e8 + 7e6 * d for d in
                                                              (5.0, 20.0, 60.0)])
    assert fixed == pytest.approx(3e8) and rate == pytest.approx(7e6) and residual < 1.0
