"""The one rule for CSV files of numbers that pmdc reads (latency traces, operator trajectories).

Fields are separated by commas, rows by line ends; blank lines and fields are skipped. The first
line is a header, and skipped, when *every* field of it is text; any other field that is not a
number is an error naming the file and the line, so a first line that mixes text and numbers
(``ms,40,80``) is refused rather than half dropped.
"""

from __future__ import annotations

import os
from pathlib import Path


def is_number(text: str) -> bool:
    """Whether ``text`` reads as a float."""
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_number_rows(path: str | os.PathLike[str], what: str) -> list[list[float]]:
    """The rows of numbers in the CSV file ``path``, each a list, by the module's rule.

    Args:
        path: the file.
        what: what the file holds, for error messages (``"latency trace"``).

    Raises:
        FileNotFoundError: if ``path`` is not a file.
        ValueError: for a field that is not a number outside an all-text first line, or a
            file that is not text.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} {str(path)!r} does not exist")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{what} {str(path)!r} is not a text (UTF-8) file") from None
    lines = [
        (number, [field.strip() for field in line.split(",") if field.strip()])
        for number, line in enumerate(text.splitlines(), start=1)
    ]
    lines = [(number, fields) for number, fields in lines if fields]
    if lines and not any(is_number(field) for field in lines[0][1]):
        lines = lines[1:]  # an all-text header
    rows = []
    for number, fields in lines:
        for field in fields:
            if not is_number(field):
                raise ValueError(
                    f"{what} {str(path)!r} line {number}: {field!r} is not a number (only a "
                    "first line of text alone is taken as a header)"
                )
        rows.append([float(field) for field in fields])
    return rows
