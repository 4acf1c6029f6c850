"""What reaches the learners: the ensemble's transitions and SAC's bootstrap flags, exactly."""

import dataclasses
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from pmdc.correction.wrappers import PredictiveDelayCorrection
from pmdc.delays import RandomDelay
from pmdc.experiments.lockstep import SeedRun
from pmdc.experiments.train import RunConfig
from pmdc.learning.sac import SAC, SAC_PRESETS

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


class ActionEchoEnv(gym.Env[np.ndarray, np.ndarray]):
    """Known dynamics: after step ``j`` applying ``u``, the state is ``[j + 1, u]``.

    So a transition ``(s, a, s')`` is right exactly when ``s'[0] = s[0] + 1`` and
    ``s'[1] = a = the action applied at step s[0]``: a shift of one step shows at once.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, length: int = 60, terminate_at: int | None = None) -> None:
        self.length, self.terminate_at = length, terminate_at
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float64)
        self.applied: list[float] = []

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.applied = []
        return np.zeros(2), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.applied.append(float(action[0]))
        j = len(self.applied)
        terminated = self.terminate_at is not None and j >= self.terminate_at
        info = {"tracking_error": 0.1}
        return np.array([float(j), float(action[0])]), -0.1, terminated, j >= self.length, info


@pytest.mark.parametrize("predictor", ["sbsp", "absp"])
def test_the_ensemble_gets_every_revealed_transition_exactly(predictor: str) -> None:
    system = ActionEchoEnv()
    channel = RandomDelay(system, 3, (1, 4), observation_loss=0.3, seed=7)
    env = PredictiveDelayCorrection(channel, predictor, reward_fn=lambda state: 0.0, seed=0)
    received: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    env.model.add = lambda s, a, s_next: received.append((s.copy(), a.copy(), s_next.copy()))  # type: ignore[method-assign]
    rng = np.random.default_rng(0)
    for episode in range(3):
        env.reset(seed=episode)
        received.clear()
        arrived = {0}
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, size=1))
            arrived |= {time for time, _ in info["arrivals"]}
            done = terminated or truncated
        for state, action, next_state in received:
            start = int(state[0])
            assert next_state[0] == start + 1
            assert action[0] == next_state[1] == system.applied[start]
        starts = [int(state[0]) for state, _, _ in received]
        assert len(starts) == len(set(starts))  # each transition once
        # every pair of consecutive times that reached the agent, and nothing else
        assert set(starts) == {k for k in arrived if k + 1 in arrived}
        assert len(arrived) < system.length  # packets were lost, so some pairs were missing


def _agent(obs_dim: int, **config: Any) -> SAC:
    return SAC(obs_dim, 1, dataclasses.replace(SAC_PRESETS["quick"], **config), seed=0)


def _stored_terminations(env: gym.Env[Any, Any], out: Path) -> list[float]:
    """Run one episode through the training loop's per-seed record; the flags it stored."""
    out.mkdir()
    config = RunConfig(method="sac", delay="none", env_id=POINT_MASS, preset="quick")
    run = SeedRun(config, out, None, env)
    run.begin_episode()
    done = False
    while not done:
        action = run.agent.random_action()
        result = env.step(action)
        run.record(action, result)
        done = result[2] or result[3]
    run.close()
    return run.agent.buffer.terminations[: run.agent.buffer.size, 0].tolist()


def test_termination_is_stored_and_truncation_is_not(tmp_path: Path) -> None:
    truncating = RandomDelay(ActionEchoEnv(length=20), 0, 0, seed=0)
    assert _stored_terminations(truncating, tmp_path / "truncating") == [0.0] * 20
    terminating = RandomDelay(ActionEchoEnv(length=20, terminate_at=7), 0, 0, seed=0)
    assert _stored_terminations(terminating, tmp_path / "terminating") == [0.0] * 6 + [1.0]


@pytest.mark.parametrize("terminated", [True, False])
def test_a_terminated_transition_is_not_bootstrapped(terminated: bool) -> None:
    # One transition, back to its own state, reward -1: its value is -1 if the episode ends
    # there, and far below (towards -1 / (1 - gamma)) if it goes on. Fast targets (tau 0.2) let
    # the bootstrap show within 300 updates.
    agent = _agent(2, tau=0.2)
    state = np.array([0.5, -0.5])
    for _ in range(agent.config.batch_size):
        agent.buffer.add(state, np.array([0.0]), -1.0, state, terminated)
    for _ in range(300):
        agent.update()
    with torch.no_grad():
        observation = torch.as_tensor(state, dtype=torch.float32)[None]
        q = agent.q_values(observation, torch.zeros((1, 1))).min().item()
    if terminated:
        assert q == pytest.approx(-1.0, abs=0.05)
    else:
        assert q < -5.0
