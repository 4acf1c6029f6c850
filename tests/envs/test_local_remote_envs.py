"""Behaviour shared by both local-remote systems (FetchPush and the point-mass twin)."""

from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pmdc
from pmdc.envs.base import LocalRemoteEnv

ENV_IDS = list(pmdc.ENV_IDS)


def rollout(env: gym.Env, seed: int, steps: int = 20) -> tuple[np.ndarray, np.ndarray]:
    obs, _ = env.reset(seed=seed)
    observations, rewards = [obs], []
    action_rng = np.random.default_rng(123)
    for _ in range(steps):
        obs, reward, _, _, _ = env.step(action_rng.uniform(-1, 1, size=2))
        observations.append(obs)
        rewards.append(reward)
    return np.array(observations), np.array(rewards)


@pytest.fixture(params=ENV_IDS)
def env(request: pytest.FixtureRequest) -> Iterator[LocalRemoteEnv]:
    environment = gym.make(request.param).unwrapped
    assert isinstance(environment, LocalRemoteEnv)
    yield environment
    environment.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env_passes(env_id: str) -> None:
    environment = gym.make(env_id, render_mode="rgb_array")
    check_env(environment.unwrapped)
    environment.close()


def test_same_seed_same_trajectory_and_different_seeds_differ(env: LocalRemoteEnv) -> None:
    first, first_rewards = rollout(env, seed=7)
    again, again_rewards = rollout(env, seed=7)
    other, _ = rollout(env, seed=8)
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first_rewards, again_rewards)
    assert not np.allclose(first, other)


def test_local_and_remote_scenes_start_identical(env: LocalRemoteEnv) -> None:
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        np.testing.assert_array_equal(obs[0:3], obs[6:9])
        np.testing.assert_array_equal(obs[3:6], obs[9:12])
        assert info["tracking_error"] == 0.0


def test_reward_is_minus_the_tracking_error(env: LocalRemoteEnv) -> None:
    env.reset(seed=0)
    for _ in range(10):
        obs, reward, terminated, truncated, info = env.step(np.array([0.0, -1.0]))
        assert reward == -info["tracking_error"]
        assert info["tracking_error"] == pytest.approx(np.linalg.norm(obs[0:3] - obs[6:9]))
        assert info["kp"] == env.gain_bounds.kp_max / 2 and info["kd"] == 0.0
        assert isinstance(info["operator_success"], bool)
        assert not terminated and not truncated


def test_episodes_last_fifty_steps(env: LocalRemoteEnv) -> None:
    env.reset(seed=0)
    truncations = [env.step(np.zeros(2))[3] for _ in range(50)]
    assert truncations == [False] * 49 + [True]


def test_pd_controller_drives_the_remote_arm(env: LocalRemoteEnv) -> None:
    env.reset(seed=1)
    _, _, _, _, info = env.step(np.array([0.0, 0.0]))
    obs, _, _, _, info = env.step(np.array([0.0, 0.0]))
    # The remote command of the next step is eq. 6 on the error it now measures.
    error = obs[6:9] - obs[0:3]
    previous = env._previous_error
    _, _, _, _, info = env.step(np.array([0.0, 0.0]))
    kp, kd = env.gain_bounds.high / 2
    expected = np.clip(kp * error + kd * (error - previous), -1.0, 1.0)
    np.testing.assert_allclose(info["remote_action"], expected)


def test_zero_gains_leave_the_remote_arm_behind(env: LocalRemoteEnv) -> None:
    env.reset(seed=2)
    errors = [env.step(np.array([-1.0, -1.0]))[4]["tracking_error"] for _ in range(30)]
    tracked = [env.step(np.array([0.0, -1.0]))[4]["tracking_error"] for _ in range(20)]
    assert max(errors) > 0.03  # the operator moves away, the remote arm stays
    assert tracked[-1] < 0.5 * errors[-1]  # half the largest Kp catches up


def test_control_period_sets_dt_and_fps() -> None:
    environment = gym.make("pmdc/LocalRemotePointMass-v0", control_period_ms=10).unwrapped
    assert environment.dt == pytest.approx(0.01)
    assert environment.metadata["render_fps"] == pytest.approx(100.0)


def test_operator_link_delay_shows_the_local_arm_late() -> None:
    delayed = gym.make("pmdc/LocalRemotePointMass-v0", operator_link_delay=3).unwrapped
    direct = gym.make("pmdc/LocalRemotePointMass-v0").unwrapped
    delayed.reset(seed=4)
    direct.reset(seed=4)
    # With zero gains the remote arm stays put, so only the local arm's part differs.
    seen_delayed, seen_direct = [], []
    for _ in range(10):
        seen_delayed.append(delayed.step(np.array([-1.0, -1.0]))[0][6:])
        seen_direct.append(direct.step(np.array([-1.0, -1.0]))[0][6:])
    np.testing.assert_array_equal(seen_delayed[3:], seen_direct[:-3])


def test_local_velocity_can_be_left_out() -> None:
    environment = gym.make("pmdc/LocalRemotePointMass-v0", local_velocity=False).unwrapped
    obs, _ = environment.reset(seed=0)
    assert obs.shape == (9,) and environment.observation_space.shape == (9,)


def test_rgb_array_shows_both_arms_side_by_side(env: LocalRemoteEnv) -> None:
    environment = gym.make(
        env.spec.id,
        render_mode="rgb_array",
        **({"width": 64, "height": 48} if "Push" in env.spec.id else {}),
    ).unwrapped
    environment.reset(seed=0)
    frame = environment.render()
    assert frame is not None and frame.dtype == np.uint8 and frame.ndim == 3
    height, width, _ = frame.shape
    assert width == 2 * height if "Push" not in env.spec.id else frame.shape == (48, 128, 3)
    environment.close()


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.zeros(3), r"action must have shape \(2,\)"),
        (np.zeros((1, 2)), r"action must have shape \(2,\)"),
        (np.array([np.nan, 0.0]), "action must be finite"),
        (np.array([0.0, np.inf]), "action must be finite"),
    ],
)
def test_bad_actions_are_rejected(env: LocalRemoteEnv, action: np.ndarray, message: str) -> None:
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"control_period_ms": 5},
            "control_period_ms must be a multiple of the 2 ms physics step in \\[2, 1000\\]",
        ),
        (
            {"control_period_ms": 0},
            "control_period_ms must be a multiple of the 2 ms physics step in \\[2, 1000\\]",
        ),
        ({"operator_link_delay": -1}, "operator_link_delay must be an integer >= 0, got -1"),
        ({"operator_link_delay": 1.5}, "operator_link_delay must be an integer >= 0"),
        ({"episode_steps": 0}, "episode_steps must be an integer >= 1"),
        (
            {"operator": "teleport"},
            r"operator must be one of \['scripted', 'human', 'reach'\], a path",
        ),
        ({"operator": 3}, r"operator must be one of .*, a trajectory path or a callable"),
        ({"render_mode": "depth"}, "render_mode must be one of"),
    ],
)
def test_bad_arguments_are_rejected(env_id: str, kwargs: dict, message: str) -> None:
    with pytest.raises((ValueError, TypeError), match=message):
        gym.make(env_id, **kwargs)


def test_an_operator_returning_garbage_is_reported() -> None:
    environment = gym.make(
        "pmdc/LocalRemotePointMass-v0", operator=lambda obs: np.full(3, np.nan)
    ).unwrapped
    environment.reset(seed=0)
    with pytest.raises(ValueError, match=r"operator must return a finite action of shape \(3,\)"):
        environment.step(np.zeros(2))


def test_fetch_push_observations_are_the_librarys_bit_for_bit() -> None:
    from pmdc.envs.local_remote import _fetch_push_class

    ours = _fetch_push_class()(reward_type="dense")
    library = ours.__class__.__mro__[1](reward_type="dense")
    rng = np.random.default_rng(0)
    for seed in range(2):
        expected, _ = library.reset(seed=seed)
        got, _ = ours.reset(seed=seed)
        for _ in range(60):
            assert all(np.array_equal(got[key], expected[key]) for key in expected)
            action = rng.uniform(-1.0, 1.0, size=4)
            expected, *_ = library.step(action)
            got, *_ = ours.step(action)
