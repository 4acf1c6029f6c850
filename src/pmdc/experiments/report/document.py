"""``REPORT.md``: the figures and the tables in one document, with its marked blocks."""

from __future__ import annotations

import os
import platform
from collections import Counter
from collections.abc import Sequence
from operator import attrgetter
from pathlib import Path

from pmdc.experiments import extension
from pmdc.experiments.blocks import mark
from pmdc.experiments.grids import Grid
from pmdc.experiments.report import teleop
from pmdc.experiments.report.collect import Cells, Run, collect
from pmdc.experiments.report.figures import (
    figure_teleop_training,
    figure_training,
    figure_trajectories,
    figure_variance,
)
from pmdc.experiments.report.published import PAPER_TABLE_I
from pmdc.experiments.report.tables import (
    FAILED_EPISODE,
    is_paper_grid,
    median_wall_time,
    table_comparisons,
    table_failed_episodes,
    table_gains,
    table_i,
    table_ii,
    table_ii_final_episode,
    table_seeds,
    table_teleoperation,
)
from pmdc.experiments.rundir import atomic_write_text, core_seconds, cpu_model

REPORT_FILE = "REPORT.md"


#: The marked blocks of ``REPORT.md`` that ``pmdc report --update FILE`` copies into ``FILE``.
BLOCKS = (
    "summary",
    "table-ii",
    "table-ii-iqm",
    "table-ii-seeds",
    "comparisons",
    "table-ii-policy",
    "table-ii-iqm-policy",
    "comparisons-policy",
    "table-ii-final-episode",
    "failed-episodes",
    "table-i",
    "teleop-tracking",
    "teleop-against-classical",
    "teleop-goal",
    "teleop-training",
    "teleop-setpoint",
    "teleop-no-link",
    "teleop-predictive",
)


def _gains_section(grid: Grid, cells: Cells) -> list[str]:
    """The report's section on the gains the policies applied, where the runs recorded them."""
    table = table_gains(grid, cells)
    if not table:
        return []
    return [
        "## Gains in the evaluation",
        "",
        "The gains each policy applied at the remote PD over the evaluation episodes, mean ± "
        "spread over the steps of the cell's runs, leaving out each episode's first α steps "
        "(the constant action delay), when the channel's initial action applies:",
        "",
        *table,
        "",
    ]


def _teleoperation_section(grid: Grid, cells: Cells, curves: bool) -> list[str]:
    """The teleoperation layout's metrics, where the runs are of that layout.

    ``curves``: whether ``teleop_training.png`` was drawn.
    """
    table = table_teleoperation(grid, cells)
    if not table:
        return []
    return [
        "## Teleoperation: against the best classical controller",
        "",
        "Tracking error against the operator's current position (mm, over the operator's "
        "episode): the interquartile mean over seeds of each run's mean, with its 95% bootstrap "
        "interval; the best classical controller at each delay (the lowest of the reference "
        "rows: the fixed-gain PDs, the predictive PD and the forecast PD) in bold:",
        "",
        *mark("teleop-tracking", teleop.table_tracking(grid, cells)),
        "",
        "Each learned method against that controller: the change of the interquartile tracking "
        "error, the probability that a run of the method tracks better than a run of the "
        "controller (0.5 is even), and the exact two-sided Mann-Whitney p-value (at best 0.008 "
        "for 5 seeds against 5):",
        "",
        *mark("teleop-against-classical", teleop.table_against_classical(grid, cells)),
        "",
        f"The goal (issue 18): at every delay a learned method tracks at least "
        f"{teleop.GOAL_IMPROVEMENT:.0%} better than the best classical controller, with p < "
        f"{teleop.GOAL_P_VALUE:g}, and the remote's task success is at most "
        f"{100 * teleop.GOAL_SUCCESS_GAP:.0f} points below the operator's (both over the "
        "evaluation episodes), each method tested on its own (no correction for the number of "
        "methods: with 5 seeds against 5 the smallest p is 0.008). The learned method that "
        "tracks best at each delay, and every learned method that meets the goal there:",
        "",
        *mark("teleop-goal", teleop.table_goal(grid, cells)),
        "",
        "### Training curves",
        "",
        "The training episodes' tracking error against the operator (mm, the agent exploring), "
        "mean over seeds with a 95% band; the dashed line is the best classical controller's "
        "interquartile error over its evaluation episodes. Both are over every step of an "
        "episode, the settling steps after the operator's included, so they sit below the "
        "tables' figures, which are over the operator's steps alone:",
        "",
        "![teleop training curves](teleop_training.png)" if curves else "No curve yet.",
        "",
        "The same curves in figures: the mean over seeds in each "
        f"{100 / extension.CURVE_WINDOWS:g}% of the cell's steps (columns: where each window "
        "ends), the change over the last window, whether the curve still falls there (by more than "
        f"{100 * extension.STILL_FALLING:g}% of its level: such a cell gets more steps), and the "
        "best classical controller's level on the same footing:",
        "",
        *mark("teleop-training", teleop.table_training(grid, cells)),
        "",
        *_setpoint_lines(grid, cells),
        *_no_link_lines(grid, cells),
        *_predictive_lines(grid, cells),
        "### Teleoperation metrics",
        "",
        "For the runs in the teleoperation layout (the operator's command on the link): tracking "
        "error against the operator's current position / against the setpoint the remote held "
        "(mm, over the operator's episode), and the share of evaluation episodes whose remote "
        "did its own task after the settling steps; means over the cell's runs.",
        "",
        *table,
        "",
    ]


def _predictive_lines(grid: Grid, cells: Cells) -> list[str]:
    """The predictive PD's tuning, where the grid has its row."""
    table = teleop.table_predictive(grid, cells)
    if not table:
        return []
    return [
        "Whether the gains matter once the setpoint is predicted: the predictive PD's tracking "
        "error (mm) on its tuning episodes at the gains it chose (no lead), the median and the "
        "worst over the gains grid, and with the lead it chose at those gains, medians over "
        "seeds; and what the seeds chose:",
        "",
        *mark("teleop-predictive", table),
        "",
    ]


def _no_link_lines(grid: Grid, cells: Cells) -> list[str]:
    """What each row makes of the link, against a remote that ignores it."""
    table = teleop.table_no_link(grid, cells)
    if not table:
        return []
    return [
        "What each row makes of the link: the share of the tracking error of a remote that "
        "ignores the link that the row takes away (interquartile means; negative: it tracks "
        "worse). That remote is fitted to the operator's other seeds' evaluation episodes and "
        "scored on each seed's own, held on one point or moved along the operator's typical "
        "path in time, whichever tracks better (`pmdc.experiments.foresight.no_link_errors`):",
        "",
        *mark("teleop-no-link", table),
        "",
    ]


def _setpoint_lines(grid: Grid, cells: Cells) -> list[str]:
    """Where the tracking error comes from, where the runs recorded their setpoints."""
    table = teleop.table_setpoint(grid, cells)
    if not table:
        return []
    return [
        "Where the tracking error comes from: the setpoint the remote held against the "
        "operator's position at the same moment (what the setpoint gets wrong: for hold the "
        "lag, for a predicted or offset setpoint its error) / the remote against that setpoint "
        "(the lag floor: what the PD leaves of following it), mm over the operator's episode, "
        "means over the "
        "cell's runs. The tracking error is at most their sum; when the first is most of it, "
        "the gains cannot matter much:",
        "",
        *mark("teleop-setpoint", table),
        "",
    ]


def _cost_against_paper(grid: Grid, cells: Cells) -> str:
    """One seed of the paper's twelve Table I cells here, against the paper's GPU hours."""
    paper_hours = sum(sum(row.values()) for row in PAPER_TABLE_I.values()) / 3600
    cells_i = [(m, d) for m in PAPER_TABLE_I for d in PAPER_TABLE_I[m] if m in grid.methods]
    known = [(m, d) for m, d in cells_i if d in grid.delays and cells.get(m, d)]
    text = (
        f"The paper's Table I sums to {paper_hours:.1f} GPU-hours per seed on an RTX 3080 "
        f"({3 * paper_hours:.1f} h over its 3 runs per cell)."
    )
    if grid.preset != "paper":
        return text + f" This grid's SAC preset is `{grid.preset}`, not the paper's: no comparison."
    if len(known) < len(cells_i):
        return text + f" Only {len(known)} of its {len(cells_i)} cells have a finished run here."
    hours = sum(median_wall_time(cells.get(m, d)) for m, d in known) / 3600
    return text + (
        f" Here one seed of those {len(known)} cells takes {hours:.1f} hours of one CPU core "
        f"(80k steps each; the sum of Table I's medians), {hours / paper_hours:.2f}× the "
        "paper's time."
    )


def _absent_lines(runs: Sequence[Run], directory: Path) -> list[str]:
    """What is not finished, one line per cell; a seed with no run begun at all is one line.

    A cell's line names its seeds by status: ``seeds 0, 3 unfinished (80020, 80074 of 160000
    steps); seeds 1, 2, 4 missing``; a failed run's error is in its directory's
    ``error.txt``. A damaged run has a line of its own, with what to do.
    """
    idle = {
        seed
        for seed in {run.seed for run in runs}
        if all(run.status == "missing" for run in runs if run.seed == seed)
    }
    lines = [
        f"- seed {seed}: none of its {sum(run.seed == seed for run in runs)} runs has started"
        for seed in sorted(idle)
    ]
    by_cell: dict[str, list[Run]] = {}
    for run in runs:
        if run.status != "finished" and run.seed not in idle:
            by_cell.setdefault(f"{run.method}/{run.delay}", []).append(run)
    for cell, of_cell in by_cell.items():
        parts = []
        for status in ("unfinished", "failed", "missing"):
            of_status = sorted(
                (run for run in of_cell if run.status == status), key=attrgetter("seed")
            )
            if of_status:
                parts.append(f"{_seeds([run.seed for run in of_status])} {status}")
                if status == "unfinished":
                    parts[-1] += _steps_so_far(of_status)
        if parts:
            lines.append(f"- `{cell}`: {'; '.join(parts)}")
        lines += [
            f"- `{run.directory.relative_to(directory)}`: damaged: {run.problem}; delete the "
            "run's directory and rerun `pmdc reproduce` to train it again"
            for run in of_cell
            if run.status == "damaged"
        ]
    return lines


def _steps_so_far(runs: Sequence[Run]) -> str:
    """`` (80020, 80074 of 160000 steps)``: the learned runs' steps so far, of those asked.

    Each run's own ``of`` where they were asked for different steps; nothing for a reference
    row's runs, which count no steps.
    """
    if any(run.steps is None for run in runs):
        return ""
    if len({run.steps for run in runs}) == 1:
        done = ", ".join(str(run.steps_done) for run in runs)
        return f" ({done} of {runs[0].steps} steps)"
    return f" ({', '.join(f'{run.steps_done} of {run.steps}' for run in runs)} steps)"


def _seeds(seeds: Sequence[int]) -> str:
    """``seed 3``, ``seeds 0, 3, 4`` or, for more than two in a row, ``seeds 0–4``."""
    if len(seeds) == 1:
        return f"seed {seeds[0]}"
    if len(seeds) > 2 and list(seeds) == list(range(seeds[0], seeds[-1] + 1)):
        return f"seeds {seeds[0]}–{seeds[-1]}"
    return f"seeds {', '.join(map(str, seeds))}"


def _complete_seeds(runs: Sequence[Run]) -> str:
    """Which seeds have every run finished: "seeds 0–2 complete"."""
    seeds = sorted({run.seed for run in runs})
    complete = [s for s in seeds if all(r.status == "finished" for r in runs if r.seed == s)]
    return f"{_seeds(complete)} complete" if complete else "no seed complete"


def _steps_per_run(grid: Grid, directory: str | os.PathLike[str], seeds: int) -> str:
    """``80000 steps per learned run``, naming the cells whose steps differ and the rule's.

    A cell's steps are its ``run.steps`` override's, or the extension rule's where it gave the
    cell more (:mod:`pmdc.experiments.extension`).
    """
    other = {
        extension.cell_of(job.name).replace("/", " at "): job.steps
        for job in extension.extended(grid, grid.jobs(seeds), directory)
        if job.steps is not None and job.steps != grid.steps
    }
    cells = "; ".join(f"{steps} for {cell}" for cell, steps in other.items())
    rule = (
        ""
        if grid.extend_steps is None
        else f"; a cell whose curve still falls at {grid.steps} goes on to {grid.extend_steps}"
    )
    return f"{grid.steps} steps per learned run" + (f" ({cells})" if cells else "") + rule


def _machine(finished: list[Run]) -> str:
    """This machine, and the CPUs the finished runs recorded (``cpu``) where any did."""
    here = (
        f"{cpu_model()}, {os.cpu_count()} logical CPUs, {platform.system()}, "
        f"Python {platform.python_version()}"
    )
    if not finished:
        return f"Report written on: {here}. No run has finished yet."
    made = Counter(run.summary.get("cpu") for run in finished)
    unrecorded = made.pop(None, 0)
    places = [f"{cpu} ({count})" for cpu, count in made.most_common()]
    if unrecorded:
        places.append(f"not recorded ({unrecorded}, runs older than the record)")
    return f"Report written on: {here}. Finished runs made on: {'; '.join(places)}."


def write_report(directory: str | os.PathLike[str]) -> Path:
    """Write ``REPORT.md`` and its PNG figures into the sweep ``directory``; the report's path.

    Raises:
        ValueError: if ``directory`` is not a sweep directory.
    """
    import matplotlib

    matplotlib.use("Agg")
    directory = Path(directory)
    grid, seeds, runs = collect(directory)
    cells = Cells(runs, seeds)
    finished = [run for run in runs if run.status == "finished"]
    lines = [
        f"# Reproduction report: grid `{grid.name}`",
        "",
        f"System `{grid.env_id}`, {_steps_per_run(grid, directory, seeds)}, "
        f"SAC preset `{grid.preset}`, {seeds} seeds, {grid.eval_episodes} evaluation episodes "
        "per run. "
        f"{_machine(finished)}",
        "",
        *mark(
            "summary",
            [
                f"**{len(finished)} of {len(runs)} runs finished** ({_complete_seeds(runs)}). "
                "Their training wall time adds up to "
                f"{sum(core_seconds(run.summary) for run in finished) / 3600:.2f} h of one core "
                "(a process per core; seeds trained together in one process share its time).",
                *(["", _cost_against_paper(grid, cells)] if is_paper_grid(grid) else []),
            ],
        ),
        "",
    ]
    absent = [run for run in runs if run.status != "finished"]
    if absent:
        lines += ["## Not in the tables", "", *_absent_lines(runs, directory)]
        lines += ["", "Rerun the same `pmdc reproduce` command to finish them.", ""]
    figures = {
        "fig3_training.png": figure_training,
        "fig3_trajectories.png": figure_trajectories,
        "fig2_variance.png": figure_variance,
        "teleop_training.png": figure_teleop_training,
    }
    drawn = {name: make(grid, cells, directory / name) for name, make in figures.items()}
    paper, iqm = table_ii(grid, cells)
    policy_paper, policy_iqm = table_ii(grid, cells, "policy")
    lines += [
        "## Training curves (Fig. 3 a–f)",
        "",
        "Reward per step measured at the environment (−tracking error, m) per training episode; "
        "mean over seeds with a 95% confidence band; the grey line is the grid-tuned fixed PD.",
        "",
        "![training curves](fig3_training.png)" if drawn["fig3_training.png"] else "No curve yet.",
        "",
        "## Table II: final performance",
        "",
        "Per-step reward (m) over the held-out evaluation episodes of each finished run, "
        "mean ± std pooled over seeds (the paper's form):",
        "",
        *mark("table-ii", paper),
        "",
        "Interquartile mean over seeds of each run's mean reward, with its 95% stratified "
        "bootstrap confidence interval (rliable):",
        "",
        *mark("table-ii-iqm", iqm),
        "",
        "Each run's mean reward, for seeds 0, 1, … in order (– where the seed's run has not "
        "finished):",
        "",
        *mark("table-ii-seeds", table_seeds(grid, cells)),
        "",
        "Probability of improvement: the chance that a run of the first method ends with a "
        "higher reward than a run of the second (ties count half; 0.5 is even), and the exact "
        "two-sided Mann-Whitney p-value. With few seeds p cannot be small: at best 0.33 for 2 "
        "seeds against 2, 0.1 for 3 against 3, 0.008 for 5 against 5. Last, in how many of the "
        "seeds both have the first scored higher: every run of a seed is evaluated on the same "
        "held-out episodes, so this count is paired:",
        "",
        *mark("comparisons", table_comparisons(grid, cells)),
        "",
        "## Table II over the policy's own steps",
        "",
        "The same figures over each evaluation episode's steps after its first α (the constant "
        "action delay, in steps). Over the first α steps the channel's initial action applies, "
        "bit for bit the same for every method, so only the later steps score what a policy "
        "chose. Mean ± std pooled over seeds and steps:",
        "",
        *mark("table-ii-policy", policy_paper),
        "",
        "Interquartile mean over seeds, with its 95% bootstrap interval:",
        "",
        *mark("table-ii-iqm-policy", policy_iqm),
        "",
        "The comparisons on these steps:",
        "",
        *mark("comparisons-policy", table_comparisons(grid, cells, "policy")),
        "",
        "## Table II as the paper measured it",
        "",
        "The paper's Table II is the reward of each run's final training episode (its agent "
        "exploring, on a training seed), not a held-out evaluation. The same statistic here, "
        "measured at the environment (−mean tracking error of the run's last training episode), "
        "mean ± std over seeds" + (", beside the published one:" if is_paper_grid(grid) else ":"),
        "",
        *mark("table-ii-final-episode", table_ii_final_episode(grid, cells)),
        "",
        *_gains_section(grid, cells),
        *_teleoperation_section(grid, cells, drawn["teleop_training.png"]),
        "## Failed training episodes",
        "",
        f"Training episodes whose tracking error is over {FAILED_EPISODE:g}× their run's median, "
        "for seeds 0, 1, … in order (– where the seed's run has not finished), and the largest "
        "ensemble variance of any episode (the members' "
        "variance per prediction; Fig. 2 shows its typical level):",
        "",
        *mark("failed-episodes", table_failed_episodes(grid, cells)),
        "",
        "## Table I: wall time",
        "",
        "Training wall time per run, scaled to 80k steps (ours: the median over seeds on this "
        "machine's CPU, one core per run"
        + ("; the paper: the mean of 3 runs on an RTX 3080" if is_paper_grid(grid) else "")
        + "), and the ratios between methods. These are medians over runs that shared the cores "
        "differently; `benchmarks/method_overhead.py` measures the methods side by side in "
        "one process, which is the ratio to quote:",
        "",
        *mark("table-i", table_i(grid, cells)),
        "",
        "## Best test trajectories (Fig. 3 g–i)",
        "",
        "Operator (dashed) and remote (solid) end effector over the best of the evaluation "
        "episodes of the lowest finished seed.",
        "",
        "![trajectories](fig3_trajectories.png)" if drawn["fig3_trajectories.png"] else "None yet.",
        "",
        "## Ensemble variance (Fig. 2)",
        "",
        "The members' variance per prediction, geometric mean over seeds: SBSP (PMDC, solid) "
        "and ABSP (dashed). Both train the same ensemble on the same kind of transitions. Each "
        "step records the variance of the call that makes the agent's state, whose input is "
        "itself predicted in both: for ABSP the last of α or more calls rolled from the newest "
        "observation through the actions in flight, for SBSP one step beyond its buffer, whose "
        "states are earlier predictions shifted by each observation's error.",
        "",
        "![ensemble variance](fig2_variance.png)" if drawn["fig2_variance.png"] else "None yet.",
        "",
    ]
    path = directory / REPORT_FILE
    atomic_write_text(path, "\n".join(lines))
    return path
