"""The extension rule: a learned cell whose training curve still falls trains on.

Issue 18 asks for more than a grid's steps wherever a cell's training curve has not flattened.
The rule, fixed before the teleop grid's cells were read (README, "Which cells get more
steps"): a cell's curve is the mean over its seeds of its training episodes' tracking error in
each of :data:`CURVE_WINDOWS` equal windows of the grid's ``steps``; a curve that fell over its
last window by more than :data:`STILL_FALLING` of that window's level has not flattened, and the
cell's runs go on from their final checkpoints to the grid's ``extend_steps``
(:func:`pmdc.experiments.sweep.run_sweep` does it as soon as a cell's last seed finishes, or
as it starts for a cell finished before).

The rule reads a cell once every seed of it has trained the grid's steps, and only the episodes
that ended within them, so it decides the same way while the runs go on and after. A cell whose
steps an override sets is left as the override says.
"""

from __future__ import annotations

import csv
import dataclasses
import os
import warnings
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pmdc.experiments.grids import Grid, Job
from pmdc.experiments.rundir import METRICS, read_metrics
from pmdc.experiments.train import RunConfig

#: A curve is cut into this many equal windows of steps.
CURVE_WINDOWS = 8
#: A curve that fell by more than this share of its level over its last window still falls.
STILL_FALLING = 0.03


def training_curve(
    metrics: Sequence[dict[str, str]], steps: int, windows: int = CURVE_WINDOWS
) -> np.ndarray:
    """The mean tracking error (m) of the training episodes ending in each window of ``steps``.

    ``metrics`` are a run's ``metrics.csv`` rows; episodes ending after ``steps`` are left out.
    NaN where no episode ends in a window.
    """
    ends = np.array([float(row["env_steps"]) for row in metrics])
    errors = np.array([float(row["mean_tracking_error"]) for row in metrics])
    within = ends <= steps
    window = ((ends[within] - 1) * windows // steps).astype(int)
    errors = errors[within]
    return np.array(
        [errors[window == k].mean() if np.any(window == k) else np.nan for k in range(windows)]
    )


def mean_curve(runs: Sequence[Sequence[dict[str, str]]], steps: int) -> np.ndarray:
    """The mean over runs (their ``metrics.csv`` rows) of :func:`training_curve`."""
    with warnings.catch_warnings():  # a window no episode ends in is NaN, not an error
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean([training_curve(metrics, steps) for metrics in runs], axis=0)


def still_falls(curve: np.ndarray) -> bool | None:
    """Whether the curve fell over its last window by more than :data:`STILL_FALLING` of it.

    ``None`` when either of its last two windows has no episode.
    """
    if not np.all(np.isfinite(curve[-2:])):
        return None
    return bool(curve[-2] - curve[-1] > STILL_FALLING * curve[-1])


def extended(grid: Grid, jobs: Sequence[Job], root: str | os.PathLike[str]) -> list[Job]:
    """``jobs`` with the grid's ``extend_steps`` for every cell the rule gives more steps.

    A cell is read once each of its runs under ``root`` has trained the grid's steps
    (:func:`_reached`); the jobs are returned unchanged without ``extend_steps``. None of them
    may be training meanwhile: a run that has reached the steps but is still being evaluated
    would be given more of them while its process holds it.
    """
    if grid.extend_steps is None:
        return list(jobs)
    cells: dict[str, list[Job]] = defaultdict(list)
    for job in jobs:
        if isinstance(job.config, RunConfig) and job.config.steps == grid.steps:
            cells[cell_of(job.name)].append(job)
    longer = set()
    for cell, cell_jobs in cells.items():
        reached = [_reached(Path(root) / job.name, grid.steps) for job in cell_jobs]
        metrics = [rows for rows in reached if rows is not None]
        if len(metrics) == len(cell_jobs) and still_falls(mean_curve(metrics, grid.steps)):
            longer.add(cell)
    return [
        dataclasses.replace(job, config=dataclasses.replace(job.config, steps=grid.extend_steps))
        if cell_of(job.name) in longer and isinstance(job.config, RunConfig)
        else job
        for job in jobs
    ]


def _reached(run: Path, steps: int) -> list[dict[str, str]] | None:
    """The run's ``metrics.csv`` rows if its episodes reach ``steps``, else ``None``.

    Its episodes, not its summary: a run going on past them has no summary until it finishes
    its new steps, and a run stopped in its final evaluation none yet (a finished run's last
    episode ends at its summary's steps). A ``metrics.csv`` that cannot be read counts as not
    there.
    """
    try:
        rows = read_metrics(run / METRICS)
    except (OSError, UnicodeDecodeError, csv.Error):
        return None
    try:
        trained = bool(rows) and float(rows[-1]["env_steps"]) >= steps
    except (KeyError, ValueError):
        return None
    return rows if trained else None


def cell_of(run: str) -> str:
    """A run's cell: ``<method>/<delay>`` of its name ``<method>/<delay>/seed-<s>``."""
    return run.rsplit("/", 1)[0]
