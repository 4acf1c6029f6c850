"""One delay specification for every command and grid: both directions of a channel as text.

A specification is a preset name (``paper-250-290``, ``pmdc delays`` lists them) or
space-separated ``key=value`` settings, ``preset`` first if given, the others replacing the
preset's (``preset=paper-250-290 observation_loss=0.05``):

* ``action=`` and ``observation=``: a delay, written as steps (``24``), milliseconds
  (``320ms``), an inclusive range of either (``1-5``, ``40ms-200ms``), the measured Wi-Fi
  distribution (``wifi``, Bouteiller et al.'s link, 20-120 ms, each latency rounded up to the
  next control step) or a trace of measured latencies (``trace:path.csv``,
  :class:`~pmdc.delays.TraceDelay`, rounded up the same way);
* ``action_loss=`` and ``observation_loss=``: the probability that a packet is lost, in
  ``[0, 1)``;
* ``layout=``: ``paper`` (the default: only the gains cross the action direction, the remote
  sees the operator at once) or ``teleop`` (the operator's command crosses it as well: the
  action direction is the forward link, the observation direction the feedback link,
  :mod:`pmdc.envs.teleop`). The ``teleop-*`` presets set it.

Example:
    >>> from pmdc.delays.spec import parse_delay
    >>> spec = parse_delay("preset=paper-250-290 observation_loss=0.05")
    >>> spec.text
    'action=24 observation=1-5 observation_loss=0.05'
    >>> print(spec.describe(40))
    action 24 steps (960 ms) + observation 1-5 steps (40-200 ms), observation loss 5% at 40 ms/step
    >>> parse_delay("paper-90-130").text
    'paper-90-130'
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from pmdc.delays.distributions import (
    WIFI_LATENCIES_MS,
    WIFI_PROBABILITIES,
    ConstantDelay,
    DelayDistribution,
    EmpiricalDelay,
    TraceDelay,
    UniformDelay,
    steps_from_milliseconds,
)
from pmdc.envs.teleop import LAYOUTS

#: The forms one direction's delay may take, for error messages.
DIRECTION_FORMS = (
    "steps (24), milliseconds (320ms), an inclusive range of either (1-5, 40ms-200ms), "
    "wifi, or trace:FILE.csv"
)
_AMOUNT = r"\d+(?:\.\d+)?ms|\d+"
_SINGLE = re.compile(rf"^({_AMOUNT})$")
_RANGE = re.compile(rf"^({_AMOUNT})-({_AMOUNT})$")
KEYS = ("preset", "action", "observation", "action_loss", "observation_loss", "layout")


@dataclass(frozen=True, kw_only=True)
class DelaySpec:
    """Both directions of a delay channel, as written; :func:`parse_delay` makes one.

    Attributes:
        action: the action delay (one of :data:`DIRECTION_FORMS`).
        observation: the observation delay (the same forms).
        action_loss: probability that an action packet is lost.
        observation_loss: probability that an observation packet is lost.
        layout: ``paper`` or ``teleop``: what crosses the action direction.
        name: the preset's name when the specification is exactly a preset, else ``None``.
    """

    action: str = "0"
    observation: str = "0"
    action_loss: float = 0.0
    observation_loss: float = 0.0
    layout: str = "paper"
    name: str | None = None

    def __post_init__(self) -> None:
        if self.layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {list(LAYOUTS)}, got {self.layout!r}")
        for direction in ("action", "observation"):
            text = getattr(self, direction)
            _check_direction(f"{direction} delay", text)
            if text.startswith("trace:"):  # absolute: the same file from any directory
                path = Path(text.removeprefix("trace:")).expanduser()
                object.__setattr__(self, direction, f"trace:{path.absolute()}")
        for key in ("action_loss", "observation_loss"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{key} must be a probability in [0, 1), got {value!r}")
            if not 0.0 <= value < 1.0:
                raise ValueError(f"{key} must be a probability in [0, 1), got {value!r}")

    def replaced(self, **changes: Any) -> DelaySpec:
        """This specification with some settings changed: a preset again if it equals one.

        Raises:
            ValueError: for a setting outside its forms.
        """
        from pmdc.delays.presets import PRESETS

        spec = replace(self, name=None, **changes)
        return next((p for p in PRESETS.values() if replace(p, name=None) == spec), spec)

    @property
    def text(self) -> str:
        """The canonical text: the preset's name, or every setting that differs from zero."""
        if self.name is not None:
            return self.name
        words = [f"action={self.action}", f"observation={self.observation}"]
        words += [
            f"{key}={float(getattr(self, key))!r}"  # repr: the shortest text that reads back exact
            for key in ("action_loss", "observation_loss")
            if getattr(self, key)
        ]
        if self.layout != "paper":
            words.append(f"layout={self.layout}")
        return " ".join(words)

    def distributions(
        self, control_period_ms: float
    ) -> tuple[DelayDistribution, DelayDistribution]:
        """The action and observation delays as distributions at ``control_period_ms``.

        Raises:
            ValueError: for milliseconds that are not whole control periods, or a bad trace.
            FileNotFoundError: for a trace file that does not exist.
        """
        return (
            direction_distribution("action delay", self.action, control_period_ms),
            direction_distribution("observation delay", self.observation, control_period_ms),
        )

    def channel_arguments(self, control_period_ms: float) -> dict[str, Any]:
        """Keyword arguments of :class:`~pmdc.delays.RandomDelay` for this specification."""
        action, observation = self.distributions(control_period_ms)
        return {
            "action_delay": action,
            "observation_delay": observation,
            "action_loss": self.action_loss,
            "observation_loss": self.observation_loss,
        }

    def action_steps(self, control_period_ms: float) -> int:
        """The action delay's smallest value in steps: alpha, when the delay is constant."""
        return self.distributions(control_period_ms)[0].min_steps

    def describe(self, control_period_ms: float) -> str:
        """What the specification means in steps and milliseconds at ``control_period_ms``."""
        parts = []
        for label, distribution in zip(
            ("action", "observation"), self.distributions(control_period_ms), strict=True
        ):
            low, high = distribution.min_steps, distribution.max_steps
            steps = f"{low}" if low == high else f"{low}-{high}"
            ms = (
                f"{low * control_period_ms:g}"
                if low == high
                else f"{low * control_period_ms:g}-{high * control_period_ms:g}"
            )
            kind = "" if isinstance(distribution, (ConstantDelay, UniformDelay)) else " "
            kind += {EmpiricalDelay: "empirical", TraceDelay: "trace"}.get(type(distribution), "")
            parts.append(f"{label} {steps} steps ({ms} ms{',' + kind if kind else ''})")
        losses = [
            f"{key.split('_')[0]} loss {100 * getattr(self, key):g}%"
            for key in ("action_loss", "observation_loss")
            if getattr(self, key)
        ]
        text = " + ".join(parts) + (", " + ", ".join(losses) if losses else "")
        if self.layout == "teleop":
            text = text.replace("action ", "forward link (command) ", 1)
            text = text.replace("observation ", "feedback link ", 1)
        return f"{text} at {control_period_ms:g} ms/step"


def _check_direction(name: str, text: str) -> None:
    """Refuse a direction that has none of :data:`DIRECTION_FORMS` (before any file is read)."""
    if not isinstance(text, str):
        raise ValueError(f"{name} must be text, one of {DIRECTION_FORMS}; got {text!r}")
    if text.startswith("trace:") and len(text) > 6:
        if any(character.isspace() for character in text):
            raise ValueError(f"{name} trace path must not contain spaces, got {text!r}")
        return
    if text == "wifi" or _SINGLE.match(text):
        return
    match = _RANGE.match(text)
    if match and match.group(1).endswith("ms") == match.group(2).endswith("ms"):
        return
    raise ValueError(f"{name} must be {DIRECTION_FORMS}; got {text!r}")


def _amount_steps(name: str, amount: str, control_period_ms: float) -> int:
    if amount.endswith("ms"):
        return steps_from_milliseconds(name, float(amount[:-2]), control_period_ms)
    return int(amount)


def wifi_delay(control_period_ms: float) -> EmpiricalDelay:
    """Bouteiller et al.'s measured Wi-Fi latencies, each rounded up to the next control step.

    A packet that lands between two control steps is used at the next one, as with a trace.
    """
    probabilities: dict[int, float] = {}
    for latency, probability in zip(WIFI_LATENCIES_MS, WIFI_PROBABILITIES, strict=True):
        steps = math.ceil(latency / control_period_ms - 1e-9)
        probabilities[steps] = probabilities.get(steps, 0.0) + probability
    return EmpiricalDelay(list(probabilities), list(probabilities.values()))


def direction_distribution(name: str, text: str, control_period_ms: float) -> DelayDistribution:
    """One direction's delay (:data:`DIRECTION_FORMS`) as a distribution.

    Raises:
        ValueError: for a malformed text, milliseconds that are not whole control periods, or a
            reversed range.
    """
    _check_direction(name, text)
    if text == "wifi":
        return wifi_delay(control_period_ms)
    if text.startswith("trace:"):
        return TraceDelay.from_csv(text.removeprefix("trace:"), control_period_ms)
    single = _SINGLE.match(text)
    if single:
        return ConstantDelay(_amount_steps(name, single.group(1), control_period_ms))
    match = _RANGE.match(text)
    assert match is not None  # _check_direction let only these through
    low, high = (_amount_steps(name, amount, control_period_ms) for amount in match.groups())
    if high < low:
        raise ValueError(f"{name} range must have its smaller end first, got {text!r}")
    return UniformDelay(low, high)


def parse_delay(text: str | DelaySpec, argument: str = "delay") -> DelaySpec:
    """The :class:`DelaySpec` a text means (the module's forms); a spec is returned as it is.

    Raises:
        ValueError: one line naming ``argument``, the value and the forms allowed.
    """
    from pmdc.delays.presets import PRESETS

    if isinstance(text, DelaySpec):
        return text
    if not isinstance(text, str) or not text.strip():
        raise ValueError(
            f"{argument} must be a preset ({', '.join(PRESETS)}) or key=value settings "
            f"({', '.join(KEYS)}), got {text!r}"
        )
    if text in PRESETS:
        return PRESETS[text]
    settings: dict[str, str] = {}
    for word in text.split():
        key, sign, value = word.partition("=")
        if not sign or key not in KEYS or not value:
            raise ValueError(
                f"{argument} {text!r}: {word!r} is neither a preset ({', '.join(PRESETS)}) nor "
                f"a key=value setting of {', '.join(KEYS)}"
            )
        if key in settings:
            raise ValueError(f"{argument} {text!r}: {key} is given twice")
        settings[key] = value
    base = DelaySpec()
    if "preset" in settings:
        name = settings.pop("preset")
        if name not in PRESETS:
            raise ValueError(f"{argument} {text!r}: preset must be one of {list(PRESETS)}")
        base = PRESETS[name]
    changes: dict[str, Any] = {}
    for key, value in settings.items():
        if key.endswith("_loss"):
            try:
                changes[key] = float(value)
            except ValueError:
                raise ValueError(
                    f"{argument} {text!r}: {key} must be a probability in [0, 1), got {value!r}"
                ) from None
        else:
            changes[key] = value
    try:
        return base.replaced(**changes)
    except ValueError as error:
        raise ValueError(f"{argument} {text!r}: {error}") from None
