"""The foresight floor: how closely any controller at the local site could track the operator.

In the teleoperation layout a step's tracking error compares the remote, at the step's end,
with where the operator's hand is then. The remote's position then is settled by the packets
that have landed, and a packet that lands has left the local site at least ``d_min`` steps
before (the forward link's shortest delay): whatever the controller, the remote at time
``i + 1`` is a function of what the local site knew at time ``t = i - d_min``. No controller can
therefore track better, on average, than the best forecast of the operator's position
``d_min + 1`` steps ahead (from the episode's start, before ``d_min`` steps have passed).

This module estimates that forecast's error by sampling the operator's futures
(:meth:`pmdc.envs.base.LocalRemoteEnv.operator_futures`): at every time ``t`` the local arm is
run on ``samples`` times under forks of the operator that know its state then (a push's phase,
the episode's speed, the pause it is in) and draw its coming pauses, hesitations and noise
afresh. The point that minimises the mean distance to those samples, their geometric median,
is the best forecast for the tracking error's metric (a mean distance); the floor is the mean
distance from the operator's true position to it over the operator's episode, the steps the
tracking error averages. The forks know more than the local site (the operator's state, not
only its past), so the true floor of a controller that sees only the past is higher still,
and the remote is taken to sit on the forecast exactly, which no PD does; a forecast from
finitely many samples is a little worse than the exact one (``floor_half``, from half the
samples, shows how much).

Its counterpart from above is :func:`no_link_errors`: how closely a remote that hears nothing
from the link tracks (a point, or a path in time, fitted to other episodes of the operator). A
controller that tracks worse has made nothing of what the link told it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import pmdc
from pmdc.delays import parse_delay
from pmdc.envs.base import DEFAULT_CONTROL_PERIOD_MS, LocalRemoteEnv
from pmdc.experiments.evaluation import evaluation_seed
from pmdc.validation import check_integer, check_seed


def geometric_median(
    points: np.ndarray, iterations: int = 100, tolerance: float = 1e-9
) -> np.ndarray:
    """The point with the least mean Euclidean distance to ``points`` (``(n, d)``), by Weiszfeld.

    Starts from the mean and re-weights each point by the inverse of its distance; a point the
    estimate lands on is given a tiny distance instead of an infinite weight.
    """
    points = np.asarray(points, dtype=np.float64)
    estimate = points.mean(axis=0)
    for _ in range(iterations):
        distances = np.maximum(np.linalg.norm(points - estimate, axis=1), 1e-12)
        weights = 1.0 / distances
        moved = weights @ points / weights.sum()
        if np.linalg.norm(moved - estimate) < tolerance:
            return moved
        estimate = moved
    return estimate


def no_link_errors(positions: np.ndarray, operating: np.ndarray) -> dict[str, np.ndarray]:
    """The tracking error (m) of each group of episodes under a remote that ignores the link.

    ``positions`` are the operator's hand, ``(groups, episodes, steps, 3)`` (a group: one seed's
    evaluation episodes); ``operating`` marks the steps the tracking error averages,
    ``(groups, episodes, steps)``. Each group is scored on a remote fitted to the other groups'
    episodes, the best it could do knowing only the operator's habits and the clock: ``point``
    holds it on the geometric median of all their positions, ``path`` at each step on the
    geometric median of their positions at that step (``point`` where none operates then).
    Returns each's mean distance to the operator per group, ``(groups,)``.

    Raises:
        ValueError: for fewer than 2 groups, or shapes that do not match.
    """
    positions, operating = np.asarray(positions, dtype=np.float64), np.asarray(operating, bool)
    if positions.ndim != 4 or positions.shape[-1] != 3 or positions.shape[0] < 2:
        raise ValueError(
            f"positions must be (groups >= 2, episodes, steps, 3), got shape {positions.shape}"
        )
    if operating.shape != positions.shape[:-1]:
        raise ValueError(
            f"operating must have shape {positions.shape[:-1]} (positions' without the last "
            f"axis), got {operating.shape}"
        )
    errors: dict[str, list[float]] = {"point": [], "path": []}
    for group in range(positions.shape[0]):
        others = np.delete(positions, group, axis=0).reshape(-1, *positions.shape[2:])
        others_operating = np.delete(operating, group, axis=0).reshape(-1, positions.shape[2])
        point = geometric_median(others[others_operating])
        path = np.array(
            [
                geometric_median(others[others_operating[:, step], step])
                if others_operating[:, step].any()
                else point
                for step in range(positions.shape[2])
            ]
        )
        scored = operating[group]
        for name, target in (("point", point), ("path", path)):
            distance = np.linalg.norm(positions[group] - target, axis=-1)
            errors[name].append(float(distance[scored].mean()))
    return {name: np.array(values) for name, values in errors.items()}


@dataclass(frozen=True)
class ForesightFloor:
    """The foresight floor of one delay, per evaluation episode and scored step.

    Attributes:
        delay: the delay preset.
        horizon: ``d_min + 1``, steps from the newest usable information to a scored step.
        errors: the operator's distance to the best forecast (m), ``(episodes, steps)``, over
            the operator's episode.
        errors_half: the same with the forecast from the first half of the samples.
        held: the operator's distance to where it was at the information time (m): the lag a
            remote that sat on the newest usable position would have.
        local_positions: the operator's hand at every scored step (m), ``(episodes, steps, 3)``:
            the same as an evaluation's ``local_positions`` of those episodes, which a check may
            compare.
        samples: futures sampled per time.
    """

    delay: str
    horizon: int
    errors: np.ndarray
    errors_half: np.ndarray
    held: np.ndarray
    local_positions: np.ndarray
    samples: int

    @property
    def floor(self) -> float:
        """The mean over episodes and steps (m)."""
        return float(self.errors.mean())

    @property
    def floor_half(self) -> float:
        """The floor with half the samples (m): above :attr:`floor` by about its bias."""
        return float(self.errors_half.mean())

    def as_dict(self) -> dict[str, Any]:
        """The figures, in millimetres, with each episode's floor."""
        return {
            "delay": self.delay,
            "horizon": self.horizon,
            "samples": self.samples,
            "floor_mm": 1000 * self.floor,
            "floor_half_samples_mm": 1000 * self.floor_half,
            "held_mm": 1000 * float(self.held.mean()),
            "episode_floors_mm": (1000 * self.errors.mean(axis=1)).tolist(),
        }


def foresight_floor(
    env_id: str = "pmdc/LocalRemotePush-v0",
    delay: str = "teleop-90-130",
    *,
    operator: str = "human",
    seed: int = 0,
    episodes: int = 10,
    samples: int = 32,
    control_period_ms: float = DEFAULT_CONTROL_PERIOD_MS,
) -> ForesightFloor:
    """Estimate the foresight floor on the held-out evaluation episodes of ``seed``.

    The episodes are those every run of the seed is evaluated on (:func:`evaluation_seed`); the
    remote is left on its initial command, since the local site does not depend on it.

    Raises:
        ValueError: for a delay outside the teleoperation layout, an unknown environment or
            counts below 1, before any step runs.
    """
    spec = parse_delay(delay)
    if spec.layout != "teleop":
        raise ValueError(
            f"delay must be in the teleoperation layout (the operator's command on the link), "
            f"got {delay!r}"
        )
    if env_id not in pmdc.ENV_IDS:
        raise ValueError(f"env_id must be one of {list(pmdc.ENV_IDS)}, got {env_id!r}")
    check_seed("seed", seed)
    check_integer("episodes", episodes, minimum=1)
    check_integer("samples", samples, minimum=2)
    action_delay, _ = spec.distributions(control_period_ms)
    shortest = action_delay.min_steps
    system = gym.make(
        env_id, layout="teleop", operator=operator, control_period_ms=control_period_ms
    ).unwrapped
    assert isinstance(system, LocalRemoteEnv)
    rng = np.random.default_rng([seed, 7])
    rows = []
    try:
        for episode in range(episodes):
            rows.append(_episode(system, evaluation_seed(seed, episode), shortest, samples, rng))
    finally:
        system.close()
    errors, errors_half, held, positions = (np.array(part) for part in zip(*rows, strict=True))
    return ForesightFloor(spec.text, shortest + 1, errors, errors_half, held, positions, samples)


def _episode(
    system: LocalRemoteEnv, reset_seed: int, shortest: int, samples: int, rng: np.random.Generator
) -> tuple[np.ndarray, ...]:
    """One episode's distances to the best forecast (all samples, half) and to the held position."""
    system.reset(seed=reset_seed)
    command = system.initial_command
    steps = system.episode_steps
    forecasts, held_at = np.empty((steps, 3)), np.empty((steps, 3))
    forecasts_half = np.empty((steps, 3))
    positions = np.empty((steps, 3))
    for time in range(steps):
        # Time `time` is the information time of the step scored at `time + shortest + 1`, and
        # at the start of the step scored at every earlier step.
        scored = range(shortest + 1) if time == 0 else [time + shortest]
        scored = [step for step in scored if step < steps]
        if scored:
            futures = system.operator_futures(scored[-1] - time + 1, samples, rng)
            now = system.local_state()[0]
            for step in scored:
                ahead = futures[:, step - time]
                forecasts[step] = geometric_median(ahead)
                forecasts_half[step] = geometric_median(ahead[: samples // 2])
                held_at[step] = now
        system.step(command)
        positions[time] = system.local_state()[0]
    distance = [np.linalg.norm(positions - point, axis=1) for point in (forecasts, forecasts_half)]
    return distance[0], distance[1], np.linalg.norm(positions - held_at, axis=1), positions
