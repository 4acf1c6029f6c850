"""The predictive PD's reference row: the model-based classical controller, run as a sweep's row.

Issue 18's control for whether reinforcement learning adds anything over the predictor
(:class:`pmdc.correction.PredictivePD`: fixed gains, and as each packet's setpoint PMDC's
predicted operator position for when the packet lands). Behind the playout buffer, so that the
forward delay is constant, per seed:

1. PMDC's ensemble learns online for ``learn_steps`` agent steps, on the learned runs' kind of
   training episodes, behind predictive PDs whose gains are drawn per episode from the grid and
   whose setpoint offset carries Gaussian noise (``offset_noise`` of the bound), so that its
   data covers the gains it is tuned over;
2. frozen, it is tuned as the classical rows are, on the same tuning episodes: the gains on the
   grid with no lead, then the lead on ``lead_grid`` at those gains;
3. it is evaluated on the seed's held-out episodes, those every run of the seed is evaluated on.

A run directory gets ``config.json``, ``evaluation.npz``, the ensemble (``ensemble.pt``) and,
last, ``summary.json``, as a fixed-gain row's does. It does not checkpoint: a run killed starts
over (about 9 minutes of one core on FetchPush, measured in the teleop grid).
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

import pmdc
from pmdc.correction import PredictiveDelayCorrection, PredictivePD
from pmdc.delays import parse_delay
from pmdc.envs.pd import GainBounds
from pmdc.experiments.baseline import KD_GRID, KP_GRID, reference_directory, run_episodes
from pmdc.experiments.evaluation import episode_seed, evaluate
from pmdc.experiments.rundir import (
    EVALUATION,
    SUMMARY,
    atomic_path,
    atomic_write_json,
    cpu_model,
    read_json,
)
from pmdc.experiments.settings import PMDCConfig, SystemConfig
from pmdc.learning.dynamics import EnsembleDynamics
from pmdc.learning.nets import fast_cpu_settings
from pmdc.make import check_method_delay
from pmdc.validation import check_integer, check_seed

#: The row's name in a sweep and its ``config.json``'s method.
ROW = "pd-predictive"
#: The trained ensemble's state in the run directory (to replay the row: :func:`replay`).
ENSEMBLE = "ensemble.pt"
#: The leads tried (control periods along the predicted velocity). ``benchmarks/
#: teleop_predictive_pd.py`` tried 0-8 and chose 8 at two presets; with low gains (a slow
#: remote) the tuned lead was 24 at 170-210 and 250-290 ms, so the grid goes on to 48.
LEAD_GRID = (0.0, 2.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0, 32.0, 48.0)


@dataclass(frozen=True, kw_only=True)
class PredictivePDRunConfig:
    """The predictive PD's row of a sweep: its ensemble learnt, its gains and lead tuned.

    Attributes:
        delay: a delay in the teleoperation layout.
        seed: the run's seed.
        env_id: the local-remote system.
        kp_grid: the Kp values tried.
        kd_grid: the Kd values tried.
        lead_grid: the leads tried at the best gains (control periods, >= 0).
        tuning_episodes: episodes per grid point.
        eval_episodes: held-out evaluation episodes.
        learn_steps: agent steps the ensemble learns for.
        offset_noise: the exploring offset's standard deviation, a share of the bound.
        env: the system's settings; the row itself sets ``command="gains+setpoint"`` and
            ``controller="buffer"``.
        pmdc: the ensemble's settings and training schedule (those of a learned PMDC run).
    """

    delay: str = "teleop-90-130"
    seed: int = 0
    env_id: str = "pmdc/LocalRemotePush-v0"
    kp_grid: tuple[float, ...] = KP_GRID
    kd_grid: tuple[float, ...] = KD_GRID
    lead_grid: tuple[float, ...] = LEAD_GRID
    tuning_episodes: int = 5
    eval_episodes: int = 10
    learn_steps: int = 20_000
    offset_noise: float = 0.1
    env: SystemConfig = field(default_factory=SystemConfig)
    pmdc: PMDCConfig = field(default_factory=PMDCConfig)

    def __post_init__(self) -> None:
        check_buffered_row(self, "a predictive PD", ("learn_steps",), ("lead_grid",))
        if any(not (0 <= lead < float("inf")) for lead in self.lead_grid):
            raise ValueError(f"lead_grid must hold numbers >= 0, got {list(self.lead_grid)}")
        if not 0 <= self.offset_noise < float("inf"):
            raise ValueError(f"offset_noise must be a number >= 0, got {self.offset_noise!r}")

    def as_dict(self) -> dict[str, Any]:
        """The resolved configuration, as ``config.json`` stores it (``method`` is the row's)."""
        return {"method": ROW, **dataclasses.asdict(self)}


def check_buffered_row(
    config: Any,
    what: str,
    counts: Sequence[str] = (),
    grids: Sequence[str] = (),
    *,
    controller: str = "buffer",
) -> None:
    """Check and complete a buffered model-based row's settings, before anything runs.

    The checks the predictive and the forecast PD's rows share: a delay in the teleoperation
    layout whose forward link a playout buffer makes constant, a known system, a seed, the
    episode counts and ``counts`` at least 1, the gain grids and ``grids`` non-empty, every gain
    pair within the bounds. The delay's text replaces its name, and the system's settings get
    ``command="gains+setpoint"`` and the remote's rule ``controller`` (the buffer's unless a
    row says otherwise: the unbuffered forecast PD's is ``"hold"``).

    Raises:
        ValueError: naming the setting, its value and what is allowed.
    """
    spec = parse_delay(config.delay)
    if spec.layout != "teleop":
        raise ValueError(
            f"delay must be in the teleoperation layout for {what} (its setpoint crosses the "
            f"link), got {config.delay!r}"
        )
    check_method_delay("pmdc", spec, config.env.control_period_ms, "buffer")
    object.__setattr__(config, "delay", spec.text)
    env = dataclasses.replace(config.env, command="gains+setpoint", controller=controller)
    object.__setattr__(config, "env", env)
    if config.env_id not in pmdc.ENV_IDS:
        raise ValueError(f"env_id must be one of {list(pmdc.ENV_IDS)}, got {config.env_id!r}")
    check_seed("seed", config.seed)
    for name in ("tuning_episodes", "eval_episodes", *counts):
        check_integer(name, getattr(config, name), minimum=1)
    for name in ("kp_grid", "kd_grid", *grids):
        if not getattr(config, name):
            raise ValueError(f"{name} must be non-empty, got {list(getattr(config, name))}")
    bounds = GainBounds()  # both systems' bounds
    for kp in config.kp_grid:
        for kd in config.kd_grid:
            bounds.action_from_gains(kp, kd)


def run_predictive_pd(config: PredictivePDRunConfig, out: str | os.PathLike[str]) -> dict[str, Any]:
    """Learn, tune and evaluate ``config`` into the run directory ``out``; returns the summary.

    Raises:
        ValueError: for a directory that holds another run, before any step runs.
    """
    fast_cpu_settings()
    env = _make_env(config)
    try:
        with reference_directory(config.as_dict(), out) as directory:
            start = time.perf_counter()
            losses = _learn(env, config)
            env.learn = False
            tuned = _tune(env, config)
            policy = PredictivePD(env, tuned["kp"], tuned["kd"], tuned["lead_steps"])
            figures = {
                "learn_steps": config.learn_steps,
                **tuned,
                "model_loss": float(np.mean(losses[-20:])) if losses else float("nan"),
            }
            weights = (ENSEMBLE, _ensemble(env).state_dict())
            return finish_model_row(directory, env, policy, config, weights, start, figures)
    finally:
        env.close()


def finish_model_row(
    directory: Path,
    env: Any,
    policy: Callable[[np.ndarray], np.ndarray],
    config: Any,
    weights: tuple[str, dict[str, Any]],
    start: float,
    figures: dict[str, Any],
) -> dict[str, Any]:
    """Evaluate a tuned model-based row and write its files; its summary.

    The predictive and the forecast PD's rows end alike: the policy is evaluated on the seed's
    held-out episodes (``evaluation.npz``), the model's weights are saved (``weights``: the
    file's name and the state), and ``summary.json`` is written last with ``figures``, the
    wall time since ``start`` and the evaluation's figures.
    """
    evaluation = evaluate(env, policy, config.eval_episodes, config.seed)
    evaluation.save(directory / EVALUATION)
    name, state = weights
    with atomic_path(directory / name) as temporary:
        torch.save(state, temporary)
    summary = {
        "steps": 0,
        "wall_time": time.perf_counter() - start,
        "cpu": cpu_model(),
        **figures,
        **evaluation.summary(),
    }
    atomic_write_json(directory / SUMMARY, summary)
    return summary


def replay(
    config: PredictivePDRunConfig, run: str | os.PathLike[str], **env_kwargs: Any
) -> tuple[PredictiveDelayCorrection, PredictivePD]:
    """A finished row's environment, its ensemble loaded and frozen, and its tuned policy.

    ``env_kwargs`` go to :func:`pmdc.make_env` (``render_mode="rgb_array"``, say), to replay
    the row's episodes.

    Raises:
        ValueError: if ``run`` lacks the row's ``summary.json`` or ``ensemble.pt``.
    """
    missing = [name for name in (SUMMARY, ENSEMBLE) if not (Path(run) / name).is_file()]
    if missing:
        raise ValueError(
            f"run {str(run)!r} is not a finished predictive PD row (it lacks {', '.join(missing)})"
        )
    summary = read_json(Path(run) / SUMMARY)
    env = _make_env(config, **env_kwargs)
    # A published row keeps the ensemble's predicting state only (pmdc.experiments.publish).
    _ensemble(env).load_predicting_state(torch.load(Path(run) / ENSEMBLE, weights_only=False))
    env.learn = False
    return env, PredictivePD(env, summary["kp"], summary["kd"], summary["lead_steps"])


def _make_env(config: PredictivePDRunConfig, **env_kwargs: Any) -> PredictiveDelayCorrection:
    env = pmdc.make_env(
        config.env_id,
        delay=config.delay,
        method="pmdc",
        seed=config.seed,
        pmdc_kwargs=config.pmdc.kwargs(),
        **env_kwargs,
        **config.env.kwargs(),
    )
    assert isinstance(env, PredictiveDelayCorrection)
    return env


def _ensemble(env: PredictiveDelayCorrection) -> EnsembleDynamics:
    model = env.model
    assert isinstance(model, EnsembleDynamics)
    return model


def tune_gains_then(
    error: Callable[[float, float, float], float],
    kp_grid: Sequence[float],
    kd_grid: Sequence[float],
    first: float,
    grid: Sequence[float],
) -> tuple[list[list[float]], list[list[float]]]:
    """The gains on their grid at ``first``, then the setting on ``grid`` at the best gains.

    ``error(kp, kd, setting)`` is a tracking error to minimise. Returns every point tried, as
    ``[kp, kd, error]`` and ``[setting, error]`` rows; the best of each is its minimum.
    """
    gains = [[kp, kd, error(kp, kd, first)] for kp in kp_grid for kd in kd_grid]
    kp, kd, _ = min(gains, key=lambda point: point[2])
    return gains, [[value, error(kp, kd, value)] for value in grid]


def _tune(env: Any, config: PredictivePDRunConfig) -> dict[str, Any]:
    """The gains on the grid with no lead, then the lead at those gains (lowest tracking error).

    On the tuning episodes of the seed's classical rows, so that every row is tuned alike. Every
    point's error is kept (``gains_tuning``: ``[kp, kd, m]``; ``lead_tuning``: ``[lead, m]``):
    how much the gains matter once the setpoint is predicted.
    """

    def error(kp: float, kd: float, lead: float) -> float:
        policy = PredictivePD(env, kp, kd, lead)
        seed = config.seed * config.tuning_episodes
        return run_episodes(env, policy, config.tuning_episodes, seed).mean_error

    gains, leads = tune_gains_then(error, config.kp_grid, config.kd_grid, 0.0, config.lead_grid)
    kp, kd, without_lead = min(gains, key=lambda point: point[2])
    lead, tuning = min(leads, key=lambda point: point[1])
    return {
        "kp": kp,
        "kd": kd,
        "lead_steps": lead,
        "tuning_error": tuning,
        "tuning_error_without_lead": without_lead,
        "gains_tuning": gains,
        "lead_tuning": leads,
    }


def _learn(env: Any, config: PredictivePDRunConfig) -> list[float]:
    """Train the ensemble online behind noisy predictive PDs; its loss at each episode's end.

    The summary's ``model_loss`` is the mean over the last 20 episodes.
    """
    rng = np.random.default_rng([config.seed, 1])
    losses, step, episode = [], 0, 0
    while step < config.learn_steps:
        kp, kd = float(rng.choice(config.kp_grid)), float(rng.choice(config.kd_grid))
        policy = PredictivePD(env, kp, kd)
        observation, _ = env.reset(seed=episode_seed(config.seed, episode))
        episode, done, info = episode + 1, False, {}
        while not done:
            action = policy(observation)
            noise = rng.normal(0.0, config.offset_noise, 3)
            action[2:] = np.clip(action[2:] + noise, -1.0, 1.0)
            observation, _, terminated, truncated, info = env.step(action)
            step, done = step + 1, terminated or truncated
        if "model_loss" in info:
            losses.append(float(info["model_loss"]))
    return losses
