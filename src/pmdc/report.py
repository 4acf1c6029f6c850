"""``pmdc report``: the paper's Tables I and II and Figs. 2 and 3, from a sweep's run directories.

The report reads only what runs wrote (``summary.json``, ``metrics.csv``, ``evaluation.npz``)
and the sweep's ``sweep.json``, which says what was asked for. A run without a ``summary.json``
is unfinished: it is listed, never averaged, and every cell says how many seeds it holds, so a
partial sweep gives a partial report rather than a wrong one.

Figures of merit, measured at the environment whatever a method's view rewards:

* Table II: the per-step reward ``-||x_R - x_L||`` (m) over the held-out evaluation episodes,
  mean ± std pooled over the seeds' episodes (the paper's form), and the interquartile mean of
  the seeds' means with a 95% stratified-bootstrap confidence interval (rliable); both again over
  the policy's own steps only (:data:`STATISTICS`), and the paper's own statistic, the reward of
  the final training episode, beside its published Table II.
* Table I: training wall time, scaled to 80k steps, and model evaluations per episode.
* Fig. 3 (a–f): ``-mean_tracking_error`` per training episode against training steps, the
  mean over seeds with a 95% confidence band (Student's t over seeds).
"""

from __future__ import annotations

import csv
import os
import platform
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from pmdc.blocks import mark
from pmdc.evaluation import Evaluation
from pmdc.grids import Grid
from pmdc.rundir import (
    CONFIG,
    EVALUATION,
    METRICS,
    SUMMARY,
    atomic_path,
    atomic_write_text,
    read_json,
)
from pmdc.sweep import ERROR_FILE, load_sweep
from pmdc.train import METRIC_COLUMNS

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
    "pd": "fixed-gain PD, grid-tuned",
}
#: The paper's delay labels (10 ms per step), for the column headings.
DELAY_LABELS = {
    "none": "no delay",
    "paper-90-130": "90-130 ms",
    "paper-170-210": "170-210 ms",
    "paper-250-290": "250-290 ms",
}
#: The paper's Table I (s per 80k steps on an RTX 3080, mean of 3 runs), as published.
PAPER_TABLE_I = {
    "pmdc-absp": {"paper-90-130": 2122, "paper-170-210": 2808, "paper-250-290": 3504},
    "pmdc": {"paper-90-130": 1538, "paper-170-210": 1560, "paper-250-290": 1577},
    "asac": {"paper-90-130": 1451, "paper-170-210": 1461, "paper-250-290": 1477},
    "sac": {"paper-90-130": 1477, "paper-170-210": 1450, "paper-250-290": 1457},
}
#: The paper's Table II (reward over the final training episode, mean ± std), as published.
PAPER_TABLE_II = {
    "pmdc": {
        "paper-90-130": "-0.030 ± 0.013",
        "paper-170-210": "-0.038 ± 0.020",
        "paper-250-290": "-0.043 ± 0.031",
    },
    "asac": {
        "paper-90-130": "-0.034 ± 0.018",
        "paper-170-210": "-0.034 ± 0.012",
        "paper-250-290": "-0.15 ± 0.17",
    },
    "sac": {
        "paper-90-130": "-0.053 ± 0.14",
        "paper-170-210": "-0.24 ± 0.33",
        "paper-250-290": "-0.25 ± 0.31",
    },
}
#: Model evaluations per episode the paper states (alpha + T and alpha x T, T = 50).
PAPER_EVALUATIONS = {
    "pmdc": {"paper-90-130": 58, "paper-170-210": 66, "paper-250-290": 74},
    "pmdc-absp": {"paper-90-130": 400, "paper-170-210": 800, "paper-250-290": 1200},
}


@dataclass
class Run:
    """One expected run of the sweep and what its directory holds."""

    method: str
    delay: str
    seed: int
    directory: Path
    status: str  # finished, damaged, unfinished, failed or missing
    summary: dict[str, Any] = field(default_factory=dict)
    metrics: list[dict[str, str]] = field(default_factory=list)
    problem: str = ""  # what is wrong with a damaged run's files
    alpha: int = 0  # the delay's smallest action delay, in steps

    @cached_property
    def policy_rewards(self) -> np.ndarray:
        """The evaluation's per-step rewards after each episode's first alpha steps, flattened.

        Over the first alpha steps (the preset's constant action delay) the channel's initial
        action applies for every method alike, bit for bit: only the steps after them score
        what the policy chose.
        """
        rewards = Evaluation.load(self.directory / EVALUATION).rewards
        return rewards[:, self.alpha :].ravel()

    @property
    def final_episode_reward(self) -> float:
        """The last training episode's reward per step at the environment: the paper's figure."""
        return -float(self.metrics[-1]["mean_tracking_error"])

    @property
    def steps_done(self) -> int:
        """Agent steps recorded in ``metrics.csv`` so far."""
        return int(self.metrics[-1]["env_steps"]) if self.metrics else 0


def _read_metrics(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        return []
    with path.open(newline="") as file:
        rows = list(csv.DictReader(file))
    # A run killed mid-write may leave a torn last row: keep whole rows only.
    return [row for row in rows if None not in row.values() and row.get("env_steps")]


#: What a finished run's ``summary.json`` must hold.
SUMMARY_KEYS = ("steps", "wall_time", "eval_episodes", "eval_reward_mean", "eval_reward_std")


def _damage(run: Path, method: str) -> str | None:
    """What is wrong with the files of the finished run ``run``, or ``None`` if nothing.

    ``summary.json`` must hold its figures, ``evaluation.npz`` must load with that many episodes,
    and a learned run's ``metrics.csv`` must hold every episode the summary counts, whole, with
    the last ending at the summary's step count.
    """
    try:
        summary = read_json(run / SUMMARY)
    except ValueError as error:
        return str(error)
    missing = [key for key in SUMMARY_KEYS if not isinstance(summary, dict) or key not in summary]
    if missing:
        return f"{SUMMARY} lacks {', '.join(missing)}"
    try:
        episodes = Evaluation.load(run / EVALUATION).rewards.shape[0]
    except Exception as error:  # numpy raises several kinds for a damaged or missing archive
        return f"{EVALUATION} cannot be read ({type(error).__name__})"
    if episodes != summary["eval_episodes"]:
        return f"{EVALUATION} holds {episodes} episodes, {SUMMARY} says {summary['eval_episodes']}"
    if method == "pd":
        return None
    path = run / METRICS
    try:
        with path.open(encoding="utf-8", newline="") as file:
            rows = list(csv.reader(file))
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        return f"{METRICS} cannot be read ({type(error).__name__})"
    if not rows or rows[0] != METRIC_COLUMNS:
        return f"{METRICS} does not start with its header"
    for number, row in enumerate(rows[1:], start=2):
        if len(row) != len(METRIC_COLUMNS) or not row[1].isdigit():
            return f"{METRICS} line {number} is damaged"
    if "episodes" in summary and len(rows) - 1 != summary["episodes"]:
        return f"{METRICS} holds {len(rows) - 1} episodes, {SUMMARY} says {summary['episodes']}"
    if int(rows[-1][1]) != summary["steps"]:
        return f"{METRICS} ends at step {rows[-1][1]}, {SUMMARY} says {summary['steps']}"
    return None


def collect(directory: str | os.PathLike[str]) -> tuple[Grid, int, list[Run]]:
    """The sweep's grid, its seeds and every run it asked for, with what each has written.

    Raises:
        ValueError: if ``directory`` is not a sweep directory.
    """
    directory = Path(directory)
    if not (directory / "sweep.json").is_file():
        raise ValueError(
            f"directory {str(directory)!r} is not a sweep directory (no sweep.json); "
            "`pmdc reproduce` makes one"
        )
    grid, seeds = load_sweep(directory)
    period = grid.system().control_period_ms
    alphas = {delay: grid.spec(delay).action_steps(period) for delay in grid.columns}
    runs = []
    for job in grid.jobs(seeds):
        method, delay, seed = job.name.split("/")
        run = directory / job.name
        problem = ""
        if (run / SUMMARY).is_file():
            problem = _damage(run, method) or ""
            status = "damaged" if problem else "finished"
        elif (run / ERROR_FILE).is_file():
            status = "failed"
        elif (run / CONFIG).is_file():
            status = "unfinished"
        else:
            status = "missing"
        runs.append(
            Run(
                method=method,
                delay=delay,
                seed=int(seed.removeprefix("seed-")),
                directory=run,
                status=status,
                summary=read_json(run / SUMMARY) if status == "finished" else {},
                metrics=_read_metrics(run / METRICS),
                problem=problem,
                alpha=alphas[delay],
            )
        )
    return grid, seeds, runs


class _Cells:
    """The finished runs of each (method, delay) and the number of seeds asked for."""

    def __init__(self, runs: Sequence[Run], seeds: int) -> None:
        self.seeds = seeds
        self.finished: dict[tuple[str, str], list[Run]] = {}
        for run in runs:
            self.finished.setdefault((run.method, run.delay), [])
            if run.status == "finished":
                self.finished[(run.method, run.delay)].append(run)

    def get(self, method: str, delay: str) -> list[Run]:
        return self.finished.get((method, delay), [])

    def count(self, method: str, delay: str) -> str:
        """`` (k/N seeds)`` when a cell holds fewer seeds than asked for, else nothing."""
        done = len(self.get(method, delay))
        return "" if done == self.seeds else f" ({done}/{self.seeds} seeds)"


#: What a run is scored by: every evaluation step (the paper's form), the policy's own evaluation
#: steps (after the first alpha, see ``Run.policy_rewards``), or the final training episode (the
#: paper's own statistic).
STATISTICS = ("evaluation", "policy", "final-episode")


def pooled_reward(runs: Sequence[Run], statistic: str = "evaluation") -> tuple[float, float]:
    """Mean and std of the per-step reward pooled over the runs' evaluation steps.

    Every run evaluates the same number of steps, so the pooled variance is the mean of the
    runs' variances plus the variance of their means. For ``final-episode``, one figure per run:
    their mean and std over the runs, as the paper's Table II gives them.
    """
    if statistic == "final-episode":
        finals = np.array([run.final_episode_reward for run in runs])
        return float(finals.mean()), float(finals.std())
    if statistic == "policy":
        steps = np.concatenate([run.policy_rewards for run in runs])
        return float(steps.mean()), float(steps.std())
    means = np.array([run.summary["eval_reward_mean"] for run in runs])
    stds = np.array([run.summary["eval_reward_std"] for run in runs])
    return float(means.mean()), float(np.sqrt(np.mean(stds**2) + means.var()))


def iqm_interval(scores: Sequence[float], seed: int = 0) -> tuple[float, float, float]:
    """Interquartile mean of ``scores`` (one per seed) and its 95% bootstrap interval."""
    from rliable import library, metrics

    # rliable's stratified bootstrap draws from NumPy's global generator, whatever random_state
    # says: seed it here, and put it back, so a report is the same every time it is written.
    state = np.random.get_state()  # noqa: NPY002 (rliable's own generator)
    np.random.seed(seed)  # noqa: NPY002
    with warnings.catch_warnings():  # arch warns that RandomState is deprecated
        warnings.simplefilter("ignore", FutureWarning)
        point, interval = library.get_interval_estimates(
            {"scores": np.asarray(scores, dtype=np.float64)[:, None]},
            lambda x: np.array([metrics.aggregate_iqm(x)]),
            reps=2_000,
            random_state=np.random.RandomState(seed),
        )
    np.random.set_state(state)  # noqa: NPY002
    return (
        float(point["scores"][0]),
        float(interval["scores"][0, 0]),
        float(interval["scores"][1, 0]),
    )


def improvement_probability(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """P(X > Y) from one score per run of each method, and the exact Mann-Whitney p-value.

    P(X > Y) is the chance that a run of X scores higher than a run of Y, ties counting half:
    the U statistic over ``len(x) * len(y)``, rliable's "probability of improvement". The
    p-value is the exact two-sided test that both come from one distribution. It is used in
    place of a bootstrap interval, which for runs that do not overlap is [1, 1] whatever their
    number; the test's smallest p-value shows what few seeds can show (0.33 for 2 against 2,
    0.1 for 3 against 3, 0.008 for 5 against 5).
    """
    from scipy import stats

    test = stats.mannwhitneyu(x, y, alternative="two-sided", method="exact")
    return float(test.statistic) / (len(x) * len(y)), float(test.pvalue)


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


def rewards_by_seed(runs: Sequence[Run], statistic: str = "evaluation") -> dict[int, float]:
    """Each finished run's mean reward by ``statistic``, by seed: for the IQM and comparisons."""
    if statistic == "policy":
        return {run.seed: float(run.policy_rewards.mean()) for run in runs}
    if statistic == "final-episode":
        return {run.seed: run.final_episode_reward for run in runs}
    return {run.seed: run.summary["eval_reward_mean"] for run in runs}


def same_seed_wins(x: dict[int, float], y: dict[int, float]) -> tuple[int, int]:
    """In how many of the seeds both have, X scored higher than Y, and how many that is.

    Every run of a seed is evaluated on the same held-out episodes, so this is a paired count.
    """
    common = set(x) & set(y)
    return sum(x[seed] > y[seed] for seed in common), len(common)


def table_comparisons(grid: Grid, cells: _Cells, statistic: str = "evaluation") -> list[str]:
    """P(X > Y), its p-value and the same-seed wins for each pair of :data:`COMPARISONS`."""
    labels = _labels(grid, grid.delays)
    present = set(_row_methods(grid))
    rows = []
    for better, worse in (pair for pair in COMPARISONS if set(pair) <= present):
        row = [f"{_method(grid, better)} > {_method(grid, worse)}"]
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
    return _table(["comparison", *labels], rows)


def _labels(grid: Grid, delays: Sequence[str]) -> list[str]:
    """Column headings: the grid's labels, else the paper's for its presets, else the names."""
    return [_delay(grid, delay) for delay in delays]


def _delay(grid: Grid, delay: str) -> str:
    return grid.label(delay, DELAY_LABELS.get(delay, delay))


def _method(grid: Grid, method: str) -> str:
    return grid.label(method, LABELS.get(method, method))


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def _wall_times(runs: Sequence[Run]) -> float:
    """Median training wall time of ``runs``, scaled to 80k steps.

    The median, not the mean: a seed that shared the machine's cores with other work runs slower,
    and one such seed must not move the cell.
    """
    return float(
        np.median([run.summary["wall_time"] * TABLE_I_STEPS / run.summary["steps"] for run in runs])
    )


def table_i(grid: Grid, cells: _Cells) -> list[str]:
    """Wall time per 80k steps and the ratios between methods, beside the paper's; evaluations."""
    labels = _labels(grid, grid.delays)
    published = _is_paper(grid)
    header = [
        "method",
        *(f"{label}: ours" for label in labels),
        *(f"{label}: paper" for label in labels if published),
    ]
    methods = _ordered(grid, ("pmdc-absp", "pmdc", "asac", "asac-no-age", "sac"))
    wall: dict[tuple[str, str], float] = {}
    rows = []
    for method in methods:
        ours, paper = [], []
        for delay in grid.delays:
            runs = cells.get(method, delay)
            if runs:
                wall[(method, delay)] = _wall_times(runs)
                ours.append(f"{wall[(method, delay)]:.0f} s{cells.count(method, delay)}")
            else:
                ours.append("no run finished")
            paper.append(
                f"{PAPER_TABLE_I[method][delay]} s"
                if delay in PAPER_TABLE_I.get(method, {})
                else "–"
            )
        rows.append([_method(grid, method), *ours, *(paper if published else [])])
    for top, bottom in (("pmdc", "sac"), ("pmdc-absp", "pmdc")):
        if top not in methods or bottom not in methods:
            continue
        ours, paper = [], []
        for delay in grid.delays:
            known = (top, delay) in wall and (bottom, delay) in wall
            ours.append(f"{wall[(top, delay)] / wall[(bottom, delay)]:.2f}" if known else "–")
            numerator, denominator = PAPER_TABLE_I[top].get(delay), PAPER_TABLE_I[bottom].get(delay)
            paper.append(f"{numerator / denominator:.2f}" if numerator and denominator else "–")
        ratio = f"ratio {_method(grid, top)} / {_method(grid, bottom)}"
        rows.append([ratio, *ours, *(paper if published else [])])
    lines = _table(header, rows)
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
        evaluation_rows.append([_method(grid, method), *cell])
    if evaluation_rows:
        lines += [
            "",
            "Model evaluations per episode"
            + (", ours (the paper's α + T and α·T in brackets). Ours" if published else ". They")
            + " also count the reset's rollout and the steps until the episode's last "
            "observation arrives:",
            "",
            *_table(["method", *labels], evaluation_rows),
        ]
    return lines


def _is_paper(grid: Grid) -> bool:
    """Whether the paper's published figures belong beside this grid's: the paper grid only."""
    return grid.name == "paper"


def _ordered(grid: Grid, order: Sequence[str]) -> list[str]:
    """The grid's methods, those in ``order`` first and in its order, the others after."""
    return [m for m in order if m in grid.methods] + [m for m in grid.methods if m not in order]


def _row_methods(grid: Grid) -> list[str]:
    return _ordered(grid, ("pmdc", "pmdc-absp", "asac", "asac-no-age", "sac")) + (
        ["pd"] if grid.pd_kp_grid else []
    )


def _columns(grid: Grid) -> list[str]:
    return list(grid.columns)


def table_ii(
    grid: Grid, cells: _Cells, statistic: str = "evaluation"
) -> tuple[list[str], list[str]]:
    """Final performance: mean ± std as the paper reports it, and the IQM with its 95% CI."""
    columns = _columns(grid)
    labels = _labels(grid, columns)
    paper_rows, iqm_rows = [], []
    methods = _row_methods(grid)
    if statistic == "final-episode":  # a training episode: the PD row has none
        methods = [method for method in methods if method != "pd"]
    for method in methods:
        paper_row, iqm_row = [_method(grid, method)], [_method(grid, method)]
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
    return _table(["method", *labels], paper_rows), _table(["method", *labels], iqm_rows)


def table_ii_final_episode(grid: Grid, cells: _Cells) -> list[str]:
    """The paper's own statistic, the final training episode's reward, beside its Table II."""
    ours, _ = table_ii(grid, cells, "final-episode")
    if not _is_paper(grid):
        return ours
    published = [
        [_method(grid, method)] + [PAPER_TABLE_II[method].get(delay, "–") for delay in grid.delays]
        for method in ("pmdc", "asac", "sac")
    ]
    return [
        *ours,
        "",
        "The paper's Table II, as published (the same statistic, over its 3 runs per cell):",
        "",
        *_table(["method", *[_delay(grid, d) for d in grid.delays]], published),
    ]


def _failed_episodes(run: Run) -> tuple[int, float]:
    """A run's failed training episodes and its ensemble's peak variance (0 without one).

    An episode has failed when its tracking error is over ``FAILED_EPISODE`` × the run's median.
    """
    errors = np.array([float(row["mean_tracking_error"]) for row in run.metrics])
    variances = [float(row.get("ensemble_variance") or 0) for row in run.metrics]
    failed = int(np.sum(errors > FAILED_EPISODE * np.median(errors))) if errors.size else 0
    return failed, max(variances, default=0.0)


def _per_seed(cells: _Cells, values: dict[int, str]) -> str:
    """Each seed's value in seed order, ``–`` where the seed's run has not finished."""
    return ", ".join(values.get(seed, "–") for seed in range(cells.seeds))


def table_seeds(grid: Grid, cells: _Cells) -> list[str]:
    """Per cell, each seed's mean evaluation reward: the values the IQM and comparisons use."""
    columns = _columns(grid)
    rows = []
    for method in _row_methods(grid):
        row = [_method(grid, method)]
        for delay in columns:
            rewards = rewards_by_seed(cells.get(method, delay))
            formatted = {seed: f"{reward:.4f}" for seed, reward in rewards.items()}
            expected = (method, delay) in cells.finished
            row.append(_per_seed(cells, formatted) if expected else "–")
        rows.append(row)
    return _table(["method", *_labels(grid, columns)], rows)


def table_failed_episodes(grid: Grid, cells: _Cells) -> list[str]:
    """Per cell, each seed's count of failed training episodes, and the ensemble's peak variance."""
    labels = _labels(grid, grid.delays)
    rows = []
    for method in (m for m in _row_methods(grid) if m != "pd"):
        row = [_method(grid, method)]
        for delay in grid.delays:
            by_seed = {run.seed: _failed_episodes(run) for run in cells.get(method, delay)}
            cell = _per_seed(cells, {seed: str(failed) for seed, (failed, _) in by_seed.items()})
            peak = max((variance for _, variance in by_seed.values()), default=0.0)
            row.append(cell + (f" (peak variance {peak:.2g})" if peak > 0 else ""))
        rows.append(row)
    return _table(["method", *labels], rows)


def _evaluation_gains(run: Run) -> np.ndarray | None:
    """The gains the run's policy chose in its evaluation (``Evaluation.policy_gains``)."""
    path = run.directory / EVALUATION
    return Evaluation.load(path).policy_gains(run.alpha) if path.is_file() else None


def table_gains(grid: Grid, cells: _Cells) -> list[str]:
    """Per cell, the mean Kp and Kd ± their spread over the evaluation steps of its runs.

    Empty when no run recorded its gains (evaluations written before they were recorded).
    """
    columns = _columns(grid)
    rows, recorded = [], False
    for method in _row_methods(grid):
        row = [_method(grid, method)]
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
    return _table(["method", *_labels(grid, columns)], rows) if recorded else []


def _curve(run: Run, edges: np.ndarray) -> np.ndarray:
    """``-mean_tracking_error`` averaged within each step bin (NaN where a bin is empty)."""
    steps = np.array([float(row["env_steps"]) for row in run.metrics])
    reward = -np.array([float(row["mean_tracking_error"]) for row in run.metrics])
    index = np.digitize(steps, edges[1:-1])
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


def _fitted_limits(values: np.ndarray) -> tuple[float, float]:
    """Y-limits around ``values`` (NaN ignored) with a quarter of their range spare each side.

    The training curves' axes are fitted to the means, not to the bands: a band over two or three
    seeds is wide (Student's t), and one seed's bad episodes would flatten every curve.
    """
    low, high = float(np.nanmin(values)), float(np.nanmax(values))
    spare = max(0.25 * (high - low), 1e-3)
    return low - spare, high + spare


def figure_training(grid: Grid, cells: _Cells, path: Path) -> bool:
    """Fig. 3 (a–c) SBSP vs ABSP and (d–f) PMDC vs A-SAC vs SAC, per delay; False if empty."""
    import matplotlib.pyplot as plt

    panels = [("pmdc", "pmdc-absp"), ("pmdc", "asac", "asac-no-age", "sac")]
    edges = _step_bins(grid.steps)
    centres = (edges[:-1] + edges[1:]) / 2
    figure, axes = plt.subplots(
        2, len(grid.delays), figsize=(4.2 * len(grid.delays), 6.5), squeeze=False
    )
    drawn = False
    for row, methods in enumerate(panels):
        for column, delay in enumerate(grid.delays):
            axis = axes[row][column]
            letter = "abcdefghi"[row * len(grid.delays) + column] if len(grid.delays) == 3 else ""
            axis.set_title(f"({letter}) {_delay(grid, delay)}" if letter else delay)
            shown: list[np.ndarray] = []  # the mean curves, which the y-axis is fitted to
            for method in methods:
                runs = [run for run in cells.get(method, delay) if run.metrics]
                if not runs:
                    continue
                mean, half = _mean_band(np.array([_curve(run, edges) for run in runs]))
                label = f"{_method(grid, method)} (n={len(runs)})"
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
                axis.axhline(level, color="grey", linestyle="--", label=_method(grid, "pd"))
                shown.append(np.array([level]))
            if shown:
                axis.set_ylim(*_fitted_limits(np.concatenate(shown)))
            axis.set_xlabel("training steps")
            axis.set_ylabel("reward per step (m)")
            axis.grid(alpha=0.3)
            if axis.get_legend_handles_labels()[0]:
                axis.legend(fontsize=7)
    figure.suptitle(
        "Training curves: -tracking error per episode, mean over seeds, 95% band "
        "(axes fitted to the means)"
    )
    figure.tight_layout()
    _save(figure, path)
    return drawn


def figure_trajectories(grid: Grid, cells: _Cells, path: Path) -> bool:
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
        axis.set_title(f"({'ghi'[column]}) {_method(grid, method)}, {_delay(grid, delay)}")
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
    _save(figure, path)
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


def figure_variance(grid: Grid, cells: _Cells, path: Path) -> bool:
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
            label = f"{'SBSP' if method == 'pmdc' else 'ABSP'} {_delay(grid, delay)}"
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
    _save(figure, path)
    return drawn


def _gains_section(grid: Grid, cells: _Cells) -> list[str]:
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


def _cost_against_paper(grid: Grid, cells: _Cells) -> str:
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
    hours = sum(_wall_times(cells.get(m, d)) for m, d in known) / 3600
    return text + (
        f" Here one seed of those {len(known)} cells takes {hours:.1f} hours of one CPU core "
        f"(80k steps each; the sum of Table I's medians), {hours / paper_hours:.2f}× the "
        "paper's time."
    )


def _save(figure: Any, path: Path) -> None:
    """Write a figure through a temporary file, so a PNG is whole or absent."""
    import matplotlib.pyplot as plt

    with atomic_path(path) as temporary:
        figure.savefig(temporary, dpi=110, format="png")
    plt.close(figure)


def _absent_lines(runs: Sequence[Run], directory: Path) -> list[str]:
    """One line per run not finished; a seed with no run begun at all is one line."""
    lines = []
    for seed in sorted({run.seed for run in runs}):
        of_seed = [run for run in runs if run.seed == seed]
        if all(run.status == "missing" for run in of_seed):
            lines.append(f"- seed {seed}: none of its {len(of_seed)} runs has started")
            continue
        lines += [
            f"- `{run.directory.relative_to(directory)}`: {run.status}"
            + (f" ({run.steps_done} steps so far)" if run.status == "unfinished" else "")
            + (
                f": {run.problem}; delete the run's directory and rerun `pmdc reproduce` to "
                "train it again"
                if run.status == "damaged"
                else ""
            )
            for run in of_seed
            if run.status != "finished"
        ]
    return lines


def _complete_seeds(runs: Sequence[Run]) -> str:
    """Which seeds have every run finished: "seeds 0–2 complete"."""
    seeds = sorted({run.seed for run in runs})
    complete = [s for s in seeds if all(r.status == "finished" for r in runs if r.seed == s)]
    if not complete:
        return "no seed complete"
    if len(complete) > 2 and complete == list(range(complete[0], complete[-1] + 1)):
        named = f"{complete[0]}–{complete[-1]}"
    else:
        named = ", ".join(map(str, complete))
    return f"seed{'s' if len(complete) > 1 else ''} {named} complete"


def _machine() -> str:
    model = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    return (
        f"{model}, {os.cpu_count()} logical CPUs, {platform.system()}, "
        f"Python {platform.python_version()}"
    )


def write_report(directory: str | os.PathLike[str]) -> Path:
    """Write ``REPORT.md`` and its PNG figures into the sweep ``directory``; the report's path.

    Raises:
        ValueError: if ``directory`` is not a sweep directory.
    """
    import matplotlib

    matplotlib.use("Agg")
    directory = Path(directory)
    grid, seeds, runs = collect(directory)
    cells = _Cells(runs, seeds)
    finished = [run for run in runs if run.status == "finished"]
    lines = [
        f"# Reproduction report: grid `{grid.name}`",
        "",
        f"System `{grid.env_id}`, {grid.steps} steps per learned run, SAC preset `{grid.preset}`, "
        f"{seeds} seeds, {grid.eval_episodes} evaluation episodes per run. "
        f"Machine: {_machine()}.",
        "",
        *mark(
            "summary",
            [
                f"**{len(finished)} of {len(runs)} runs finished** ({_complete_seeds(runs)}). "
                "Their training wall time adds up to "
                f"{sum(run.summary['wall_time'] for run in finished) / 3600:.2f} h of one core "
                "each (runs share the machine's cores, one run per core).",
                *(["", _cost_against_paper(grid, cells)] if _is_paper(grid) else []),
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
        "mean ± std over seeds" + (", beside the published one:" if _is_paper(grid) else ":"),
        "",
        *mark("table-ii-final-episode", table_ii_final_episode(grid, cells)),
        "",
        *_gains_section(grid, cells),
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
        + ("; the paper: the mean of 3 runs on an RTX 3080" if _is_paper(grid) else "")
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
