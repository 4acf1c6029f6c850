"""How far a sweep has come: each cell's runs and steps, and the compute its runs have left.

Read from the run directories alone (``summary.json`` and ``metrics.csv``), so it may be asked
while the sweep runs. A learned run's steps so far are those of its last finished episode; a run
that is stopped resumes from its last checkpoint, up to ``checkpoint_every`` steps before.

The compute left is estimated from what the sweep has measured: per method, the finished runs'
core-seconds per seed-step (their wall time over their steps and the seeds trained with them, one
core a process), per reference row its finished runs' wall time. Cells of a method with no
finished run yet have no estimate, and are named.
"""

from __future__ import annotations

import csv
import os
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pmdc.experiments.grids import Job
from pmdc.experiments.rundir import METRICS, SUMMARY, read_json
from pmdc.experiments.sweep import SWEEP_FILE, load_sweep


@dataclass(frozen=True)
class CellProgress:
    """A cell of a sweep (a learned method or a reference row, at one delay) and its runs.

    Attributes:
        row: the method's or reference row's name.
        delay: the delay's name.
        runs: the runs the grid has of it (one a seed).
        finished: how many of them are finished.
        steps: the steps a learned run takes; ``None`` for a reference row.
        steps_done: a learned cell's steps so far, summed over its runs.
    """

    row: str
    delay: str
    runs: int
    finished: int
    steps: int | None
    steps_done: int

    @property
    def learned(self) -> bool:
        """Whether the cell is a learned method's (not a reference row's)."""
        return self.steps is not None


def sweep_progress(out: str | os.PathLike[str]) -> list[CellProgress]:
    """Each cell of the sweep in ``out``, in the grid's order.

    Raises:
        ValueError: if ``out`` holds no sweep (its ``sweep.json``).
    """
    if not (Path(out) / SWEEP_FILE).is_file():
        raise ValueError(f"directory {str(out)!r} holds no sweep (no {SWEEP_FILE})")
    grid, seeds = load_sweep(out)
    cells: dict[tuple[str, str], list[Job]] = defaultdict(list)
    for job in grid.jobs(seeds):
        row, delay, _ = job.name.split("/")
        cells[row, delay].append(job)
    progress = []
    for (row, delay), jobs in cells.items():
        summaries = [_summary(Path(out) / job.name) for job in jobs]
        steps = jobs[0].steps
        finished = [
            summary is not None and (steps is None or summary["steps"] >= steps)
            for summary in summaries
        ]
        done = 0
        if steps is not None:
            done = sum(
                steps if whole else _steps_so_far(Path(out) / job.name)
                for job, whole in zip(jobs, finished, strict=True)
            )
        progress.append(CellProgress(row, delay, len(jobs), sum(finished), steps, done))
    return progress


def compute_left(out: str | os.PathLike[str], cells: list[CellProgress]) -> tuple[float, list[str]]:
    """Core-seconds the unfinished runs need, at the sweep's measured costs.

    Returns:
        The estimate, and the rows (methods or reference rows) with unfinished runs but no
        finished run to measure, which it leaves out.
    """
    costs: dict[str, list[float]] = defaultdict(list)
    for cell in cells:
        for seed in range(cell.runs):
            summary = _summary(Path(out) / cell.row / cell.delay / f"seed-{seed}")
            if summary is None or "wall_time" not in summary:
                continue
            if cell.learned:
                together = summary.get("seeds_together", 1)
                costs[cell.row].append(summary["wall_time"] / (summary["steps"] * together))
            else:
                costs[cell.row].append(summary["wall_time"])
    seconds, unmeasured = 0.0, []
    for cell in cells:
        if cell.steps is not None:
            left = cell.runs * cell.steps - cell.steps_done
        else:
            left = cell.runs - cell.finished
        if not left:
            continue
        if not costs[cell.row]:
            unmeasured.append(cell.row)
            continue
        seconds += left * float(np.median(costs[cell.row]))
    return seconds, sorted(set(unmeasured))


def describe(out: str | os.PathLike[str], workers: int = 2) -> str:
    """The progress of the sweep in ``out`` in words.

    A line per learned cell and per reference row (its delays together), then what is left.
    """
    cells = sweep_progress(out)
    reference: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    table = [("cell", "runs finished", "steps (mean over runs)")]
    for cell in cells:
        if cell.steps is None:
            reference[cell.row][0] += cell.finished
            reference[cell.row][1] += cell.runs
            continue
        steps = f"{cell.steps_done / cell.runs / 1000:.1f}k of {cell.steps / 1000:g}k"
        table.append((f"{cell.row}/{cell.delay}", f"{cell.finished}/{cell.runs}", steps))
    for row, (finished, runs) in reference.items():
        table.append((f"{row} (reference row, every delay)", f"{finished}/{runs}", ""))
    width = max(len(name) for name, _, _ in table)
    lines = [f"{name:<{width}}  {count:>13}  {steps}".rstrip() for name, count, steps in table]
    runs = sum(cell.runs for cell in cells)
    finished = sum(cell.finished for cell in cells)
    seconds, unmeasured = compute_left(out, cells)
    lines.append(
        f"{finished} of {runs} runs finished; about {seconds / 3600:.1f} core-hours left "
        f"({seconds / 3600 / workers:.1f} h on {workers} workers) at the finished runs' costs"
        + (f", not counting {', '.join(unmeasured)} (no finished run yet)" if unmeasured else "")
    )
    return "\n".join(lines)


def _summary(run: Path) -> dict[str, Any] | None:
    """A run's summary, or ``None`` while it has none that reads."""
    try:
        summary = read_json(run / SUMMARY)
    except (OSError, ValueError):
        return None
    return summary if isinstance(summary, dict) else None


def _steps_so_far(run: Path) -> int:
    """An unfinished learned run's steps at its last finished episode (0 before the first)."""
    try:
        with open(run / METRICS, newline="") as file:
            rows = list(csv.DictReader(file))
    except OSError:
        return 0
    for row in reversed(rows):  # a row being written as it is read may be cut short
        if None not in row.values():
            try:
                return int(row["env_steps"])
            except (KeyError, ValueError):
                pass
    return 0
