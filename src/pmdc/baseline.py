"""The classical baseline: a PD controller with fixed gains, evaluated and grid-tuned.

The paper has no such row; it is what the learned, adaptive gains must beat. Under a delay
preset the gains travel through the channel like any agent's action, so until the first one
arrives the remote site applies the channel's initial action (zeros: mid-range gains). The
tracking error is measured at the environment, every environment step.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import pmdc
from pmdc.envs.base import LocalRemoteEnv
from pmdc.make import make_env
from pmdc.validation import check_integer


@dataclass(frozen=True, kw_only=True)
class TrackingResult:
    """Per-step tracking error of a fixed-gain PD controller over several episodes.

    Attributes:
        kp: proportional gain.
        kd: derivative gain.
        episodes: number of episodes.
        mean_error: mean per-step tracking error ``||x_R - x_L||`` (m); the reward is its negative.
        std_error: standard deviation of the per-step tracking error (m).
        operator_success: fraction of episodes whose operator succeeded at the final step.
    """

    kp: float
    kd: float
    episodes: int
    mean_error: float
    std_error: float
    operator_success: float


def _make_env(
    env_id: str, delay: str, env_kwargs: dict[str, Any] | None
) -> tuple[gym.Env[Any, Any], LocalRemoteEnv]:
    if env_id not in pmdc.ENV_IDS:
        raise ValueError(f"env must be one of {list(pmdc.ENV_IDS)}, got {env_id!r}")
    env = make_env(env_id, delay=delay, method="sac", **(env_kwargs or {}))
    system = env.unwrapped
    assert isinstance(system, LocalRemoteEnv)
    return env, system


def _run_episodes(
    env: gym.Env[Any, Any], system: LocalRemoteEnv, kp: float, kd: float, episodes: int, seed: int
) -> TrackingResult:
    action = system.gain_bounds.action_from_gains(kp, kd)
    errors, successes = [], []
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        done, last = False, dict[str, Any]()
        while not done:
            _, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            if "environment_info" in info:  # the channel's view of the environment's own step
                last = info["environment_info"]
                errors.append(last["tracking_error"])
        successes.append(last["operator_success"])
    return TrackingResult(
        kp=float(kp),
        kd=float(kd),
        episodes=episodes,
        mean_error=float(np.mean(errors)),
        std_error=float(np.std(errors)),
        operator_success=float(np.mean(successes)),
    )


def evaluate_fixed_gains(
    env_id: str,
    kp: float,
    kd: float,
    *,
    episodes: int = 10,
    seed: int = 0,
    delay: str = "none",
    env_kwargs: dict[str, Any] | None = None,
) -> TrackingResult:
    """Run ``episodes`` episodes (seeds ``seed, seed + 1, ...``) with constant gains.

    Raises:
        ValueError: for an unknown environment or delay preset, gains outside the
            environment's bounds or ``episodes < 1``, before any episode runs.
    """
    return tune_fixed_gains(
        env_id, [kp], [kd], episodes=episodes, seed=seed, delay=delay, env_kwargs=env_kwargs
    )[0]


def tune_fixed_gains(
    env_id: str,
    kp_grid: Sequence[float],
    kd_grid: Sequence[float],
    *,
    episodes: int = 5,
    seed: int = 0,
    delay: str = "none",
    env_kwargs: dict[str, Any] | None = None,
) -> list[TrackingResult]:
    """Grid-search the fixed gains; the results, best (lowest mean error) first.

    Every grid point is evaluated on the same seeds, so the comparison is paired.

    Raises:
        ValueError: for an unknown environment or delay preset, an empty grid, a gain outside
            the environment's bounds or ``episodes < 1``, before any episode runs.
    """
    check_integer("episodes", episodes, minimum=1)
    if len(kp_grid) == 0 or len(kd_grid) == 0:
        raise ValueError(
            f"kp_grid and kd_grid must be non-empty, got {list(kp_grid)} and {list(kd_grid)}"
        )
    env, system = _make_env(env_id, delay, env_kwargs)
    try:
        for kp in kp_grid:
            for kd in kd_grid:
                system.gain_bounds.action_from_gains(kp, kd)  # validate the whole grid first
        results = [
            _run_episodes(env, system, kp, kd, episodes, seed) for kp in kp_grid for kd in kd_grid
        ]
    finally:
        env.close()
    return sorted(results, key=lambda result: result.mean_error)
