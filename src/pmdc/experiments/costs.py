"""What a sweep's runs have cost, measured from their files, and what its unfinished ones will.

A finished learned run costs core-seconds per seed-step: its recorded share of its processes'
time (:func:`~pmdc.experiments.rundir.core_seconds`) over its steps. A finished reference row
costs its wall time. A learned run counts at the steps it finished, even where a grid has
given it more since. Where a row has finished runs trained with other seeds (``seeds_together``
> 1), those give the cost of seeds trained together (``pmdc reproduce``'s default), which the
runs trained one per process overstate; the others give the cost of a seed alone. An
unfinished learned run has the steps of its last finished episode (``metrics.csv``); it resumes
from its last checkpoint (:func:`resume_point`), up to ``checkpoint_every`` steps before.
Runs are measured on whatever machines trained them; given a CPU (``summary.json``'s ``cpu``), a
row that has runs measured on it counts those alone, and a row that has none counts its runs at
that CPU's speed relative to the others' (:func:`relative_cost`), where the rows measured both
on it and elsewhere say what that is.

Read by :mod:`pmdc.experiments.progress` (the compute a sweep has left) and
:mod:`pmdc.experiments.deadline` (which packs fit before a time).
"""

from __future__ import annotations

import csv
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from pmdc.experiments.rundir import (
    METRICS,
    SUMMARY,
    core_seconds,
    is_finished,
    read_json,
    read_metrics,
)


@dataclass
class MeasuredCosts:
    """Each row's finished runs' costs (a row: a learned method or a reference row).

    Attributes:
        together: per row, the costs of its finished runs trained with other seeds.
        alone: per row, those of its finished runs trained one per process.
    """

    together: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    alone: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))

    @classmethod
    def of(
        cls, root: Path, runs: Iterable[tuple[str, int | None]], cpu: str | None = None
    ) -> MeasuredCosts:
        """The costs of the finished ones of ``runs``.

        Args:
            root: the sweep directory.
            runs: each ``(name, steps)``: the run ``<row>/<delay>/seed-<s>`` under ``root`` and
                the steps it is to have (``None`` for a reference row).
            cpu: a CPU as runs record it (:func:`~pmdc.experiments.rundir.cpu_model`): a row
                with finished runs measured on it counts only those; one without counts its
                runs scaled by :func:`relative_cost` of the rows of its kind (learned or
                reference), where any row of that kind was measured both on ``cpu`` and
                elsewhere.
        """
        by_row: dict[str, list[RunCost]] = defaultdict(list)
        learned_rows: set[str] = set()
        for name, steps in runs:
            measured = run_cost(root / name, learned=steps is not None)
            if measured is not None:
                by_row[row_of(name)].append(measured)
                if steps is not None:
                    learned_rows.add(row_of(name))
        scale = {
            learned: relative_cost(
                [finished for row, finished in by_row.items() if (row in learned_rows) == learned],
                cpu,
            )
            for learned in (True, False)
        }
        costs = cls()
        for row, finished in by_row.items():
            here = [run for run in finished if cpu is not None and run.cpu == cpu]
            factor = 1.0 if here else (scale[row in learned_rows] or 1.0)
            for run in here or finished:
                (costs.together if run.with_others else costs.alone)[row].append(run.cost * factor)
        return costs

    def median(self, row: str, *, together: bool = True) -> float | None:
        """The row's median cost; ``None`` if it has no finished run.

        Of its seeds trained together if ``together`` and it has such runs, else of its seeds
        alone; without ``together``, the other way round.
        """
        first, second = (self.together, self.alone) if together else (self.alone, self.together)
        costs = first.get(row) or second.get(row)
        return float(np.median(costs)) if costs else None


def relative_cost(rows: Iterable[Sequence[RunCost]], cpu: str | None) -> float | None:
    """What a run costs on ``cpu`` relative to the other CPUs the runs were measured on.

    The median, over the rows (each its finished runs) measured both on ``cpu`` and elsewhere,
    of the row's median cost on ``cpu`` over its median cost elsewhere: seeds trained together
    against seeds together where both sides have such runs, else seeds alone against alone,
    else all its runs against all. A run that records no CPU counts as elsewhere.
    ``None`` where no row was measured on both (or ``cpu`` is ``None``).
    """
    if cpu is None:
        return None
    ratios = []
    for finished in rows:
        here = [run for run in finished if run.cpu == cpu]
        elsewhere = [run for run in finished if run.cpu != cpu]
        if not (here and elsewhere):
            continue
        for kind in (True, False, None):
            ours = [run.cost for run in here if kind is None or run.with_others == kind]
            theirs = [run.cost for run in elsewhere if kind is None or run.with_others == kind]
            if ours and theirs and np.median(theirs) > 0:
                ratios.append(float(np.median(ours) / np.median(theirs)))
                break
    return float(np.median(ratios)) if ratios else None


def row_of(name: str) -> str:
    """The row of the run ``<row>/<delay>/seed-<s>``."""
    return name.split("/")[0]


class RunCost(NamedTuple):
    """A finished run's cost: core-seconds per seed-step (learned) or in all (reference row)."""

    cost: float
    with_others: bool  # trained with other seeds in its process
    cpu: str | None  # the CPU it ran on, as its summary records it


def run_cost(run: Path, *, learned: bool) -> RunCost | None:
    """A finished run's cost.

    ``None`` for a run that has not finished (any steps) or whose summary lacks what the cost
    needs.
    """
    if not is_finished(run, 1 if learned else None):
        return None
    try:
        summary = read_json(run / SUMMARY)
    except (OSError, ValueError):
        return None
    wall_time = summary.get("wall_time") if isinstance(summary, dict) else None
    if not isinstance(wall_time, int | float) or wall_time < 0:
        return None
    cpu = summary.get("cpu")
    cpu = cpu if isinstance(cpu, str) else None
    if not learned:
        return RunCost(float(wall_time), False, cpu)
    together = summary.get("seeds_together", 1)  # older runs trained alone
    if not (isinstance(together, int) and together >= 1):
        return None
    steps = summary["steps"]  # at least 1: is_finished
    return RunCost(core_seconds(summary) / steps, together > 1, cpu)


def steps_so_far(run: Path) -> int:
    """An unfinished learned run's steps at its last finished episode (0 before the first)."""
    ends = _episode_ends(run)
    return ends[-1] if ends else 0


def resume_point(run: Path, checkpoint_every: int) -> int:
    """The steps of the checkpoint a learned run resumes from, read from its episodes.

    A run checkpoints at the end of the first episode past each multiple of
    ``checkpoint_every`` (and at its last step): the checkpoint's steps are those of the first
    episode end at or after its last episode's multiple; 0 before the first.
    """
    ends = _episode_ends(run)
    if not ends:
        return 0
    multiple = ends[-1] // checkpoint_every * checkpoint_every
    return next(end for end in ends if end >= multiple) if multiple else 0


def _episode_ends(run: Path) -> list[int]:
    """The steps at each finished episode's end in ``metrics.csv`` (none if it is unreadable)."""
    try:
        rows = read_metrics(run / METRICS)  # whole rows: one being written is left out
        return [int(row["env_steps"]) for row in rows]
    except (OSError, UnicodeDecodeError, csv.Error, KeyError, ValueError):
        return []
