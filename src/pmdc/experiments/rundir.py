"""The run directory's layout, and the one way its files are written: whole or not at all.

Every file a reader relies on is written to a temporary name and renamed (an atomic step on a
POSIX file system), except ``metrics.csv``, which is appended a row at a time and cut back to
the last checkpoint on resume. ``summary.json`` is written last: it marks a finished run.
"""

from __future__ import annotations

import csv
import json
import os
import platform
import stat
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

CONFIG = "config.json"
METRICS = "metrics.csv"
EVALUATION = "evaluation.npz"
SUMMARY = "summary.json"
CHECKPOINT = Path("checkpoints") / "latest.pt"
#: What a published run keeps of its last checkpoint: what acting needs (pmdc.experiments.runs).
POLICY = "policy.pt"
#: Held (``flock``) by the process that trains the run; it names that process.
LOCK = ".lock"


def cpu_model() -> str:
    """This machine's CPU: its name, family, model and stepping, and PyTorch's kernels on it.

    Every run's ``summary.json`` records it (``cpu``): PyTorch's arithmetic, and so a run's
    numbers past the first network update, differ from one kind of CPU to another. A virtual
    machine's name alone can hide the kind (two CPUs named "AMD EPYC" rounded a rerun's
    networks differently), so the identifiers ``/proc/cpuinfo`` gives and the vector
    instructions PyTorch's kernels use follow it: ``AMD EPYC (family 25, model 17, stepping 1;
    PyTorch AVX512)``. Without ``/proc/cpuinfo``, what :mod:`platform` says.
    """
    import torch

    fields: dict[str, str] = {}
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text().splitlines():
            key, _, value = line.partition(":")
            if not key.strip():  # the first processor's block ends at its blank line
                break
            fields.setdefault(key.strip(), value.strip())
    name = fields.get("model name") or platform.processor() or platform.machine()
    kind = [f"{key.split()[-1]} {fields[key]}" for key in _CPU_KIND if fields.get(key)]
    kernels = f"PyTorch {torch.backends.cpu.get_cpu_capability()}"
    return f"{name} ({', '.join(kind)}; {kernels})" if kind else f"{name} ({kernels})"


#: The ``/proc/cpuinfo`` fields that tell one kind of CPU from another under one name.
_CPU_KIND = ("cpu family", "model", "stepping")


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path to write, renamed over ``path`` once the block ends without error.

    On an error the temporary file is removed; a file replaced keeps its permission bits.
    """
    path = Path(path)
    temporary = path.with_name(path.name + ".tmp")
    try:
        yield temporary
        if path.exists():  # a rewritten file keeps its permissions
            os.chmod(temporary, stat.S_IMODE(path.stat().st_mode))
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)  # nothing half-written is left behind
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` (UTF-8, line ends as given) through a temporary file."""
    with atomic_path(path) as temporary, temporary.open("w", encoding="utf-8", newline="") as file:
        file.write(text)


def core_seconds(summary: dict[str, Any]) -> float:
    """A run's share of its processes' training wall time: seeds trained together split it.

    ``core_time`` where the run recorded it (since 2026-12-20: exact when a seed trained alone
    for part of its run and with others for the rest); before, the wall time over the last
    process's ``seeds_together``.
    """
    if isinstance(summary.get("core_time"), int | float):
        return float(summary["core_time"])
    return float(summary["wall_time"]) / int(summary.get("seeds_together", 1))


def read_json(path: str | os.PathLike[str]) -> Any:
    """The JSON in ``path``; a ``ValueError`` naming the file if it is not JSON."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as error:
        raise ValueError(f"{str(path)!r} is not valid JSON: {error}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{str(path)!r} is not a text (UTF-8) JSON file") from None


def atomic_write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as indented JSON, atomically."""
    atomic_write_text(path, json.dumps(data, indent=2) + "\n")


def checked_directory(name: str, path: str | os.PathLike[str]) -> Path:
    """``path`` as a ``Path``; an empty one (which would mean the current directory) refused."""
    if not str(os.fspath(path)).strip():
        raise ValueError(f"{name} must name a directory, got {str(os.fspath(path))!r}")
    return Path(path)


@contextmanager
def exclusive(run: str | os.PathLike[str]) -> Iterator[None]:
    """Hold ``run``'s lock while the block trains it: a second trainer of ``run`` is refused.

    The lock is the kernel's (``flock``), so it goes with its process, however that ends; the
    file keeps the holder's PID and command line for the message.

    Raises:
        ValueError: if another process holds it, naming that process.
    """
    import fcntl

    path = Path(run) / LOCK
    with path.open("a+", encoding="utf-8") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.seek(0)
            holder = lock.read().strip() or "unknown"
            raise ValueError(
                f"run {str(run)!r} is being trained by another process ({holder}); "
                "wait for it or stop it"
            ) from None
        lock.seek(0)
        lock.truncate()
        lock.write(f"pid {os.getpid()}: {' '.join(sys.argv)}\n")
        lock.flush()
        yield


def remove_temporaries(folder: str | os.PathLike[str]) -> None:
    """Remove the ``*.tmp`` files in ``folder`` and its subfolders.

    A write killed outright (``kill -9``) cannot remove its temporary file; the next process to
    hold the folder's lock does, before it writes anything.
    """
    for temporary in Path(folder).rglob("*.tmp"):
        if temporary.is_file():
            temporary.unlink(missing_ok=True)


def superseded(name: str, steps: int) -> str:
    """The name a finished run's ``name`` (its summary or evaluation) keeps as the run trains on.

    ``summary.json`` of a run of 80,000 steps becomes ``summary-80000.json``.
    """
    stem, dot, suffix = name.partition(".")
    return f"{stem}-{steps}{dot}{suffix}"


def set_aside_finished(run: str | os.PathLike[str]) -> None:
    """Keep a finished run's summary and evaluation under :func:`superseded` names.

    A finished run given more steps (the extension rule) is unfinished again: without this,
    its figures at its shorter steps would be gone once it goes on (``pmdc publish`` copies
    them with the rest). The trainer has refused a summary with no step count before.
    """
    run = Path(run)
    if not (run / SUMMARY).is_file():
        return
    steps = int(read_json(run / SUMMARY)["steps"])
    if (run / EVALUATION).is_file():
        (run / EVALUATION).replace(run / superseded(EVALUATION, steps))
    (run / SUMMARY).replace(run / superseded(SUMMARY, steps))  # last: until then it is finished


def is_finished(run: str | os.PathLike[str], steps: int | None = None) -> bool:
    """Whether ``run`` holds a finished run (its ``summary.json``), of at least ``steps``.

    A summary that cannot be read counts as unfinished: the trainer that resumes the run says
    what is wrong with it.
    """
    path = Path(run) / SUMMARY
    if not path.is_file():
        return False
    if steps is None:
        return True
    try:
        summary = read_json(path)
    except (OSError, ValueError):
        return False
    return (
        isinstance(summary, dict)
        and isinstance(summary.get("steps"), int)
        and (summary["steps"] >= steps)
    )


def read_metrics(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    """The whole rows of a run's ``metrics.csv`` (none if there is no such file).

    A run killed mid-write may leave a torn last row: only whole rows are kept.
    """
    path = Path(path)
    if not path.is_file():
        return []
    with path.open(newline="") as file:
        rows = list(csv.DictReader(file))
    return [row for row in rows if None not in row.values() and row.get("env_steps")]
