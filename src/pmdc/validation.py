"""Argument checks shared across the package, with one-line errors that name the argument."""

from __future__ import annotations

from typing import Any

import numpy as np


def check_integer(name: str, value: Any, *, minimum: int) -> int:
    """Return ``value`` as an ``int``, or raise a ``ValueError`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)
