from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium_robotics.envs.fetch.push import MujocoFetchPushEnv

from pmdc.envs.operators import (
    PathOperator,
    ScriptedPushOperator,
    TrajectoryOperator,
    resolve_operator,
)


def test_scripted_push_operator_pushes_the_block_to_the_goal() -> None:
    # The benchmark measures the rate over 200 seeds; here 10 fixed seeds, all but one succeed.
    env = MujocoFetchPushEnv(reward_type="dense")
    operator = ScriptedPushOperator()
    successes = 0
    for seed in range(10):
        obs, _ = env.reset(seed=seed)
        operator.reset(obs, np.random.default_rng(seed))
        for _ in range(50):
            obs, _, _, _, info = env.step(operator(obs))
        successes += int(info["is_success"])
    env.close()
    assert successes >= 9


def test_path_operator_reaches_its_goal_on_the_point_mass() -> None:
    env = gym.make("pmdc/LocalRemotePointMass-v0").unwrapped
    for seed in range(5):
        env.reset(seed=seed)
        for _ in range(50):
            *_, info = env.step(np.zeros(2))
        assert info["operator_success"]


@pytest.mark.parametrize("suffix", [".npy", ".csv"])
def test_a_recorded_trajectory_replays_the_same_episode(tmp_path: Path, suffix: str) -> None:
    recorded: list[np.ndarray] = []
    scripted = ScriptedPushOperator()

    def recording(obs: dict) -> np.ndarray:
        action = scripted(obs)
        recorded.append(action)
        return action

    live = gym.make("pmdc/LocalRemotePush-v0", operator=recording).unwrapped
    live.reset(seed=3)
    scripted.reset({}, np.random.default_rng())
    live_obs = [live.step(np.zeros(2))[0] for _ in range(20)]
    path = tmp_path / f"operator{suffix}"
    TrajectoryOperator(np.array(recorded)).save(path)

    replay = gym.make("pmdc/LocalRemotePush-v0", operator=str(path)).unwrapped
    replay.reset(seed=3)
    replay_obs = [replay.step(np.zeros(2))[0] for _ in range(20)]
    np.testing.assert_allclose(replay_obs, live_obs, atol=1e-12)
    # Past its end the recording holds the arm still.
    assert np.all(replay.operator(replay._local_observation) == 0.0)


def test_path_operator_is_deterministic_given_the_generator() -> None:
    obs = {"achieved_goal": np.zeros(3), "desired_goal": np.ones(3) * 0.1}
    first, second = PathOperator(), PathOperator()
    first.reset(obs, np.random.default_rng(5))
    second.reset(obs, np.random.default_rng(5))
    np.testing.assert_array_equal(first(obs), second(obs))


def test_trajectory_files_are_validated(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="does not exist"):
        TrajectoryOperator.from_file(tmp_path / "missing.npy")
    (tmp_path / "actions.txt").write_text("0,0,0,0\n")
    with pytest.raises(ValueError, match=r"must end in \.npy or \.csv"):
        TrajectoryOperator.from_file(tmp_path / "actions.txt")
    with pytest.raises(ValueError, match=r"shape \(steps, action_dim\)"):
        TrajectoryOperator(np.zeros(4))
    with pytest.raises(ValueError, match="must be finite"):
        TrajectoryOperator(np.full((2, 4), np.nan))


def test_resolve_operator_accepts_callables_and_the_default() -> None:
    def hold(obs: dict) -> np.ndarray:
        return np.zeros(4)

    assert resolve_operator(hold, ScriptedPushOperator) is hold
    assert isinstance(resolve_operator(None, ScriptedPushOperator), ScriptedPushOperator)
    assert isinstance(resolve_operator("scripted", ScriptedPushOperator), ScriptedPushOperator)


@pytest.mark.parametrize(("period", "gain"), [(10, 5.0), (40, 10.0), (80, 10.0)])
def test_the_push_operator_gain_follows_the_control_period(period: float, gain: float) -> None:
    assert ScriptedPushOperator.for_control_period(period).gain == pytest.approx(gain)
    env = gym.make("pmdc/LocalRemotePush-v0", control_period_ms=period).unwrapped
    assert env.operator.gain == pytest.approx(gain)
    env.close()


def test_an_operator_csv_follows_the_trace_files_rule(tmp_path: Path) -> None:
    # One rule for every CSV of numbers: a first line of text alone is a header.
    path = tmp_path / "operator.csv"
    path.write_text("dx,dy,dz,grip\n0.1,0.2,0.3,0\n0.4,0.5,0.6,1\n")
    np.testing.assert_array_equal(
        TrajectoryOperator.from_file(path).actions, [[0.1, 0.2, 0.3, 0], [0.4, 0.5, 0.6, 1]]
    )
    path.write_text("dx,0.1,0.2,0.3\n")
    with pytest.raises(ValueError, match="line 1: 'dx' is not a number"):
        TrajectoryOperator.from_file(path)
    path.write_text("0.1,0.2,0.3,0\n0.4,0.5\n")
    with pytest.raises(ValueError, match=r"rows of \[2, 4\] values"):
        TrajectoryOperator.from_file(path)
