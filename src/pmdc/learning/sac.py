"""Soft Actor-Critic (Haarnoja et al., 2018) written for small problems on one CPU core.

The same algorithm as Stable-Baselines3's ``SAC`` with its defaults (twin critics, target
networks updated by Polyak averaging, automatic entropy tuning towards ``-dim(A)``, a
tanh-squashed Gaussian policy), built for speed where SB3 pays per-operation overhead:

* every network is a :class:`~pmdc.learning.nets.BatchedMLP`: the twin critics are one of two
  members, evaluated together;
* several seeds train as one: :func:`update_batch` concatenates their networks into one batched
  network per role, so a grid cell's five seeds pay the per-operation overhead of autograd and
  the optimisers once, and each seed's arithmetic is what it is alone;
* the replay buffer is preallocated tensors, sampled with one indexing operation;
* the target update is one fused ``torch._foreach_lerp_``; Adam runs fused, over every seed;
* the actor's and the entropy coefficient's losses share one policy sample, and the critics
  enter the actor's loss as constants;
* optionally (``bf16=True``) the matrix products run in bfloat16 under ``torch.autocast``,
  which uses the CPU's AMX units: about 5x the fp32 matmul rate on this machine's cores.

With ``critic_dim`` the critics read an observation of their own (an asymmetric actor-critic):
BPQL's critic on the true state of the undelayed system, learnt in hindsight, while the actor
acts on the augmented state (:mod:`pmdc.delays.hindsight`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch
from torch.nn import functional

from pmdc.learning.nets import AdamState, BatchedMLP, adam_step, mlp_forward, stacked

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0  # as SB3


@dataclass(frozen=True, kw_only=True)
class SACConfig:
    """SAC hyper-parameters; the defaults are SB3's, with the paper's buffer and start.

    Attributes:
        hidden: hidden widths of the actor and of each critic (SB3: 256, 256).
        learning_rate: Adam's learning rate for actor, critics and entropy coefficient.
        buffer_size: replay capacity (the paper: 20,000).
        learning_starts: steps of uniformly random actions before learning (the paper: 20,000).
        batch_size: transitions per gradient step.
        tau: Polyak coefficient of the target critics.
        gamma: discount factor.
        train_freq: environment steps between training calls.
        gradient_steps: gradient steps per training call.
        initial_entropy_coefficient: starting value of the tuned entropy coefficient.
        bf16: run the networks' matrix products in bfloat16 (autocast).
    """

    hidden: tuple[int, ...] = (256, 256)
    learning_rate: float = 3e-4
    buffer_size: int = 20_000
    learning_starts: int = 20_000
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.99
    train_freq: int = 1
    gradient_steps: int = 1
    initial_entropy_coefficient: float = 1.0
    bf16: bool = False

    def __post_init__(self) -> None:
        for name in ("buffer_size", "batch_size", "train_freq"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.learning_starts < 0 or self.gradient_steps < 0:
            raise ValueError(
                "learning_starts and gradient_steps must be >= 0, "
                f"got {self.learning_starts} and {self.gradient_steps}"
            )
        if not 0.0 < self.tau <= 1.0 or not 0.0 <= self.gamma <= 1.0:
            raise ValueError(
                f"tau must be in (0, 1] and gamma in [0, 1], got {self.tau}, {self.gamma}"
            )


#: Named configurations: ``paper`` (the defaults) and ``quick`` (small and early, for smoke runs).
SAC_PRESETS: dict[str, SACConfig] = {
    "paper": SACConfig(),
    "quick": SACConfig(hidden=(64, 64), buffer_size=20_000, learning_starts=500, batch_size=64),
}


class Batch(NamedTuple):
    """A minibatch of transitions; the critics' observations are the actor's unless given."""

    observations: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_observations: torch.Tensor
    terminations: torch.Tensor
    critic_observations: torch.Tensor
    next_critic_observations: torch.Tensor


#: The buffer's columns, in :class:`Batch`'s order.
_COLUMNS = (
    "observations",
    "actions",
    "rewards",
    "next_observations",
    "terminations",
    "critic_observations",
    "next_critic_observations",
)


class ReplayBuffer:
    """A ring buffer of transitions in preallocated float32 tensors.

    With ``critic_dim`` each transition also holds the critics' own observation and next one.
    """

    def __init__(
        self, capacity: int, obs_dim: int, action_dim: int, critic_dim: int | None = None
    ) -> None:
        self.observations = torch.zeros((capacity, obs_dim))
        self.actions = torch.zeros((capacity, action_dim))
        self.rewards = torch.zeros((capacity, 1))
        self.next_observations = torch.zeros((capacity, obs_dim))
        self.terminations = torch.zeros((capacity, 1))
        self.asymmetric = critic_dim is not None
        if critic_dim is None:  # the critics read the actor's observations
            self.critic_observations = self.observations
            self.next_critic_observations = self.next_observations
        else:
            self.critic_observations = torch.zeros((capacity, critic_dim))
            self.next_critic_observations = torch.zeros((capacity, critic_dim))
        self.size = self.position = 0

    def add(
        self,
        observation: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_observation: np.ndarray,
        terminated: bool,
        critic_observation: np.ndarray | None = None,
        next_critic_observation: np.ndarray | None = None,
    ) -> None:
        """Store one transition; ``terminated`` (not truncation) stops the bootstrap.

        Raises:
            ValueError: for critic observations missing from an asymmetric buffer, or given to
                a symmetric one.
        """
        if self.asymmetric != (critic_observation is not None) or (
            (critic_observation is None) != (next_critic_observation is None)
        ):
            raise ValueError(
                "critic_observation and next_critic_observation are needed exactly when the "
                "buffer has a critic_dim"
            )
        index = self.position
        self.observations[index] = torch.from_numpy(np.asarray(observation, dtype=np.float32))
        self.actions[index] = torch.from_numpy(np.asarray(action, dtype=np.float32))
        self.rewards[index, 0] = float(reward)
        self.next_observations[index] = torch.from_numpy(
            np.asarray(next_observation, dtype=np.float32)
        )
        self.terminations[index, 0] = float(terminated)
        if self.asymmetric:
            for column, value in (
                (self.critic_observations, critic_observation),
                (self.next_critic_observations, next_critic_observation),
            ):
                column[index] = torch.from_numpy(np.asarray(value, dtype=np.float32))
        self.position = (self.position + 1) % len(self.observations)
        self.size = min(self.size + 1, len(self.observations))

    def sample(self, batch_size: int, generator: torch.Generator) -> Batch:
        """A uniform minibatch."""
        index = torch.randint(self.size, (batch_size,), generator=generator)
        observations, next_observations = self.observations[index], self.next_observations[index]
        if self.asymmetric:
            critic = self.critic_observations[index], self.next_critic_observations[index]
        else:
            critic = observations, next_observations
        return Batch(
            observations,
            self.actions[index],
            self.rewards[index],
            next_observations,
            self.terminations[index],
            *critic,
        )

    def _stored(self) -> tuple[str, ...]:
        return _COLUMNS if self.asymmetric else _COLUMNS[:5]

    def state_dict(self) -> dict[str, Any]:
        """The stored transitions, for checkpoints."""
        state: dict[str, Any] = {
            name: getattr(self, name)[: self.size].clone() for name in self._stored()
        }
        state["position"] = self.position
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved."""
        size = len(state["observations"])
        for name in self._stored():
            getattr(self, name)[:size] = state[name]
        self.size, self.position = size, int(state["position"])


def _squashed(
    outputs: torch.Tensor, noise: torch.Tensor | None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Actions in ``[-1, 1]`` and their log-probabilities from the actor's ``(mean, log-std)``.

    ``outputs`` is ``(..., 2 * action_dim)``; ``noise=None`` gives the mean action.
    """
    mean, log_std = outputs.float().chunk(2, dim=-1)
    if noise is None:
        return torch.tanh(mean), torch.zeros((*mean.shape[:-1], 1))
    log_std = log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)
    pre_tanh = mean + log_std.exp() * noise  # the reparameterisation trick
    action = torch.tanh(pre_tanh)
    # log N(pre_tanh; mean, std) minus the log-determinant of tanh (SAC paper, appendix C).
    log_prob = (-0.5 * noise.pow(2) - log_std - 0.5 * np.log(2.0 * np.pi)).sum(-1, keepdim=True)
    log_prob = log_prob - torch.log1p(-action.pow(2) + 1e-6).sum(-1, keepdim=True)
    return action, log_prob


class SAC:
    """One seed's SAC learner: networks, optimiser state, replay and random stream.

    The actor is a tanh-squashed Gaussian policy (an MLP whose last layer gives the mean and
    log-std), the twin critics one :class:`~pmdc.learning.nets.BatchedMLP` of two members.
    :func:`act_batch` and :func:`update_batch` run many learners (one per seed) as one batched
    network; :meth:`act` and :meth:`update` are those for this learner alone, the same arithmetic.

    Args:
        obs_dim: size of the observation.
        action_dim: size of the action, in ``[-1, 1]``.
        config: hyper-parameters.
        seed: seeds the initial weights, exploration noise and minibatch draws.
        critic_dim: size of the critics' own observation (BPQL's true state), if they have one.

    Example:
        >>> import numpy as np
        >>> agent = SAC(3, 1, SACConfig(hidden=(8,), learning_starts=4, batch_size=4), seed=0)
        >>> for _ in range(4):
        ...     agent.buffer.add(np.zeros(3), np.zeros(1), 1.0, np.zeros(3), False)
        >>> sorted(agent.update())
        ['actor_loss', 'critic_loss', 'entropy_coefficient']
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        config: SACConfig,
        seed: int = 0,
        critic_dim: int | None = None,
    ) -> None:
        self.config = config
        self.obs_dim, self.action_dim, self.critic_dim = obs_dim, action_dim, critic_dim
        self.generator = torch.Generator().manual_seed(seed)
        self.actor = BatchedMLP(1, [obs_dim, *config.hidden, 2 * action_dim], self.generator)
        sizes = [(obs_dim if critic_dim is None else critic_dim) + action_dim, *config.hidden, 1]
        self.critics = BatchedMLP(2, sizes, self.generator)
        self.target_critics = BatchedMLP(2, sizes, self.generator)
        self.target_critics.load_state_dict(self.critics.state_dict())
        self.target_critics.requires_grad_(False)
        self.log_entropy_coefficient = torch.tensor(
            [float(np.log(config.initial_entropy_coefficient))], requires_grad=True
        )
        self.target_entropy = -float(action_dim)
        self.actor_adam = AdamState(list(self.actor.parameters()))
        self.critic_adam = AdamState(list(self.critics.parameters()))
        self.entropy_adam = AdamState([self.log_entropy_coefficient])
        self.buffer = ReplayBuffer(config.buffer_size, obs_dim, action_dim, critic_dim)
        self.updates = 0

    def act(self, observation: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """The policy's action for one observation."""
        return act_batch([self], np.asarray(observation)[None], deterministic)[0]

    @torch.no_grad()
    def bellman_residuals(
        self, stored: slice, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """The critics' errors against their own training target on replay rows ``stored``.

        ``mean_i Q_i(c, a) - y`` with :func:`update_batch`'s target ``y = r + gamma (1 - d)
        (min_j Q'_j(c', a') - alpha log pi(a' | x'))``, ``a' ~ pi(x')`` drawn from ``generator``
        (default: a fresh one, seed 0, so that the learner's own stream stays untouched):
        ``(rows, 1)``. The twins are averaged at ``(c, a)``, each being trained on its own.
        """
        generator = generator or torch.Generator().manual_seed(0)
        rows = Batch(*(getattr(self.buffer, name)[stored][None] for name in _COLUMNS))
        noise = torch.randn((1, rows.observations.shape[1], self.action_dim), generator=generator)
        alpha = self.log_entropy_coefficient.detach().exp()[:, None, None]
        with _autocast(self.config):
            target = _bellman_target(
                stacked([self.actor]), stacked([self.target_critics]), rows, alpha, noise,
                self.config.gamma,
            )  # fmt: skip
            q = _q(stacked([self.critics]), rows.critic_observations, rows.actions)
        return (q[0].mean(dim=0) - target[0]).float()

    @torch.no_grad()
    def soft_values(
        self,
        stored: slice | torch.Tensor,
        generator: torch.Generator | None = None,
        *,
        following: bool = False,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The policy's soft value, as the critic target has it, at replay rows ``stored``.

        ``min_j Q'_j(c, a) - alpha log pi(a | x)``, ``a ~ pi(x)`` drawn from ``generator``
        (default: a fresh one, seed 0), at each row's state, or with ``following`` at its next
        state (the target's bootstrap, before ``gamma (1 - d)``), and its entropy bonus
        ``-alpha log pi(a | x)``: each ``(rows, 1)``.
        """
        generator = generator or torch.Generator().manual_seed(0)
        prefix = "next_" if following else ""
        observations = getattr(self.buffer, f"{prefix}observations")[stored][None]
        critic_observations = getattr(self.buffer, f"{prefix}critic_observations")[stored][None]
        noise = torch.randn((1, observations.shape[1], self.action_dim), generator=generator)
        alpha = self.log_entropy_coefficient.detach().exp()[:, None, None]
        with _autocast(self.config):
            value, bonus = _soft_value(
                stacked([self.actor]), stacked([self.target_critics]), observations,
                critic_observations, alpha, noise,
            )  # fmt: skip
        return value[0].float(), bonus[0].float()

    @torch.no_grad()
    def q_values(self, observations: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """The twin critics' values, ``(batch, .) -> (2, batch, 1)``, of critic observations."""
        return _q(stacked([self.critics]), observations[None], actions[None])[0]

    def random_action(self) -> np.ndarray:
        """A uniform action in ``[-1, 1]``, for the steps before ``learning_starts``."""
        return (torch.rand(self.action_dim, generator=self.generator) * 2.0 - 1.0).numpy()

    def update(self) -> dict[str, float]:
        """One gradient step on the critics, the actor and the entropy coefficient."""
        return update_batch([self])[0]

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue training exactly: networks, optimisers, replay, RNG."""
        return {
            "actor": self.actor.state_dict(),
            "critics": self.critics.state_dict(),
            "target_critics": self.target_critics.state_dict(),
            "log_entropy_coefficient": self.log_entropy_coefficient.detach().clone(),
            "actor_adam": self.actor_adam.state_dict(),
            "critic_adam": self.critic_adam.state_dict(),
            "entropy_adam": self.entropy_adam.state_dict(),
            "buffer": self.buffer.state_dict(),
            "generator": self.generator.get_state(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved.

        Raises:
            ValueError: for the state of an older pmdc's learner (separate actor layers and
                ``torch.optim`` optimisers), which this one cannot continue.
        """
        if "actor_adam" not in state:
            raise ValueError(
                "the checkpoint holds a SAC learner of an older pmdc (before seeds trained in "
                "batches); it cannot be continued: retrain the run"
            )
        self.actor.load_state_dict(state["actor"])
        self.critics.load_state_dict(state["critics"])
        self.target_critics.load_state_dict(state["target_critics"])
        with torch.no_grad():
            self.log_entropy_coefficient.copy_(state["log_entropy_coefficient"])
        self.actor_adam.load_state_dict(state["actor_adam"])
        self.critic_adam.load_state_dict(state["critic_adam"])
        self.entropy_adam.load_state_dict(state["entropy_adam"])
        self.buffer.load_state_dict(state["buffer"])
        self.generator.set_state(state["generator"])
        self.updates = int(state["updates"])


def _autocast(config: SACConfig) -> torch.autocast:
    return torch.autocast("cpu", dtype=torch.bfloat16, enabled=config.bf16)


def _shared_config(agents: Sequence[SAC]) -> SACConfig:
    """The learners' one configuration; batching learners of different shapes is refused."""
    first = agents[0]
    for agent in agents[1:]:
        if (agent.config, agent.obs_dim, agent.action_dim, agent.critic_dim) != (
            first.config,
            first.obs_dim,
            first.action_dim,
            first.critic_dim,
        ):
            raise ValueError(
                "learners batched together must share their configuration and dimensions"
            )
    return first.config


def _noise(agents: Sequence[SAC], rows: int) -> torch.Tensor:
    """``(seeds, rows, action_dim)`` standard normal draws, each seed's from its own stream."""
    return torch.stack(
        [torch.randn((rows, agent.action_dim), generator=agent.generator) for agent in agents]
    )


@torch.no_grad()
def act_batch(
    agents: Sequence[SAC], observations: np.ndarray, deterministic: bool = False
) -> np.ndarray:
    """Each learner's action for its own observation, ``(seeds, obs_dim) -> (seeds, action)``."""
    config = _shared_config(agents)
    obs = torch.as_tensor(np.asarray(observations, dtype=np.float32))[:, None, :]
    weights, biases = stacked([agent.actor for agent in agents])
    with _autocast(config):
        outputs = mlp_forward(weights, biases, obs)
    action, _ = _squashed(outputs, None if deterministic else _noise(agents, 1))
    return action[:, 0].float().numpy()


def _q(
    critics: tuple[list[torch.Tensor], list[torch.Tensor]],
    observations: torch.Tensor,
    actions: torch.Tensor,
) -> torch.Tensor:
    """Twin critics of each seed: ``(seeds, batch, .) -> (seeds, 2, batch, 1)``."""
    inputs = torch.cat([observations, actions], dim=-1)
    seeds, batch, width = inputs.shape
    twice = inputs[:, None].expand(seeds, 2, batch, width).reshape(2 * seeds, batch, width)
    return mlp_forward(*critics, twice).float().view(seeds, 2, batch, 1)


def _bellman_target(
    actors: tuple[list[torch.Tensor], list[torch.Tensor]],
    target_critics: tuple[list[torch.Tensor], list[torch.Tensor]],
    rows: Batch,
    alpha: torch.Tensor,
    noise: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """SAC's critic target ``r + gamma (1 - d) (min_j Q'_j(c', a') - alpha log pi(a' | x'))``.

    ``a' ~ pi(x')`` by the reparameterisation ``noise``; every column of ``rows`` and ``noise``
    is ``(seeds, batch, .)``, ``alpha`` ``(seeds, 1, 1)``; the target ``(seeds, batch, 1)``.
    """
    soft_value, _ = _soft_value(
        actors, target_critics, rows.next_observations, rows.next_critic_observations, alpha,
        noise,
    )  # fmt: skip
    return rows.rewards + gamma * (1.0 - rows.terminations) * soft_value


def _soft_value(
    actors: tuple[list[torch.Tensor], list[torch.Tensor]],
    target_critics: tuple[list[torch.Tensor], list[torch.Tensor]],
    observations: torch.Tensor,
    critic_observations: torch.Tensor,
    alpha: torch.Tensor,
    noise: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The soft value and its entropy bonus, ``a ~ pi(x)`` by the reparameterisation ``noise``.

    The value is ``min_j Q'_j(c, a) - alpha log pi(a | x)``, the bonus ``-alpha log pi(a | x)``.
    Each of ``observations``, ``critic_observations`` and ``noise`` is ``(seeds, batch, .)``;
    the value and the bonus ``(seeds, batch, 1)``.
    """
    actions, log_prob = _squashed(mlp_forward(*actors, observations), noise)
    bonus = -alpha * log_prob
    return _q(target_critics, critic_observations, actions).min(dim=1).values + bonus, bonus


def update_batch(agents: Sequence[SAC]) -> list[dict[str, float]]:
    """One gradient step of every learner on its own minibatch, as one batched computation.

    Each loss is the sum over seeds of that seed's loss, so each seed's parameters receive
    exactly its own gradient; the optimiser steps each seed's parameters with its own state.
    """
    config = _shared_config(agents)
    batches = [agent.buffer.sample(config.batch_size, agent.generator) for agent in agents]
    columns = list(zip(*batches, strict=True))
    if agents[0].critic_dim is None:  # the critics read the actor's observations
        columns = columns[:5]
    stacked_columns = [torch.stack(part) for part in columns]
    obs, actions, rewards, next_obs, terminations = stacked_columns[:5]
    critic_obs, next_critic_obs = stacked_columns[5:] or (obs, next_obs)
    rows = Batch(obs, actions, rewards, next_obs, terminations, critic_obs, next_critic_obs)
    log_alpha = torch.stack([agent.log_entropy_coefficient for agent in agents])[:, :, None]
    alpha = log_alpha.detach().exp()  # (seeds, 1, 1)
    actors = stacked([agent.actor for agent in agents])
    critic_nets = [agent.critics for agent in agents]
    with _autocast(config):
        with torch.no_grad():
            targets = stacked([agent.target_critics for agent in agents])
            noise = _noise(agents, config.batch_size)
            target = _bellman_target(actors, targets, rows, alpha, noise, config.gamma)
        q = _q(stacked(critic_nets), critic_obs, actions)
        critic_loss = 0.5 * functional.mse_loss(q, target[:, None].expand_as(q), reduction="none")
        critic_loss = critic_loss.mean(dim=(2, 3)).sum(dim=1)  # SB3: half the sum over critics
    critic_loss.sum().backward()  # type: ignore[no-untyped-call]
    adam_step([agent.critic_adam for agent in agents], config.learning_rate)

    with _autocast(config):
        policy_actions, log_prob = _squashed(
            mlp_forward(*actors, obs), _noise(agents, config.batch_size)
        )
        # The updated critics, as constants: the actor's loss must not train them.
        critics = stacked(critic_nets, detach=True)
        q_policy = _q(critics, critic_obs, policy_actions).min(dim=1).values
        actor_loss = (alpha * log_prob - q_policy).mean(dim=(1, 2))
    actor_loss.sum().backward()  # type: ignore[no-untyped-call]
    adam_step([agent.actor_adam for agent in agents], config.learning_rate)

    entropy_loss = -(log_alpha * (log_prob.detach() + agents[0].target_entropy)).mean(dim=(1, 2))
    entropy_loss.sum().backward()  # type: ignore[no-untyped-call]
    adam_step([agent.entropy_adam for agent in agents], config.learning_rate)

    with torch.no_grad():
        torch._foreach_lerp_(
            [p for agent in agents for p in agent.target_critics.parameters()],
            [p for agent in agents for p in agent.critics.parameters()],
            config.tau,
        )
    for agent in agents:
        agent.updates += 1
    critic_values, actor_values = critic_loss.tolist(), actor_loss.tolist()
    alpha_values = alpha.flatten().tolist()
    return [
        {
            "critic_loss": critic_values[k],
            "actor_loss": actor_values[k],
            "entropy_coefficient": alpha_values[k],
        }
        for k in range(len(agents))
    ]
