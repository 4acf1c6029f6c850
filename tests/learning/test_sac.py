import dataclasses
import io

import numpy as np
import pytest
import torch

from pmdc.learning.sac import SAC, ReplayBuffer, SACConfig

SMALL = SACConfig(hidden=(32, 32), learning_starts=64, batch_size=64, buffer_size=1_000)


def bandit_agent(seed: int = 0, config: SACConfig = SMALL) -> SAC:
    """One-step episodes with reward -(a - 0.5)^2: the best action is 0.5."""
    agent = SAC(1, 1, config, seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(500):
        action = rng.uniform(-1.0, 1.0, size=1)
        reward = -float((action[0] - 0.5) ** 2)
        agent.buffer.add(np.ones(1), action, reward, np.ones(1), True)
    return agent


def test_actions_lie_in_the_box_and_the_deterministic_one_repeats() -> None:
    agent = SAC(4, 2, SMALL, seed=0)
    observation = np.linspace(-1.0, 1.0, 4)
    samples = np.array([agent.act(observation) for _ in range(200)])
    assert samples.shape == (200, 2) and np.all(np.abs(samples) <= 1.0)
    assert samples.std(axis=0).min() > 0.1  # a fresh policy explores
    assert np.array_equal(agent.act(observation, True), agent.act(observation, True))


@pytest.mark.parametrize("bf16", [False, True])
def test_sac_learns_the_best_action_of_a_bandit(bf16: bool) -> None:
    agent = bandit_agent(config=dataclasses.replace(SMALL, bf16=bf16))
    before = abs(agent.act(np.ones(1), deterministic=True)[0] - 0.5)
    for _ in range(1_500):
        agent.update()
    after = abs(agent.act(np.ones(1), deterministic=True)[0] - 0.5)
    assert before > 0.3 and after < 0.15  # the entropy bonus keeps it a little short of 0.5


def test_bf16_changes_the_arithmetic_and_keeps_the_parameters_in_fp32() -> None:
    fp32 = bandit_agent()
    bf16 = bandit_agent(config=dataclasses.replace(SMALL, bf16=True))
    assert [fp32.update() for _ in range(3)] != [bf16.update() for _ in range(3)]
    networks = (bf16.actor, bf16.critics, bf16.target_critics)
    assert all(p.dtype == torch.float32 for net in networks for p in net.parameters())


def test_the_target_critics_follow_by_tau() -> None:
    agent = bandit_agent()
    target = [p.clone() for p in agent.target_critics.parameters()]
    agent.update()
    for old, new, online in zip(
        target, agent.target_critics.parameters(), agent.critics.parameters(), strict=True
    ):
        torch.testing.assert_close(new, old + SMALL.tau * (online - old))


def test_a_restored_agent_continues_exactly() -> None:
    original, copy = bandit_agent(seed=0), bandit_agent(seed=1)
    for _ in range(5):
        original.update()
    checkpoint = io.BytesIO()  # as checkpoints do: state_dict() shares the live tensors
    torch.save(original.state_dict(), checkpoint)
    checkpoint.seek(0)
    copy.load_state_dict(torch.load(checkpoint, weights_only=False))
    assert [original.update() for _ in range(3)] == [copy.update() for _ in range(3)]
    assert np.array_equal(original.act(np.ones(1)), copy.act(np.ones(1)))


def test_an_asymmetric_critic_values_what_its_own_observation_shows() -> None:
    # The reward is the critic observation's first entry; the actor sees nothing of it.
    config = SACConfig(hidden=(32, 32), batch_size=64, learning_starts=0, gamma=0.0)
    learner = SAC(2, 1, config, seed=0, critic_dim=1)
    rng = np.random.default_rng(0)
    for _ in range(256):
        shown = rng.choice([-1.0, 1.0])
        action = rng.uniform(-1, 1, 1)
        learner.buffer.add(np.zeros(2), action, shown, np.zeros(2), False, [shown], [shown])
    for _ in range(300):
        learner.update()
    high, low = (
        learner.q_values(torch.tensor([[value]]), torch.zeros(1, 1)).mean().item()
        for value in (1.0, -1.0)
    )
    assert high > 0.5 and low < -0.5


def test_an_asymmetric_buffer_refuses_a_transition_without_the_critics_observations() -> None:
    buffer = ReplayBuffer(4, 2, 1, critic_dim=3)
    with pytest.raises(ValueError, match="critic_observation and next_critic_observation"):
        buffer.add(np.zeros(2), np.zeros(1), 0.0, np.zeros(2), False)
    with pytest.raises(ValueError, match="exactly when the buffer has a critic_dim"):
        ReplayBuffer(4, 2, 1).add(np.zeros(2), np.zeros(1), 0.0, np.zeros(2), False, [0], [0])
