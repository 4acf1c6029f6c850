"""The forecast PD's reference rows: a directly learnt forecast of the operator as the setpoint.

:class:`pmdc.correction.ForecastPD` run as a sweep's row, as the predictive PD's row runs
(:mod:`pmdc.experiments.predictive`): behind the playout buffer (``pd-forecast``,
:class:`ForecastPDRunConfig`), or with none, the remote holding the newest packet that has
arrived (``pd-forecast-hold``, :class:`UnbufferedForecastPDRunConfig`). Per seed:

1. the local site records ``record_episodes`` operator episodes (the learned runs' training
   episodes; 222 of 90 steps are the 20,000 agent steps the predictive row's ensemble learns
   from) and fits an :class:`~pmdc.correction.OperatorForecaster` for every horizon up to the
   landing's ``alpha + 1`` plus ``extra_horizon``;
2. the gains are tuned on the grid at the landing's horizon, then about a dozen horizons
   (:func:`~pmdc.correction.forecast.horizons_to_try`) at those gains, on the classical rows'
   tuning episodes;
3. it is evaluated on the seed's held-out episodes.

A run directory gets ``config.json``, ``evaluation.npz``, the forecaster (``forecaster.pt``)
and, last, ``summary.json``. It does not checkpoint: a run killed starts over.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch

import pmdc
from pmdc.correction.forecast import (
    ForecastPD,
    OperatorForecaster,
    horizons_to_try,
    record_operator,
)
from pmdc.delays import parse_delay
from pmdc.delays.channel import constant_delay_steps
from pmdc.envs.base import LocalRemoteEnv
from pmdc.experiments.baseline import KD_GRID, KP_GRID, reference_directory, run_episodes
from pmdc.experiments.evaluation import episode_seed
from pmdc.experiments.predictive import check_buffered_row, finish_model_row, tune_gains_then
from pmdc.experiments.rundir import SUMMARY, is_finished, read_json
from pmdc.experiments.settings import SystemConfig
from pmdc.learning.nets import fast_cpu_settings
from pmdc.validation import check_integer

if TYPE_CHECKING:  # the grids import this module's row configurations
    from pmdc.experiments.grids import Grid

#: The buffered row's name in a sweep and its ``config.json``'s method.
ROW = "pd-forecast"
#: The unbuffered row's.
UNBUFFERED_ROW = "pd-forecast-hold"
#: The fitted forecaster's state in the run directory (to replay the row: :func:`replay`).
FORECASTER = "forecaster.pt"


@dataclass(frozen=True, kw_only=True)
class ForecastPDRunConfig:
    """The forecast PD's row of a sweep: its forecaster fitted, its gains and horizon tuned.

    Attributes:
        delay: a delay in the teleoperation layout.
        seed: the run's seed.
        env_id: the local-remote system.
        kp_grid: the Kp values tried.
        kd_grid: the Kd values tried.
        tuning_episodes: episodes per grid point.
        eval_episodes: held-out evaluation episodes.
        record_episodes: operator episodes recorded to fit the forecaster.
        gradient_steps: the forecaster's gradient steps.
        extra_horizon: horizons forecast past the landing's (steps, >= 0).
        env: the system's settings; the row itself sets ``command="gains+setpoint"``,
            ``controller`` (the class's: ``"buffer"`` here) and ``observation="scene"`` (the
            forecaster reads the scene).
    """

    #: The row's name in a sweep and its ``config.json``'s method.
    row: ClassVar[str] = ROW
    #: The remote's rule for the packets that arrive (:data:`~pmdc.envs.teleop.CONTROLLERS`).
    controller: ClassVar[str] = "buffer"

    delay: str = "teleop-90-130"
    seed: int = 0
    env_id: str = "pmdc/LocalRemotePush-v0"
    kp_grid: tuple[float, ...] = KP_GRID
    kd_grid: tuple[float, ...] = KD_GRID
    tuning_episodes: int = 5
    eval_episodes: int = 10
    record_episodes: int = 222
    gradient_steps: int = 6000
    extra_horizon: int = 8
    env: SystemConfig = field(default_factory=SystemConfig)

    def __post_init__(self) -> None:
        counts = ("record_episodes", "gradient_steps")
        check_buffered_row(self, "a forecast PD", counts, controller=self.controller)
        check_integer("extra_horizon", self.extra_horizon, minimum=0)
        system = dataclasses.replace(self.env, observation="scene")
        object.__setattr__(self, "env", system)

    @property
    def alpha(self) -> int:
        """The steps a packet takes behind the playout buffer: the forward link's largest.

        The landing's horizon ``alpha + 1`` is where the gains are tuned, with or without the
        buffer: the furthest a packet can land.
        """
        spec = parse_delay(self.delay)
        action, _ = spec.distributions(self.env.control_period_ms)
        steps = constant_delay_steps(action, spec.action_loss, playout=True)
        assert steps is not None  # check_buffered_row refused a lossy forward link
        return steps

    def as_dict(self) -> dict[str, Any]:
        """The resolved configuration, as ``config.json`` stores it (``method`` is the row's)."""
        return {"method": self.row, **dataclasses.asdict(self)}


@dataclass(frozen=True, kw_only=True)
class UnbufferedForecastPDRunConfig(ForecastPDRunConfig):
    """The forecast PD's row with no playout buffer: the remote holds the newest packet.

    Behind the buffer every packet lands ``alpha`` steps after it left, the forward link's
    largest delay. Without it a packet lands as soon as it arrives, and one overtaken by a
    younger packet is dropped (the channel's rule), so the packet the remote holds is mostly
    younger than that. The gains and the horizon are tuned as the buffered row's are (the
    horizon's tuning finds the packets' typical age); the forward link must still be one a
    buffer could make constant, which bounds the horizons to forecast.
    """

    row: ClassVar[str] = UNBUFFERED_ROW
    controller: ClassVar[str] = "hold"


def run_forecast_pd(config: ForecastPDRunConfig, out: str | os.PathLike[str]) -> dict[str, Any]:
    """Record, fit, tune and evaluate ``config`` into the run directory ``out``; the summary.

    Raises:
        ValueError: for a directory that holds another run, before any step runs.
    """
    fast_cpu_settings()
    env = make_row_env(config)
    try:
        with reference_directory(config.as_dict(), out) as directory:
            start = time.perf_counter()
            forecaster, losses = _fit(env, config)
            tuned = tune(env, forecaster, config)
            policy = ForecastPD(env, forecaster, tuned["kp"], tuned["kd"], tuned["horizon"])
            figures = {
                "record_episodes": config.record_episodes,
                **tuned,
                "forecaster_loss": float(np.mean(losses[-5:])),
            }
            weights = (FORECASTER, forecaster.state_dict())
            return finish_model_row(directory, env, policy, config, weights, start, figures)
    finally:
        env.close()


def replay(
    config: ForecastPDRunConfig, run: str | os.PathLike[str], **env_kwargs: Any
) -> tuple[Any, ForecastPD]:
    """A finished row's environment and its tuned policy, the forecaster loaded.

    ``env_kwargs`` go to :func:`pmdc.make_env` (``render_mode="rgb_array"``, say).

    Raises:
        ValueError: if ``run`` lacks the row's ``summary.json`` or ``forecaster.pt``.
    """
    missing = [name for name in (SUMMARY, FORECASTER) if not (Path(run) / name).is_file()]
    if missing:
        raise ValueError(
            f"run {str(run)!r} is not a finished forecast PD row (it lacks {', '.join(missing)})"
        )
    summary = read_json(Path(run) / SUMMARY)
    env = make_row_env(config, **env_kwargs)
    forecaster = _forecaster(env, config)
    forecaster.load_state_dict(torch.load(Path(run) / FORECASTER, weights_only=False))
    return env, ForecastPD(env, forecaster, summary["kp"], summary["kd"], summary["horizon"])


def finished_rows(
    grid: Grid, seeds: int, sweep: str | os.PathLike[str], row: str, delays: Sequence[str]
) -> list[tuple[str, ForecastPDRunConfig, Path]]:
    """A sweep's finished runs of the forecast PD's ``row`` at ``delays``, in the grid's order.

    ``grid`` and ``seeds`` are the sweep's (:func:`pmdc.experiments.sweep.load_sweep`); each
    run is given as its delay, its configuration and its directory under ``sweep``.

    Raises:
        ValueError: for a row that is not a forecast PD's or a delay the grid lacks.
    """
    if row not in (ROW, UNBUFFERED_ROW):
        raise ValueError(f"row must be {ROW!r} or {UNBUFFERED_ROW!r}, got {row!r}")
    unknown = [delay for delay in delays if delay not in grid.delays]
    if unknown:
        raise ValueError(f"delays must be among {list(grid.delays)}, got {unknown}")
    found = []
    for job in grid.jobs(seeds):
        method, delay, _ = job.name.split("/")
        run = Path(sweep) / job.name
        if method == row and delay in delays and is_finished(run):
            assert isinstance(job.config, ForecastPDRunConfig)
            found.append((delay, job.config, run))
    return found


def median_changes(changes: dict[str, list[float]], what: str) -> list[str]:
    """A line per delay of ``changes`` with any: its seeds' median relative change, in words.

    ``changes`` maps a delay to each seed's change (``-0.1``: 10% lower); ``what`` says what
    was set against what. What the forecast benchmarks print last.
    """
    return [
        f"{delay}: {len(change)} seeds, {what}: median change {100 * np.median(change):+.1f}%"
        for delay, change in changes.items()
        if change
    ]


def fit_and_tune(config: ForecastPDRunConfig) -> tuple[OperatorForecaster, dict[str, Any]]:
    """The row's forecaster fitted and its gains and horizon tuned, writing nothing.

    What :func:`run_forecast_pd` does before it evaluates (the same forecaster and settings):
    the base of a ``forecast-residual`` run (:mod:`pmdc.experiments.residual`).
    """
    fast_cpu_settings()
    env = make_row_env(config)
    try:
        forecaster, _ = _fit(env, config)
        return forecaster, tune(env, forecaster, config)
    finally:
        env.close()


def make_forecaster(config: ForecastPDRunConfig) -> OperatorForecaster:
    """An untrained forecaster of the row's shape (to load a fitted one's state into)."""
    env = make_row_env(config)
    try:
        return _forecaster(env, config)
    finally:
        env.close()


def make_row_env(config: ForecastPDRunConfig, **env_kwargs: Any) -> Any:
    """The row's system at its delay and seed; ``env_kwargs`` go to :func:`pmdc.make_env`."""
    return pmdc.make_env(
        config.env_id,
        delay=config.delay,
        method="sac",
        seed=config.seed,
        **env_kwargs,
        **config.env.kwargs(),
    )


def _forecaster(env: Any, config: ForecastPDRunConfig) -> OperatorForecaster:
    system: LocalRemoteEnv = env.unwrapped
    size = 6 + system.scene_size
    return OperatorForecaster(size, config.alpha + 1 + config.extra_horizon, seed=config.seed)


def _fit(env: Any, config: ForecastPDRunConfig) -> tuple[OperatorForecaster, list[float]]:
    """Record the operator on the learned runs' training episodes and fit the forecaster."""
    seeds = [episode_seed(config.seed, episode) for episode in range(config.record_episodes)]
    episodes = record_operator(env.unwrapped, seeds)
    forecaster = _forecaster(env, config)
    losses = forecaster.fit(episodes, gradient_steps=config.gradient_steps)
    return forecaster, losses


def tune(env: Any, forecaster: OperatorForecaster, config: ForecastPDRunConfig) -> dict[str, Any]:
    """The gains at the landing's horizon, then the horizon at those gains.

    On the classical rows' tuning episodes; every point's error is kept (``gains_tuning``:
    ``[kp, kd, m]``; ``horizon_tuning``: ``[horizon, m]``).
    """

    def error(kp: float, kd: float, horizon: float) -> float:
        policy = ForecastPD(env, forecaster, kp, kd, int(horizon))
        seed = config.seed * config.tuning_episodes
        return run_episodes(env, policy, config.tuning_episodes, seed).mean_error

    landing = config.alpha + 1
    horizons = horizons_to_try(config.alpha, config.extra_horizon)
    gains, tried = tune_gains_then(error, config.kp_grid, config.kd_grid, landing, horizons)
    kp, kd, at_landing = min(gains, key=lambda point: point[2])
    horizon, tuning = min(tried, key=lambda point: point[1])
    return {
        "kp": kp,
        "kd": kd,
        "horizon": int(horizon),
        "tuning_error": tuning,
        "tuning_error_at_landing": at_landing,
        "gains_tuning": gains,
        "horizon_tuning": tried,
    }
