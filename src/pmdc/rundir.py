"""The run directory's layout, and the one way its files are written: whole or not at all.

Every file a reader relies on is written to a temporary name and renamed (an atomic step on a
POSIX file system), except ``metrics.csv``, which is appended a row at a time and cut back to
the last checkpoint on resume. ``summary.json`` is written last: it marks a finished run.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

CONFIG = "config.json"
METRICS = "metrics.csv"
EVALUATION = "evaluation.npz"
SUMMARY = "summary.json"
CHECKPOINT = Path("checkpoints") / "latest.pt"


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path to write, renamed over ``path`` once the block ends without error."""
    path = Path(path)
    temporary = path.with_name(path.name + ".tmp")
    yield temporary
    os.replace(temporary, path)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` (UTF-8, line ends as given) through a temporary file."""
    with atomic_path(path) as temporary, temporary.open("w", encoding="utf-8", newline="") as file:
        file.write(text)


def read_json(path: str | os.PathLike[str]) -> Any:
    """The JSON in ``path``; a ``ValueError`` naming the file if it is not JSON."""
    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{str(path)!r} is not valid JSON: {error}") from None


def atomic_write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as indented JSON, atomically."""
    atomic_write_text(path, json.dumps(data, indent=2) + "\n")


def checked_directory(name: str, path: str | os.PathLike[str]) -> Path:
    """``path`` as a ``Path``; an empty one (which would mean the current directory) refused."""
    if not str(os.fspath(path)).strip():
        raise ValueError(f"{name} must name a directory, got {str(os.fspath(path))!r}")
    return Path(path)


def is_finished(run: str | os.PathLike[str]) -> bool:
    """Whether ``run`` holds a finished run (its ``summary.json``)."""
    return (Path(run) / SUMMARY).is_file()
