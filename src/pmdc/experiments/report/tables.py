"""The report's tables (Markdown), from the collected runs and their statistics."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from pmdc.experiments.evaluation import Evaluation
from pmdc.experiments.grids import Grid, is_pd_row
from pmdc.experiments.report.collect import Cells, Run
from pmdc.experiments.report.published import PAPER_EVALUATIONS, PAPER_TABLE_I, PAPER_TABLE_II
from pmdc.experiments.report.statistics import (
    improvement_probability,
    iqm_interval,
    pooled_reward,
    rewards_by_seed,
    same_seed_wins,
)
from pmdc.experiments.rundir import (
    EVALUATION,
    core_seconds,
)

TABLE_I_STEPS = 80_000


#: A training episode has failed when its tracking error is over this multiple of its run's median.
FAILED_EPISODE = 3.0


LABELS = {
    "pmdc": "PMDC (SBSP)",
    "pmdc-absp": "PMDC-ABSP",
    "asac": "A-SAC",
    "asac-no-age": "A-SAC, no ages",
    "sac": "SAC",
    "bpql": "BPQL",
    "conservative-bpql": "conservative agent (BPQL)",
    "forecast-residual": "residual SAC on the forecast PD",
    "pd": "fixed-gain PD, grid-tuned",
    "pd-extrapolation": "PD, extrapolation",
    "pd-buffer": "PD, playout buffer",
    "pd-buffer-extrapolation": "PD, buffer + extrapolation",
    "pd-predictive": "predictive PD (ensemble, buffer)",
    "pd-forecast": "forecast PD (direct forecast, buffer)",
    "pd-forecast-hold": "forecast PD (direct forecast, hold)",
}


#: The paper's delay labels (10 ms per step), for the column headings.
DELAY_LABELS = {
    "none": "no delay",
    "paper-90-130": "90-130 ms",
    "paper-170-210": "170-210 ms",
    "paper-250-290": "250-290 ms",
}


#: The comparisons the report makes: the paper's claims, and the methods against the PD.
COMPARISONS = (
    ("pmdc", "asac"),
    ("pmdc", "sac"),
    ("asac", "sac"),
    ("pmdc-absp", "pmdc"),
    ("pmdc-absp", "asac"),
    ("pmdc-absp", "pd"),
    ("asac", "asac-no-age"),
    ("pmdc", "asac-no-age"),
    ("pmdc-absp", "asac-no-age"),
)


def table_comparisons(grid: Grid, cells: Cells, statistic: str = "evaluation") -> list[str]:
    """P(X > Y), its p-value and the same-seed wins for each pair of :data:`COMPARISONS`."""
    labels = delay_labels(grid, grid.delays)
    present = set(row_methods(grid))
    rows = []
    for better, worse in (pair for pair in COMPARISONS if set(pair) <= present):
        row = [f"{method_label(grid, better)} > {method_label(grid, worse)}"]
        for delay in grid.delays:
            x = rewards_by_seed(cells.get(better, delay), statistic)
            y = rewards_by_seed(cells.get(worse, delay), statistic)
            if not x or not y:
                row.append("–")
                continue
            probability, p_value = improvement_probability(list(x.values()), list(y.values()))
            seeds = "" if len(x) == len(y) == cells.seeds else f", {len(x)} vs {len(y)} seeds"
            paired = "same seed {} of {}".format(*same_seed_wins(x, y))
            row.append(f"{probability:.2f} (p = {p_value:.2g}{seeds}; {paired})")
        rows.append(row)
    return markdown_table(["comparison", *labels], rows)


def delay_labels(grid: Grid, delays: Sequence[str]) -> list[str]:
    """Column headings: the grid's labels, else the paper's for its presets, else the names."""
    return [delay_label(grid, delay) for delay in delays]


def delay_label(grid: Grid, delay: str) -> str:
    """A delay's heading: the grid's label, else the paper's for its presets, else the name."""
    return grid.label(delay, DELAY_LABELS.get(delay, delay))


def method_label(grid: Grid, method: str) -> str:
    """A method's row label: the grid's, else the report's own, else the name."""
    return grid.label(method, LABELS.get(method, method))


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """A Markdown table's lines."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


#: A cell's text from its method and delay; None for a cell without figures.
CellText = Callable[[str, str], str | None]


def cell_rows(
    grid: Grid, methods: Sequence[str], columns: Sequence[str], text: CellText
) -> tuple[list[list[str]], bool]:
    """A row per method, a cell per delay of ``columns``: ``text(method, delay)``, "–" for None.

    Also whether any cell had figures.
    """
    rows, found = [], False
    for method in methods:
        row = [method_label(grid, method)]
        for delay in columns:
            cell = text(method, delay)
            found = found or cell is not None
            row.append("–" if cell is None else cell)
        rows.append(row)
    return rows, found


def delay_table(grid: Grid, columns: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """Markdown for ``rows`` under the header "method" and the delays ``columns``."""
    return markdown_table(["method", *delay_labels(grid, columns)], rows)


def median_wall_time(runs: Sequence[Run]) -> float:
    """Median training wall time of ``runs`` (each its share, :func:`core_seconds`), at 80k steps.

    The median, not the mean: a seed that shared the machine's cores with other work runs slower,
    and one such seed must not move the cell.
    """
    return float(
        np.median(
            [core_seconds(run.summary) * TABLE_I_STEPS / run.summary["steps"] for run in runs]
        )
    )


def table_i(grid: Grid, cells: Cells) -> list[str]:
    """Wall time per 80k steps and the ratios between methods, beside the paper's; evaluations."""
    labels = delay_labels(grid, grid.delays)
    published = is_paper_grid(grid)
    header = [
        "method",
        *(f"{label}: ours" for label in labels),
        *(f"{label}: paper" for label in labels if published),
    ]
    methods = ordered_methods(grid, ("pmdc-absp", "pmdc", "asac", "asac-no-age", "sac"))
    wall: dict[tuple[str, str], float] = {}
    rows = []
    for method in methods:
        ours, paper = [], []
        for delay in grid.delays:
            runs = cells.get(method, delay)
            if runs:
                wall[(method, delay)] = median_wall_time(runs)
                ours.append(f"{wall[(method, delay)]:.0f} s{cells.count(method, delay)}")
            else:
                ours.append("no run finished")
            paper.append(
                f"{PAPER_TABLE_I[method][delay]} s"
                if delay in PAPER_TABLE_I.get(method, {})
                else "–"
            )
        rows.append([method_label(grid, method), *ours, *(paper if published else [])])
    for top, bottom in (("pmdc", "sac"), ("pmdc-absp", "pmdc")):
        if top not in methods or bottom not in methods:
            continue
        ours, paper = [], []
        for delay in grid.delays:
            known = (top, delay) in wall and (bottom, delay) in wall
            ours.append(f"{wall[(top, delay)] / wall[(bottom, delay)]:.2f}" if known else "–")
            numerator, denominator = PAPER_TABLE_I[top].get(delay), PAPER_TABLE_I[bottom].get(delay)
            paper.append(f"{numerator / denominator:.2f}" if numerator and denominator else "–")
        ratio = f"ratio {method_label(grid, top)} / {method_label(grid, bottom)}"
        rows.append([ratio, *ours, *(paper if published else [])])
    lines = markdown_table(header, rows)
    evaluation_rows = []
    for method in (m for m in methods if m.startswith("pmdc")):
        cell = []
        for delay in grid.delays:
            runs = [run for run in cells.get(method, delay) if run.metrics]
            per_episode = [
                np.mean([float(row["model_evaluations"]) for row in run.metrics]) for run in runs
            ]
            mean = f"{np.mean(per_episode):.0f}" if runs else "–"
            stated = PAPER_EVALUATIONS[method].get(delay, "–")
            cell.append(f"{mean} ({stated})" if published else mean)
        evaluation_rows.append([method_label(grid, method), *cell])
    if evaluation_rows:
        lines += [
            "",
            "Model evaluations per episode"
            + (", ours (the paper's α + T and α·T in brackets). Ours" if published else ". They")
            + " also count the reset's rollout and the steps until the episode's last "
            "observation arrives:",
            "",
            *markdown_table(["method", *labels], evaluation_rows),
        ]
    return lines


def is_paper_grid(grid: Grid) -> bool:
    """Whether the paper's published figures belong beside this grid's: the paper grid only.

    Its seeds and checkpoint interval may differ; any other change (fewer steps, another system)
    makes it another grid.
    """
    from pmdc.experiments.grids import GRIDS, RESUMABLE_CHANGES

    ignored = {key: 0 for key in ("seeds", *RESUMABLE_CHANGES)}
    return {**grid.as_dict(), **ignored} == {**GRIDS["paper"].as_dict(), **ignored}


def ordered_methods(grid: Grid, order: Sequence[str]) -> list[str]:
    """The grid's methods, those in ``order`` first and in its order, the others after."""
    return [m for m in order if m in grid.methods] + [m for m in grid.methods if m not in order]


def row_methods(grid: Grid) -> list[str]:
    """The tables' rows: the learned methods in the report's order, then the PD rows."""
    return ordered_methods(grid, ("pmdc", "pmdc-absp", "asac", "asac-no-age", "sac")) + [
        row for row, _ in grid.pd_rows
    ]


def learned_rows(grid: Grid) -> list[str]:
    """The tables' rows less the PD reference rows."""
    return [method for method in row_methods(grid) if not is_pd_row(method)]


def table_ii(
    grid: Grid, cells: Cells, statistic: str = "evaluation"
) -> tuple[list[str], list[str]]:
    """Final performance: mean ± std as the paper reports it, and the IQM with its 95% CI."""
    columns = list(grid.columns)
    labels = delay_labels(grid, columns)
    paper_rows, iqm_rows = [], []
    methods = row_methods(grid)
    if statistic == "final-episode":  # a training episode: the PD row has none
        methods = [method for method in methods if not is_pd_row(method)]
    for method in methods:
        paper_row, iqm_row = [method_label(grid, method)], [method_label(grid, method)]
        for delay in columns:
            runs = cells.get(method, delay)
            if not runs:
                expected = (method, delay) in cells.finished
                paper_row.append("no run finished" if expected else "–")
                iqm_row.append("no run finished" if expected else "–")
                continue
            mean, std = pooled_reward(runs, statistic)
            iqm, low, high = iqm_interval(list(rewards_by_seed(runs, statistic).values()))
            paper_row.append(f"{mean:.4f} ± {std:.4f}{cells.count(method, delay)}")
            iqm_row.append(f"{iqm:.4f} [{low:.4f}, {high:.4f}]{cells.count(method, delay)}")
        paper_rows.append(paper_row)
        iqm_rows.append(iqm_row)
    return markdown_table(["method", *labels], paper_rows), markdown_table(
        ["method", *labels], iqm_rows
    )


def table_teleoperation(grid: Grid, cells: Cells) -> list[str]:
    """The teleoperation layout's three metrics per cell, means over its runs; [] if none has them.

    Each cell reads "tracking error / setpoint error (mm), remote success": the error against the
    operator's current position and against the setpoint the remote held, over the operator's
    episode, and the share of episodes whose remote did its own task.
    """

    def text(method: str, delay: str) -> str | None:
        runs = [run for run in cells.get(method, delay) if "eval_tracking_error" in run.summary]
        if not runs:
            return None
        tracking, setpoint, success = (
            float(np.mean([run.summary[key] for run in runs]))
            for key in ("eval_tracking_error", "eval_setpoint_error", "eval_remote_success")
        )
        return (
            f"{1000 * tracking:.1f} / {1000 * setpoint:.1f}, {success:.0%}"
            f"{cells.count(method, delay)}"
        )

    rows, found = cell_rows(grid, row_methods(grid), grid.columns, text)
    return delay_table(grid, grid.columns, rows) if found else []


def table_ii_final_episode(grid: Grid, cells: Cells) -> list[str]:
    """The paper's own statistic, the final training episode's reward, beside its Table II."""
    ours, _ = table_ii(grid, cells, "final-episode")
    if not is_paper_grid(grid):
        return ours
    published = [
        [method_label(grid, method)]
        + [PAPER_TABLE_II[method].get(delay, "–") for delay in grid.delays]
        for method in ("pmdc", "asac-no-age", "sac")
    ]
    return [
        *ours,
        "",
        "The paper's Table II, as published (the same statistic, over its 3 runs per cell):",
        "",
        *markdown_table(["method", *[delay_label(grid, d) for d in grid.delays]], published),
    ]


def _failed_episodes(run: Run) -> tuple[int, float]:
    """A run's failed training episodes and its ensemble's peak variance (0 without one).

    An episode has failed when its tracking error is over ``FAILED_EPISODE`` × the run's median.
    """
    errors = np.array([float(row["mean_tracking_error"]) for row in run.metrics])
    variances = [float(row.get("ensemble_variance") or 0) for row in run.metrics]
    failed = int(np.sum(errors > FAILED_EPISODE * np.median(errors))) if errors.size else 0
    return failed, max(variances, default=0.0)


def _per_seed(cells: Cells, values: dict[int, str]) -> str:
    """Each seed's value in seed order, ``–`` where the seed's run has not finished."""
    return ", ".join(values.get(seed, "–") for seed in range(cells.seeds))


def table_seeds(grid: Grid, cells: Cells) -> list[str]:
    """Per cell, each seed's mean evaluation reward: the values the IQM and comparisons use."""

    def text(method: str, delay: str) -> str | None:
        if (method, delay) not in cells.finished:
            return None
        rewards = rewards_by_seed(cells.get(method, delay))
        return _per_seed(cells, {seed: f"{reward:.4f}" for seed, reward in rewards.items()})

    rows, _ = cell_rows(grid, row_methods(grid), grid.columns, text)
    return delay_table(grid, grid.columns, rows)


def table_failed_episodes(grid: Grid, cells: Cells) -> list[str]:
    """Per cell, each seed's count of failed training episodes, and the ensemble's peak variance."""

    def text(method: str, delay: str) -> str:
        by_seed = {run.seed: _failed_episodes(run) for run in cells.get(method, delay)}
        cell = _per_seed(cells, {seed: str(failed) for seed, (failed, _) in by_seed.items()})
        peak = max((variance for _, variance in by_seed.values()), default=0.0)
        return cell + (f" (peak variance {peak:.2g})" if peak > 0 else "")

    rows, _ = cell_rows(grid, learned_rows(grid), grid.delays, text)
    return delay_table(grid, grid.delays, rows)


def _evaluation_gains(run: Run) -> np.ndarray | None:
    """The gains the run's policy chose in its evaluation (``Evaluation.policy_gains``)."""
    path = run.directory / EVALUATION
    return Evaluation.load(path).policy_gains(run.alpha) if path.is_file() else None


def table_gains(grid: Grid, cells: Cells) -> list[str]:
    """Per cell, the mean Kp and Kd ± their spread over the evaluation steps of its runs.

    Empty when no run recorded its gains (evaluations written before they were recorded).
    """
    columns = list(grid.columns)
    rows, recorded = [], False
    for method in row_methods(grid):
        row = [method_label(grid, method)]
        for delay in columns:
            found = [
                g for run in cells.get(method, delay) if (g := _evaluation_gains(run)) is not None
            ]
            if not found:
                row.append("–")
                continue
            recorded = True
            kp, kd = np.concatenate(found).T
            seeds = f" ({len(found)}/{cells.seeds} seeds)" if len(found) < cells.seeds else ""
            row.append(
                f"Kp {kp.mean():.1f} ± {kp.std():.1f}, Kd {kd.mean():.2f} ± {kd.std():.2f}{seeds}"
            )
        rows.append(row)
    return markdown_table(["method", *delay_labels(grid, columns)], rows) if recorded else []
