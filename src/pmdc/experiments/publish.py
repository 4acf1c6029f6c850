"""A sweep's finished runs, copied out of its directory and back: publishing and restoring.

``runs/`` is not kept: a new machine starts without it, and a session's processes end with the
session. A long grid therefore lives in two places. :func:`publish` copies the sweep's record
and the small files of every finished run into a directory that is committed
(``results/<sweep>``, ``make results``): no checkpoint, TensorBoard file or saved network, but
a learned run's ``policy.pt``, its last checkpoint cut to what acting needs
(:func:`pmdc.experiments.runs.policy_of`), so that a published run can still be evaluated,
filmed and looked inside; a predictive PD row keeps its ensemble's predicting part, a forecast
PD row its forecaster. :func:`restore` copies them back into a sweep directory that lacks
them (``make restore``), where ``pmdc reproduce`` counts them as finished and trains only the
rest. A restored run given more steps has no checkpoint to go on from: it trains again from
step 0, to the same steps as before and on (the same run on the same kind of CPU; on another,
whose arithmetic rounds differently, another sample of the same seed's experiment).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import torch

from pmdc.experiments.forecasting import FORECASTER
from pmdc.experiments.grids import Grid
from pmdc.experiments.predictive import ENSEMBLE
from pmdc.experiments.residual import BASE
from pmdc.experiments.rundir import CHECKPOINT, LOCK, POLICY, SUMMARY, is_finished
from pmdc.experiments.runs import policy_of
from pmdc.experiments.sweep import SWEEP_FILE, check_directory, load_sweep
from pmdc.experiments.train import _load_checkpoint
from pmdc.learning.dynamics import predicting_part

#: What a published run leaves out: what resumes a run.
LEFT_OUT = ("checkpoints", "tensorboard", LOCK)
#: The networks a published run keeps whole (small: the forecast PD's forecaster).
KEPT_WHOLE = (POLICY, FORECASTER, BASE)


def _left_out(directory: str, names: list[str]) -> set[str]:
    """``shutil.copytree``'s ``ignore``: :data:`LEFT_OUT`, temporary files, other networks."""
    return {
        name
        for name in names
        if name in LEFT_OUT
        or name.endswith(".tmp")
        or (name.endswith(".pt") and name not in KEPT_WHOLE)
    }


def _cut_networks(run: Path, copy: Path) -> None:
    """Into ``copy``: ``run``'s checkpoint as its policy, its ensemble as its predicting part."""
    if (run / CHECKPOINT).is_file():
        torch.save(policy_of(_load_checkpoint(run / CHECKPOINT)), copy / POLICY)
    if (run / ENSEMBLE).is_file():  # a predictive PD row's
        state = torch.load(run / ENSEMBLE, weights_only=False)
        torch.save(predicting_part(state), copy / ENSEMBLE)


def _checked_sweep(name: str, directory: Path) -> Grid:
    """The grid in ``directory``'s sweep record, else a one-line ``ValueError`` naming ``name``."""
    if not (directory / SWEEP_FILE).is_file():
        raise ValueError(
            f"{name} {str(directory)!r} is not a sweep directory (it has no {SWEEP_FILE}): "
            "give one that `pmdc reproduce` wrote or `make results` published"
        )
    grid, _ = load_sweep(directory)  # a readable record of a known grid, or its own error
    return grid


def _check_apart(first: tuple[str, Path], second: tuple[str, Path]) -> None:
    """Refuse two directories that are one, or one inside the other: a copy would eat itself."""
    (name_a, a), (name_b, b) = first, second
    a_resolved, b_resolved = a.resolve(), b.resolve()
    if (
        a_resolved == b_resolved
        or a_resolved in b_resolved.parents
        or (b_resolved in a_resolved.parents)
    ):
        raise ValueError(
            f"{name_a} {str(a)!r} and {name_b} {str(b)!r} overlap; give two separate "
            "directories (runs/<sweep> and results/<sweep>)"
        )


def finished_runs(sweep: str | os.PathLike[str]) -> list[Path]:
    """The finished runs under ``sweep`` (each with its ``summary.json``), relative to it."""
    root = Path(sweep)
    return sorted(
        summary.parent.relative_to(root)
        for summary in root.rglob(SUMMARY)
        if is_finished(summary.parent)
    )


def publish(sweep: str | os.PathLike[str], destination: str | os.PathLike[str]) -> int:
    """Replace ``destination`` with the record and the finished runs of ``sweep``; how many.

    Unfinished runs are left out, so that a grid may be published while it runs; a learned run
    keeps its ``policy.pt``. A run the sweep is training again (a cell extended to more steps)
    keeps the version ``destination`` has already published of the same grid until the longer
    one finishes. The copy is made beside ``destination`` and renamed over it: an error leaves
    the old one whole.

    Raises:
        ValueError: if ``sweep`` holds no sweep record.
    """
    sweep, destination = Path(sweep), Path(destination)
    grid = _checked_sweep("sweep", sweep)
    _check_apart(("sweep", sweep), ("destination", destination))
    runs = finished_runs(sweep)
    kept = _published_while_retrained(grid, sweep, destination, runs)
    staging = destination.with_name(destination.name + ".tmp")
    shutil.rmtree(staging, ignore_errors=True)
    try:
        staging.mkdir(parents=True)
        shutil.copy2(sweep / SWEEP_FILE, staging / SWEEP_FILE)
        for run in runs:
            shutil.copytree(sweep / run, staging / run, ignore=_left_out)
            _cut_networks(sweep / run, staging / run)
        for run in kept:
            shutil.copytree(destination / run, staging / run)
        shutil.rmtree(destination, ignore_errors=True)
        staging.rename(destination)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return len(runs) + len(kept)


def _published_while_retrained(
    grid: Grid, sweep: Path, destination: Path, finished: list[Path]
) -> list[Path]:
    """The runs ``destination`` published of ``grid`` that ``sweep`` holds unfinished."""
    try:
        published, _ = load_sweep(destination)
    except ValueError:  # no record, or a damaged one: nothing of it is kept
        return []
    if published.name != grid.name:
        return []
    done = set(finished)
    return [run for run in finished_runs(destination) if run not in done and (sweep / run).is_dir()]


def restore(published: str | os.PathLike[str], sweep: str | os.PathLike[str]) -> int:
    """Copy into ``sweep`` the finished runs of ``published`` that it lacks; how many.

    A run directory ``sweep`` has already, finished or not, is never touched. ``sweep`` gets
    the published record if it has none.

    Raises:
        ValueError: if ``published`` is not a sweep, or ``sweep`` holds another grid's, before
            anything is copied.
    """
    published, sweep = Path(published), Path(sweep)
    grid = _checked_sweep("published", published)
    _check_apart(("published", published), ("sweep", sweep))
    if check_directory(grid, sweep, every_cell=True) is None:
        sweep.mkdir(parents=True, exist_ok=True)
        shutil.copy2(published / SWEEP_FILE, sweep / SWEEP_FILE)
    missing = [run for run in finished_runs(published) if not (sweep / run).exists()]
    for run in missing:
        staging = (sweep / run).with_name(run.name + ".tmp")
        staging.parent.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(staging, ignore_errors=True)
        shutil.copytree(published / run, staging)
        staging.rename(sweep / run)
    return len(missing)


__all__ = ["LEFT_OUT", "finished_runs", "publish", "restore"]
