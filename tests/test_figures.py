"""The figures and tables say what they show: the scorecard's panels titled in words with their
unit and which way is better (from ``metrics.METRICS``), the step-rejection study's x ticks
apart, no legend entry of the fault study for a curve hidden under another, and ``tables.md``'s
marks for a missing value each meaning one thing."""

import json

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from gsp_drake.metrics import METRICS  # noqa: E402
from gsp_drake.paper.names import PAPER_CONTROLLERS  # noqa: E402
from gsp_drake.paper.tables import write_tables  # noqa: E402
from gsp_drake.scoring import scorecard  # noqa: E402
from tests.conftest import load_script  # noqa: E402


def test_the_scorecard_panels_say_their_metric_unit_and_direction_in_words():
    rows = scorecard.read_reference()
    kinds = {r["controller"]: "reference" for r in rows} | {rows[0]["controller"]: "scored"}
    figure = scorecard.scorecard_figure(rows, kinds)
    panels = [ax for ax in figure.axes if ax.get_visible()]
    assert len(panels) == len(METRICS)
    for ax, metric in zip(panels, METRICS):
        title = ax.get_title()
        assert metric.name not in title, f"panel {metric.name} titled by its raw key"
        assert scorecard.PANEL_TITLES[metric.name] in title
        assert f"({metric.better} is better" in title
        other = "higher" if metric.better == "lower" else "lower"
        assert f"{other} is better" not in title
        assert ("dashed: the goal" in title) == (metric.goal is not None)
        assert ax.get_ylabel() == scorecard.UNIT_WORDS[metric.unit]
        ticks = [t.get_text() for t in ax.get_xticklabels()]
        assert ticks[:2] == ["PD", "APID"] and all(t.get_fontsize() >= 9
                                                   for t in ax.get_xticklabels())
    robustness = panels[[m.name for m in METRICS].index("robustness_share")]
    assert "higher is better" in robustness.get_title()
    assert "gsp-drake" not in figure.get_suptitle()  # a title, not a command line
    # Three panels a row: at a page's ~800 px its 9 pt words are ~10 px high.
    assert figure.get_figwidth() <= 10.5
    plt.close(figure)


def _overlapping(labels, gap_px=4.0):
    """The pairs of shown tick labels closer than ``gap_px`` (touching reads as one label)."""
    boxes = [t.get_window_extent().padded(gap_px / 2) for t in labels
             if t.get_visible() and t.get_text()]
    return [(a, b) for i, a in enumerate(boxes) for b in boxes[i + 1:] if a.overlaps(b)]


def test_the_step_rejection_study_has_its_x_ticks_apart():
    studies = load_script("sweep_studies")
    rows = [{"controller.d0": str(d0), "disturbance.step_force": json.dumps([0, 0, step]),
             "status": "ok", "average_tracking_error_m": str(1e-4 * (1 + step) / d0 ** 0.5)}
            for d0 in (24.0, 48.0, 96.0, 192.0, 384.0) for step in (0.0, 50.0, 100.0, 200.0)]
    figure, table = studies.step_rejection_figure(rows)
    (ax,) = figure.axes
    figure.canvas.draw()
    labels = ax.get_xticklabels(minor=False) + ax.get_xticklabels(minor=True)
    shown = [t.get_text() for t in labels if t.get_visible() and t.get_text()]
    assert shown == ["24", "48", "96", "192", "384"], shown
    assert not _overlapping(labels)
    assert set(table["error_m_by_step_then_d0"]) == {"0", "50", "100", "200"}
    plt.close(figure)


def _results(noise, quantization, fk):
    """fault_study.py's results: each controller's error per level (and the FK's)."""
    levels = ["1e-06", "1e-05", "0.0001", "0.001"]
    results = {"noise": {}, "quantization": {}}
    for name in PAPER_CONTROLLERS:
        results["noise"][name] = {"0": {"final_1s_error_m": noise[name][0]}}
        results["quantization"][name] = {"0": {"final_1s_error_m": quantization[name][0]}}
        for level, a, b, c in zip(levels, noise[name], quantization[name], fk.get(name, [])
                                  or [None] * 4):
            results["noise"][name][level] = {"final_1s_error_m": a,
                                             "fk_position_error_rms_m": c}
            results["quantization"][name][level] = {"final_1s_error_m": b}
    return results


def _hidden(ax):
    """The legend entries of curves drawn exactly under a later one, as wide and as large."""
    lines = [line for line in ax.get_lines() if not line.get_label().startswith("_")]
    hidden = []
    for i, low in enumerate(lines):
        for high in lines[i + 1:]:
            y, z = np.asarray(low.get_ydata(), float), np.asarray(high.get_ydata(), float)
            if y.shape == z.shape and np.allclose(y, z, rtol=0.05, equal_nan=True) and \
                    low.get_linewidth() <= high.get_linewidth() and \
                    low.get_markersize() <= high.get_markersize():
                hidden.append((low.get_label(), high.get_label()))
    return hidden


def test_no_legend_entry_of_the_fault_study_is_a_hidden_curve():
    study = load_script("fault_study")
    # As measured: PD and APID track to within 0.3 %, Prop SM and PropSat's FK errors agree.
    base = {"pd": 5.978e-3, "adaptive_pid": 5.958e-3, "linear_smc": 4.8e-5,
            "finite_time_smc": 3.7e-5, "finite_time_smc_sat": 1.2e-4}
    errors = {name: [value * (1 + 0.01 * k) for k in range(5)] for name, value in base.items()}
    fk = {"finite_time_smc": [1.6e-6, 1.6e-5, 1.6e-4, 1.6e-3],
          "finite_time_smc_sat": [1.61e-6, 1.6e-5, 1.6e-4, 1.6e-3]}
    results = _results(errors, errors, fk)
    noise = study.noise_figure(results)
    for ax in noise.axes:
        assert not _hidden(ax), _hidden(ax)
    texts = [t.get_text() for t in noise.axes[0].get_legend().get_texts()]
    assert "PD (under APID)" in texts and "APID" in texts
    fk_figure = study.fk_figure(results)
    (ax,) = fk_figure.axes
    assert not _hidden(ax), _hidden(ax)
    assert [t.get_text() for t in ax.get_legend().get_texts()][:2] == \
        ["Prop SM (under PropSat)", "PropSat"]
    # Curves apart are drawn alike, their labels plain.
    assert study._same([1.0, 2.0], [1.01, 2.0]) and not study._same([1.0, 2.0], [1.5, 2.0])
    assert not study._same([1.0, None], [1.0, 2.0])
    for figure in (noise, fk_figure):
        plt.close(figure)


def _case(convergence):
    legs = [1e-4] * 6
    return {"average_tracking_error_m": legs, "convergence_time_steps": convergence,
            "control_effort_N2s": [100.0] * 6, "force_total_variation_N": [10.0] * 6}


def test_tables_md_marks_a_leg_that_never_settles_apart_from_a_missing_paper_value(tmp_path):
    case = {name: _case([50, 60, 70, 80, 90, 100]) for name in PAPER_CONTROLLERS}
    case["linear_smc"] = _case([222, 230, None, None, None, None])
    write_tables({"complex_trajectory": case}, tmp_path)
    text = (tmp_path / "tables.md").read_text()
    caption = text.splitlines()[2]
    assert "– where the paper gives no value" in caption and "n/s: the leg never settles" \
        in caption
    convergence = text.split("## Table 2: convergence time")[1].split("## ")[0]
    (ours,) = [line for line in convergence.splitlines() if line.startswith("| LSM | ours |")]
    assert ours.split(" | ")[2:] == ["222", "230", "n/s", "n/s", "n/s", "n/s", "n/s |"]
    assert "–" not in ours
    # The paper gives no PropSat row at all; a missing paper value is the dash alone.
    assert "| PropSat | paper |" not in text
    for line in text.splitlines():
        if "| ours |" in line:
            assert "–" not in line, line
