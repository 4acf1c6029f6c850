"""Delay distributions over whole control steps: constant, uniform, empirical and trace replay.

A delay is a number of control steps. Every distribution knows its smallest and largest value,
which fix the size of the augmented views, and draws one delay per packet from the channel's
generator. Milliseconds are converted with the environment's control period; a value that is not
a whole number of periods is an error, never a rounding (trace replays excepted: see
:class:`TraceDelay`).
"""

from __future__ import annotations

import math
import os
import re
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from pmdc.numbers_csv import read_number_rows

#: One-way latencies (ms) and their probabilities of the real-world Wi-Fi link measured by
#: Bouteiller et al. (ICLR 2021, "Reinforcement Learning with Random Delays").
WIFI_LATENCIES_MS = (20.0, 40.0, 60.0, 80.0, 100.0, 120.0)
WIFI_PROBABILITIES = (0.3082, 0.5927, 0.0829, 0.0075, 0.0031, 0.0056)

_MILLISECONDS = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*ms\s*$")


class DelayDistribution(ABC):
    """Delays in whole control steps, drawn independently per packet."""

    min_steps: int
    max_steps: int

    @abstractmethod
    def sample(self, rng: np.random.Generator) -> int:
        """Draw the delay of one packet."""

    def start_episode(self, rng: np.random.Generator) -> None:  # noqa: B027 (optional hook)
        """Called at every reset; stateless distributions ignore it."""


def _check_period(control_period_ms: float) -> float:
    if not np.isfinite(control_period_ms) or control_period_ms <= 0:
        raise ValueError(f"control_period_ms must be a number > 0, got {control_period_ms!r}")
    return float(control_period_ms)


#: The longest delay a channel takes, in steps: far past any link worth controlling across,
#: and small enough that a packet's arrival time stays an exact integer.
MAX_DELAY_STEPS = 10_000


def _check_steps(name: str, value: Any) -> int:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, np.integer))
        or not 0 <= value <= MAX_DELAY_STEPS
    ):
        raise ValueError(
            f"{name} must be a whole number of steps in [0, {MAX_DELAY_STEPS}], got {value!r}"
        )
    return int(value)


def steps_from_milliseconds(name: str, milliseconds: float, control_period_ms: float) -> int:
    """``milliseconds`` as a whole number of control periods.

    Raises:
        ValueError: if it is negative or not a whole number of periods.
    """
    periods = milliseconds / _check_period(control_period_ms)
    if not np.isfinite(periods) or periods > MAX_DELAY_STEPS:
        raise ValueError(
            f"{name} must be at most {MAX_DELAY_STEPS} control periods, got {milliseconds:g} ms"
        )
    if milliseconds < 0 or not math.isclose(periods, round(periods), abs_tol=1e-9):
        raise ValueError(
            f"{name} must be a whole number of {control_period_ms:g} ms control periods >= 0, "
            f"got {milliseconds:g} ms"
        )
    return round(periods)


class ConstantDelay(DelayDistribution):
    """Every packet takes exactly ``steps`` steps."""

    def __init__(self, steps: int) -> None:
        self.min_steps = self.max_steps = _check_steps("steps", steps)

    def sample(self, rng: np.random.Generator) -> int:
        """Return the constant."""
        return self.min_steps

    def __repr__(self) -> str:
        return f"ConstantDelay({self.min_steps})"


class UniformDelay(DelayDistribution):
    """Uniform over the integers ``low, low + 1, ..., high`` (inclusive)."""

    def __init__(self, low: int, high: int) -> None:
        low, high = _check_steps("low", low), _check_steps("high", high)
        if high < low:
            raise ValueError(f"low must be <= high, got low={low}, high={high}")
        self.min_steps, self.max_steps = low, high

    def sample(self, rng: np.random.Generator) -> int:
        """Draw uniformly from the range."""
        return int(rng.integers(self.min_steps, self.max_steps + 1))

    def __repr__(self) -> str:
        return f"UniformDelay({self.min_steps}, {self.max_steps})"


class EmpiricalDelay(DelayDistribution):
    """Given probabilities over step counts.

    Example:
        >>> from pmdc.delays import EmpiricalDelay, WIFI_LATENCIES_MS, WIFI_PROBABILITIES
        >>> wifi = EmpiricalDelay.from_milliseconds(WIFI_LATENCIES_MS, WIFI_PROBABILITIES, 20)
        >>> wifi.min_steps, wifi.max_steps
        (1, 6)
    """

    def __init__(self, steps: Sequence[int], probabilities: Sequence[float]) -> None:
        if len(steps) == 0 or len(steps) != len(probabilities):
            raise ValueError(
                "steps and probabilities must be non-empty and of equal length, "
                f"got {len(steps)} and {len(probabilities)}"
            )
        self.steps = np.array([_check_steps("steps", step) for step in steps])
        self.probabilities = np.asarray(probabilities, dtype=np.float64)
        if np.any(~np.isfinite(self.probabilities)) or np.any(self.probabilities < 0):
            raise ValueError(f"probabilities must be >= 0, got {list(probabilities)}")
        if not math.isclose(float(self.probabilities.sum()), 1.0, abs_tol=1e-6):
            raise ValueError(
                f"probabilities must sum to 1, got {list(probabilities)} "
                f"(sum {self.probabilities.sum():.6g})"
            )
        self.probabilities = self.probabilities / self.probabilities.sum()
        support = self.steps[self.probabilities > 0]
        self.min_steps, self.max_steps = int(support.min()), int(support.max())

    @classmethod
    def from_milliseconds(
        cls,
        latencies_ms: Sequence[float],
        probabilities: Sequence[float],
        control_period_ms: float,
    ) -> EmpiricalDelay:
        """Probabilities over latencies, each a whole number of control periods."""
        steps = [steps_from_milliseconds("latency", ms, control_period_ms) for ms in latencies_ms]
        return cls(steps, probabilities)

    def sample(self, rng: np.random.Generator) -> int:
        """Draw a step count with the given probabilities."""
        return int(rng.choice(self.steps, p=self.probabilities))

    def __repr__(self) -> str:
        pairs = zip(self.steps, self.probabilities, strict=True)
        return "EmpiricalDelay({" + ", ".join(f"{s}: {p:.4g}" for s, p in pairs) + "})"


class TraceDelay(DelayDistribution):
    """Replays a recorded sequence of one-way latencies, packet after packet.

    A latency of ``L`` ms becomes ``ceil(L / period)`` steps: a packet that lands between two
    control steps is used at the next one, as a real controller would (measured latencies are
    rarely whole periods). Each episode starts at an offset drawn from the channel's generator,
    so the same seed replays the same stretch; the trace wraps around at its end.

    Args:
        latencies_ms: the recorded latencies, >= 0.
        control_period_ms: the environment's control period.
    """

    def __init__(self, latencies_ms: Sequence[float], control_period_ms: float) -> None:
        latencies = np.asarray(latencies_ms, dtype=np.float64)
        if latencies.ndim != 1 or latencies.size == 0:
            raise ValueError("latencies_ms must hold at least one value")
        period = _check_period(control_period_ms)
        longest = MAX_DELAY_STEPS * period
        if np.any(~np.isfinite(latencies)) or np.any(latencies < 0) or np.any(latencies > longest):
            raise ValueError(
                f"latencies_ms must be in [0, {longest:g}] ms ({MAX_DELAY_STEPS} steps of "
                f"{period:g} ms), got values from {latencies.min():g} to {latencies.max():g}"
            )
        self.steps = np.ceil(latencies / period - 1e-9).astype(np.int64)
        self.min_steps, self.max_steps = int(self.steps.min()), int(self.steps.max())
        self._position = 0

    @classmethod
    def from_csv(cls, path: str | os.PathLike[str], control_period_ms: float) -> TraceDelay:
        """Read latencies (ms), one per line or comma-separated.

        :mod:`pmdc.numbers_csv`'s rule applies: a first line of text alone is a header.

        Raises:
            FileNotFoundError: if ``path`` does not exist.
            ValueError: for a non-numeric, negative or too long value.
        """
        rows = read_number_rows(path, "latency trace")
        return cls([value for row in rows for value in row], control_period_ms)

    def start_episode(self, rng: np.random.Generator) -> None:
        """Start this episode at a random place in the trace."""
        self._position = int(rng.integers(len(self.steps)))

    def sample(self, rng: np.random.Generator) -> int:
        """The next recorded latency, in steps."""
        steps = int(self.steps[self._position % len(self.steps)])
        self._position += 1
        return steps

    def __repr__(self) -> str:
        return f"TraceDelay({len(self.steps)} packets, {self.min_steps}-{self.max_steps} steps)"


def as_distribution(name: str, spec: Any, control_period_ms: float | None) -> DelayDistribution:
    """Turn a delay argument into a distribution.

    Args:
        name: the argument's name, for error messages.
        spec: an ``int`` (constant steps), a ``"80ms"`` string (constant), an inclusive
            ``(min, max)`` pair of either (uniform), or a :class:`DelayDistribution`.
        control_period_ms: needed for millisecond values.

    Raises:
        ValueError: for a negative, reversed or non-whole-period delay.
        TypeError: for anything else.
    """
    if isinstance(spec, DelayDistribution):
        return spec
    if isinstance(spec, (tuple, list)):
        if len(spec) != 2:
            raise ValueError(f"{name} range must be a (min, max) pair, got {spec!r}")
        low, high = (_as_steps(name, item, control_period_ms) for item in spec)
        if high < low:
            raise ValueError(f"{name} range must have min <= max, got {tuple(spec)!r}")
        return UniformDelay(low, high)
    return ConstantDelay(_as_steps(name, spec, control_period_ms))


def _as_steps(name: str, value: Any, control_period_ms: float | None) -> int:
    if isinstance(value, str):
        match = _MILLISECONDS.match(value)
        if match is None:
            raise ValueError(f"{name} must be steps or milliseconds like '80ms', got {value!r}")
        if control_period_ms is None:
            raise ValueError(
                f"{name} in milliseconds needs the control period: pass control_period_ms"
            )
        return steps_from_milliseconds(name, float(match.group(1)), control_period_ms)
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(
            f"{name} must be an int, a '...ms' string, a (min, max) pair or a "
            f"DelayDistribution, got {value!r}"
        )
    if value < 0:
        raise ValueError(f"{name} must be >= 0 steps, got {value}")
    return int(value)
