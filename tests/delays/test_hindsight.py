"""BPQL's view: each step's true transition, revealed a delay later; the conservative channel."""

from typing import Any

import numpy as np
import pytest

import pmdc
from pmdc.delays.hindsight import HindsightTransitions

POINT_MASS = "pmdc/LocalRemotePointMass-v0"
TELEOP = {"controller": "buffer", "command": "gains+setpoint", "observation": "scene"}


def episode(env: Any, seed: int) -> tuple[list[np.ndarray], list[dict], list[tuple], list]:
    """The system's states by time, its step infos, the revealed transitions, the actions."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    system = env.unwrapped
    states, infos, transitions, actions = [system.latest_observation.copy()], [], [], []
    done = False
    while not done:
        action = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        _, _, terminated, truncated, info = env.step(action)
        actions.append(action)
        if "environment_info" in info:
            states.append(system.latest_observation.copy())
            infos.append(info["environment_info"])
        transitions += info["hindsight"]
        done = terminated or truncated
    return states, infos, transitions, actions


def time_of(state: np.ndarray, states: list[np.ndarray]) -> int:
    """The system step whose state ``state`` is."""
    return next(time for time, seen in enumerate(states) if np.array_equal(seen, state))


@pytest.mark.parametrize("method", ["bpql", "conservative-bpql"])
def test_each_transition_pairs_an_action_with_the_true_states_it_met(method: str) -> None:
    env = pmdc.make_env(POINT_MASS, delay="paper-90-130", method=method, seed=0)
    assert isinstance(env, HindsightTransitions) and env.alpha == 8 and env.critic_dim == 12
    states, infos, transitions, actions = episode(env, seed=4)
    # Steps 0-41 act on the system's steps 8-49; their transitions end within its 50 steps.
    assert len(transitions) == 42
    times = [time_of(critic, states) for *_, critic, _ in transitions]
    assert sorted(times) == list(range(8, 50))  # in the order their states arrived
    for time, (_, action, reward, _, _, next_critic) in zip(times, transitions, strict=True):
        np.testing.assert_array_equal(action, actions[time - 8])
        np.testing.assert_array_equal(next_critic, states[time + 1])
        assert reward == pytest.approx(-infos[time]["tracking_error"], abs=1e-12)


def test_the_actor_observations_are_the_views_own_at_both_ends() -> None:
    env = pmdc.make_env(POINT_MASS, delay="paper-90-130", method="bpql", seed=0)
    observations = [env.reset(seed=2)[0]]
    transitions = []
    for _ in range(30):
        observation, *_, info = env.step(env.action_space.sample())
        observations.append(observation)
        transitions += info["hindsight"]
    assert transitions
    for x, _, _, next_x, _, _ in transitions:
        step = next(n for n, seen in enumerate(observations) if np.array_equal(seen, x))
        np.testing.assert_array_equal(next_x, observations[step + 1])


@pytest.mark.parametrize("delay", ["teleop-90-130", "action=8 observation=0 layout=teleop"])
def test_the_teleop_critic_also_knows_where_the_packet_left_from_and_the_pds_memory(
    delay: str,
) -> None:
    env = pmdc.make_env(POINT_MASS, delay=delay, method="bpql", seed=0, **TELEOP)
    alpha = env.alpha  # the playout buffer's constant delay at teleop-90-130
    assert env.critic_dim == 15 + 3 + 3 and alpha == (12 if delay.startswith("teleop") else 8)
    rng = np.random.default_rng(1)
    env.reset(seed=1)
    system = env.unwrapped
    states, memories, infos, transitions = [system.latest_observation.copy()], [], [], []
    memories.append(system.previous_error.copy())
    for _ in range(system.episode_steps + system.settle_steps):
        *_, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        states.append(system.latest_observation.copy())
        memories.append(system.previous_error.copy())
        infos.append(info["environment_info"])
        transitions += info["hindsight"]
    assert len(transitions) >= len(states) - alpha - 10  # a few in flight at the end are lost
    for _, _, reward, _, critic, next_critic in transitions:
        time = time_of(critic[:15], states)
        np.testing.assert_array_equal(next_critic[:15], states[time + 1])
        # The packet applied at `time` left alpha steps earlier, from where the operator was
        # then; the remote PD's derivative term reads its error of the step before.
        np.testing.assert_array_equal(critic[15:18], states[time - alpha][6:9])
        np.testing.assert_array_equal(critic[18:], memories[time])
        np.testing.assert_array_equal(next_critic[18:], memories[time + 1])
        assert reward == pytest.approx(-infos[time]["tracking_error"], abs=1e-12)
    assert any(np.abs(critic[18:]).max() > 0 for *_, critic, _ in transitions)


def test_the_conservative_channel_holds_both_directions_at_their_largest_delay() -> None:
    env = pmdc.make_env(POINT_MASS, delay="teleop-90-130", method="conservative-bpql", seed=0)
    env.reset(seed=0)
    ages = set()
    for step in range(40):
        *_, info = env.step(env.action_space.sample())
        if step >= 12:  # past the reset observation and the initial command
            ages.add((info["action_age"], info["observation_age"]))
    # Commands land 12 steps after they leave and observations 5 after they were produced.
    assert ages == {(12, 5)}
    assert env.channel.stochastic_range == 0


def test_methods_that_need_a_constant_action_delay_refuse_a_random_one() -> None:
    with pytest.raises(ValueError, match="method 'bpql' needs a constant, lossless action delay"):
        pmdc.make_env(POINT_MASS, delay="action=8-12 observation=1-5", method="bpql")
    with pytest.raises(ValueError, match="'conservative-bpql' needs a lossless action delay"):
        pmdc.make_env(POINT_MASS, delay="action=8-12 action_loss=0.1", method="conservative-bpql")
    with pytest.raises(ValueError, match=r"lossless observation delay \(a lost observation"):
        pmdc.make_env(
            POINT_MASS, delay="action=8-12 observation_loss=0.05", method="conservative-bpql"
        )
    env = pmdc.make_env(POINT_MASS, delay="action=8-12 observation=1-5", method="conservative-bpql")
    assert env.alpha == 12
