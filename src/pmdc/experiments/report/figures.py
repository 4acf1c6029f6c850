"""The report's figures (PNG): training curves, best trajectories, ensemble variance.

Fig. 3 (a-f), Fig. 3 (g-i) and Fig. 2 of the paper, from the collected runs, and the teleop
layout's training curves against the best classical controller.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np

from pmdc.experiments.evaluation import Evaluation
from pmdc.experiments.grids import Grid
from pmdc.experiments.report.collect import Cells, Run
from pmdc.experiments.report.statistics import pooled_reward
from pmdc.experiments.report.tables import delay_label, method_label
from pmdc.experiments.report.teleop import all_steps_level, best_classical
from pmdc.experiments.rundir import (
    EVALUATION,
    atomic_path,
)


def _curve(run: Run, edges: np.ndarray) -> np.ndarray:
    """``-mean_tracking_error`` averaged within each step bin (NaN where a bin is empty).

    An episode counts in the bin its last step falls in, ``(start, end]``. The episode that ends
    past the steps the sweep asks of the run (an episode runs to its end) is left out, as the
    extension rule's curve leaves it (:func:`~pmdc.experiments.extension.training_curve`): in a
    grid whose extended cells draw the axis further, it would be a bin of its own past the
    run's end.
    """
    steps = np.array([float(row["env_steps"]) for row in run.metrics])
    reward = -np.array([float(row["mean_tracking_error"]) for row in run.metrics])
    if run.steps is not None:
        within = steps <= run.steps
        steps, reward = steps[within], reward[within]
    index = np.digitize(steps - 1, edges[1:-1])
    return np.array(
        [reward[index == k].mean() if np.any(index == k) else np.nan for k in range(len(edges) - 1)]
    )


def _step_bins(steps: int, episode_steps: int = 50) -> np.ndarray:
    """Edges of up to 40 bins over ``steps``, each at least five episodes wide."""
    count = int(np.clip(steps // (5 * episode_steps), 1, 40))
    return np.linspace(0, steps, count + 1)


def _mean_band(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean over seeds (rows) and the half-width of its 95% t interval (0 for one seed)."""
    from scipy import stats

    count = np.sum(~np.isnan(curves), axis=0)  # seeds with data in each step bin
    with warnings.catch_warnings():  # a step bin without an episode end is NaN, not an error
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(curves, axis=0)
        spread = np.nanstd(curves, axis=0, ddof=1)
        half = stats.t.ppf(0.975, count - 1) * spread / np.sqrt(count)
    return mean, np.where(count >= 2, half, 0.0)


def _fitted_limits(values: np.ndarray, least: float = 1e-3) -> tuple[float, float]:
    """Y-limits around ``values`` (NaN ignored) with a quarter of their range spare each side.

    At least ``least`` is spare (in the values' unit). The training curves' axes are fitted to
    the means, not to the bands: a band over two or three seeds is wide (Student's t), and one
    seed's bad episodes would flatten every curve.
    """
    low, high = float(np.nanmin(values)), float(np.nanmax(values))
    spare = max(0.25 * (high - low), least)
    return low - spare, high + spare


def _finish_training_axis(
    axis: Any, shown: list[np.ndarray], ylabel: str, least: float = 1e-3
) -> None:
    """Label a training-curve panel and fit its y-axis to the curves ``shown``."""
    if shown:
        axis.set_ylim(*_fitted_limits(np.concatenate(shown), least))
    axis.set_xlabel("training steps")
    axis.xaxis.set_major_formatter(lambda steps, _: f"{steps / 1000:g}k" if steps else "0")
    axis.set_ylabel(ylabel)
    axis.grid(alpha=0.3)
    if axis.get_legend_handles_labels()[0]:
        axis.legend(fontsize=7)


def figure_training(grid: Grid, cells: Cells, path: Path) -> bool:
    """Fig. 3 (a–c) SBSP vs ABSP and (d–f) PMDC vs A-SAC vs SAC, per delay; False if empty."""
    import matplotlib.pyplot as plt

    panels = [("pmdc", "pmdc-absp"), ("pmdc", "asac", "asac-no-age", "sac")]
    edges = _step_bins(grid.most_steps)
    centres = (edges[:-1] + edges[1:]) / 2
    figure, axes = plt.subplots(
        2, len(grid.delays), figsize=(4.2 * len(grid.delays), 6.5), squeeze=False
    )
    drawn = False
    for row, methods in enumerate(panels):
        for column, delay in enumerate(grid.delays):
            axis = axes[row][column]
            letter = "abcdefghi"[row * len(grid.delays) + column] if len(grid.delays) == 3 else ""
            axis.set_title(f"({letter}) {delay_label(grid, delay)}" if letter else delay)
            shown: list[np.ndarray] = []  # the mean curves, which the y-axis is fitted to
            for method in methods:
                runs = [run for run in cells.get(method, delay) if run.metrics]
                if not runs:
                    continue
                mean, half = _mean_band(np.array([_curve(run, edges) for run in runs]))
                label = f"{method_label(grid, method)} (n={len(runs)})"
                line = axis.plot(
                    centres, mean, marker="." if len(centres) < 20 else "", label=label
                )[0]
                axis.fill_between(
                    centres, mean - half, mean + half, color=line.get_color(), alpha=0.2
                )
                shown.append(mean)
                drawn = True
            pd = cells.get("pd", delay)
            if row == 1 and pd:
                level = pooled_reward(pd)[0]
                axis.axhline(level, color="grey", linestyle="--", label=method_label(grid, "pd"))
                shown.append(np.array([level]))
            _finish_training_axis(axis, shown, "reward per step (m)")
    figure.suptitle(
        "Training curves: -tracking error per episode, mean over seeds, 95% band "
        "(axes fitted to the means)"
    )
    figure.tight_layout()
    save_figure(figure, path)
    return drawn


def figure_teleop_training(grid: Grid, cells: Cells, path: Path) -> bool:
    """Every learned method's training curve per teleop delay, with the best classical level.

    The curve is the training episodes' tracking error against the operator (mm, over every
    step, the settling steps included), mean over seeds with a 95% band; the dashed line is the
    best classical controller's on the same footing (:func:`~pmdc.experiments.report.teleop.
    all_steps_level`). False if no teleop run has finished.
    """
    import matplotlib.pyplot as plt

    delays = [d for d in grid.delays if grid.spec(d).layout == "teleop"]
    if not delays:
        return False
    edges = _step_bins(grid.most_steps)
    centres = (edges[:-1] + edges[1:]) / 2
    figure, axes = plt.subplots(1, len(delays), figsize=(4.2 * len(delays), 3.8), squeeze=False)
    drawn = False
    for axis, delay in zip(axes[0], delays, strict=True):
        shown: list[np.ndarray] = []
        for method in grid.methods:
            runs = [run for run in cells.get(method, delay) if run.metrics]
            if not runs:
                continue
            mean, half = _mean_band(-1000 * np.array([_curve(run, edges) for run in runs]))
            label = f"{method_label(grid, method)} (n={len(runs)})"
            colour = axis.plot(centres, mean, label=label)[0].get_color()
            axis.fill_between(centres, mean - half, mean + half, color=colour, alpha=0.2)
            shown.append(mean)
            drawn = True
        best, level = best_classical(grid, cells, delay), all_steps_level(grid, cells, delay)
        if best is not None and level is not None:
            axis.axhline(1000 * level, color="grey", linestyle="--", label=method_label(grid, best))
            shown.append(np.array([1000 * level]))
        axis.set_xlim(0, grid.most_steps)
        axis.set_title(delay_label(grid, delay))
        _finish_training_axis(axis, shown, "tracking error (mm)", least=5.0)
    figure.suptitle(
        "Training curves: tracking error against the operator per training episode (every "
        "step), mean over seeds, 95% band; dashed: the best classical controller's evaluation"
    )
    figure.tight_layout()
    save_figure(figure, path)
    return drawn


def figure_trajectories(grid: Grid, cells: Cells, path: Path) -> bool:
    """Fig. 3 (g–i): the best of the test episodes of each method under the largest delay."""
    import matplotlib.pyplot as plt

    delay = grid.delays[-1]
    methods = [m for m in ("pmdc", "asac", "sac") if m in grid.methods]
    if not methods:
        return False
    figure, axes = plt.subplots(1, len(methods), figsize=(4.2 * len(methods), 3.6), squeeze=False)
    drawn = False
    for column, method in enumerate(methods):
        axis = axes[0][column]
        runs = [run for run in cells.get(method, delay) if (run.directory / EVALUATION).is_file()]
        axis.set_title(
            f"({'ghi'[column]}) {method_label(grid, method)}, {delay_label(grid, delay)}"
        )
        if not runs:
            axis.text(0.5, 0.5, "no finished run", ha="center", transform=axis.transAxes)
            continue
        run = min(runs, key=lambda run: run.seed)
        evaluation = Evaluation.load(run.directory / EVALUATION)
        best = evaluation.best_episode()
        start = evaluation.local_positions[best, 0]  # displacements: the motion fills the axis
        for k, (coordinate, colour) in enumerate(zip("xyz", ("C0", "C1", "C2"), strict=True)):
            axis.plot(
                evaluation.local_positions[best, :, k] - start[k],
                color=colour,
                linestyle="--",
                label=f"operator {coordinate}",
            )
            axis.plot(
                evaluation.remote_positions[best, :, k] - start[k],
                color=colour,
                label=f"remote {coordinate}",
            )
        reward = evaluation.rewards[best].mean()
        axis.set_xlabel(f"step (seed {run.seed}, episode {best}, reward {reward:.4f} m)")
        axis.set_ylabel("position from the operator's start (m)")
        axis.grid(alpha=0.3)
        axis.legend(fontsize=6, ncol=2)
        drawn = True
    figure.tight_layout()
    save_figure(figure, path)
    return drawn


def _variance_curve(run: Run, edges: np.ndarray, window: int) -> list[float] | None:
    """A run's mean ensemble variance per step bin, from its first episode with a spread."""
    rows = [row for row in run.metrics if float(row.get("ensemble_variance") or 0) > 0]
    if not rows:
        return None
    steps = np.array([float(row["env_steps"]) for row in rows])
    steps -= steps[0]
    variance = np.array([float(row["ensemble_variance"]) for row in rows])
    index = np.digitize(steps, edges[1:-1])
    inside = [(index == k) & (steps <= window) for k in range(len(edges) - 1)]
    return [variance[mask].mean() if np.any(mask) else np.nan for mask in inside]


def figure_variance(grid: Grid, cells: Cells, path: Path) -> bool:
    """Fig. 2: the ensemble's variance per episode over its first quarter-run of training.

    The clock starts at the first episode with a spread (the ensemble predicts no change, with
    no spread, until it has trained), and runs for a quarter of the run's steps. SBSP (solid)
    and ABSP (dashed) share the ensemble's design but not its inputs. Each step records the
    variance of the call that makes the agent's state, and in both that call's input is itself a
    prediction: ABSP's is the last of a rollout of alpha or more calls from the newest
    observation, SBSP's one step beyond its buffer, whose states are older predictions shifted by
    each observation's error (Algorithm 1, lines 13-16).
    """
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(8, 4.2))
    window = max(grid.steps // 4, 1)
    edges = _step_bins(window)
    centres = (edges[:-1] + edges[1:]) / 2
    drawn = False
    for method, style in (("pmdc", "-"), ("pmdc-absp", "--")):
        for colour, delay in enumerate(grid.delays):
            curves = [
                curve
                for run in cells.get(method, delay)
                if (curve := _variance_curve(run, edges, window)) is not None
            ]
            if not curves:
                continue
            # Variances spread over decades: the mean and band are taken over their logarithms.
            mean, half = _mean_band(np.log10(np.array(curves)))
            label = f"{'SBSP' if method == 'pmdc' else 'ABSP'} {delay_label(grid, delay)}"
            axis.plot(
                centres, 10**mean, style, color=f"C{colour}", label=f"{label} (n={len(curves)})"
            )
            axis.fill_between(
                centres, 10 ** (mean - half), 10 ** (mean + half), color=f"C{colour}", alpha=0.2
            )
            drawn = True
    axis.set_yscale("log")
    axis.set_xlabel("training steps since the ensemble's first gradient step")
    axis.set_ylabel("variance per prediction")
    axis.set_title(
        "Fig. 2: ensemble variance over the initial training period\n"
        "(geometric mean over seeds, 95% band)"
    )
    axis.grid(alpha=0.3)
    if drawn:
        axis.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    figure.tight_layout()
    save_figure(figure, path)
    return drawn


def save_figure(figure: Any, path: Path) -> None:
    """Write a figure through a temporary file, so a PNG is whole or absent."""
    import matplotlib.pyplot as plt

    with atomic_path(path) as temporary:
        figure.savefig(temporary, dpi=110, format="png")
    plt.close(figure)
