from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium_robotics.envs.fetch.push import MujocoFetchPushEnv

from pmdc.envs.operators import (
    HumanLikeOperator,
    PathOperator,
    RandomReachOperator,
    ScriptedPushOperator,
    TrajectoryOperator,
    minimum_jerk,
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


SIZES = {"action_size": 4, "control_period_ms": 40.0, "episode_steps": 50}


def test_resolve_operator_accepts_callables_and_the_default() -> None:
    def hold(obs: dict) -> np.ndarray:
        return np.zeros(4)

    assert resolve_operator(hold, ScriptedPushOperator, **SIZES) is hold
    assert isinstance(resolve_operator(None, ScriptedPushOperator, **SIZES), ScriptedPushOperator)
    assert isinstance(
        resolve_operator("scripted", ScriptedPushOperator, **SIZES), ScriptedPushOperator
    )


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


def _commands(env_kwargs: dict, seed: int, steps: int = 50) -> np.ndarray:
    env = gym.make("pmdc/LocalRemotePointMass-v0", **env_kwargs).unwrapped
    env.reset(seed=seed)
    actions = []
    for _ in range(steps):
        env.step(np.zeros(2))
        actions.append(env.local_state()[0])
    return np.array(actions)


def test_the_human_like_operator_is_seeded_and_varies_the_expert() -> None:
    human = {"operator": "human"}
    assert np.array_equal(_commands(human, 3), _commands(human, 3))
    assert not np.array_equal(_commands(human, 3), _commands(human, 4))
    assert not np.allclose(_commands(human, 3), _commands({}, 3))


def test_the_human_like_operator_pauses_and_hesitates() -> None:
    def steady(observation: dict) -> np.ndarray:
        return np.array([0.5, 0.0, 0.0, 0.7])

    operator = HumanLikeOperator(
        steady, action_size=4, pause_chance=0.2, hesitation_chance=0.2, noise=0.0
    )
    operator.reset({}, np.random.default_rng(0))
    commands = np.array([operator({}) for _ in range(300)])
    speeds = commands[:, 0] / 0.5
    assert np.any(speeds == 0.0)  # paused
    assert np.any(np.isclose(speeds, operator._speed * 0.3))  # hesitating
    assert np.all(speeds <= 1.0) and np.all(commands[:, 3] == 0.7)  # the gripper passes through


def test_the_hidden_state_is_the_speed_the_pause_and_hesitation_left_and_the_phase() -> None:
    def steady(observation: dict) -> np.ndarray:
        return np.array([0.5, 0.0, 0.0, 0.0])

    operator = HumanLikeOperator(
        steady, action_size=4, pause_chance=0.2, hesitation_chance=0.2, noise=0.0
    )
    operator.reset({}, np.random.default_rng(0))
    speed = operator.hidden_state()[0]
    assert 0.6 <= speed <= 1.0
    np.testing.assert_array_equal(operator.hidden_state(), [speed, 0, 0, 0])
    seen = set()
    for _ in range(100):
        command = operator({})[0]
        state = operator.hidden_state()
        assert state[0] == speed and state[3] == 0.0  # one speed; it varies no push expert
        if state[1]:  # a pause this step and more steps of it to come: the hand rests
            assert command == 0.0 and state[1] <= operator.pause_steps[1] - 1
            seen.add("paused")
        elif state[2] and command:  # hesitating (a pause's last step rests it still)
            assert np.isclose(command, 0.5 * speed * operator.hesitation_speed)
            seen.add("hesitating")
    assert seen == {"paused", "hesitating"}


def test_the_push_expert_says_when_it_pushes() -> None:
    expert = ScriptedPushOperator()
    behind = {"observation": np.array([-0.055, 0, 0, 0, 0, 0]), "desired_goal": np.array([1, 0, 0])}
    assert not expert.pushing
    expert(behind)  # at the pre-push point, at the block's height: the push begins
    assert expert.pushing
    assert HumanLikeOperator(expert, action_size=4).hidden_state()[3] == 1.0


def test_minimum_jerk_starts_and_ends_at_rest() -> None:
    path = minimum_jerk(np.zeros(3), np.ones(3), 20)
    assert np.array_equal(path[0], np.zeros(3)) and np.allclose(path[-1], np.ones(3))
    assert np.allclose(path[1] - path[0], 0.0, atol=1e-2)
    assert np.allclose(path[-1] - path[-2], 0.0, atol=1e-2)
    assert np.all(np.diff(path[:, 0]) >= 0)


def test_the_random_reach_operator_is_seeded_and_reaches_its_targets() -> None:
    reach = {"operator": "reach"}
    assert np.array_equal(_commands(reach, 5), _commands(reach, 5))
    assert not np.array_equal(_commands(reach, 5), _commands(reach, 6))
    operator = RandomReachOperator(action_size=4, control_period_ms=40.0, episode_steps=50)
    start = np.array([1.3, 0.7, 0.5])
    operator.reset({"observation": start}, np.random.default_rng(0))
    assert operator._path.shape == (51, 3)
    offsets = operator._path - start
    assert np.all(np.abs(offsets[:, :2]) <= 0.15 + 1e-12)
    assert np.all((offsets[:, 2] >= -1e-12) & (offsets[:, 2] <= 0.1 + 1e-12))
    assert operator({"observation": start}).shape == (4,)


def test_operators_resolve_by_name() -> None:
    assert isinstance(resolve_operator("human", ScriptedPushOperator, **SIZES), HumanLikeOperator)
    assert isinstance(resolve_operator("reach", ScriptedPushOperator, **SIZES), RandomReachOperator)
