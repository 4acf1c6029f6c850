"""The deterministic evaluation that ends a run: Table II's figure and Fig. 3 (g–i)'s paths.

Every run, learned or fixed-gain, is evaluated on the same held-out episodes for a given seed
(:func:`evaluation_seed`), and the figures are measured at the environment, whatever the
agent's view rewards: the per-step reward ``-tracking_error`` of eq. 5, and the true positions
of both end effectors, and the gains applied at the remote arm. ``evaluation.npz`` in a run
directory holds them.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pmdc.experiments.rundir import atomic_path

#: The fields an ``evaluation.npz`` may lack: written before they were recorded, or of the paper's
#: layout.
_OPTIONAL = (
    "gains", "setpoint_errors", "settling", "remote_success", "operator_success", "setpoints",
)  # fmt: skip

#: Evaluation episodes draw their seeds from ``seed + EVALUATION_SEED_OFFSET``, away from training.
EVALUATION_SEED_OFFSET = 1_000_003


def episode_seed(seed: int, episode: int) -> int:
    """The reset seed of training episode ``episode`` of a run seeded ``seed``."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


def evaluation_seed(seed: int, episode: int) -> int:
    """The reset seed of held-out evaluation episode ``episode`` of a run seeded ``seed``."""
    return episode_seed(seed + EVALUATION_SEED_OFFSET, episode)


@dataclass(frozen=True)
class Evaluation:
    """Per-environment-step figures of the evaluation episodes, shaped ``(episodes, steps)``.

    Attributes:
        rewards: ``-tracking_error`` (m) at every environment step.
        local_positions: the operator's end effector (m), ``(episodes, steps, 3)``.
        remote_positions: the remote end effector (m), ``(episodes, steps, 3)``.
        gains: the ``(Kp, Kd)`` the remote PD applied, ``(episodes, steps, 2)``; ``None`` in
            files written before the gains were recorded.
        setpoint_errors: the teleoperation layout's ``||x_R - setpoint||`` (m) at every step;
            ``None`` in the paper's layout.
        settling: whether each step lies after the operator's episode (teleop layout).
        remote_success: whether each episode's remote did its own task (teleop layout).
        operator_success: whether each episode's operator did its task at the last step
            (teleop layout; ``None`` in files written before it was recorded).
        setpoints: the setpoint the remote PD held at every step, ``(episodes, steps, 3)``
            (teleop layout; ``None`` in files written before it was recorded).
    """

    rewards: np.ndarray
    local_positions: np.ndarray
    remote_positions: np.ndarray
    gains: np.ndarray | None = None
    setpoint_errors: np.ndarray | None = None
    settling: np.ndarray | None = None
    remote_success: np.ndarray | None = None
    operator_success: np.ndarray | None = None
    setpoints: np.ndarray | None = None

    def summary(self) -> dict[str, Any]:
        """The figures ``summary.json`` stores: Table II's mean ± std of the per-step reward.

        In the teleoperation layout also its three metrics: the tracking error and the setpoint
        error over the operator's episode (the settling steps left out), and the remote's
        success rate, and the operator's where it was recorded.
        """
        summary = {
            "eval_episodes": int(self.rewards.shape[0]),
            "eval_reward_mean": float(self.rewards.mean()),
            "eval_reward_std": float(self.rewards.std()),
        }
        if self.setpoint_errors is not None:
            assert self.settling is not None and self.remote_success is not None
            operating = ~self.settling
            summary["eval_tracking_error"] = float(-self.rewards[operating].mean())
            summary["eval_setpoint_error"] = float(self.setpoint_errors[operating].mean())
            summary["eval_remote_success"] = float(self.remote_success.mean())
            if self.operator_success is not None:
                summary["eval_operator_success"] = float(self.operator_success.mean())
        return summary

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write ``path`` (``.npz``) through a temporary file, so it is whole or absent."""
        arrays: dict[str, np.ndarray] = {
            "rewards": self.rewards,
            "local_positions": self.local_positions,
            "remote_positions": self.remote_positions,
        }
        for name in _OPTIONAL:
            if getattr(self, name) is not None:
                arrays[name] = getattr(self, name)
        with atomic_path(path) as temporary, temporary.open("wb") as file:
            np.savez_compressed(file, allow_pickle=False, **arrays)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Evaluation:
        """Read what :meth:`save` wrote."""
        with np.load(path) as arrays:
            optional = {name: arrays[name] if name in arrays.files else None for name in _OPTIONAL}
            return cls(
                rewards=arrays["rewards"],
                local_positions=arrays["local_positions"],
                remote_positions=arrays["remote_positions"],
                **optional,
            )

    def policy_gains(self, alpha: int) -> np.ndarray | None:
        """The ``(Kp, Kd)`` the policy chose, ``(steps, 2)`` over all episodes; None unrecorded.

        Each episode's first ``alpha`` steps (the smallest action delay) are left out: the
        channel's initial action applies there, before the first chosen gains can arrive.
        """
        if self.gains is None:
            return None
        return self.gains[:, alpha:].reshape(-1, 2)

    def best_episode(self) -> int:
        """The episode with the highest mean reward: the one Fig. 3 (g–i) shows."""
        return int(np.argmax(self.rewards.mean(axis=1)))


def evaluate(
    env: Any, policy: Callable[[np.ndarray], np.ndarray], episodes: int, seed: int
) -> Evaluation:
    """Run ``policy`` over ``episodes`` held-out episodes, with a PMDC model frozen.

    Args:
        env: an environment from :func:`pmdc.make_env` (any method's view).
        policy: from the agent's observation to its action, deterministic.
        episodes: how many; their seeds are ``evaluation_seed(seed, 0..episodes-1)``.
        seed: the run's seed.
    """
    return evaluate_episodes(env, policy, [evaluation_seed(seed, n) for n in range(episodes)])


def evaluate_episodes(
    env: Any, policy: Callable[[np.ndarray], np.ndarray], reset_seeds: Sequence[int]
) -> Evaluation:
    """As :func:`evaluate`, over the episodes that ``env.reset`` starts from ``reset_seeds``.

    For figures on episodes other than a run's held-out ones (another seed stream, or the run's
    own training episodes), measured exactly as the run's evaluation measures them.
    """
    learning = getattr(env, "learn", None)
    if learning is not None:
        env.learn = False
    rewards, local, remote, gains = [], [], [], []
    setpoint_errors, settling, remote_success, operator_success, setpoints = [], [], [], [], []
    teleop = False  # the local site of the teleoperation layout reports the packets it sends
    try:
        for reset_seed in reset_seeds:
            observation, _ = env.reset(seed=reset_seed)
            steps: list[dict[str, Any]] = []
            done = False
            while not done:
                observation, _, terminated, truncated, info = env.step(policy(observation))
                teleop = teleop or "command" in info
                if "environment_info" in info:  # the channel's record of a real step
                    steps.append(info["environment_info"])
                done = terminated or truncated
            rewards.append([-step["tracking_error"] for step in steps])
            local.append([step["local_position"] for step in steps])
            remote.append([step["remote_position"] for step in steps])
            gains.append([(step["kp"], step["kd"]) for step in steps])
            setpoint_errors.append([step["setpoint_error"] for step in steps])
            settling.append([step["settling"] for step in steps])
            remote_success.append(steps[-1]["remote_success"])
            operator_success.append(steps[-1]["operator_success"])
            setpoints.append([step["setpoint"] for step in steps])
    finally:
        if learning is not None:
            env.learn = learning
    return Evaluation(
        rewards=np.asarray(rewards, dtype=np.float64),
        local_positions=np.asarray(local, dtype=np.float64),
        remote_positions=np.asarray(remote, dtype=np.float64),
        gains=np.asarray(gains, dtype=np.float64),
        setpoint_errors=np.asarray(setpoint_errors, dtype=np.float64) if teleop else None,
        settling=np.asarray(settling, dtype=bool) if teleop else None,
        remote_success=np.asarray(remote_success, dtype=bool) if teleop else None,
        operator_success=np.asarray(operator_success, dtype=bool) if teleop else None,
        setpoints=np.asarray(setpoints, dtype=np.float64) if teleop else None,
    )
