"""Learners batched over seeds compute exactly what each computes alone."""

import dataclasses

import numpy as np
import pytest
import torch

from pmdc.learning.dynamics import DynamicsConfig, EnsembleDynamics, train_ensembles
from pmdc.learning.sac import SAC, SACConfig, act_batch, update_batch

CONFIG = SACConfig(hidden=(32, 32), batch_size=16, learning_starts=0)


def agent(seed: int, config: SACConfig = CONFIG) -> SAC:
    learner = SAC(5, 2, config, seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(64):
        learner.buffer.add(
            rng.normal(size=5), rng.uniform(-1, 1, 2), rng.normal(), rng.normal(size=5), False
        )
    return learner


def parameters(learner: SAC) -> list[torch.Tensor]:
    return [
        *learner.actor.parameters(),
        *learner.critics.parameters(),
        *learner.target_critics.parameters(),
        learner.log_entropy_coefficient,
    ]


def same(first: SAC, second: SAC) -> bool:
    pairs = zip(parameters(first), parameters(second), strict=True)
    return all(torch.equal(a, b) for a, b in pairs)


@pytest.mark.parametrize("bf16", [False, True])
def test_a_batched_update_is_each_seeds_own_update(bf16: bool) -> None:
    config = dataclasses.replace(CONFIG, bf16=bf16)
    alone = [agent(seed, config) for seed in range(3)]
    together = [agent(seed, config) for seed in range(3)]
    for _ in range(5):
        losses = [learner.update() for learner in alone]
        assert update_batch(together) == losses
    assert all(same(a, b) for a, b in zip(alone, together, strict=True))
    assert not same(together[0], together[1])


def test_a_seed_left_out_of_updates_goes_on_as_if_they_never_happened() -> None:
    alone, batched, other = agent(0), agent(0), agent(1)
    for _ in range(5):
        alone.update()
    for learners, times in (([batched, other], 2), ([other], 3), ([batched, other], 3)):
        for _ in range(times):
            update_batch(learners)
    assert batched.updates == alone.updates == 5
    assert same(alone, batched)


def test_batched_actions_are_each_seeds_own() -> None:
    observations = np.random.default_rng(0).normal(size=(3, 5))
    alone, together = [agent(seed) for seed in range(3)], [agent(seed) for seed in range(3)]
    expected = [learner.act(obs) for learner, obs in zip(alone, observations, strict=True)]
    np.testing.assert_array_equal(act_batch(together, observations), np.stack(expected))


def ensemble(seed: int) -> EnsembleDynamics:
    model = EnsembleDynamics(3, 1, DynamicsConfig(hidden=(16,), learning_starts=10), seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(20):
        model.add(rng.normal(size=3), rng.normal(size=1), rng.normal(size=3))
    return model


def test_ensembles_trained_together_learn_what_each_learns_alone() -> None:
    alone, together = [ensemble(seed) for seed in range(2)], [ensemble(seed) for seed in range(2)]
    for _ in range(4):
        losses = [model.train_step() for model in alone]
        np.testing.assert_allclose(train_ensembles(together), losses, rtol=1e-6)
    state = np.ones(3)
    for first, second in zip(alone, together, strict=True):
        np.testing.assert_array_equal(first(state, np.ones(1)), second(state, np.ones(1)))


def asymmetric(seed: int) -> SAC:
    learner = SAC(5, 2, CONFIG, seed=seed, critic_dim=3)
    rng = np.random.default_rng(seed)
    for _ in range(64):
        learner.buffer.add(
            rng.normal(size=5),
            rng.uniform(-1, 1, 2),
            rng.normal(),
            rng.normal(size=5),
            False,
            rng.normal(size=3),
            rng.normal(size=3),
        )
    return learner


def test_learners_whose_critics_read_their_own_observations_batch_exactly_too() -> None:
    alone, together = (
        [asymmetric(seed) for seed in range(2)],
        [asymmetric(seed) for seed in range(2)],
    )
    for _ in range(3):
        losses = [learner.update() for learner in alone]
        assert update_batch(together) == losses
    assert all(same(a, b) for a, b in zip(alone, together, strict=True))
