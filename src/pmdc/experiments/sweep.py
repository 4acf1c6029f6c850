"""A grid of runs, on a local pool of processes or on Ray, resumable at any moment.

A sweep directory holds ``sweep.json`` (the grid and the seeds asked for) and one run directory
per job, named ``<method>/<delay>/seed-<s>``. Running a sweep again skips the finished runs
(those whose ``summary.json`` has the job's steps) and resumes the others from their
checkpoints, so a sweep killed at any moment loses at most each run's work since its last
checkpoint. A run given more steps since (a cell's ``run.steps`` override, say) goes on from its
final checkpoint, as do the runs of a cell the extension rule gives more steps
(:mod:`pmdc.experiments.extension`) as soon as the sweep has finished the cell's seeds.

The learned runs of one grid cell (its seeds) train together in one process, in lockstep
(:func:`pmdc.experiments.train.train_seeds`): their networks run as one batched network, which
pays PyTorch's per-operation overhead once for them all. :func:`pack_jobs` splits the cells so
that every worker has a process to run; each process has one intra-op thread.

What a sweep runs is a :class:`~pmdc.experiments.grids.Grid`, read from a TOML file.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import multiprocessing.connection
import os
import shutil
import signal
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from pmdc.experiments.baseline import run_fixed_gains
from pmdc.experiments.deadline import Deadline
from pmdc.experiments.extension import cell_of, extended
from pmdc.experiments.forecasting import ForecastPDRunConfig, run_forecast_pd
from pmdc.experiments.grids import (
    GRIDS as GRIDS,
)  # re-exported: pmdc.experiments.sweep.GRIDS is public
from pmdc.experiments.grids import MAX_SEEDS, Grid, Job, refused_changes
from pmdc.experiments.predictive import PredictivePDRunConfig, run_predictive_pd
from pmdc.experiments.rundir import (
    CHECKPOINT,
    LOCK,
    SUMMARY,
    atomic_write_json,
    checked_directory,
    is_finished,
    read_json,
)
from pmdc.experiments.train import RunConfig
from pmdc.validation import check_integer

SWEEP_FILE = "sweep.json"
ERROR_FILE = "error.txt"
BACKENDS = ("local", "ray")
PAPER_DELAYS = ("paper-90-130", "paper-170-210", "paper-250-290")


@dataclass(frozen=True)
class Outcome:
    """What became of a job.

    ``done`` (run now), ``skipped`` (finished before), ``failed``, or ``deferred`` (not begun:
    it would not have ended before the sweep's deadline).
    """

    name: str
    status: str
    seconds: float = 0.0
    error: str = ""


def _ready_to_run(job: Job, run: Path) -> None:
    """Clear an unfinished job's run of what would stop it.

    That is an earlier failure being retried, and a finished run with no checkpoint to go on
    from to the job's steps. Such a run was restored from a published sweep
    (:mod:`pmdc.experiments.publish`): it trains again from step 0, to its steps and on (the
    same run on the same kind of CPU).
    """
    (run / ERROR_FILE).unlink(missing_ok=True)
    if isinstance(job.config, RunConfig) and (run / SUMMARY).is_file():
        if not (run / CHECKPOINT).is_file():
            shutil.rmtree(run)


def run_job(job: Job, root: str | os.PathLike[str]) -> Outcome:
    """Run (or resume) one job into ``root / job.name``; an error is recorded, not raised."""
    from pmdc.experiments.train import train

    run = Path(root) / job.name
    if is_finished(run, job.steps):
        return Outcome(job.name, "skipped")
    _ready_to_run(job, run)
    start = time.perf_counter()
    try:
        if isinstance(job.config, RunConfig):
            train(job.config, run, resume=True, progress=False)
        elif isinstance(job.config, PredictivePDRunConfig):
            run_predictive_pd(job.config, run)
        elif isinstance(job.config, ForecastPDRunConfig):
            run_forecast_pd(job.config, run)
        else:
            run_fixed_gains(job.config, run)
    except Exception as error:
        run.mkdir(parents=True, exist_ok=True)
        (run / ERROR_FILE).write_text(traceback.format_exc())
        return Outcome(job.name, "failed", time.perf_counter() - start, f"{error}")
    return Outcome(job.name, "done", time.perf_counter() - start)


def run_pack(jobs: Sequence[Job], root: str | os.PathLike[str]) -> list[Outcome]:
    """Run (or resume) a pack of jobs (:func:`pack_jobs`); each job's outcome.

    A pack is one fixed-gain job, or seeds of one learned cell, trained together. An error is
    recorded in its run's ``error.txt``, not raised.
    """
    from pmdc.experiments.lockstep import SeedFailures
    from pmdc.experiments.train import train_seeds

    if len(jobs) == 1:
        return [run_job(jobs[0], root)]
    runs = [Path(root) / job.name for job in jobs]
    outcomes = {
        job.name: Outcome(job.name, "skipped")
        for job, run in zip(jobs, runs, strict=True)
        if is_finished(run, job.steps)
    }
    pending = [(job, run) for job, run in zip(jobs, runs, strict=True) if job.name not in outcomes]
    for job, run in pending:
        _ready_to_run(job, run)
    start = time.perf_counter()
    errors: dict[str, str] = {}
    try:
        train_seeds(
            [job.config for job, _ in pending],  # type: ignore[misc]
            [run for _, run in pending],
            resume=True,
            progress=False,
        )
    except SeedFailures as failures:
        for job, _ in pending:
            error = failures.failures.get(job.config.seed)
            if error is not None:
                errors[job.name] = "".join(traceback.format_exception(error))
    except Exception:
        errors = {job.name: traceback.format_exc() for job, _ in pending}
    seconds = time.perf_counter() - start
    for job, run in pending:
        if job.name in errors:
            run.mkdir(parents=True, exist_ok=True)
            (run / ERROR_FILE).write_text(errors[job.name])
            message = errors[job.name].strip().splitlines()[-1]
            outcomes[job.name] = Outcome(job.name, "failed", seconds, message)
        else:
            outcomes[job.name] = Outcome(job.name, "done", seconds)
    return [outcomes[job.name] for job in jobs]


def pack_jobs(
    jobs: Sequence[Job], workers: int, seeds_per_process: int | None = None
) -> list[list[Job]]:
    """The jobs in packs, each run by one process: the seeds of one learned cell together.

    A fixed-gain job is a pack of its own. A cell's seeds are one pack of at most
    ``seeds_per_process``; by default all of them, split further (the largest pack in halves)
    while there are fewer packs than ``workers``, so that no core waits for want of a process.
    """
    cells: dict[str, list[Job]] = {}
    packs: list[list[Job]] = []
    for job in jobs:
        key = _pack_key(job)
        if key not in cells:
            cells[key] = []
            packs.append(cells[key])
        cells[key].append(job)
    size = seeds_per_process or max((len(pack) for pack in packs), default=1)
    packs = [pack[i : i + size] for pack in packs for i in range(0, len(pack), size)]
    while seeds_per_process is None and len(packs) < workers:
        largest = max(range(len(packs)), key=lambda i: len(packs[i]), default=None)
        if largest is None or len(packs[largest]) < 2:
            break
        pack = packs.pop(largest)
        half = (len(pack) + 1) // 2
        packs[largest:largest] = [pack[:half], pack[half:]]
    return packs


def in_grid_order(pending: Sequence[Job], jobs: Sequence[Job]) -> list[Job]:
    """``pending``, some of ``jobs``, in the order the sweep runs them: column by column.

    A learned cell's seeds come where its first seed is, finished or not, so that a sweep
    resumed finishes the cells it had begun before it begins others. A classical row, of any
    seed, comes just before the first learned cell at its delay: the rows are cheap, and every
    comparison of a column's cells needs all of its seeds' rows.
    """
    first: dict[str, int] = {}
    column: dict[str, int] = {}
    for index, job in enumerate(jobs):
        first.setdefault(_pack_key(job), index)
        if isinstance(job.config, RunConfig):
            column.setdefault(_delay_of(job), index)

    def position(job: Job) -> tuple[int, int]:
        if isinstance(job.config, RunConfig):
            return first[_pack_key(job)], 1
        return column.get(_delay_of(job), first[_pack_key(job)]), 0

    return sorted(pending, key=position)  # stable: seeds keep their order


def _delay_of(job: Job) -> str:
    """The grid's name for the delay of a job (``METHOD/DELAY/seed-S``)."""
    return job.name.split("/")[1]


def _pack_key(job: Job) -> str:
    """What the jobs packed together share: a learned cell's configuration, else the job."""
    if isinstance(job.config, RunConfig):
        return json.dumps(dataclasses.replace(job.config, seed=0).as_dict(), sort_keys=True)
    return job.name


def prepare(grid: Grid, out: str | os.PathLike[str], seeds: int | None = None) -> list[Job]:
    """Check ``out`` against ``grid`` and record the sweep; the jobs, before any work.

    A sweep directory may be rerun with a grid grown since (more seeds, cells, reference rows,
    or steps for learned runs) or changed in cells it has not begun, never with one that
    changes a run it has (its ``checkpoint_every`` aside:
    :func:`~pmdc.experiments.grids.refused_changes`).

    Raises:
        ValueError: if ``out`` holds a sweep of another grid, or something that is not a sweep.
    """
    out = Path(out)
    jobs = grid.jobs(seeds)
    saved = check_directory(grid, out)
    if saved is not None:
        seeds = max(saved["seeds"], seeds or grid.seeds)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / SWEEP_FILE, {"grid": grid.as_dict(), "seeds": seeds or grid.seeds})
    return jobs


def check_directory(grid: Grid, out: Path, *, every_cell: bool = False) -> dict[str, Any] | None:
    """Refuse ``out`` unless it is new, empty or a sweep of ``grid``; its record, if any.

    A change to a cell the sweep has not begun is allowed, unless ``every_cell`` (for a copy
    that is about to fill cells: :func:`pmdc.experiments.publish.restore`).
    """
    record = out / SWEEP_FILE
    if record.exists():
        saved = _read_record(record)
        # A grid setting added since the sweep began has its default there.
        defaults = Grid(name=grid.name).as_dict()
        recorded = {**{key: defaults[key] for key in defaults if key not in saved["grid"]}}
        recorded.update(saved["grid"])
        changed = refused_changes(
            Grid.from_dict(recorded, repr(str(record))),
            grid,
            begun=None if every_cell else lambda cell: any((out / cell).glob("seed-*")),
        )
        if changed:
            raise ValueError(
                f"out {str(out)!r} holds a sweep of another grid "
                f"(differs in {', '.join(changed)}); a sweep may grow (more seeds, cells, "
                "rows or steps), change its checkpoint_every and change a cell it has not "
                "begun, never change a run it has; use another directory"
            )
        return saved
    if out.exists() and (
        not out.is_dir()
        or any(path.suffix != ".tmp" and path.name != LOCK for path in out.iterdir())
    ):
        raise ValueError(f"out {str(out)!r} exists and is not a pmdc sweep directory")
    return None


def _read_record(record: Path) -> dict[str, Any]:
    """A sweep's ``sweep.json``, or a ``ValueError`` naming it if it is not one."""
    saved = read_json(record)
    if not isinstance(saved, dict):
        saved = {}
    seeds = saved.get("seeds")
    if not (
        isinstance(saved.get("grid"), dict)
        and type(seeds) is int  # not a bool
        and seeds >= 1
    ):
        raise ValueError(f"{str(record)!r} is not a sweep record (a grid and its seeds, >= 1)")
    return saved


def load_sweep(out: str | os.PathLike[str]) -> tuple[Grid, int]:
    """The grid and number of seeds recorded in a sweep directory.

    Raises:
        ValueError: if ``out`` has no ``sweep.json``, or one that is not a sweep record of a known
            grid's fields.
    """
    record = Path(out) / SWEEP_FILE
    if not record.is_file():
        raise ValueError(
            f"directory {str(out)!r} is not a sweep directory (no {SWEEP_FILE}); "
            "`pmdc reproduce` makes one"
        )
    saved = _read_record(record)
    try:
        grid = Grid.from_dict(saved["grid"], repr(str(record)))
    except (AttributeError, TypeError) as error:  # a field of the wrong shape
        raise ValueError(f"{str(record)!r} holds a damaged grid: {error}") from None
    return grid, int(saved["seeds"])


def run_sweep(
    grid: Grid,
    out: str | os.PathLike[str],
    *,
    seeds: int | None = None,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    seeds_per_process: int | None = None,
    on_outcome: Callable[[Outcome], None] | None = None,
    on_extend: Callable[[str], None] | None = None,
    on_hold: Callable[[str, float, float], None] | None = None,
    until: datetime | None = None,
) -> list[Outcome]:
    """Run every unfinished job of ``grid`` into the sweep directory ``out``.

    Args:
        grid: what to run (:data:`GRIDS` has the named ones).
        out: the sweep directory; created, or continued if it holds this grid already (its
            ``checkpoint_every`` may differ).
        seeds: seeds ``0 .. seeds-1`` (default: the grid's).
        backend: ``local`` (a pool of processes here) or ``ray`` (tasks on a Ray cluster, whose
            workers must see ``out`` at the same path: a shared file system).
        workers: parallel jobs (default: the CPU count on ``local``, the cluster's on ``ray``).
        address: the Ray cluster to join (``ray`` only; default: start a local one).
        seeds_per_process: the most seeds of a cell trained together (:func:`pack_jobs`;
            default: a cell's seeds, split while there are fewer processes than workers).
        on_outcome: called as each job ends.
        on_extend: called with a cell's name (``<method>/<delay>``) when the extension rule
            gives it the grid's ``extend_steps`` (:mod:`pmdc.experiments.extension`).
        on_hold: called with a job's name, the seconds the smallest pack with it needs and
            those left, the first time ``until`` holds it back (it may start later, or end
            ``deferred``; :class:`~pmdc.experiments.deadline.Deadline`).
        until: start only the packs that the sweep's measured costs say will end before this
            time (:mod:`pmdc.experiments.deadline`; ``local`` only); the others are
            ``deferred``, for the next run of the sweep.

    Returns:
        The outcome of every job, in the grid's order.

    Raises:
        ValueError: for a bad backend, worker count, deadline or sweep directory, before any
            job runs.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if workers is not None:
        check_integer("workers", workers, minimum=1)
    if seeds is not None:
        check_integer("seeds", seeds, minimum=1, maximum=MAX_SEEDS)
    if seeds_per_process is not None:
        check_integer("seeds_per_process", seeds_per_process, minimum=1)
    if address is not None and backend != "ray":
        raise ValueError(f"address is for the ray backend only, got backend {backend!r}")
    if until is not None and backend != "local":
        raise ValueError(f"until is for the local backend only, got backend {backend!r}")
    if until is not None and until.timestamp() <= time.time():
        raise ValueError(f"until must be a time to come, got {until.isoformat(timespec='minutes')}")
    if backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise ValueError("backend 'ray' needs Ray: pip install 'pmdc[ray]'") from None
    out = checked_directory("out", out)
    check_directory(grid, out)  # before anything is written; again under the lock
    out.mkdir(parents=True, exist_ok=True)
    with _sweep_lock(out):
        # The sweep's own (a report's are its own business, its runs clean theirs).
        (out / f"{SWEEP_FILE}.tmp").unlink(missing_ok=True)
        told = on_extend or (lambda cell: None)

        def extend(cell: list[Job]) -> list[Job]:
            """The jobs of ``cell`` (none running) that the extension rule gives more steps."""
            longer = [
                job for job, was in zip(extended(grid, cell, out), cell, strict=True) if job != was
            ]
            if any(not is_finished(out / job.name, job.steps) for job in longer):
                told(cell_of(longer[0].name))  # each session while its runs have steps to go
            return longer

        return _run_jobs(
            prepare(grid, out, seeds),
            str(out.resolve()),
            backend,
            workers,
            address,
            seeds_per_process,
            on_outcome,
            extend,
            until,
            on_hold,
        )


@contextmanager
def _sweep_lock(out: Path) -> Iterator[None]:
    """Hold ``out/.lock`` for the sweep: two sweeps must not write the same runs."""
    import fcntl

    with (out / ".lock").open("w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ValueError(
                f"out {str(out)!r} is in use by another pmdc reproduce; wait for it or stop it"
            ) from None
        yield


def _run_jobs(
    jobs: Sequence[Job],
    root: str,
    backend: str,
    workers: int | None,
    address: str | None,
    seeds_per_process: int | None,
    on_outcome: Callable[[Outcome], None] | None,
    extend: Callable[[list[Job]], list[Job]] = lambda cell: [],
    until: datetime | None = None,
    on_hold: Callable[[str, float, float], None] | None = None,
) -> list[Outcome]:
    """Run the unfinished ``jobs`` on ``backend``, in packs; every job's outcome, in order.

    ``extend`` is given a learned cell's jobs when none of them is queued or running (first
    every cell, then a cell as its last job ends): the jobs it returns, the cell's with more
    steps, run next, and their outcomes replace the earlier ones. With ``until``, the packs
    start as they fit before it (:class:`~pmdc.experiments.deadline.Deadline`).
    """
    report = on_outcome or (lambda outcome: None)
    current = {job.name: job for job in jobs}
    cells: dict[str, list[str]] = {}
    for job in jobs:
        if isinstance(job.config, RunConfig):
            cells.setdefault(cell_of(job.name), []).append(job.name)

    def longer(cell: str) -> list[Job]:
        found = extend([current[name] for name in cells[cell]])
        current.update((job.name, job) for job in found)
        return found

    for cell in cells:
        longer(cell)
    outcomes: dict[str, Outcome] = {}
    pending = []
    for job in current.values():
        if is_finished(Path(root) / job.name, job.steps):
            outcomes[job.name] = Outcome(job.name, "skipped")
            report(outcomes[job.name])
        else:
            pending.append(job)
    if backend == "local":
        slots = workers or len(os.sched_getaffinity(0))
        runner = _run_local
    else:
        slots = workers or 1  # a cluster's size is not known before it starts
        runner = _run_ray
    queue = pack_jobs(in_grid_order(pending, list(current.values())), slots, seeds_per_process)
    unfinished = {job.name for job in pending}

    def hold(job: Job, needs: float, left: float) -> None:
        if on_hold is not None:
            on_hold(job.name, needs, left)

    take = _first if until is None else Deadline(until, root, list(current.values()), hold).take
    for outcome in runner(queue, root, workers, address, take):
        outcomes[outcome.name] = outcome
        report(outcome)
        unfinished.discard(outcome.name)
        cell = cell_of(outcome.name)
        if cell in cells and not unfinished.intersection(cells[cell]):
            more = longer(cell)
            unfinished.update(job.name for job in more)
            queue[:0] = pack_jobs(more, slots, seeds_per_process)  # the runner takes them next
    for name in (name for name in current if name in unfinished):  # in the grid's order
        outcomes[name] = Outcome(name, "deferred")
        report(outcomes[name])
    return [outcomes[job.name] for job in jobs]


def _first(queue: list[list[Job]]) -> list[Job] | None:
    """The queue's next pack, taken from it; ``None`` once it is empty."""
    return queue.pop(0) if queue else None


def _watch_lifeline(lifeline: Any) -> None:
    """Exit this worker as soon as the sweep's process is gone, however it ended.

    ``lifeline`` is the reading end of a pipe whose only writing end the sweep's process holds
    (it never writes): when that process ends, even by ``kill -9``, the kernel closes it and the
    read here returns end-of-file. A worker's parent is the forkserver, not the sweep, so
    watching the parent would not do.
    """

    def watch() -> None:
        try:
            lifeline.recv_bytes()
        except (EOFError, OSError):
            pass
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def _local_worker(pack: list[Job], root: str, connection: Any, lifeline: Any) -> None:
    _watch_lifeline(lifeline)
    connection.send(run_pack(pack, root))
    connection.close()


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised as an interrupt so that the same clean-up runs."""

    exit_status = 128 + signal.SIGTERM  # what the shell reports for a process it terminated


@contextmanager
def _terminate_on_sigterm() -> Iterator[None]:
    """Turn SIGTERM into ``Terminated`` here, so the pool stops its workers first."""

    def interrupt(signum: int, frame: object) -> None:
        raise Terminated

    try:
        previous = signal.signal(signal.SIGTERM, interrupt)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run_local(
    queue: list[list[Job]],
    root: str,
    workers: int | None,
    address: str | None,
    take: Callable[[list[list[Job]]], list[Job] | None],
) -> Iterator[Outcome]:
    """One process per pack of ``queue``, ``workers`` at a time; on an interrupt, all stopped.

    ``take`` removes the next pack to start from ``queue`` (``None``: none now); when none is
    running and it gives none, the packs left stay in ``queue``. Packs put in ``queue``
    meanwhile run too. Each worker sends its outcomes through a pipe of
    its own; a worker that ends without them (killed, out of memory) failed its jobs, recorded
    in their runs' ``error.txt``.
    """
    context = multiprocessing.get_context("forkserver")
    # Workers run the code the forkserver loaded when the sweep began: the modules a job needs
    # are loaded here, so that editing the files meanwhile does not mix versions. pmdc.cli too:
    # a worker runs the `pmdc` script again as its __mp_main__, and the script imports it.
    context.set_forkserver_preload(
        [
            "pmdc.cli",
            "pmdc.experiments.sweep",
            "pmdc.experiments.train",
            "pmdc.correction.wrappers",
            "pmdc.envs.local_remote",
            "pmdc.envs.point_mass",
            "torch.utils.tensorboard",
        ]
    )
    limit = workers or len(os.sched_getaffinity(0))
    lifeline, lifeline_end = context.Pipe(duplex=False)  # the sweep keeps the only writing end
    running: dict[Any, tuple[list[Job], Any, Any]] = {}  # sentinel -> (pack, process, pipe)
    with _terminate_on_sigterm():
        try:
            while True:
                while len(running) < limit and (pack := take(queue)) is not None:
                    reader, writer = context.Pipe(duplex=False)
                    process = context.Process(
                        target=_local_worker, args=(pack, root, writer, lifeline), daemon=True
                    )
                    process.start()
                    writer.close()
                    running[process.sentinel] = (pack, process, reader)
                if not running:
                    break
                ready = multiprocessing.connection.wait(list(running))
                for sentinel in ready:
                    pack, process, reader = running.pop(sentinel)
                    yield from _outcomes_of(pack, process, reader, root)
        finally:
            for _, process, _ in running.values():
                process.terminate()
            for _, process, _ in running.values():
                process.join()
            lifeline_end.close()
            lifeline.close()


def _outcomes_of(pack: list[Job], process: Any, reader: Any, root: str) -> list[Outcome]:
    """What an ended worker sent, or failed outcomes if it died before sending them."""
    outcomes: list[Outcome] | None = None
    try:
        if reader.poll():
            outcomes = reader.recv()
    except (EOFError, OSError):
        outcomes = None
    finally:
        reader.close()
    process.join()
    if outcomes is None:
        error = f"worker exited with code {process.exitcode} before finishing"
        outcomes = []
        for job in pack:
            run = Path(root) / job.name
            run.mkdir(parents=True, exist_ok=True)
            (run / ERROR_FILE).write_text(error + "\n")
            outcomes.append(Outcome(job.name, "failed", error=error))
    return outcomes


def _run_ray(
    queue: list[list[Job]],
    root: str,
    workers: int | None,
    address: str | None,
    take: Callable[[list[list[Job]]], list[Job] | None],
) -> Iterator[Outcome]:
    """Each pack of ``queue`` a Ray task of one CPU; results land under ``root`` (shared).

    Packs put in ``queue`` meanwhile run too; the workers see ``root`` on a shared file system.
    """
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        if address is None:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    task = ray.remote(num_cpus=1, max_retries=0)(run_pack)
    running = dict[Any, list[Job]]()
    try:
        while queue or running:
            while (workers is None or len(running) < workers) and (pack := take(queue)):
                running[task.remote(pack, root)] = pack  # (without workers, Ray queues them)
            ready, _ = ray.wait(list(running), num_returns=1)
            pack = running.pop(ready[0])
            try:
                yield from ray.get(ready[0])
            except ray.exceptions.RayError as error:  # the task's worker died
                message = str(error).splitlines()[0]
                yield from (Outcome(job.name, "failed", error=message) for job in pack)
    finally:
        for reference in running:
            ray.cancel(reference, force=True)
        if started_here:
            ray.shutdown()
