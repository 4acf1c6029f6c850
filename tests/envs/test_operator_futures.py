"""The operator's sampled futures: forks that know its state now and draw the rest afresh."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import pmdc  # noqa: F401  (registers the environments)
from pmdc.envs.operators import HumanLikeOperator, ScriptedPushOperator, fork_operator


def teleop_system(env_id: str, operator: str):
    system = gym.make(env_id, layout="teleop", operator=operator).unwrapped
    system.reset(seed=5)
    return system


def run_on(system, steps: int) -> np.ndarray:
    """The local arm's positions over the next ``steps`` steps of the episode itself."""
    positions = []
    for _ in range(steps):
        system.step(system.initial_command)
        positions.append(system.local_state()[0])
    return np.array(positions)


@pytest.mark.parametrize("env_id", ["pmdc/LocalRemotePointMass-v0", "pmdc/LocalRemotePush-v0"])
def test_a_deterministic_operators_futures_are_its_future(env_id):
    system = teleop_system(env_id, "scripted")
    run_on(system, 7)
    futures = system.operator_futures(12, 3, np.random.default_rng(0))
    assert futures.shape == (3, 12, 3)
    np.testing.assert_array_equal(futures, np.broadcast_to(run_on(system, 12), futures.shape))


@pytest.mark.parametrize("env_id", ["pmdc/LocalRemotePointMass-v0", "pmdc/LocalRemotePush-v0"])
def test_sampling_futures_leaves_the_episode_as_it_was(env_id):
    looked, plain = teleop_system(env_id, "human"), teleop_system(env_id, "human")
    for _ in range(4):
        looked.operator_futures(6, 2, np.random.default_rng(1))
        run_on(looked, 5)
        run_on(plain, 5)
    np.testing.assert_array_equal(run_on(looked, 20), run_on(plain, 20))
    np.testing.assert_array_equal(looked.latest_observation, plain.latest_observation)


def test_a_human_like_operators_futures_spread_and_repeat_with_the_generator():
    system = teleop_system("pmdc/LocalRemotePointMass-v0", "human")
    run_on(system, 3)
    first = system.operator_futures(10, 8, np.random.default_rng(2))
    again = system.operator_futures(10, 8, np.random.default_rng(2))
    np.testing.assert_array_equal(first, again)
    spread = first.std(axis=0).mean(axis=-1)
    assert spread[-1] > spread[0] > 0  # noise from the first step, growing with the horizon


def test_futures_hold_still_after_the_operators_episode():
    system = teleop_system("pmdc/LocalRemotePointMass-v0", "human")
    run_on(system, system.episode_steps)
    futures = system.operator_futures(5, 2, np.random.default_rng(3))
    # No command after the episode: the arm coasts to rest as the settling steps do.
    np.testing.assert_array_equal(futures, np.broadcast_to(run_on(system, 5), futures.shape))


@pytest.mark.parametrize(("name", "steps", "samples"), [("steps", 0, 2), ("samples", 3, 0)])
def test_futures_refuse_counts_below_one(name, steps, samples):
    system = teleop_system("pmdc/LocalRemotePointMass-v0", "human")
    with pytest.raises(ValueError, match=name):
        system.operator_futures(steps, samples, np.random.default_rng(0))


def test_a_fork_draws_from_its_generator_and_leaves_the_original_alone():
    operator = HumanLikeOperator(ScriptedPushOperator(), action_size=4)
    operator._rng = np.random.default_rng(9)
    state = operator._rng.bit_generator.state
    fork = fork_operator(operator, np.random.default_rng(4))
    assert fork is not operator and fork.operator is not operator.operator
    assert fork._rng.bit_generator.state == np.random.default_rng(4).bit_generator.state
    assert operator._rng.bit_generator.state == state
