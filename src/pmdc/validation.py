"""Argument checks shared across the package, with one-line errors that name the argument."""

from __future__ import annotations

from typing import Any

import numpy as np

#: The largest seed: every stream derived from it (episode and evaluation seeds, torch's
#: generators, which take at most 2^63 - 1) stays in range.
MAX_SEED = 2**32 - 1


def check_integer(name: str, value: Any, *, minimum: int, maximum: int | None = None) -> int:
    """Return ``value`` as an ``int``, or raise a ``ValueError`` naming ``name`` and the bounds."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, np.integer))
        or value < minimum
        or (maximum is not None and value > maximum)
    ):
        allowed = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
        raise ValueError(f"{name} must be an integer {allowed}, got {value!r}")
    return int(value)


def check_choice(name: str, value: Any, choices: Any) -> str:
    """``value`` if it is one of ``choices``, else a one-line ``ValueError`` naming both."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")
    return value


def check_seed(name: str, value: Any) -> int:
    """``value`` as a seed in ``[0, MAX_SEED]``, or a ``ValueError`` naming ``name``."""
    return check_integer(name, value, minimum=0, maximum=MAX_SEED)
