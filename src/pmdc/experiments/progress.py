"""How far a sweep has come: each cell's runs and steps, and the compute its runs have left.

Read from the run directories alone (``summary.json`` and ``metrics.csv``), so it may be asked
while the sweep runs. A run is finished as the sweep counts it (:func:`~pmdc.experiments.rundir.
is_finished`). An unfinished learned run's steps are those of its last finished episode; a run
that is stopped resumes from its last checkpoint, up to ``checkpoint_every`` steps before.

The compute left is estimated from what the sweep has measured (:mod:`pmdc.experiments.costs`):
per method, its finished runs' core-seconds per seed-step, those of seeds trained together
where it has any (``pmdc reproduce`` trains its remaining cells so), and per reference row its
finished runs' wall time. A run part-way is charged its steps left at the
whole-run average, which its first, random steps make cheaper than the learning ones: an
underestimate. Methods with unfinished runs but no finished run to measure are named and left
out of the estimate rather than guessed.
"""

from __future__ import annotations

import os
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

from pmdc.experiments.costs import MeasuredCosts, steps_so_far
from pmdc.experiments.extension import extended
from pmdc.experiments.grids import Job
from pmdc.experiments.rundir import checked_directory, cpu_model, is_finished
from pmdc.experiments.sweep import load_sweep
from pmdc.validation import check_integer


@dataclass(frozen=True)
class CellProgress:
    """A cell of a sweep (a learned method or a reference row, at one delay) and its runs.

    Attributes:
        row: the method's or reference row's name.
        delay: the delay's name.
        runs: the runs' directories under the sweep (``<row>/<delay>/seed-<s>``), one a seed.
        finished: how many of them are finished.
        steps_per_run: the steps a learned run takes; ``None`` for a reference row.
        total_steps_done: a learned cell's steps so far, summed over its runs (each at most
            ``steps_per_run``).
    """

    row: str
    delay: str
    runs: tuple[str, ...]
    finished: int
    steps_per_run: int | None
    total_steps_done: int

    @property
    def learned(self) -> bool:
        """Whether the cell is a learned method's (not a reference row's)."""
        return self.steps_per_run is not None

    @property
    def left(self) -> int:
        """A learned cell's seed-steps left; a reference row's runs left."""
        if self.steps_per_run is None:
            return len(self.runs) - self.finished
        return len(self.runs) * self.steps_per_run - self.total_steps_done


def sweep_progress(out: str | os.PathLike[str]) -> list[CellProgress]:
    """Each cell of the sweep in ``out``, in the grid's order.

    Raises:
        ValueError: if ``out`` is not a sweep directory.
    """
    out = checked_directory("directory", out)
    grid, seeds = load_sweep(out)
    cells: dict[tuple[str, str], list[Job]] = defaultdict(list)
    for job in extended(grid, grid.jobs(seeds), out):  # the steps the sweep will train them to
        row, delay, _ = job.name.split("/")
        cells[row, delay].append(job)
    progress = []
    for (row, delay), jobs in cells.items():
        steps = jobs[0].steps
        finished = [is_finished(out / job.name, job.steps) for job in jobs]
        done = 0
        if steps is not None:
            done = sum(
                steps if whole else min(steps_so_far(out / job.name), steps)
                for job, whole in zip(jobs, finished, strict=True)
            )
        names = tuple(job.name for job in jobs)
        progress.append(CellProgress(row, delay, names, sum(finished), steps, done))
    return progress


def core_seconds_left(
    out: str | os.PathLike[str], cells: list[CellProgress], cpu: str | None = None
) -> tuple[float, list[str]]:
    """Core-seconds the unfinished runs need, at the sweep's measured costs.

    With ``cpu``, a row with finished runs on that CPU is costed by those alone, one without by
    its runs elsewhere scaled to it (:meth:`~pmdc.experiments.costs.MeasuredCosts.of`).

    Returns:
        The estimate, and the rows (methods or reference rows) with unfinished runs but no
        finished run to measure, which it leaves out.
    """
    costs = MeasuredCosts.of(
        Path(out), ((run, cell.steps_per_run) for cell in cells for run in cell.runs), cpu
    )
    seconds, unmeasured = 0.0, []
    for cell in (cell for cell in cells if cell.left > 0):
        cost = costs.median(cell.row)
        if cost is not None:
            seconds += cell.left * cost
        else:
            unmeasured.append(cell.row)
    return seconds, sorted(set(unmeasured))


def describe(out: str | os.PathLike[str], workers: int | None = None) -> str:
    """The progress of the sweep in ``out`` in words.

    A line per learned cell and per reference row (its delays together), then what is left:
    core-hours (at the costs measured on this machine's kind of CPU where a row has them, else
    at its costs elsewhere scaled to this CPU), and
    hours on ``workers`` parallel runs (default: one per CPU this process may use, as ``pmdc
    reproduce`` has), a lower bound since the last runs leave workers idle.

    Raises:
        ValueError: if ``out`` is not a sweep directory, or for a bad ``workers``.
    """
    if workers is not None:
        check_integer("workers", workers, minimum=1)
    workers = workers or len(os.sched_getaffinity(0))
    cells = sweep_progress(out)
    reference: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    table = [("cell", "runs finished", "steps (mean over runs)")]
    for cell in cells:
        if cell.steps_per_run is None:
            reference[cell.row][0] += cell.finished
            reference[cell.row][1] += len(cell.runs)
            continue
        mean = cell.total_steps_done / len(cell.runs)
        steps = f"{mean / 1000:.1f}k of {cell.steps_per_run / 1000:g}k"
        table.append((f"{cell.row}/{cell.delay}", f"{cell.finished}/{len(cell.runs)}", steps))
    for row, (finished, runs) in reference.items():
        table.append((f"{row} (reference row, every delay)", f"{finished}/{runs}", ""))
    width = max(len(name) for name, _, _ in table)
    lines = [f"{name:<{width}}  {count:>13}  {steps}".rstrip() for name, count, steps in table]
    runs = sum(len(cell.runs) for cell in cells)
    finished = sum(cell.finished for cell in cells)
    seconds, unmeasured = core_seconds_left(out, cells, cpu_model())
    if finished == runs:
        left = "nothing left"
    elif unmeasured and not seconds:
        left = "no finished run to measure the compute left by yet"
    else:
        hours = seconds / 3600
        left = (
            f"at least {hours:.1f} core-hours left ({hours / workers:.1f} h on {workers} "
            "workers) at the finished runs' costs on this machine's CPU, or scaled to it"
        )
        if unmeasured:
            left += f", not counting {', '.join(unmeasured)} (no finished run yet)"
    lines.append(f"{finished} of {runs} runs finished; {left}")
    return "\n".join(lines)
