"""Which packs of a sweep fit before a time: ``pmdc reproduce --until``.

A machine that is lent for a while (a session, a batch system's time limit) takes the work of
its unfinished runs with it when it goes back: back to each run's last checkpoint, or all of it
where the run directories go with the machine. Given a deadline, a sweep starts only what its
measured costs (:mod:`pmdc.experiments.costs`) say will end before it, in the grid's order:

- a pack that fits starts whole;
- a learned cell's pack that does not fit starts with as many of its seeds as fit, the rest
  left in the queue;
- a pack that does not fit even in part waits, and the packs after it are tried: cheaper ones,
  a later column's classical rows, say, may fit where it does not.

A pack's time is its runs' steps left (from the checkpoints they resume from) at its method's median
cost per seed-step, that of seeds trained together for a pack of two or more (where the row has
none, of a seed alone), of a seed alone for one (where it has none, of seeds together); or its
reference row's median wall time. A row with finished runs on this machine's kind of CPU is costed
by those alone, even where that means a seed alone's cost for a pack; a row without, by its runs
elsewhere scaled to this CPU (:func:`~pmdc.experiments.costs.relative_cost`). A split pack keeps the
seeds with the fewest steps left. A row with no finished run yet is charged the costliest measured
row of its kind (learned or reference); a pack of a sweep that has measured nothing of its kind
starts, since nothing says it will not fit, as long as the deadline has not passed. A pack already
running is not stopped at the deadline. The first time a run is held back, ``on_hold`` is told
(``pmdc reproduce`` prints a ``waiting`` line), so that a sweep stopped before its end says which
runs it had held back by then (not those queued behind a pack that fits, nor any once the deadline
has passed).

The estimate leaves out a process's start and a run's final evaluation, and seeds trained
together cost a little more each in a smaller pack than in the cells of five that measure
them: leave a margin.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Sequence
from datetime import date, datetime, timedelta, tzinfo
from datetime import time as time_of_day
from pathlib import Path

from pmdc.experiments.costs import MeasuredCosts, resume_point, row_of, steps_so_far
from pmdc.experiments.grids import Job
from pmdc.experiments.rundir import CHECKPOINT, cpu_model, is_finished
from pmdc.experiments.train import RunConfig

TIME_FORMS = "HH:MM (the next such time) or an ISO date and time such as 2026-12-23T20:40"
_TIME_OF_DAY = re.compile(r"(\d{1,2}):(\d{2})")


def parse_until(text: str, now: datetime | None = None) -> datetime:
    """The deadline ``text`` names, in local time unless it gives its zone.

    Raises:
        ValueError: naming ``until``, if ``text`` is neither form (:data:`TIME_FORMS`) or is
            not after ``now`` (default: the present).
    """
    zone = None if now is None else now.tzinfo  # None: local, with its offset on the day
    now = now or datetime.now().astimezone()
    try:
        if match := _TIME_OF_DAY.fullmatch(text):
            clock = time_of_day(int(match[1]), int(match[2]))
            at = _on(now.date(), clock, zone)
            if at <= now:
                at = _on(now.date() + timedelta(days=1), clock, zone)
        elif "T" in text or " " in text:
            at = datetime.fromisoformat(text)
            if at.tzinfo is None:
                at = at.astimezone()  # local time
        else:
            raise ValueError(text)  # a date alone: no time to stop at
    except ValueError:
        raise ValueError(f"until must be {TIME_FORMS}, got {text!r}") from None
    if at <= now:
        raise ValueError(f"until must be a time to come, got {text!r} (now: {now:%Y-%m-%dT%H:%M})")
    return at


def _on(day: date, clock: time_of_day, zone: tzinfo | None) -> datetime:
    """``clock`` on ``day`` in ``zone``, or in local time (its offset on that day) for None."""
    at = datetime.combine(day, clock)
    return at.astimezone() if zone is None else at.replace(tzinfo=zone)


class Deadline:
    """Takes from a sweep's queue of packs those that fit before ``at`` (module docstring).

    Args:
        at: the deadline.
        root: the sweep directory.
        jobs: every job of the sweep, finished or not: the finished ones measure the costs.
        on_hold: called once for each run first held back, with the seconds the smallest
            pack with it would take (the part of its pack that starts and its seed; its seed
            alone where none of its pack starts) and those left before ``at``.
    """

    def __init__(
        self,
        at: datetime,
        root: str | Path,
        jobs: Sequence[Job],
        on_hold: Callable[[Job, float, float], None] | None = None,
    ) -> None:
        self.at, self.root = at.timestamp(), Path(root)
        self.runs = [(job.name, job.steps) for job in jobs]
        self.on_hold = on_hold or (lambda job, needs, left: None)
        self.held: set[str] = set()
        self.cpu = cpu_model()  # the costs measured on this machine's kind of CPU, where any

    def take(self, queue: list[list[Job]]) -> list[Job] | None:
        """Remove from ``queue`` and return the first pack that fits, or ``None``.

        A pack that fits in part is split: the seeds furthest on are returned, the rest stay.
        """
        left = self.at - time.time()
        if left <= 0:
            return None
        costs = MeasuredCosts.of(self.root, self.runs, self.cpu)
        for index, pack in enumerate(queue):
            if len(pack) > 1:  # the seeds furthest on first, should it be split
                pack = sorted(pack, key=self._steps_done, reverse=True)
            for size in range(len(pack), 0, -1):
                seconds = self.seconds(pack[:size], costs)
                if seconds is None or seconds <= left:
                    if size == len(pack):
                        return queue.pop(index)
                    queue[index] = pack[size:]
                    self._hold(pack[:size], pack[size:], costs, left)
                    return pack[:size]
            self._hold([], pack, costs, left)
        return None

    def _hold(
        self, starting: Sequence[Job], held: Sequence[Job], costs: MeasuredCosts, left: float
    ) -> None:
        """Tell ``on_hold`` of each run ``held`` not held back before, with ``starting``'s seeds.

        What it is told a run needs is the pack of the seeds that start and that run's.
        """
        for job in held:
            if job.name not in self.held:
                self.held.add(job.name)
                self.on_hold(job, self.seconds([*starting, job], costs) or 0.0, left)

    def seconds(self, pack: Sequence[Job], costs: MeasuredCosts) -> float | None:
        """The wall time ``pack`` needs at ``costs``; ``None``: nothing of its kind measured."""
        learned = pack[0].steps is not None
        together = len(pack) > 1
        cost = costs.median(row_of(pack[0].name), together=together)
        if cost is None:  # the costliest row of its kind
            kind = {row_of(name) for name, steps in self.runs if (steps is not None) == learned}
            measured = [costs.median(row, together=together) for row in kind]
            cost = max((c for c in measured if c is not None), default=None)
        if cost is None:
            return None
        if not learned:
            return cost
        return cost * sum(max((job.steps or 0) - self._steps_done(job), 0) for job in pack)

    def _steps_done(self, job: Job) -> int:
        """The steps a learned run resumes from.

        None without a checkpoint (a restored run, say); its last episode's if it finished at
        fewer steps (its final checkpoint).
        """
        run = self.root / job.name
        if not isinstance(job.config, RunConfig) or not (run / CHECKPOINT).is_file():
            return 0
        if is_finished(run, 1):
            return steps_so_far(run)
        return resume_point(run, job.config.checkpoint_every)
