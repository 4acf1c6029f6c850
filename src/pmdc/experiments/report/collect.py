"""Collecting a sweep's run files: every run its grid asked for, what it wrote, what is wrong."""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from pmdc.experiments.evaluation import Evaluation
from pmdc.experiments.extension import extended
from pmdc.experiments.grids import Grid, is_pd_row
from pmdc.experiments.lockstep import METRIC_COLUMNS
from pmdc.experiments.rundir import (
    CONFIG,
    EVALUATION,
    METRICS,
    SUMMARY,
    is_finished,
    read_json,
    read_metrics,
)
from pmdc.experiments.sweep import ERROR_FILE, load_sweep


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
    steps: int | None = None  # a learned run's steps as the sweep asks (the extension rule's)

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
    if is_pd_row(method):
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
    grid, seeds = load_sweep(directory)
    period = grid.system().control_period_ms
    alphas = {delay: grid.spec(delay).action_steps(period) for delay in grid.columns}
    runs = []
    for job in extended(grid, grid.jobs(seeds), directory):
        method, delay, seed = job.name.split("/")
        run = directory / job.name
        problem = ""
        if (run / SUMMARY).is_file():
            problem = _damage(run, method) or ""
            status = "damaged" if problem else "finished"
            if status == "finished" and not is_finished(run, job.steps):
                status = "unfinished"  # given more steps since it finished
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
                metrics=read_metrics(run / METRICS),
                problem=problem,
                alpha=alphas[delay],
                steps=job.steps,
            )
        )
    return grid, seeds, runs


class Cells:
    """The finished runs of each (method, delay) and the number of seeds asked for."""

    def __init__(self, runs: Sequence[Run], seeds: int) -> None:
        self.seeds = seeds
        self.finished: dict[tuple[str, str], list[Run]] = {}
        for run in runs:
            self.finished.setdefault((run.method, run.delay), [])
            if run.status == "finished":
                self.finished[(run.method, run.delay)].append(run)

    def get(self, method: str, delay: str) -> list[Run]:
        """The finished runs of the cell."""
        return self.finished.get((method, delay), [])

    def count(self, method: str, delay: str) -> str:
        """`` (k/N seeds)`` when a cell holds fewer seeds than asked for, else nothing."""
        done = len(self.get(method, delay))
        return "" if done == self.seeds else f" ({done}/{self.seeds} seeds)"
