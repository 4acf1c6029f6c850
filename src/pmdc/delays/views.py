"""What the agent sees of the channel: the unseen, augmented (A-SAC) and stochastic (PMDC) views.

* unseen view (plain SAC): :class:`~pmdc.delays.RandomDelay` itself, the latest observation only;
* augmented view (A-SAC): that observation, the last ``max_total_delay`` actions sent, which
  include every action still in flight over the whole round trip, and the delays: the
  observation's age, and the age of the action that produced it where the action delay is random
  or lossy. That is Bouteiller et al.'s random-delay MDP state, in a fixed-size vector: without
  the ages, under a random observation delay the agent cannot tell which buffered actions the
  observation already reflects (the state is not Markov);
* augmented view without the ages (``asac-no-age``): the actions only, as this project ran A-SAC
  before;
* stochastic view (PMDC): the observation plus the last ``stochastic_range`` actions only, the
  actions over the random part of the delay (the paper: "if the delay is 8-12 time steps, the
  state would include the 4 previous actions"); the predictor of PMDC covers the constant part.
"""

from __future__ import annotations

from collections import deque
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from pmdc.delays.channel import RandomDelay
from pmdc.envs.teleop import PacketHistoryObservation
from pmdc.validation import check_integer


class ActionHistoryObservation(
    gym.Wrapper[np.ndarray, Any, Any, Any], gym.utils.RecordConstructorArgs
):
    """Appends the last ``length`` actions sent, oldest first, to a flat Box observation.

    At reset the history holds ``initial_action`` ``length`` times: the action the environment
    applies until the first one arrives.

    Args:
        env: an environment with a flat ``Box`` observation and action space.
        length: number of past actions to append (0 leaves the observation as it is).
        initial_action: fills the history at reset; zeros by default.

    Example:
        >>> import gymnasium as gym, pmdc
        >>> env = ActionHistoryObservation(gym.make("pmdc/LocalRemotePointMass-v0"), 3)
        >>> env.observation_space.shape
        (18,)
    """

    def __init__(self, env: gym.Env[Any, Any], length: int, initial_action: Any = None) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, length=length, initial_action=initial_action)
        gym.Wrapper.__init__(self, env)
        observation_space, action_space = env.observation_space, env.action_space
        for name, space in (("observation", observation_space), ("action", action_space)):
            if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
                raise TypeError(f"{name} space must be a flat Box, got {space}")
        assert isinstance(observation_space, gym.spaces.Box)
        assert isinstance(action_space, gym.spaces.Box)
        self.length = check_integer("length", length, minimum=0)
        if initial_action is None:
            initial_action = getattr(env, "initial_action", np.zeros(action_space.shape))
        self.initial_action = np.asarray(initial_action, dtype=np.float64)
        dtype = np.result_type(observation_space.dtype, action_space.dtype)
        self.observation_space = gym.spaces.Box(
            low=np.concatenate([observation_space.low, np.tile(action_space.low, self.length)]),
            high=np.concatenate([observation_space.high, np.tile(action_space.high, self.length)]),
            dtype=dtype,
        )
        self._history: deque[np.ndarray] = deque(maxlen=max(self.length, 1))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the environment and refill the history with the initial action."""
        observation, info = self.env.reset(seed=seed, options=options)
        self._history.clear()
        self._history.extend([self.initial_action] * self.length)
        return self._augmented(observation), info

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the environment and record ``action`` in the history."""
        observation, reward, terminated, truncated, info = self.env.step(action)
        if self.length:
            self._history.append(np.array(action, dtype=np.float64))  # a copy
        return self._augmented(observation), reward, terminated, truncated, info

    def _augmented(self, observation: np.ndarray) -> np.ndarray:
        if not self.length:
            return np.asarray(observation, dtype=self.observation_space.dtype)
        return np.concatenate([observation, *self._history]).astype(self.observation_space.dtype)


class DelayAgeObservation(
    gym.ObservationWrapper[np.ndarray, Any, np.ndarray], gym.utils.RecordConstructorArgs
):
    """Appends the channel's delays, as ``info`` reports them, to a flat Box observation.

    Each age is divided by its direction's largest delay (so it lies in ``[0, 1]`` unless packets
    are lost and an older observation is held), which keeps the network's inputs on the scale of
    the actions.

    Args:
        env: a :class:`~pmdc.delays.RandomDelay`, possibly behind other views.
        observation_age: append ``info["observation_age"] / observation_delay.max_steps``.
        action_age: append ``info["observed_action_age"] / action_delay.max_steps``, the age of
            the action that produced the observation (it travels in the observation packet).

    Example:
        >>> import gymnasium as gym, pmdc
        >>> from pmdc.delays import RandomDelay
        >>> channel = RandomDelay(gym.make("pmdc/LocalRemotePointMass-v0"), 8, (1, 5))
        >>> env = DelayAgeObservation(channel)
        >>> env.observation_space.shape
        (13,)
    """

    def __init__(
        self, env: gym.Env[Any, Any], observation_age: bool = True, action_age: bool = False
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, observation_age=observation_age, action_age=action_age
        )
        gym.ObservationWrapper.__init__(self, env)
        space = env.observation_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise TypeError(f"observation space must be a flat Box, got {space}")
        channel = channel_of(env)
        self._ages = [
            (key, max(delay.max_steps, 1))
            for key, delay, wanted in (
                ("observation_age", channel.observation_delay, observation_age),
                ("observed_action_age", channel.action_delay, action_age),
            )
            if wanted
        ]
        count = len(self._ages)
        self.observation_space = gym.spaces.Box(
            low=np.concatenate([space.low, np.zeros(count)]),
            high=np.concatenate([space.high, np.full(count, np.inf)]),
            dtype=space.dtype,
        )
        self._info: dict[str, Any] = {}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the environment; the ages are those of the reset observation."""
        observation, self._info = self.env.reset(seed=seed, options=options)
        return self.observation(observation), self._info

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the environment and append the ages of the observation received."""
        observation, reward, terminated, truncated, self._info = self.env.step(action)
        return self.observation(observation), reward, terminated, truncated, self._info

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """``observation`` followed by the scaled ages of the last step's ``info``."""
        ages = [self._info[key] / scale for key, scale in self._ages]
        return np.concatenate([observation, ages]).astype(self.observation_space.dtype)


def channel_of(env: gym.Env[Any, Any]) -> RandomDelay:
    """The delay channel at or under ``env``."""
    while not isinstance(env, RandomDelay):
        if not isinstance(env, gym.Wrapper):
            raise TypeError("DelayAgeObservation needs a RandomDelay channel under it")
        env = env.env
    return env


def augmented_view(env: gym.Env[Any, Any], packets: bool = False) -> DelayAgeObservation:
    """A-SAC's view: the observation, the last ``max_total_delay`` actions and the delays.

    ``env`` is the channel, or what the agent acts through in front of it (the teleoperation
    layout's :class:`~pmdc.envs.teleop.LocalSite`), whose actions the view records; with
    ``packets`` (the teleoperation layout only) the packets it sent instead, as the remote
    applies them (:class:`~pmdc.envs.teleop.PacketHistoryObservation`). The observation's age
    is always there; the action's age only where the action delay is random, a playout buffer
    aside, or its packets may be lost (else it is a constant).
    """
    channel = channel_of(env)
    actions = augmented_view_without_ages(env, packets)
    return DelayAgeObservation(actions, action_age=channel.constant_action_delay is None)


def augmented_view_without_ages(
    env: gym.Env[Any, Any], packets: bool = False
) -> gym.Wrapper[np.ndarray, Any, Any, Any]:
    """A-SAC's view as this project first ran it: the observation and the actions, no ages."""
    length = channel_of(env).max_total_delay
    if packets:
        return PacketHistoryObservation(env, length)
    return ActionHistoryObservation(env, length, initial_action_of(env))


def stochastic_view(env: gym.Env[Any, Any]) -> ActionHistoryObservation:
    """PMDC's augmentation: the observation and the last ``stochastic_range`` actions."""
    return ActionHistoryObservation(env, channel_of(env).stochastic_range, initial_action_of(env))


def initial_action_of(env: gym.Env[Any, Any]) -> np.ndarray:
    """What ``env`` takes as sent before the first step: its own ``initial_action``."""
    return np.asarray(
        env.initial_action if hasattr(env, "initial_action") else channel_of(env).initial_action
    )
