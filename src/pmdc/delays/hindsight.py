"""BPQL's view: the augmented state for the actor, and the true transitions revealed in hindsight.

Belief-projection Q-learning (BPQL; Kim et al., NeurIPS 2023) learns its critic on the
undelayed system's own state, which the agent learns a delay later, and its actor on the
augmented state it acts on: the actor maximises the critic's value of the true state its action
will meet (their eq. 11-13). Under a constant action delay ``alpha`` (a playout buffer makes a
random one so), the action chosen at the agent's step ``n`` is applied at the system's step
``n + alpha``; the transition it takes part in, ``s_{n + alpha} -> s_{n + alpha + 1}``, is known
once both states have arrived, whatever the observation delay. :class:`HindsightTransitions`
keeps each step's actor data until then and reports the whole transition in
``info["hindsight"]``:

``(x_n, a_n, r, x_{n + 1}, c_n, c_{n + 1})``: the actor's observations ``x`` (A-SAC's augmented
view, with the delays), the action, the reward of the true transition, ``-||x_R - x_L||`` of
``s_{n + alpha + 1}`` (the system's own reward function: the paper's known reward), and the
critic's observations ``c``: ``s_{n + alpha}``, and in the teleoperation layout also the local
arm's position when the packet left, which the setpoint it carries is relative to, and the
remote PD's error of the step before (eq. 6's ``e_prev``, set by the previous packet's setpoint,
which the derivative term reads: without it the critic's state is not Markov, and ``Q(c_n,
a_n)`` averages over the action before).

Behind a residual view (:class:`~pmdc.correction.residual.ForecastResidual`, whose action moves
the forecast PD's packet), the critic's observations also hold the forecast PD's packet of the
step, ``info["base_action"]``: the packet applied is that one moved by the action, so without it
``Q(c_n, a_n)`` would average over the packets the forecast PD sent.

Transitions whose states never arrive (the agent's last actions, which land after the system's
episode, or packets still in flight or lost when it ends) are dropped.

The **conservative agent** (Lee et al., 2025, arXiv 2507.18992) holds every command and every
observation to its link's largest delay (:class:`~pmdc.delays.RandomDelay` ``playout`` and
``observation_playout``), so that random delays become constant and BPQL applies unchanged.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from pmdc.delays.views import channel_of
from pmdc.envs.base import LocalRemoteEnv
from pmdc.envs.teleop import local_site_of

#: One revealed transition: actor observation, action, reward, next actor observation, critic
#: observation, next critic observation.
Transition = tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray, np.ndarray]


class HindsightTransitions(
    gym.Wrapper[np.ndarray, np.ndarray, Any, Any], gym.utils.RecordConstructorArgs
):
    """Reports each step's true transition once the channel has revealed it (module docstring).

    Args:
        env: the actor's view (A-SAC's augmented view, or a residual view) of a channel whose
            action delay is constant or held constant by a playout buffer, and lossless.
        base_action_size: the size of ``info["base_action"]``, the packet a residual view's
            action moves, which the critic then reads as well (0: a view without one).

    Attributes:
        critic_dim: the size of the critic's observation.
        alpha: the constant action delay, in steps.

    Raises:
        ValueError: for a random action delay without a playout buffer, or action loss.
    """

    def __init__(self, env: gym.Env[Any, Any], base_action_size: int = 0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, base_action_size=base_action_size)
        gym.Wrapper.__init__(self, env)
        channel = self.channel = channel_of(env)
        alpha = channel.constant_action_delay
        if alpha is None:
            raise ValueError(
                "HindsightTransitions needs a constant, lossless action delay (or a playout "
                f"buffer), got {channel.action_delay!r} with action_loss={channel.action_loss}"
            )
        self.alpha = alpha
        system = channel.unwrapped
        if not isinstance(system, LocalRemoteEnv):
            raise TypeError(
                f"HindsightTransitions needs a local-remote system, got {type(system).__name__}"
            )
        self.system: LocalRemoteEnv = system
        self.teleop = local_site_of(env) is not None
        state_space = channel.observation_space
        assert isinstance(state_space, gym.spaces.Box)
        if base_action_size and not self.teleop:
            raise ValueError(
                f"base_action_size must be 0 outside the teleop layout (a residual view sends "
                f"setpoints), got {base_action_size!r}"
            )
        self.base_action_size = base_action_size
        self.critic_dim = state_space.shape[0] + (6 if self.teleop else 0) + base_action_size
        self._step = 0
        self._observation = np.zeros(0)
        self._states: dict[int, np.ndarray] = {}  # true states by time
        self._sent_from: dict[int, np.ndarray] = {}  # the local position as step n's packet left
        self._memory: dict[int, np.ndarray] = {}  # the remote PD's previous error by time
        self._base: dict[int, np.ndarray] = {}  # the residual view's base packet by step
        self._pending: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the view; nothing is pending."""
        observation, info = self.env.reset(seed=seed, options=options)
        self._step, self._observation = 0, observation
        self._states = {0: np.array(self.system.latest_observation, dtype=np.float64)}
        self._sent_from, self._pending, self._base = {}, {}, {}
        self._memory = {0: self.system.previous_error.copy()} if self.teleop else {}
        return observation, {**info, "hindsight": []}

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the view; ``info["hindsight"]`` holds the transitions completed now."""
        step = self._step
        if self.teleop:  # the local site's arm now: what this packet's setpoint is relative to
            self._sent_from[step] = np.array(self.system.latest_observation[6:9])
        observation, reward, terminated, truncated, info = self.env.step(action)
        if self.teleop:  # the system has stepped once: its time is now step + 1
            self._memory[step + 1] = self.system.previous_error.copy()
        if self.base_action_size:
            self._base[step] = np.asarray(info["base_action"], dtype=np.float64)
        self._pending[step] = (self._observation, np.array(action, dtype=np.float32), observation)
        self._step, self._observation = step + 1, observation
        for time, state in info["arrivals"]:
            self._states[time] = np.asarray(state, dtype=np.float64)
        info["hindsight"] = self._completed()
        return observation, reward, terminated, truncated, info

    def _completed(self) -> list[Transition]:
        completed = []
        for step in sorted(self._pending):
            applied = step + self.alpha  # the system step that applies this step's action
            if applied not in self._states or applied + 1 not in self._states:
                continue
            if self.teleop and step + 1 not in self._sent_from:
                continue  # the next packet has not left yet (no observation delay)
            observation, action, next_observation = self._pending.pop(step)
            critic = self._critic(applied, step)
            next_critic = self._critic(applied + 1, step + 1)
            reward = float(self.system.reward_from_observation(self._states[applied + 1]))
            completed.append((observation, action, reward, next_observation, critic, next_critic))
        oldest = min(self._pending, default=self._step) + self.alpha
        for time in [time for time in self._states if time < oldest]:
            del self._states[time]
        for time in [time for time in self._memory if time < oldest]:
            del self._memory[time]
        for sent in [sent for sent in self._sent_from if sent < oldest - self.alpha]:
            del self._sent_from[sent]
            self._base.pop(sent, None)
        return completed

    def _critic(self, time: int, step: int) -> np.ndarray:
        if not self.teleop:
            return self._states[time]
        parts = [self._states[time], self._sent_from[step], self._memory[time]]
        if self.base_action_size:
            parts.append(self._base[step])
        return np.concatenate(parts)
