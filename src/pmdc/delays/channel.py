"""The delay channel between an agent and its environment: ``RandomDelay``.

Time is counted in agent steps. Agent step ``t`` sends action ``a_t`` and runs environment step
``t`` (while the environment's episode lasts). The contract, which the tests pin:

* An action sent at step ``t`` with delay ``k`` reaches the environment at its step ``t + k``. The
  environment applies the most recently *sent* action that has arrived; before any has arrived it
  applies ``initial_action``. Delay 0 means applied at once. With ``playout=True`` a playout
  (jitter) buffer at the receiving end holds each action until ``t + max action delay``, so every
  delay in range becomes the largest (a lost packet stays lost).
* The observation produced by environment step ``j`` with delay ``k`` reaches the agent at step
  ``j + k``. The agent receives the most recently *produced* observation that has arrived, so
  what it sees never goes back in time (a late, older packet is ignored). Before the first one
  arrives it sees the reset observation.
* Rewards travel with observations: every packet carries the cumulative reward of its episode so
  far, and the agent is paid the increase since the observation it held before. So it is credited
  when it learns of a state, a lost or overtaken packet loses no reward, and an episode's rewards
  add up to the environment's.
* Termination and truncation travel with the observation that carries them: the agent's episode
  ends when the final observation reaches it, up to ``max observation delay`` steps after the
  environment's episode ended. Those extra steps run no environment step; the actions sent in
  them are never applied. ``info["environment_steps"]`` keeps the honest count. The final packet
  is never lost (an end-of-episode message is delivered reliably); any other packet of either
  direction is lost with the configured probability and never arrives.

``info`` carries the ``info`` of the received observation, plus:

* ``observation_age``: steps since the returned observation was produced (the reset observation
  counts as produced at reset);
* ``action_age``: steps since the action applied at the environment this step was sent (the
  initial action counts as sent just before the episode), -1 when no environment step ran;
* ``observed_action_age``: the same age for the action that produced the received observation
  (0 for the reset observation); it travels in the observation packet, so the agent may use it;
* ``applied_action``: that action;
* ``environment_steps``: environment steps run so far this episode;
* ``arrivals``: every observation that arrived this step, overtaken ones included, as
  ``(time, observation)`` pairs, ``time`` being the environment steps behind the observed state
  (a learner of the dynamics may use them all, while the agent holds only the newest);
* ``environment_info``: the ``info`` of the environment step run this step (absent when none
  ran), for logging and evaluation only: an agent reading it would see through the delay.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from pmdc.delays.distributions import DelayDistribution, as_distribution


@dataclass(frozen=True)
class _ObservationPacket:
    produced: int  # environment step that produced it, -1 for the reset observation
    action_age: int  # age of the action applied in that step, 0 for the reset observation
    observation: Any
    cumulative_reward: float
    terminated: bool
    truncated: bool
    info: dict[str, Any]


def _fresh(value: Any) -> Any:
    """A copy of the arrays, dicts and lists in ``value``, sharing only immutable leaves.

    Much cheaper than ``copy.deepcopy`` on the small observations and infos of a step.
    """
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, dict):
        return {key: _fresh(item) for key, item in value.items()}
    if type(value) in (list, tuple):
        return type(value)(_fresh(item) for item in value)
    return value


def constant_delay_steps(delay: DelayDistribution, loss: float, playout: bool) -> int | None:
    """The steps every packet of a link takes, if all take the same; else ``None``.

    They do when none is lost, and the delay has one value or a playout buffer (``playout``)
    holds every packet to its largest.
    """
    if loss > 0 or (delay.min_steps != delay.max_steps and not playout):
        return None
    return delay.max_steps


def _check_loss(name: str, value: float) -> float:
    if not 0.0 <= value < 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1), got {value!r}")
    return float(value)


class RandomDelay(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """Constant, random, empirical or replayed delays on both directions, with packet loss.

    The module docstring states the contract. This is the unseen view (plain SAC: the latest
    observation only); :func:`pmdc.delays.augmented_view` and :func:`pmdc.delays.stochastic_view`
    add the actions in flight.

    Args:
        env: any Gymnasium environment.
        action_delay: an ``int`` (steps), a ``"80ms"`` string, an inclusive ``(min, max)`` pair of
            either, or a :class:`~pmdc.delays.DelayDistribution`.
        observation_delay: the same, for observations (and the rewards they carry).
        action_loss: probability that an action packet is lost.
        observation_loss: probability that an observation packet is lost.
        initial_action: applied until the first action arrives; by default the system's
            ``initial_command`` where it has one, else zeros.
        playout: hold every action until the action delay's largest value has passed since it
            was sent (a playout buffer); refused where that value is not below the system's
            ``episode_steps``, for then no action would ever be applied.
        observation_playout: the same for observations: each is delivered exactly the
            observation delay's largest value after it was produced (the conservative agent of
            Lee et al., 2025, holds both directions so).
        control_period_ms: for millisecond delays; read from ``env.unwrapped.control_period_ms``
            when not given, and then the only value allowed.
        seed: used by the first ``reset()`` called without a seed, for the environment and the
            channel alike; ``reset(seed=s)`` reseeds both from ``s``.

    Example:
        >>> import gymnasium as gym, pmdc
        >>> from pmdc.delays import RandomDelay
        >>> env = RandomDelay(gym.make("pmdc/LocalRemotePointMass-v0"), "320ms", (1, 5))
        >>> env.action_delay, env.observation_delay
        (ConstantDelay(8), UniformDelay(1, 5))
        >>> obs, info = env.reset(seed=0)
        >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        >>> info["action_age"], 1 <= info["observation_age"] + 1 <= 6
        (1, True)
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        action_delay: Any = 0,
        observation_delay: Any = 0,
        *,
        action_loss: float = 0.0,
        observation_loss: float = 0.0,
        initial_action: Any = None,
        control_period_ms: float | None = None,
        playout: bool = False,
        observation_playout: bool = False,
        seed: int | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self,
            action_delay=action_delay,
            observation_delay=observation_delay,
            action_loss=action_loss,
            observation_loss=observation_loss,
            initial_action=initial_action,
            control_period_ms=control_period_ms,
            playout=playout,
            observation_playout=observation_playout,
            seed=seed,
        )
        gym.Wrapper.__init__(self, env)
        system_period = getattr(env.unwrapped, "control_period_ms", None)
        if control_period_ms is None:
            control_period_ms = system_period
        elif system_period is not None and control_period_ms != system_period:
            raise ValueError(
                f"control_period_ms must be the environment's own, {system_period:g} ms, or "
                f"None (read from it), got {control_period_ms!r}"
            )
        self.action_delay: DelayDistribution = as_distribution(
            "action_delay", action_delay, control_period_ms
        )
        self.observation_delay: DelayDistribution = as_distribution(
            "observation_delay", observation_delay, control_period_ms
        )
        if self.observation_delay is self.action_delay:
            # One object for both directions would share its state (a trace's position, say).
            self.observation_delay = copy.deepcopy(self.action_delay)
        self.action_loss = _check_loss("action_loss", action_loss)
        self.observation_loss = _check_loss("observation_loss", observation_loss)
        self.playout = bool(playout)
        self.observation_playout = bool(observation_playout)
        episode_steps = getattr(env.unwrapped, "episode_steps", None)
        if (
            self.playout
            and episode_steps is not None
            and (self.action_delay.max_steps >= episode_steps)
        ):
            raise ValueError(
                f"playout: a buffer releasing actions at the action delay's largest value, "
                f"{self.action_delay.max_steps} steps, would hold every action past the "
                f"episode's {episode_steps} steps; use a shorter action delay"
            )
        if initial_action is None:
            initial_action = getattr(env.unwrapped, "initial_command", None)
        if initial_action is None:
            initial_action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
        if not env.action_space.contains(np.asarray(initial_action, env.action_space.dtype)):
            raise ValueError(
                f"initial_action must lie in the action space {env.action_space}, "
                f"got {initial_action!r}"
            )
        self.initial_action = np.asarray(initial_action, dtype=env.action_space.dtype)
        self._rng = np.random.default_rng()
        self._first_seed = seed

        self._step = 0  # agent steps this episode
        self._environment_steps = 0
        self._environment_done = False
        self._cumulative_reward = 0.0
        self._actions_in_flight: list[tuple[int, int, np.ndarray]] = []  # (arrival, sent, action)
        self._applied: tuple[int, np.ndarray] = (-1, self.initial_action)  # (sent, action)
        self._observations_in_flight: list[tuple[int, _ObservationPacket]] = []
        self._received: _ObservationPacket | None = None

    @property
    def max_total_delay(self) -> int:
        """The longest round trip: the A-SAC view carries this many actions."""
        return self.action_delay.max_steps + self.observation_delay.max_steps

    @property
    def constant_action_delay(self) -> int | None:
        """The steps every action takes to arrive, if all take the same; else ``None``.

        :func:`constant_delay_steps` of the action link: what PMDC's ``alpha`` and BPQL's
        pairing of an action with the state it meets need.
        """
        return constant_delay_steps(self.action_delay, self.action_loss, self.playout)

    @property
    def stochastic_range(self) -> int:
        """Width of the random part of the round trip: the PMDC view carries this many actions.

        A playout buffer holds every packet of its direction to that delay's largest value.
        """
        action, observation = self.action_delay, self.observation_delay
        shortest_action = action.max_steps if self.playout else action.min_steps
        shortest_observation = (
            observation.max_steps if self.observation_playout else observation.min_steps
        )
        return self.max_total_delay - shortest_action - shortest_observation

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the environment and empty both directions of the channel."""
        if seed is None:
            seed, self._first_seed = self._first_seed, None
        if seed is not None:
            self._rng = np.random.default_rng([seed, 0xDE1A7])  # a stream apart from the env's
        observation, info = self.env.reset(seed=seed, options=options)
        for distribution in (self.action_delay, self.observation_delay):
            distribution.start_episode(self._rng)
        self._step = 0
        self._environment_steps = 0
        self._environment_done = False
        self._cumulative_reward = 0.0
        self._actions_in_flight = []
        self._applied = (-1, self.initial_action)
        self._observations_in_flight = []
        self._received = _ObservationPacket(
            -1, 0, _fresh(observation), 0.0, False, False, _fresh(info)
        )
        return observation, {
            **info,
            "observation_age": 0,
            "observed_action_age": 0,
            "environment_steps": 0,
        }

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Send ``action``, run one environment step if its episode lasts, deliver what arrives."""
        if self._received is None:
            raise RuntimeError("call reset() before step()")
        action = self._checked(action)
        t = self._step
        if self._rng.random() >= self.action_loss:
            delay = self.action_delay.sample(self._rng)
            if self.playout:  # sampled all the same, so that the channel's stream is unchanged
                delay = self.action_delay.max_steps
            self._actions_in_flight.append((t + delay, t, action))

        extra: dict[str, Any] = {"action_age": -1}
        if not self._environment_done:
            self._deliver_actions(t)
            sent, applied = self._applied
            observation, reward, terminated, truncated, info = self.env.step(applied)
            self._environment_steps += 1
            self._cumulative_reward += float(reward)
            self._environment_done = terminated or truncated
            # Copied now: an environment may reuse its arrays, which would leak through the delay.
            packet = _ObservationPacket(
                t,
                t - sent,
                _fresh(observation),
                self._cumulative_reward,
                terminated,
                truncated,
                _fresh(info),
            )
            if self._environment_done or self._rng.random() >= self.observation_loss:
                delay = self.observation_delay.sample(self._rng)
                if self.observation_playout:  # sampled all the same, as for actions
                    delay = self.observation_delay.max_steps
                arrival = t + delay
                self._observations_in_flight.append((arrival, packet))
            extra = {
                "action_age": t - sent,
                "applied_action": applied.copy(),
                "environment_info": info,
            }
        previous = self._received
        arrivals = self._deliver_observations(t)
        received = self._received
        self._step += 1
        reward = received.cumulative_reward - previous.cumulative_reward
        info = {
            **_fresh(received.info),
            **extra,
            "observation_age": t - received.produced,
            "observed_action_age": received.action_age,
            "environment_steps": self._environment_steps,
            "arrivals": arrivals,
        }
        # A held packet may be returned again: hand out copies (Gymnasium's checker insists).
        observation = _fresh(received.observation)
        return observation, reward, received.terminated, received.truncated, info

    def _checked(self, action: Any) -> np.ndarray:
        space = self.env.action_space
        array = np.asarray(action, dtype=space.dtype)
        if space.shape is not None and array.shape != space.shape:
            raise ValueError(f"action must have shape {space.shape}, got shape {array.shape}")
        if np.issubdtype(array.dtype, np.floating) and not np.all(np.isfinite(array)):
            raise ValueError(f"action must be finite, got {array.tolist()}")
        return array.copy()

    def _deliver_actions(self, t: int) -> None:
        """Apply the newest sent action among those arrived by environment step ``t``."""
        still_in_flight = []
        for arrival, sent, action in self._actions_in_flight:
            if arrival > t:
                still_in_flight.append((arrival, sent, action))
            elif sent > self._applied[0]:
                self._applied = (sent, action)
        self._actions_in_flight = still_in_flight

    def _deliver_observations(self, t: int) -> list[tuple[int, Any]]:
        """Hold the newest produced observation among those arrived by agent step ``t``.

        Returns every packet that arrived, as ``(time of its state, observation)`` in time order.
        """
        still_in_flight, arrived = [], []
        for arrival, packet in self._observations_in_flight:
            if arrival > t:
                still_in_flight.append((arrival, packet))
                continue
            arrived.append((packet.produced + 1, _fresh(packet.observation)))
            if self._received is None or packet.produced > self._received.produced:
                self._received = packet
        self._observations_in_flight = still_in_flight
        return sorted(arrived, key=lambda item: item[0])
