"""The classical baseline: a PD controller with fixed gains, evaluated and grid-tuned.

The paper has no such row; it is what the learned, adaptive gains must beat. Under a delay
preset the gains travel through the channel like any agent's action, so until the first one
arrives the remote site applies the channel's initial action (zeros: mid-range gains). The
tracking error is measured at the environment, every environment step of the operator's
episode (the settling steps after it count only for the remote's success). In the teleoperation
layout the system's ``controller`` (:mod:`pmdc.envs.teleop`) is the classical rule whose gains
are tuned: ``env_kwargs={"controller": "buffer"}``, say.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import pmdc
from pmdc.delays import parse_delay
from pmdc.envs.base import LocalRemoteEnv
from pmdc.experiments.evaluation import evaluate
from pmdc.experiments.rundir import (
    CONFIG,
    EVALUATION,
    SUMMARY,
    atomic_write_json,
    checked_directory,
    cpu_model,
    exclusive,
    read_json,
    remove_temporaries,
)
from pmdc.experiments.settings import SystemConfig
from pmdc.make import make_env
from pmdc.validation import check_integer, check_seed

#: The default tuning grid: Kp 5, 10, ..., 60 and Kd 0, 1.25, ..., 5 (inside the default bounds).
KP_GRID = tuple(float(kp) for kp in np.linspace(5, 60, 12))
KD_GRID = (0.0, 1.25, 2.5, 3.75, 5.0)


@dataclass(frozen=True, kw_only=True)
class TrackingResult:
    """Per-step tracking error of a fixed-gain PD controller over several episodes.

    Attributes:
        kp: proportional gain.
        kd: derivative gain.
        episodes: number of episodes.
        mean_error: mean per-step tracking error ``||x_R - x_L||`` (m) against the operator's
            current position, over the operator's episode; the reward is its negative.
        std_error: standard deviation of the per-step tracking error (m).
        operator_success: fraction of episodes whose operator succeeded at the final step.
        setpoint_error: mean per-step ``||x_R - setpoint||`` (m) over the operator's episode,
            against the setpoint the remote held: what the controller leaves of the lag.
        remote_success: fraction of episodes whose remote had done its own task (its block at
            its goal) at the final step, after the settling steps.
    """

    kp: float
    kd: float
    episodes: int
    mean_error: float
    std_error: float
    operator_success: float
    setpoint_error: float
    remote_success: float


def _make_env(
    env_id: str, delay: str, env_kwargs: dict[str, Any] | None
) -> tuple[gym.Env[Any, Any], LocalRemoteEnv]:
    if env_id not in pmdc.ENV_IDS:
        raise ValueError(f"env must be one of {list(pmdc.ENV_IDS)}, got {env_id!r}")
    env = make_env(env_id, delay=delay, method="sac", **(env_kwargs or {}))
    system = env.unwrapped
    assert isinstance(system, LocalRemoteEnv)
    return env, system


def run_episodes(
    env: gym.Env[Any, Any],
    policy: Callable[[np.ndarray], np.ndarray],
    episodes: int,
    seed: int,
) -> TrackingResult:
    """Run ``policy`` for ``episodes`` episodes (reset seeds ``seed, seed + 1, ...``).

    Measured at the environment, whatever the policy sees: the per-step tracking error and
    setpoint error over the operator's episode, the operator's and the remote's success at each
    episode's last step, and the gains the remote PD applied (their means over all steps, the
    fixed gains for a fixed-gain policy).
    """
    errors, setpoint_errors, successes, remote_successes, gains = [], [], [], [], []
    for episode in range(episodes):
        observation, _ = env.reset(seed=seed + episode)
        done, last = False, dict[str, Any]()
        while not done:
            observation, _, terminated, truncated, info = env.step(policy(observation))
            done = terminated or truncated
            if "environment_info" in info:  # the channel's view of the environment's own step
                last = info["environment_info"]
                gains.append((last["kp"], last["kd"]))
                if not last["settling"]:
                    errors.append(last["tracking_error"])
                    setpoint_errors.append(last["setpoint_error"])
        successes.append(last["operator_success"])
        remote_successes.append(last["remote_success"])
    kp, kd = np.mean(gains, axis=0)
    return TrackingResult(
        kp=float(kp),
        kd=float(kd),
        episodes=episodes,
        mean_error=float(np.mean(errors)),
        std_error=float(np.std(errors)),
        operator_success=float(np.mean(successes)),
        setpoint_error=float(np.mean(setpoint_errors)),
        remote_success=float(np.mean(remote_successes)),
    )


def _run_episodes(
    env: gym.Env[Any, Any], system: LocalRemoteEnv, kp: float, kd: float, episodes: int, seed: int
) -> TrackingResult:
    action = system.gain_bounds.action_from_gains(kp, kd)
    result = run_episodes(env, lambda _: action, episodes, seed)
    # The gains as asked for (the channel's initial action applies before they arrive).
    return dataclasses.replace(result, kp=float(kp), kd=float(kd))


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
            environment's bounds, ``episodes < 1`` or ``seed < 0``, before any episode runs.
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
            the environment's bounds, ``episodes < 1`` or ``seed < 0``, before any episode runs.
    """
    check_integer("episodes", episodes, minimum=1)
    check_seed("seed", seed)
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


@dataclass(frozen=True, kw_only=True)
class FixedGainRunConfig:
    """The fixed-gain reference row of a sweep: gains grid-tuned under ``delay``, then evaluated.

    Tuning runs ``tuning_episodes`` episodes per grid point (reset seeds from
    ``seed * tuning_episodes`` on, so no two seeds share one);
    the best gains are evaluated on the held-out episodes every learned run of ``seed`` is
    evaluated on (:func:`pmdc.experiments.evaluation.evaluation_seed`), so Table II compares
    like with like.

    Attributes:
        delay: a delay preset; the gains travel through it as an agent's would.
        seed: the run's seed.
        env_id: the local-remote system.
        kp_grid: the Kp values tried.
        kd_grid: the Kd values tried.
        tuning_episodes: episodes per grid point.
        eval_episodes: held-out evaluation episodes.
        env: the system's settings.
    """

    delay: str = "none"
    seed: int = 0
    env_id: str = "pmdc/LocalRemotePush-v0"
    kp_grid: tuple[float, ...] = KP_GRID
    kd_grid: tuple[float, ...] = KD_GRID
    tuning_episodes: int = 5
    eval_episodes: int = 10
    env: SystemConfig = field(default_factory=SystemConfig)

    def __post_init__(self) -> None:
        spec = parse_delay(self.delay)
        spec.distributions(self.env.control_period_ms)
        object.__setattr__(self, "delay", spec.text)
        if self.env_id not in pmdc.ENV_IDS:
            raise ValueError(f"env_id must be one of {list(pmdc.ENV_IDS)}, got {self.env_id!r}")
        if self.env.command != "gains":
            raise ValueError(
                f"env.command must be 'gains' for a fixed-gain PD (its action is the gains "
                f"alone), got {self.env.command!r}"
            )
        check_seed("seed", self.seed)
        for name in ("tuning_episodes", "eval_episodes"):
            check_integer(name, getattr(self, name), minimum=1)

    def as_dict(self) -> dict[str, Any]:
        """The resolved configuration, as ``config.json`` stores it (``method`` is ``"pd"``).

        The system's settings appear only where they differ from the defaults, so the files of
        runs made before they could be set still describe their runs.
        """
        saved = {"method": "pd", **dataclasses.asdict(self)}
        if not self.env.kwargs():
            del saved["env"]
        return saved


def run_fixed_gains(config: FixedGainRunConfig, out: str | os.PathLike[str]) -> dict[str, Any]:
    """Tune and evaluate ``config`` into the run directory ``out``; returns the summary.

    The directory gets ``config.json``, ``evaluation.npz`` and, last, ``summary.json``, as a
    learned run's does. A directory that holds another configuration is refused.

    Raises:
        ValueError: for a directory that holds another run, or gains outside the bounds,
            before any episode runs.
    """
    with reference_directory(config.as_dict(), out) as directory:
        return _tune_and_evaluate(config, directory)


@contextmanager
def reference_directory(config: dict[str, Any], out: str | os.PathLike[str]) -> Iterator[Path]:
    """The run directory of a reference row (no checkpoints), held while the block runs.

    A directory that holds another configuration is refused; one killed before its
    ``summary.json`` is done over. The configuration is written first.

    Raises:
        ValueError: for a directory that holds a different run, or one another process holds.
    """
    out = checked_directory("out", out)
    wanted = json.loads(json.dumps(config))  # tuples as JSON lists
    if (out / CONFIG).exists() and read_json(out / CONFIG) != wanted:
        raise ValueError(f"out {str(out)!r} already holds a different run")
    out.mkdir(parents=True, exist_ok=True)
    with exclusive(out):
        remove_temporaries(out)
        atomic_write_json(out / CONFIG, wanted)
        yield out


def _tune_and_evaluate(config: FixedGainRunConfig, out: Path) -> dict[str, Any]:
    """The work of :func:`run_fixed_gains`, in a directory it holds."""
    start = time.perf_counter()
    best = tune_fixed_gains(
        config.env_id,
        config.kp_grid,
        config.kd_grid,
        episodes=config.tuning_episodes,
        seed=config.seed * config.tuning_episodes,  # disjoint tuning episodes for each seed
        delay=config.delay,
        env_kwargs=config.env.kwargs(),
    )[0]
    env, system = _make_env(config.env_id, config.delay, config.env.kwargs())
    action = system.gain_bounds.action_from_gains(best.kp, best.kd)
    try:
        evaluation = evaluate(env, lambda _: action, config.eval_episodes, config.seed)
    finally:
        env.close()
    evaluation.save(out / EVALUATION)
    summary = {
        "steps": 0,
        "wall_time": time.perf_counter() - start,
        "cpu": cpu_model(),
        "kp": best.kp,
        "kd": best.kd,
        "tuning_error": best.mean_error,
        **evaluation.summary(),
    }
    atomic_write_json(out / SUMMARY, summary)
    return summary
