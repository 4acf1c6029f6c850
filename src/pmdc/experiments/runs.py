"""A finished (or checkpointed) run, loaded in one call: its configuration, policy and ensemble.

Example:
    >>> import pmdc  # doctest: +SKIP
    >>> run = pmdc.load_run("runs/paper/pmdc/paper-90-130/seed-0")  # doctest: +SKIP
    >>> env = run.make_env(delay="paper-250-290")  # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from pmdc.delays import DelaySpec, parse_delay
from pmdc.experiments.grids import is_pd_row
from pmdc.experiments.residual import BASE, load_residual_base
from pmdc.experiments.rundir import CHECKPOINT, CONFIG, POLICY, SUMMARY, read_json
from pmdc.experiments.settings import PMDCConfig, SystemConfig
from pmdc.experiments.train import RunConfig, _load_checkpoint
from pmdc.learning.dynamics import DynamicsConfig, predicting_part
from pmdc.learning.sac import SAC, SACConfig
from pmdc.make import make_env


def config_from_dict(saved: dict[str, Any]) -> RunConfig:
    """The :class:`~pmdc.experiments.train.RunConfig` a ``config.json`` holds.

    Older files lack the ``env`` and ``pmdc`` sections: they get the defaults.

    Raises:
        ValueError: for a file that is not a learned run's configuration.
    """
    sections = {"env", "sac", "pmdc"}
    own = {f.name for f in dataclasses.fields(RunConfig)} - sections
    if not isinstance(saved, dict) or "method" not in saved or is_pd_row(str(saved["method"])):
        raise ValueError("the configuration is not a learned run's (a PD reference row?)")
    unknown = sorted(set(saved) - own - sections)
    if unknown:
        raise ValueError(f"the configuration has settings no run has: {', '.join(unknown)}")

    def tuples(values: dict[str, Any]) -> dict[str, Any]:
        return {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}

    pmdc_saved = dict(saved.get("pmdc", {}))
    dynamics = DynamicsConfig(**tuples(pmdc_saved.pop("dynamics", {})))
    return RunConfig(
        **{key: value for key, value in saved.items() if key in own},
        env=SystemConfig(**saved.get("env", {})),
        sac=SACConfig(**tuples(saved["sac"])) if "sac" in saved else None,  # type: ignore[arg-type]
        pmdc=PMDCConfig(**pmdc_saved, dynamics=dynamics),
    )


#: The parts of a checkpoint's agent that act: no critic, optimiser, replay or generator.
AGENT_POLICY = ("actor", "log_entropy_coefficient", "updates")


def policy_of(checkpoint: dict[str, Any]) -> dict[str, Any]:
    """A checkpoint cut to what acting needs: ``policy.pt``, a published run's.

    The actor, the entropy coefficient and PMDC's ensemble's predicting part: 0.3 of a
    FetchPush SAC run's 6.7 MB at 160,000 steps. It loads as a checkpoint does
    (:func:`load_run`), its critics NaN, so that a value read from them is NaN rather than an
    untrained network's: a run cannot be continued from it or its critic read, only evaluated,
    filmed and looked inside.
    """
    dynamics = checkpoint["dynamics"]
    return {
        **checkpoint,
        "agent": {key: checkpoint["agent"][key] for key in AGENT_POLICY},
        "dynamics": None if dynamics is None else predicting_part(dynamics),
    }


@dataclass
class TrainedRun:
    """What :func:`load_run` returns.

    Attributes:
        directory: the run directory.
        config: its resolved configuration.
        agent: the SAC learner with the checkpoint's networks.
        dynamics: the PMDC ensemble's state (``None`` for the other methods).
        residual: a ``forecast-residual`` run's forecast PD, as :func:`pmdc.make_env`'s
            ``residual_kwargs`` (``None`` for the other methods).
        summary: ``summary.json`` of a finished run, else ``None``.
        steps: the environment steps its checkpoint had trained.
    """

    directory: Path
    config: RunConfig
    agent: SAC
    dynamics: dict[str, Any] | None
    summary: dict[str, Any] | None
    steps: int
    residual: dict[str, Any] | None = None

    def policy(self, observation: np.ndarray) -> np.ndarray:
        """The trained policy's deterministic action."""
        return self.agent.act(observation, deterministic=True)

    def make_env(
        self, delay: str | DelaySpec | None = None, **env_kwargs: Any
    ) -> gym.Env[Any, Any]:
        """The run's environment (its method's view, its ensemble frozen), or another one.

        Args:
            delay: a delay specification other than the run's own (:mod:`pmdc.delays.spec`).
            **env_kwargs: system settings other than the run's own (``control_period_ms``...).

        Raises:
            ValueError: if the policy cannot read that view (A-SAC's grows with the delay).
        """
        config = self.config
        spec = parse_delay(config.delay if delay is None else delay)
        env = make_env(
            config.env_id,
            delay=spec,
            method=config.method,
            seed=config.seed,
            pmdc_kwargs={**config.pmdc.kwargs(), "learn": False},
            residual_kwargs=self.residual,
            action_history=config.action_history,
            **{**config.env.kwargs(), **env_kwargs},
        )
        size = int(np.prod(env.observation_space.shape or (0,)))
        if size != self.agent.obs_dim:
            env.close()
            raise ValueError(
                f"the policy of {str(self.directory)!r} reads {self.agent.obs_dim} inputs, but "
                f"{config.method}'s view under {spec.text!r} has {size}: a view that carries the "
                "delay's actions or ages changes size with the delay specification"
            )
        if self.dynamics is not None:  # frozen: what predicts is all it needs
            env.model.load_predicting_state(self.dynamics)  # type: ignore[attr-defined]
        return env


def load_run(path: str | os.PathLike[str]) -> TrainedRun:
    """Load the run in ``path``: configuration, policy and ensemble.

    They come from its latest checkpoint or, for a run published without one
    (:mod:`pmdc.experiments.publish`), from its ``policy.pt`` (:func:`policy_of`).

    Raises:
        ValueError: for a directory that is not a learned run, or a damaged checkpoint.
    """
    directory = Path(path)
    if not (directory / CONFIG).is_file():
        raise ValueError(f"run {str(directory)!r} has no {CONFIG}: not a pmdc run directory")
    try:
        config = config_from_dict(read_json(directory / CONFIG))
    except (TypeError, ValueError) as error:
        raise ValueError(f"{str(directory / CONFIG)!r}: {error}") from None
    # A published run (pmdc.experiments.publish) keeps its policy, not its checkpoint.
    saved = next(
        (directory / name for name in (CHECKPOINT, POLICY) if (directory / name).is_file()), None
    )
    if saved is None:
        raise ValueError(
            f"run {str(directory)!r} has no checkpoint ({CHECKPOINT}) or policy ({POLICY}) to load"
        )
    checkpoint = _load_checkpoint(saved)
    residual = None
    if config.method == "forecast-residual":
        residual = load_residual_base(config, directory)
        if residual is None:
            raise ValueError(f"run {str(directory)!r} has no forecast PD ({BASE}) to act around")
    probe = make_env(
        config.env_id,
        delay=config.delay,
        method=config.method,
        residual_kwargs=residual,
        action_history=config.action_history,
        **config.env.kwargs(),
    )
    try:
        obs_dim = int(np.prod(probe.observation_space.shape or (0,)))
        action_dim = int(np.prod(probe.action_space.shape or (0,)))
        critic_dim = getattr(probe, "critic_dim", None)  # BPQL's critic on the true state
    finally:
        probe.close()
    agent = SAC(obs_dim, action_dim, config.sac, seed=config.seed, critic_dim=critic_dim)
    # A policy's missing parts (replay, optimisers) are a new agent's, its critics NaN.
    state = agent.state_dict()
    if "critics" not in checkpoint["agent"]:
        unknown = {name: torch.full_like(t, float("nan")) for name, t in state["critics"].items()}
        state["critics"] = state["target_critics"] = unknown
    agent.load_state_dict({**state, **checkpoint["agent"]})
    summary = read_json(directory / SUMMARY) if (directory / SUMMARY).is_file() else None
    return TrainedRun(
        directory,
        config,
        agent,
        checkpoint["dynamics"],
        summary,
        int(checkpoint["steps"]),
        residual,
    )
