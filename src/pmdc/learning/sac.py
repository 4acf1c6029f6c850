"""Soft Actor-Critic (Haarnoja et al., 2018) written for small problems on one CPU core.

The same algorithm as Stable-Baselines3's ``SAC`` with its defaults (twin critics, target
networks updated by Polyak averaging, automatic entropy tuning towards ``-dim(A)``, a
tanh-squashed Gaussian policy), built for speed where SB3 pays per-operation overhead:

* the twin critics are one :class:`~pmdc.learning.nets.BatchedMLP` of two members, evaluated
  together;
* the replay buffer is preallocated tensors, sampled with one indexing operation;
* the target update is one fused ``torch._foreach_lerp_``; the networks' Adam runs fused;
* the actor's and the entropy coefficient's losses share one policy sample, and the critics'
  parameters are frozen while the actor's loss is back-propagated through them;
* optionally (``bf16=True``) the matrix products run in bfloat16 under ``torch.autocast``,
  which uses the CPU's AMX units: about 5x the fp32 matmul rate on this machine's cores.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import nn
from torch.nn import functional

from pmdc.learning.nets import BatchedMLP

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
    """A minibatch of transitions."""

    observations: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_observations: torch.Tensor
    terminations: torch.Tensor


class ReplayBuffer:
    """A ring buffer of transitions in preallocated float32 tensors."""

    def __init__(self, capacity: int, obs_dim: int, action_dim: int) -> None:
        self.observations = torch.zeros((capacity, obs_dim))
        self.actions = torch.zeros((capacity, action_dim))
        self.rewards = torch.zeros((capacity, 1))
        self.next_observations = torch.zeros((capacity, obs_dim))
        self.terminations = torch.zeros((capacity, 1))
        self.size = self.position = 0

    def add(
        self,
        observation: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_observation: np.ndarray,
        terminated: bool,
    ) -> None:
        """Store one transition; ``terminated`` (not truncation) stops the bootstrap."""
        index = self.position
        self.observations[index] = torch.from_numpy(np.asarray(observation, dtype=np.float32))
        self.actions[index] = torch.from_numpy(np.asarray(action, dtype=np.float32))
        self.rewards[index, 0] = float(reward)
        self.next_observations[index] = torch.from_numpy(
            np.asarray(next_observation, dtype=np.float32)
        )
        self.terminations[index, 0] = float(terminated)
        self.position = (self.position + 1) % len(self.observations)
        self.size = min(self.size + 1, len(self.observations))

    def sample(self, batch_size: int, generator: torch.Generator) -> Batch:
        """A uniform minibatch."""
        index = torch.randint(self.size, (batch_size,), generator=generator)
        return Batch(
            self.observations[index],
            self.actions[index],
            self.rewards[index],
            self.next_observations[index],
            self.terminations[index],
        )

    def state_dict(self) -> dict[str, Any]:
        """The stored transitions, for checkpoints."""
        return {
            "observations": self.observations[: self.size].clone(),
            "actions": self.actions[: self.size].clone(),
            "rewards": self.rewards[: self.size].clone(),
            "next_observations": self.next_observations[: self.size].clone(),
            "terminations": self.terminations[: self.size].clone(),
            "position": self.position,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved."""
        size = len(state["observations"])
        for name in ("observations", "actions", "rewards", "next_observations", "terminations"):
            getattr(self, name)[:size] = state[name]
        self.size, self.position = size, int(state["position"])


class Actor(nn.Module):
    """A tanh-squashed Gaussian policy: an MLP trunk, then mean and log-std heads."""

    def __init__(self, obs_dim: int, action_dim: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = obs_dim
        for size in hidden:
            layers += [nn.Linear(width, size), nn.ReLU()]
            width = size
        self.trunk = nn.Sequential(*layers)
        self.mean = nn.Linear(width, action_dim)
        self.log_std = nn.Linear(width, action_dim)

    def forward(
        self, observations: torch.Tensor, noise: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Actions in ``[-1, 1]`` and their log-probabilities; ``noise=None`` gives the mean."""
        features = self.trunk(observations)
        mean = self.mean(features).float()
        if noise is None:
            return torch.tanh(mean), torch.zeros(len(mean), 1)
        log_std = self.log_std(features).float().clamp(LOG_STD_MIN, LOG_STD_MAX)
        std = log_std.exp()
        pre_tanh = mean + std * noise  # the reparameterisation trick
        action = torch.tanh(pre_tanh)
        # log N(pre_tanh; mean, std) minus the log-determinant of tanh (SAC paper, appendix C).
        log_prob = (-0.5 * noise.pow(2) - log_std - 0.5 * np.log(2.0 * np.pi)).sum(1, keepdim=True)
        log_prob = log_prob - torch.log1p(-action.pow(2) + 1e-6).sum(1, keepdim=True)
        return action, log_prob


class SAC:
    """The SAC learner: networks, optimisers, replay and one ``update()`` per gradient step.

    Args:
        obs_dim: size of the observation.
        action_dim: size of the action, in ``[-1, 1]``.
        config: hyper-parameters.
        seed: seeds the initial weights, exploration noise and minibatch draws.

    Example:
        >>> import numpy as np
        >>> agent = SAC(3, 1, SACConfig(hidden=(8,), learning_starts=4, batch_size=4), seed=0)
        >>> for _ in range(4):
        ...     agent.buffer.add(np.zeros(3), np.zeros(1), 1.0, np.zeros(3), False)
        >>> sorted(agent.update())
        ['actor_loss', 'critic_loss', 'entropy_coefficient']
    """

    def __init__(self, obs_dim: int, action_dim: int, config: SACConfig, seed: int = 0) -> None:
        self.config = config
        self.obs_dim, self.action_dim = obs_dim, action_dim
        torch.manual_seed(seed)  # nn.Linear initialisation draws from the global generator
        self.generator = torch.Generator().manual_seed(seed)
        self.actor = Actor(obs_dim, action_dim, config.hidden)
        sizes = [obs_dim + action_dim, *config.hidden, 1]
        self.critics = BatchedMLP(2, sizes, self.generator)
        self.target_critics = BatchedMLP(2, sizes, self.generator)
        self.target_critics.load_state_dict(self.critics.state_dict())
        self.target_critics.requires_grad_(False)
        self.log_entropy_coefficient = torch.tensor(
            [float(np.log(config.initial_entropy_coefficient))], requires_grad=True
        )
        self.target_entropy = -float(action_dim)
        lr = config.learning_rate
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=lr, fused=True)
        self.critic_optimizer = torch.optim.Adam(self.critics.parameters(), lr=lr, fused=True)
        self.entropy_optimizer = torch.optim.Adam([self.log_entropy_coefficient], lr=lr)
        self.buffer = ReplayBuffer(config.buffer_size, obs_dim, action_dim)
        self.updates = 0

    def _autocast(self) -> torch.autocast:
        return torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.config.bf16)

    def _q(
        self, critics: BatchedMLP, observations: torch.Tensor, actions: torch.Tensor
    ) -> torch.Tensor:
        inputs = torch.cat([observations, actions], dim=1)
        return critics(inputs.expand(2, -1, -1)).float()  # (2, batch, 1)

    def _noise(self, rows: int) -> torch.Tensor:
        return torch.randn((rows, self.action_dim), generator=self.generator)

    @torch.no_grad()
    def act(self, observation: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """The policy's action for one observation."""
        obs = torch.as_tensor(np.asarray(observation, dtype=np.float32))[None]
        with self._autocast():
            action, _ = self.actor(obs, None if deterministic else self._noise(1))
        return action[0].float().numpy()

    def random_action(self) -> np.ndarray:
        """A uniform action in ``[-1, 1]``, for the steps before ``learning_starts``."""
        return (torch.rand(self.action_dim, generator=self.generator) * 2.0 - 1.0).numpy()

    def update(self) -> dict[str, float]:
        """One gradient step on the critics, the actor and the entropy coefficient."""
        config = self.config
        batch = self.buffer.sample(config.batch_size, self.generator)
        alpha = self.log_entropy_coefficient.detach().exp()
        with self._autocast():
            with torch.no_grad():
                next_actions, next_log_prob = self.actor(
                    batch.next_observations, self._noise(config.batch_size)
                )
                next_q = self._q(self.target_critics, batch.next_observations, next_actions)
                soft_value = next_q.min(dim=0).values - alpha * next_log_prob
                target = batch.rewards + config.gamma * (1.0 - batch.terminations) * soft_value
            q = self._q(self.critics, batch.observations, batch.actions)
            critic_loss = 0.5 * functional.mse_loss(q, target.expand(2, -1, -1), reduction="none")
            critic_loss = critic_loss.mean(dim=(1, 2)).sum()  # SB3: half the sum over critics
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()  # type: ignore[no-untyped-call]
        self.critic_optimizer.step()

        self.critics.requires_grad_(False)  # the actor's loss must not train the critics
        with self._autocast():
            actions, log_prob = self.actor(batch.observations, self._noise(config.batch_size))
            q_policy = self._q(self.critics, batch.observations, actions).min(dim=0).values
            actor_loss = (alpha * log_prob - q_policy).mean()
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_optimizer.step()
        self.critics.requires_grad_(True)

        entropy_loss = -(
            self.log_entropy_coefficient * (log_prob.detach() + self.target_entropy)
        ).mean()
        self.entropy_optimizer.zero_grad(set_to_none=True)
        entropy_loss.backward()
        self.entropy_optimizer.step()

        with torch.no_grad():
            torch._foreach_lerp_(
                list(self.target_critics.parameters()), list(self.critics.parameters()), config.tau
            )
        self.updates += 1
        return {
            "critic_loss": float(critic_loss.detach()),
            "actor_loss": float(actor_loss.detach()),
            "entropy_coefficient": float(alpha),
        }

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue training exactly: networks, optimisers, replay, RNG."""
        return {
            "actor": self.actor.state_dict(),
            "critics": self.critics.state_dict(),
            "target_critics": self.target_critics.state_dict(),
            "log_entropy_coefficient": self.log_entropy_coefficient.detach().clone(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "entropy_optimizer": self.entropy_optimizer.state_dict(),
            "buffer": self.buffer.state_dict(),
            "generator": self.generator.get_state(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved."""
        self.actor.load_state_dict(state["actor"])
        self.critics.load_state_dict(state["critics"])
        self.target_critics.load_state_dict(state["target_critics"])
        with torch.no_grad():
            self.log_entropy_coefficient.copy_(state["log_entropy_coefficient"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.entropy_optimizer.load_state_dict(state["entropy_optimizer"])
        self.buffer.load_state_dict(state["buffer"])
        self.generator.set_state(state["generator"])
        self.updates = int(state["updates"])
