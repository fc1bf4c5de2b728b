"""The files of the forward-kinematics study (Case 4): its table, figure and JSON."""

import json
from pathlib import Path
from typing import Any

import numpy as np

from gsp_drake import files


def format_table(study: dict[str, Any]) -> str:
    """The study's text table: per initializer its times, iterations and errors."""
    head = (f"{'guess':<11}{'guess us':>14}{'LM us':>14}{'solve us':>10}{'iters':>7}"
            f"{'true %':>8}{'guess mm':>10}{'guess deg':>10}{'batch ms':>10}{'scipy us':>10}"
            f"{'x scipy':>9}")
    lines = [f"FK study: {study['points']} poses, median (p95) per single solve", head,
             "-" * len(head)]
    for name, row in study["initializers"].items():
        solve, guess, lm = row["single_solve_time"], row["initial_guess_time"], row["lm_time"]
        lines.append(
            f"{name:<11}"
            f"{guess['median_us']:>6.1f} ({guess['p95_us']:>5.1f})"
            f"{lm['median_us']:>6.1f} ({lm['p95_us']:>5.1f})"
            f"{(solve['median_us'] if solve else float('nan')):>10.1f}"
            f"{row['lm_iterations']['median']:>7.0f}"
            f"{100 * row['true_pose_share']:>8.2f}"
            f"{row['initial_guess_error']['position_rms_mm']:>10.4f}"
            f"{row['initial_guess_error']['rotation_rms_deg']:>10.5f}"
            f"{row['batch']['total_ms_median']:>10.2f}"
            f"{row['scipy_lm']['median_us']:>10.1f}"
            f"{row['scipy_lm']['speedup_of_lm_median']:>9.1f}")
    lines.append("guess mm/deg: RMS initial-guess error; x scipy: scipy LM median / our LM median "
                 "from the same guesses")
    return "\n".join(lines)


def plot_study(study: dict[str, Any], path: str | Path) -> None:
    """fk_study.png: (a) guess and LM times per solve, (b) guess errors and LM iterations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(study["initializers"])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    data = [study["initializers"][n]["_samples_us"]["guess"] for n in names]
    data_lm = [study["initializers"][n]["_samples_us"]["lm"] for n in names]
    positions = np.arange(len(names))
    axes[0].boxplot(data, positions=positions - 0.18, widths=0.3, showfliers=False,
                    patch_artist=True, boxprops={"facecolor": "tab:blue", "alpha": 0.6})
    axes[0].boxplot(data_lm, positions=positions + 0.18, widths=0.3, showfliers=False,
                    patch_artist=True, boxprops={"facecolor": "tab:orange", "alpha": 0.6})
    axes[0].set_xticks(positions, names)
    axes[0].set_ylabel("time per solve (µs)")
    axes[0].set_title("(a) initial guess (blue) and LM refinement (orange)")
    medians = [study["initializers"][n]["lm_iterations"]["median"] for n in names]
    errors = [study["initializers"][n]["initial_guess_error"]["position_rms_mm"] for n in names]
    axes[1].bar(positions, errors, color="tab:green", alpha=0.7)
    axes[1].set_yscale("log")
    axes[1].set_xticks(positions, [f"{n}\n{m:.0f} it." for n, m in zip(names, medians)])
    axes[1].set_ylabel("initial-guess position error, RMS (mm)")
    axes[1].set_title("(b) guess error and median LM iterations")
    fig.suptitle(f"Forward kinematics over {study['points']} workspace poses (Fig. 15 "
                 "equivalent)")
    fig.tight_layout()
    files.save_figure(fig, path, dpi=120)
    plt.close(fig)


def write_outputs(study: dict[str, Any], out_dir: str | Path) -> Path:
    """fk_study.png, fk_study.json (without the raw samples) and fk_study.txt in
    ``out_dir``; returns the folder."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    plot_study(study, out_dir / "fk_study.png")
    public = json.loads(json.dumps(study))
    for row in public["initializers"].values():
        row.pop("_samples_us")
    files.write_json(out_dir / "fk_study.json", public)
    files.write_text(out_dir / "fk_study.txt", format_table(study) + "\n")
    return out_dir
