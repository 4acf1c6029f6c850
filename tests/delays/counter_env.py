"""A counter environment: its observation is its step index, and it records what it applies."""

from typing import Any

import gymnasium as gym
import numpy as np


class CounterEnv(gym.Env[np.ndarray, np.ndarray]):
    """Observation ``[j]`` after ``j`` steps, reward ``j`` for step ``j``; ``length`` steps."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, length: int = 30) -> None:
        self.length = length
        self.observation_space = gym.spaces.Box(0.0, np.inf, shape=(1,), dtype=np.float64)
        self.action_space = gym.spaces.Box(-1e6, 1e6, shape=(1,), dtype=np.float64)
        self.applied: list[float] = []
        self.control_period_ms = 40.0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.applied = []
        return np.array([0.0]), {"step": 0}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.applied.append(float(action[0]))
        j = len(self.applied)
        return np.array([float(j)]), float(j - 1), False, j >= self.length, {"step": j}
