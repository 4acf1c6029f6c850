"""Marked blocks of Markdown: named spans that one file publishes and another copies.

A block is the lines between ``<!-- pmdc:NAME -->`` and ``<!-- /pmdc:NAME -->`` (HTML comments,
invisible once rendered), each marker alone on its line from its first column, outside fenced
code. ``pmdc report`` marks its tables so, and ``pmdc report DIR --update README.md`` copies them
into the README's blocks of the same names: the tables a README shows are then the report's,
never a hand copy that has drifted. A README that shows several sweeps' tables names each
block's sweep (its grid's name) before a slash, ``<!-- pmdc:teleop/teleop-goal -->``: that block
takes the ``teleop-goal`` block of the ``teleop`` grid's report only, and every other sweep's
report leaves it alone (an unqualified block takes any report's).

Lines are split on line feeds only, and a line's carriage return is kept, so that a CRLF file
keeps its line ends and nothing outside the blocks changes.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

_MARKER = re.compile(r"<!-- (/?)pmdc:((?:[A-Za-z0-9._-]+/)?[a-z0-9-]+) -->")
_NEAR_MISS = re.compile(r"\s*<!--\s*/?\s*pmdc:", re.IGNORECASE)  # a line meant as a marker


def mark(name: str, lines: Sequence[str]) -> list[str]:
    """``lines`` as the block ``name``."""
    return [f"<!-- pmdc:{name} -->", *lines, f"<!-- /pmdc:{name} -->"]


def blocks(text: str, source: str) -> dict[str, tuple[int, int]]:
    """Each block's name and the line numbers (0-based) of its opening and closing markers.

    Raises:
        ValueError: naming ``source`` and the line, for a block opened twice, left open, closed
            without being opened, or opened inside another, and for a marker misspelt.
    """
    found: dict[str, tuple[int, int]] = {}
    open_name, open_line, fenced = None, 0, False
    for number, line in enumerate(text.split("\n")):
        line = line.removesuffix("\r")
        if line.lstrip().startswith("```"):
            fenced = not fenced
        if fenced:
            continue
        where = f"{source}, line {number + 1}"
        match = _MARKER.fullmatch(line)
        if not match:
            if _NEAR_MISS.match(line):
                raise ValueError(
                    f"{where}: {line.strip()!r} is not a block marker; write "
                    "<!-- pmdc:NAME --> or <!-- /pmdc:NAME --> alone on the line, NAME in "
                    "lower case (SWEEP/NAME for one sweep's block)"
                )
            continue
        closing, name = match.group(1) == "/", match.group(2)
        if not closing and open_name is not None:
            raise ValueError(f"{where}: block {name!r} opens inside block {open_name!r}")
        if not closing and name in found:
            raise ValueError(f"{where}: block {name!r} appears twice")
        if closing and open_name is not None and name != open_name:
            raise ValueError(f"{where}: block {name!r} closes while block {open_name!r} is open")
        if closing and open_name is None:
            raise ValueError(f"{where}: block {name!r} closes without being open")
        if closing:
            found[name] = (open_line, number)
            open_name = None
        else:
            open_name, open_line = name, number
    if open_name is not None:
        raise ValueError(f"{source}, line {open_line + 1}: block {open_name!r} is never closed")
    return found


def unqualified(name: str) -> str:
    """A block's name without the sweep it names: ``teleop/teleop-goal`` gives ``teleop-goal``."""
    return name.rpartition("/")[2]


def blocks_of(names: Sequence[str], sweep: str | None) -> list[str]:
    """The blocks of ``names`` that the report of the grid named ``sweep`` updates."""
    return [name for name in names if "/" not in name or name.partition("/")[0] == sweep]


def copy_blocks(
    source_text: str, target_text: str, source: str, target: str, sweep: str | None = None
) -> str:
    """``target_text`` with each of its blocks replaced by the same-named block of the source.

    The source is the report of the grid named ``sweep``; a target block that names another
    sweep (:func:`blocks_of`) is left as it is. The copied lines take the target's line ends
    (CRLF where its opening marker has one).

    Raises:
        ValueError: for a malformed file (see :func:`blocks`), or a block of the target that the
            source lacks.
    """
    published, found = blocks(source_text, source), blocks(target_text, target)
    wanted = {name: found[name] for name in blocks_of(list(found), sweep)}
    missing = sorted(name for name in wanted if unqualified(name) not in published)
    if missing:
        raise ValueError(
            f"{target}: block(s) {', '.join(missing)} are not in {source}, which has: "
            + (", ".join(published) or "none")
        )
    source_lines = [line.removesuffix("\r") for line in source_text.split("\n")]
    target_lines = target_text.split("\n")
    for name, (begin, end) in sorted(wanted.items(), key=lambda item: -item[1][0]):
        first, last = published[unqualified(name)]
        ending = "\r" if target_lines[begin].endswith("\r") else ""
        target_lines[begin + 1 : end] = [line + ending for line in source_lines[first + 1 : last]]
    return "\n".join(target_lines)
