"""The teleoperation grid's tables: tracking, the best classical controller, issue 18's goal.

Every figure is in millimetres of tracking error against the operator's current position over
the operator's episode (``eval_tracking_error``), lower is better. The best classical controller
at a delay is the reference row (a fixed-gain PD; the predictive PD, whose ensemble predicts
the operator, :mod:`pmdc.experiments.predictive`; or the forecast PD, whose forecaster learns
the operator directly, :mod:`pmdc.experiments.forecasting`) with the lowest interquartile mean
there; a learned method is scored against it by the change in interquartile mean, the
probability that one of its runs tracks better than one of the controller's, and the exact
Mann-Whitney p-value (5 seeds against 5 can reach 0.008 at best). The goal's table checks
issue 18's goal cell by cell.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pmdc.experiments.evaluation import Evaluation
from pmdc.experiments.extension import CURVE_WINDOWS, mean_curve, still_falls
from pmdc.experiments.foresight import no_link_errors
from pmdc.experiments.grids import Grid
from pmdc.experiments.report.collect import Cells, Run
from pmdc.experiments.report.statistics import improvement_probability, iqm, iqm_interval
from pmdc.experiments.report.tables import (
    cell_rows,
    delay_labels,
    delay_table,
    learned_rows,
    markdown_table,
    method_label,
    row_methods,
)
from pmdc.experiments.rundir import EVALUATION

#: Issue 18's goal: at least this much less tracking error than the best classical controller,
GOAL_IMPROVEMENT = 0.30
#: at this significance,
GOAL_P_VALUE = 0.01
#: with the remote's task success at most this far below the operator's.
GOAL_SUCCESS_GAP = 0.05


def tracking_by_seed(runs: Sequence[Run]) -> dict[int, float]:
    """Each finished teleop run's tracking error (m), by seed."""
    return {
        run.seed: float(run.summary["eval_tracking_error"])
        for run in runs
        if "eval_tracking_error" in run.summary
    }


def best_classical(grid: Grid, cells: Cells, delay: str) -> str | None:
    """The classical row with the lowest interquartile tracking error at ``delay``, or None."""
    return _lowest([row for row, _ in grid.pd_rows], cells, delay)


def best_learned(grid: Grid, cells: Cells, delay: str) -> str | None:
    """The learned method with the lowest interquartile tracking error at ``delay``, or None."""
    return _lowest(grid.methods, cells, delay)


def _lowest(methods: Sequence[str], cells: Cells, delay: str) -> str | None:
    scores = {
        method: iqm(list(errors.values()))
        for method in methods
        if (errors := tracking_by_seed(cells.get(method, delay)))
    }
    finite = {method: score for method, score in scores.items() if np.isfinite(score)}
    return min(finite, key=finite.__getitem__) if finite else None


def operator_success(cells: Cells, delay: str, seeds: set[int] | None = None) -> float | None:
    """The operator's success over the evaluation episodes at ``delay``, mean over ``seeds``.

    The operator's arm does not feel the remote, so every run of a seed has the same operator
    episodes: each seed counts once, from any run that recorded it. ``seeds``: all by default.
    """
    by_seed: dict[int, float] = {}
    for (_, cell_delay), runs in cells.finished.items():
        if cell_delay == delay:
            for run in runs:
                if "eval_operator_success" in run.summary and (seeds is None or run.seed in seeds):
                    by_seed[run.seed] = float(run.summary["eval_operator_success"])
    return float(np.mean(list(by_seed.values()))) if by_seed else None


def remote_success(runs: Sequence[Run]) -> float:
    """The remote's task success over the runs' evaluation episodes, mean over runs."""
    return float(np.mean([run.summary["eval_remote_success"] for run in runs]))


def against(learned: dict[int, float], classical: dict[int, float]) -> tuple[float, float, float]:
    """Change of the interquartile tracking error, P(a learned run tracks better), exact p."""
    change = iqm(list(learned.values())) / iqm(list(classical.values())) - 1.0
    probability, p_value = improvement_probability(
        [-error for error in learned.values()], [-error for error in classical.values()]
    )
    return change, probability, p_value


def table_tracking(grid: Grid, cells: Cells) -> list[str]:
    """Interquartile tracking error (mm) with its 95% bootstrap interval, per cell.

    The best classical controller at each delay is in bold; [] when no run has the metrics.
    """
    best = {delay: best_classical(grid, cells, delay) for delay in grid.delays}

    def text(method: str, delay: str) -> str | None:
        errors = tracking_by_seed(cells.get(method, delay))
        if not errors:
            return None
        middle, low, high = (1000 * v for v in iqm_interval(list(errors.values())))
        figure = f"{middle:.1f} [{low:.1f}, {high:.1f}]{cells.count(method, delay)}"
        return f"**{figure}**" if method == best[delay] else figure

    rows, found = cell_rows(grid, row_methods(grid), grid.delays, text)
    return delay_table(grid, grid.delays, rows) if found else []


def table_against_classical(grid: Grid, cells: Cells) -> list[str]:
    """Each learned method against the best classical controller at each delay."""
    best = {delay: best_classical(grid, cells, delay) for delay in grid.delays}
    if not any(best.values()):
        return []

    def text(method: str, delay: str) -> str | None:
        learned, classical = tracking_by_seed(cells.get(method, delay)), best[delay]
        if not learned or classical is None:
            return None
        change, probability, p_value = against(
            learned, tracking_by_seed(cells.get(classical, delay))
        )
        return f"{change:+.0%} (P = {probability:.2f}, p = {p_value:.2g})"

    first = ["best classical", *(method_label(grid, b) if b else "–" for b in best.values())]
    rows, _ = cell_rows(grid, learned_rows(grid), grid.delays, text)
    return delay_table(grid, grid.delays, [first, *rows])


@dataclass(frozen=True)
class GoalFigures:
    """A learned method's figures against the best classical controller at one delay."""

    classical: str
    change: float  # of the interquartile tracking error
    p_value: float
    remote: float  # the remote's task success
    operator: float | None  # the operator's, on the method's seeds

    @property
    def met(self) -> bool:
        """Whether issue 18's goal is met.

        ``GOAL_IMPROVEMENT`` less error at p < ``GOAL_P_VALUE`` (uncorrected for the number of
        methods: 5 seeds against 5 cannot go below 0.008), and the remote's success at most
        ``GOAL_SUCCESS_GAP`` below the operator's.
        """
        return (
            self.change <= -GOAL_IMPROVEMENT
            and self.p_value < GOAL_P_VALUE
            and self.operator is not None
            and self.remote >= self.operator - GOAL_SUCCESS_GAP - 1e-9  # rates are sums of 1/n
        )


def goal_figures(grid: Grid, cells: Cells, method: str, delay: str) -> GoalFigures | None:
    """``method``'s :class:`GoalFigures` at ``delay``; None without its runs or a classical row."""
    classical = best_classical(grid, cells, delay)
    learned = tracking_by_seed(cells.get(method, delay))
    if classical is None or not learned:
        return None
    change, _, p_value = against(learned, tracking_by_seed(cells.get(classical, delay)))
    return GoalFigures(
        classical=classical,
        change=change,
        p_value=p_value,
        remote=remote_success(cells.get(method, delay)),
        operator=operator_success(cells, delay, seeds=set(learned)),
    )


def table_goal(grid: Grid, cells: Cells) -> list[str]:
    """Per delay, the learned method that tracks best, and which learned methods meet the goal."""
    rows = []
    for delay, label in zip(grid.delays, delay_labels(grid, grid.delays), strict=True):
        method = best_learned(grid, cells, delay)
        best = None if method is None else goal_figures(grid, cells, method, delay)
        if method is None or best is None:
            rows.append([label, *["–"] * 6])
            continue
        meeting = [m for m in grid.methods if (f := goal_figures(grid, cells, m, delay)) and f.met]
        rows.append(
            [
                label,
                method_label(grid, method) + cells.count(method, delay),
                f"{best.change:+.0%} against {method_label(grid, best.classical)}",
                f"{best.p_value:.2g}",
                f"{best.remote:.0%}",
                "–" if best.operator is None else f"{best.operator:.0%}",
                ", ".join(method_label(grid, m) for m in meeting) or "none",
            ]
        )
    header = ["delay", "best learned", "tracking error", "p", "remote success"]
    return markdown_table([*header, "operator success", "methods meeting the goal"], rows)


def setpoint_errors(run: Run) -> tuple[float, float] | None:
    """Setpoint against operator, remote against setpoint (m); None where unrecorded.

    Where a run's tracking error comes from, means over the operator's episode. The first is what
    the setpoint gets wrong of where the operator is now (for hold, the lag; for a predicted
    setpoint, the prediction's error), the second what the PD leaves of following it (the lag
    floor); the tracking error is at most their sum.
    """
    path = run.directory / EVALUATION
    evaluation = Evaluation.load(path) if path.is_file() else None
    if evaluation is None or evaluation.setpoints is None or evaluation.settling is None:
        return None
    operating = ~evaluation.settling
    ahead = np.linalg.norm(evaluation.setpoints - evaluation.local_positions, axis=-1)
    assert evaluation.setpoint_errors is not None
    return float(ahead[operating].mean()), float(evaluation.setpoint_errors[operating].mean())


def no_link_level(grid: Grid, cells: Cells, delay: str) -> float | None:
    """How closely a remote that ignores the link tracks at ``delay`` (m), or None.

    :func:`~pmdc.experiments.foresight.no_link_errors` on the operator's paths in the best
    classical controller's evaluations there (every row is evaluated on the same operator),
    each seed scored on a remote fitted to the others: the interquartile mean over seeds of the
    better of its two remotes (a point, a path in time). None with fewer than 2 seeds recorded.
    """
    best = best_classical(grid, cells, delay)
    paths = [run.directory / EVALUATION for run in cells.get(best, delay)] if best else []
    evaluations = [Evaluation.load(path) for path in paths if path.is_file()]
    recorded = [(e.local_positions, ~e.settling) for e in evaluations if e.settling is not None]
    if len(recorded) < 2 or len({positions.shape for positions, _ in recorded}) > 1:
        return None
    positions, operating = (np.stack(part) for part in zip(*recorded, strict=True))
    return min(iqm(values) for values in no_link_errors(positions, operating).values())


def table_no_link(grid: Grid, cells: Cells) -> list[str]:
    """Per cell, the share it takes away of the no-link remote's error (:func:`no_link_level`).

    What the row has made of the link (negative: it tracks worse than ignoring it). The first
    row gives that remote's error (mm); [] where no delay has it.
    """
    levels = {delay: no_link_level(grid, cells, delay) for delay in grid.delays}
    if not any(level is not None for level in levels.values()):
        return []

    def text(method: str, delay: str) -> str | None:
        errors, level = tracking_by_seed(cells.get(method, delay)), levels[delay]
        if not errors or level is None:
            return None
        return f"{1 - iqm(list(errors.values())) / level:.0%}{cells.count(method, delay)}"

    first = [
        "remote ignoring the link (mm)",
        *("–" if level is None else f"{1000 * level:.1f}" for level in levels.values()),
    ]
    rows, _ = cell_rows(grid, row_methods(grid), grid.delays, text)
    return delay_table(grid, grid.delays, [first, *rows])


def table_setpoint(grid: Grid, cells: Cells) -> list[str]:
    """Per cell, "setpoint vs operator / remote vs setpoint" (mm), means over its runs.

    Empty when no run recorded its setpoints (evaluations written before they were recorded).
    """

    def text(method: str, delay: str) -> str | None:
        found = [e for run in cells.get(method, delay) if (e := setpoint_errors(run))]
        if not found:
            return None
        ahead, following = 1000 * np.mean(found, axis=0)
        seeds = f" ({len(found)}/{cells.seeds} seeds)" if len(found) < cells.seeds else ""
        return f"{ahead:.1f} / {following:.1f}{seeds}"

    rows, recorded = cell_rows(grid, row_methods(grid), grid.delays, text)
    return delay_table(grid, grid.delays, rows) if recorded else []


def all_steps_level(grid: Grid, cells: Cells, delay: str) -> float | None:
    """The best classical controller's tracking error (m) over every evaluation step, or None.

    Settling steps included, as a training episode's ``mean_tracking_error`` has them: the level
    its curve is drawn against. The interquartile mean over seeds of ``-eval_reward_mean``.
    """
    best = best_classical(grid, cells, delay)
    if best is None:
        return None
    return iqm([-float(run.summary["eval_reward_mean"]) for run in cells.get(best, delay)])


def table_training(grid: Grid, cells: Cells) -> list[str]:
    """The learned cells' training curves in figures: mean over seeds per window of steps (mm).

    The columns after the windows: the change over the last window (last minus the one before);
    whether the curve still falls (:func:`~pmdc.experiments.extension.still_falls`: the rule
    that gives a cell more steps); the best classical controller's level on the same footing
    (:func:`all_steps_level`). [] before any learned teleop run has finished.
    """
    rows = []
    for delay in grid.delays:
        level = all_steps_level(grid, cells, delay)
        for method in learned_rows(grid):
            runs = [run for run in cells.get(method, delay) if run.metrics]
            if not runs or "eval_tracking_error" not in runs[0].summary:
                continue
            # The steps the sweep asks of the cell, as the extension rule reads its curve.
            steps = runs[0].steps or max(int(run.summary["steps"]) for run in runs)
            curve = 1000 * mean_curve([run.metrics for run in runs], steps)
            rows.append(
                [
                    method_label(grid, method) + cells.count(method, delay),
                    delay_labels(grid, [delay])[0],
                    f"{steps // 1000}k" if steps >= 1000 else f"{steps}",
                    *(_millimetres(value) for value in curve),
                    _millimetres(curve[-1] - curve[-2], "+"),
                    {True: "yes", False: "no", None: "–"}[still_falls(curve)],
                    "–" if level is None else _millimetres(1000 * level),
                ]
            )
    windows = [f"{100 * (k + 1) / CURVE_WINDOWS:g}%" for k in range(CURVE_WINDOWS)]
    header = [
        "method",
        "delay",
        "steps",
        *windows,
        "last change",
        "still falling",
        "best classical",
    ]
    return markdown_table(header, rows) if rows else []


def _millimetres(value: float, sign: str = "") -> str:
    return f"{value:{sign}.0f}" if np.isfinite(value) else "–"


def table_predictive(grid: Grid, cells: Cells) -> list[str]:
    """The predictive PD's tuning per delay: whether its gains and its lead matter.

    Over its tuning episodes, the median over seeds of: the error at the tuned gains (no
    lead), the median and the worst over the gains grid, and the error with the tuned lead; the
    gains and leads the seeds chose. [] without a predictive row that recorded its tuning.
    """
    rows = []
    for delay in grid.delays:
        runs = [r for r in cells.get("pd-predictive", delay) if "gains_tuning" in r.summary]
        if not runs:
            continue
        gains = [np.array([point[2] for point in r.summary["gains_tuning"]]) for r in runs]
        figures = [
            np.median([1000 * float(r.summary[key]) for r in runs])
            for key in ("tuning_error_without_lead", "tuning_error")
        ]
        chosen = sorted(
            {f"{r.summary['kp']:g}/{r.summary['kd']:g}/{r.summary['lead_steps']:g}" for r in runs}
        )
        rows.append(
            [
                delay_labels(grid, [delay])[0] + cells.count("pd-predictive", delay),
                f"{figures[0]:.1f}",
                f"{np.median([1000 * np.median(g) for g in gains]):.1f}",
                f"{np.median([1000 * g.max() for g in gains]):.1f}",
                f"{figures[1]:.1f}",
                ", ".join(chosen),
            ]
        )
    header = ["delay", "tuned gains", "median gains", "worst gains", "with its lead", "Kp/Kd/lead"]
    return markdown_table(header, rows) if rows else []
