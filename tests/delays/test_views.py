import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pmdc
from pmdc.delays import (
    ActionHistoryObservation,
    DelayAgeObservation,
    RandomDelay,
    augmented_view,
    augmented_view_without_ages,
    stochastic_view,
)
from tests.delays.counter_env import CounterEnv


def test_the_history_holds_the_last_actions_oldest_first() -> None:
    view = ActionHistoryObservation(CounterEnv(), 3, initial_action=np.array([-1.0]))
    obs, _ = view.reset(seed=0)
    np.testing.assert_array_equal(obs, [0.0, -1.0, -1.0, -1.0])
    for action in (5.0, 6.0, 7.0, 8.0):
        obs, *_ = view.step(np.array([action]))
    np.testing.assert_array_equal(obs, [4.0, 6.0, 7.0, 8.0])
    obs, _ = view.reset()
    np.testing.assert_array_equal(obs, [0.0, -1.0, -1.0, -1.0])  # reset clears the history


def test_view_sizes_follow_the_delay() -> None:
    # The paper's example: a delay of 8-12 steps gives 4 actions in the PMDC view.
    channel = RandomDelay(CounterEnv(), 8, (0, 4))
    assert stochastic_view(channel).observation_space.shape == (1 + 4,)
    assert augmented_view(channel).observation_space.shape == (1 + 12 + 1,)
    assert ActionHistoryObservation(channel, 0).observation_space.shape == (1,)


@pytest.mark.filterwarnings("ignore:.*is different from the unwrapped version")
@pytest.mark.parametrize("env_id", pmdc.ENV_IDS)
# forecast-residual needs a fitted forecast PD: tests/correction/test_residual.py checks its view.
@pytest.mark.parametrize(
    "method", [*(m for m in pmdc.METHODS if m != "forecast-residual"), "stochastic"]
)
@pytest.mark.parametrize("delay", ["none", "paper-250-290"])
def test_check_env_passes_on_every_view(env_id: str, method: str, delay: str) -> None:
    if method == "stochastic":
        env = stochastic_view(pmdc.make_env(env_id, delay=delay, seed=0))
        assert env.observation_space.shape == (12 + 2 * (4 if delay != "none" else 0),)
    else:
        # A learning PMDC model changes between resets; check_env needs a frozen one.
        frozen = {"learn": False} if method.startswith("pmdc") else None
        env = pmdc.make_env(env_id, delay=delay, method=method, seed=0, pmdc_kwargs=frozen)
    check_env(env, skip_render_check=True)
    env.close()


def test_views_refuse_non_box_spaces() -> None:
    with pytest.raises(TypeError, match="observation space must be a flat Box"):
        ActionHistoryObservation(gym.make("FrozenLake-v1"), 2)
    with pytest.raises(ValueError, match="length must be an integer >= 0"):
        ActionHistoryObservation(CounterEnv(), -1)


def test_the_augmented_view_carries_the_observation_age() -> None:
    # The counter's observation is its step index, so the age is readable from the observation.
    channel = RandomDelay(CounterEnv(), 3, (1, 5), seed=4)
    view = augmented_view(channel)
    assert view.observation_space.shape == (1 + 8 + 1,)  # no action age: a constant delay
    obs, info = view.reset(seed=4)
    assert obs[-1] == 0.0 and info["observation_age"] == 0
    ages = set()
    for t in range(20):
        obs, _, _, _, info = view.step(np.array([float(t)]))
        produced = int(obs[0]) - 1  # observation [j] is produced by environment step j - 1
        assert info["observation_age"] == t - produced  # the reset observation: produced at -1
        assert obs[-1] == info["observation_age"] / 5
        ages.add(info["observation_age"])
    assert ages >= {1, 2, 3, 4}  # the age varies: it is information the actions lack


def test_the_observed_action_age_travels_with_the_observation() -> None:
    # A random action delay: the view adds the age of the action that produced the observation.
    channel = RandomDelay(CounterEnv(), (2, 6), 3, seed=1)
    view = augmented_view(channel)
    assert view.observation_space.shape == (1 + 9 + 2,)
    view.reset(seed=1)
    ages_at_environment = []
    for t in range(25):
        obs, _, _, _, info = view.step(np.array([float(t)]))
        ages_at_environment.append(info["action_age"])
        produced = int(obs[0]) - 1
        if produced >= 0:
            assert info["observed_action_age"] == ages_at_environment[produced]
            assert obs[-1] == info["observed_action_age"] / 6
    assert len(set(ages_at_environment[6:])) > 1


def test_the_view_without_ages_is_the_action_history() -> None:
    channel = RandomDelay(CounterEnv(), 8, (1, 5))
    view = augmented_view_without_ages(channel)
    assert isinstance(view, ActionHistoryObservation)
    assert view.observation_space.shape == (1 + 13,)
    assert pmdc.make_env(
        "pmdc/LocalRemotePointMass-v0", delay="paper-90-130", method="asac-no-age"
    ).observation_space.shape == (12 + 2 * 13,)


def test_the_age_view_needs_a_channel() -> None:
    with pytest.raises(TypeError, match="needs a RandomDelay channel"):
        DelayAgeObservation(CounterEnv())


def test_the_augmented_view_records_the_local_site_s_actions() -> None:
    env = pmdc.make_env(
        "pmdc/LocalRemotePointMass-v0",
        delay="teleop-90-130",
        method="asac",
        seed=0,
        command="gains+setpoint",
    )
    # 12 + (12 + 5) actions of 5 + the observation's age + the forward packet's age.
    assert env.observation_space.shape == (12 + 17 * 5 + 2,)
    buffered = pmdc.make_env(
        "pmdc/LocalRemotePointMass-v0", delay="teleop-90-130", method="asac", controller="buffer"
    )
    assert buffered.observation_space.shape == (12 + 17 * 2 + 1,)  # the buffered delay is constant
    observation, _ = env.reset()
    assert np.array_equal(observation[12:97], np.zeros(85))  # the initial actions: no offset
