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

A pack's time is its runs' steps left (from their checkpoints) at its method's median cost per
seed-step, that of seeds trained together for a pack of two or more, of a seed alone for one;
or its reference row's median wall time. Seeds trained together cost a little more each in a
smaller pack than in the cells of five that measure it, so leave a margin. A row with no
finished run yet is charged the costliest measured row of its kind (learned or reference); a
pack of a sweep that has measured nothing of its kind starts, since nothing says it will not
fit. A pack already running is not stopped at the deadline.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from datetime import datetime, timedelta
from pathlib import Path

from pmdc.experiments.costs import MeasuredCosts, row_of, steps_so_far
from pmdc.experiments.grids import Job
from pmdc.experiments.rundir import CHECKPOINT

TIME_FORMS = "HH:MM (the next such time) or an ISO date and time such as 2026-12-23T20:40"


def parse_until(text: str, now: datetime | None = None) -> datetime:
    """The deadline ``text`` names, in local time unless it gives its zone.

    Raises:
        ValueError: naming ``until``, if ``text`` is neither form (:data:`TIME_FORMS`) or is
            not after ``now`` (default: the present).
    """
    now = now or datetime.now().astimezone()
    try:
        if len(text) == 5 and text[2] == ":":
            hour, minute = int(text[:2]), int(text[3:])
            at = now.replace(hour=hour, minute=minute, second=0, microsecond=0)
            if at <= now:
                at += timedelta(days=1)
        else:
            at = datetime.fromisoformat(text)
            if at.tzinfo is None:
                at = at.astimezone()  # local time
    except ValueError:
        raise ValueError(f"until must be {TIME_FORMS}, got {text!r}") from None
    if at <= now:
        raise ValueError(f"until must be a time to come, got {text!r} (now: {now:%Y-%m-%dT%H:%M})")
    return at


class Deadline:
    """Takes from a sweep's queue of packs those that fit before ``at`` (module docstring).

    Args:
        at: the deadline.
        root: the sweep directory.
        jobs: every job of the sweep, finished or not: the finished ones measure the costs.
    """

    def __init__(self, at: datetime, root: str | Path, jobs: Sequence[Job]) -> None:
        self.at, self.root = at.timestamp(), Path(root)
        self.runs = [(job.name, job.steps) for job in jobs]

    def take(self, queue: list[list[Job]]) -> list[Job] | None:
        """Remove from ``queue`` and return the first pack that fits, or ``None``.

        A pack that fits in part is split: its first seeds are returned, the rest stay.
        """
        left = self.at - time.time()
        costs = MeasuredCosts.of(self.root, self.runs)
        for index, pack in enumerate(queue):
            for size in range(len(pack), 0, -1):
                seconds = self.seconds(pack[:size], costs)
                if seconds is None or seconds <= left:
                    if size == len(pack):
                        return queue.pop(index)
                    queue[index] = pack[size:]
                    return pack[:size]
        return None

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
        """The steps a run resumes from: none without a checkpoint (a restored run, say)."""
        run = self.root / job.name
        return steps_so_far(run) if (run / CHECKPOINT).is_file() else 0
