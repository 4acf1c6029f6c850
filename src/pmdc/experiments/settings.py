"""Typed ``key=value`` overrides of a run's configuration, validated against its dataclasses.

A run's configuration (:class:`pmdc.experiments.train.RunConfig`) has four sections: ``run``
(its own fields: ``run.steps``, ``run.eval_episodes``, ...), ``env`` (the system's keyword
arguments, :class:`SystemConfig`), ``sac`` (:class:`~pmdc.learning.sac.SACConfig`) and ``pmdc``
(the PMDC wrapper's schedule and, under ``pmdc.dynamics``, its ensemble, :class:`PMDCConfig`).
An override names a field by its dotted path and gives its value as text, parsed by the
field's type::

    sac.learning_starts=1000  env.control_period_ms=20  pmdc.train_every=10
    pmdc.dynamics.learning_rate=1e-4  sac.hidden=64,64  env.local_velocity=false

An unknown key is an error that lists the valid ones; a value that is not of the field's type
names the type expected.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from typing import Any

from pmdc.correction.wrappers import SETPOINT_FRAMES
from pmdc.envs.base import DEFAULT_CONTROL_PERIOD_MS
from pmdc.envs.teleop import DEFAULT_OFFSET_BOUND
from pmdc.learning.dynamics import DynamicsConfig


@dataclass(frozen=True, kw_only=True)
class SystemConfig:
    """The system's keyword arguments a run may set (both systems take them all).

    Attributes:
        control_period_ms: the control period, a multiple of 2 ms.
        operator: ``scripted``, ``human``, ``reach`` or a ``.npy``/``.csv`` trajectory of local
            actions.
        operator_link_delay: steps by which the remote site sees the operator late.
        local_velocity: observe the local arm's velocity (12-D) or not (the 9-D eq. 4 state).
        episode_steps: environment steps per episode (the operator's).
        command: the teleop layout's action, ``gains`` or ``gains+setpoint``.
        observation: the teleop layout's observation, ``paper`` (eq. 4) or ``scene``.
        offset_bound: the largest setpoint offset (m) of ``gains+setpoint``.
        controller: the teleop layout's remote rule, ``hold``, ``extrapolation``, ``buffer`` or
            ``buffer+extrapolation``.
        settle_steps: steps after the operator's episode (``None``: 0 in the paper's layout,
            40 in the teleop layout).
    """

    control_period_ms: float = DEFAULT_CONTROL_PERIOD_MS
    operator: str = "scripted"
    operator_link_delay: int = 0
    local_velocity: bool = True
    episode_steps: int = 50
    command: str = "gains"
    observation: str = "paper"
    offset_bound: float = DEFAULT_OFFSET_BOUND
    controller: str = "hold"
    settle_steps: int | None = None

    def kwargs(self) -> dict[str, Any]:
        """The keyword arguments for ``gymnasium.make``; those at their default are left out."""
        default = SystemConfig()
        return {
            item.name: getattr(self, item.name)
            for item in dataclasses.fields(self)
            if getattr(self, item.name) != getattr(default, item.name)
        }


@dataclass(frozen=True, kw_only=True)
class PMDCConfig:
    """The PMDC wrapper's settings (:class:`~pmdc.correction.wrappers.PredictiveDelayCorrection`).

    Attributes:
        train_every: agent steps between the ensemble's training calls (0: never).
        gradient_steps: gradient steps per training call.
        dynamics: the ensemble's hyper-parameters.
        setpoint_frame: the teleop setpoint offset relative to the local arm now (``"local"``)
            or to the ensemble's forecast of the operator (``"forecast"``).
    """

    train_every: int = 1
    gradient_steps: int = 1
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    setpoint_frame: str = "local"

    def __post_init__(self) -> None:
        if self.setpoint_frame not in SETPOINT_FRAMES:
            raise ValueError(
                f"pmdc.setpoint_frame must be one of {list(SETPOINT_FRAMES)}, got "
                f"{self.setpoint_frame!r}"
            )

    def kwargs(self) -> dict[str, Any]:
        """The wrapper's keyword arguments."""
        return {
            "train_every": self.train_every,
            "gradient_steps": self.gradient_steps,
            "dynamics_config": self.dynamics,
            "setpoint_frame": self.setpoint_frame,
        }


def setting_keys(config: Any, prefix: str = "") -> list[str]:
    """Every dotted key of the dataclass ``config`` that holds a value, in field order."""
    keys = []
    for item in dataclasses.fields(config):
        value = getattr(config, item.name)
        if dataclasses.is_dataclass(value):
            keys += setting_keys(value, f"{prefix}{item.name}.")
        else:
            keys.append(f"{prefix}{item.name}")
    return keys


def parse_assignment(text: str) -> tuple[str, str]:
    """``"a.b=value"`` as ``("a.b", "value")``.

    Raises:
        ValueError: for text without ``=`` or with an empty key.
    """
    key, sign, value = text.partition("=")
    if not sign or not key.strip():
        raise ValueError(f"--set {text!r}: an override is KEY=VALUE, for instance sac.tau=0.01")
    return key.strip(), value.strip()


def override(
    config: Any, key: str, text: str, *, valid: list[str] | None = None, name: str | None = None
) -> Any:
    """``config`` (a frozen dataclass) with the field at dotted ``key`` set from ``text``.

    Args:
        config: the configuration.
        key: a dotted path to a field, for instance ``"dynamics.learning_rate"``.
        text: the value, parsed by the field's type.
        valid: the keys to list when ``key`` is unknown (default: ``config``'s own).
        name: the key as the user wrote it, for messages (default: ``key``).

    Raises:
        ValueError: for an unknown key (listing the valid ones), a value of the wrong type
            (naming the type), or a value the dataclass itself refuses.
    """
    valid = setting_keys(config) if valid is None else valid
    name = key if name is None else name
    head, _, rest = key.partition(".")
    names = {item.name for item in dataclasses.fields(config)}
    if head not in names:
        raise ValueError(f"unknown setting {name!r}; valid ones: {', '.join(valid)}")
    current = getattr(config, head)
    if dataclasses.is_dataclass(current):
        if not rest:
            raise ValueError(f"{name!r} is a section; valid ones: {', '.join(valid)}")
        inner = override(current, rest, text, valid=valid, name=name)
        return dataclasses.replace(config, **{head: inner})
    if rest:
        raise ValueError(f"unknown setting {name!r}; valid ones: {', '.join(valid)}")
    kind = typing.get_type_hints(type(config))[head]
    try:
        return dataclasses.replace(config, **{head: parse_value(name, text, kind)})
    except TypeError as error:  # a dataclass's own check of the value's type
        raise ValueError(f"{name}: {error}") from None


def parse_value(key: str, text: str, kind: Any) -> Any:
    """``text`` as a value of the type ``kind`` (bool, int, float, str, a tuple, or Optional).

    Raises:
        ValueError: naming ``key``, the value and the type expected.
    """
    arguments = typing.get_args(kind)
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        if text.lower() == "none" and type(None) in arguments:
            return None
        kind = next(argument for argument in arguments if argument is not type(None))
        arguments = typing.get_args(kind)
    if typing.get_origin(kind) is tuple:
        parts = [part.strip() for part in text.strip("()[] ").split(",") if part.strip()]
        return tuple(parse_value(key, part, arguments[0]) for part in parts)
    if kind is bool:
        words = {"true": True, "yes": True, "1": True, "false": False, "no": False, "0": False}
        if text.lower() not in words:
            raise ValueError(f"{key} must be true or false, got {text!r}")
        return words[text.lower()]
    if kind is int:
        try:
            return int(text)
        except ValueError:
            raise ValueError(f"{key} must be an integer, got {text!r}") from None
    if kind is float:
        try:
            return float(text)
        except ValueError:
            raise ValueError(f"{key} must be a number, got {text!r}") from None
    return text
