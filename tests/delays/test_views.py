import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pmdc
from pmdc.delays import ActionHistoryObservation, RandomDelay, augmented_view, stochastic_view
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
    assert augmented_view(channel).observation_space.shape == (1 + 12,)
    assert ActionHistoryObservation(channel, 0).observation_space.shape == (1,)


@pytest.mark.filterwarnings("ignore:.*is different from the unwrapped version")
@pytest.mark.parametrize("env_id", pmdc.ENV_IDS)
@pytest.mark.parametrize("method", [*pmdc.METHODS, "stochastic"])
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
