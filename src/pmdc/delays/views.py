"""What the agent sees of the channel: the unseen, augmented (A-SAC) and stochastic (PMDC) views.

* unseen view (plain SAC): :class:`~pmdc.delays.RandomDelay` itself, the latest observation only;
* augmented view (A-SAC): that observation plus the last ``max_total_delay`` actions sent, which
  include every action still in flight over the whole round trip (Bouteiller et al.'s augmented
  state, in a fixed-size vector);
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


def augmented_view(channel: RandomDelay) -> ActionHistoryObservation:
    """A-SAC's view: the observation and the last ``max_total_delay`` actions."""
    return ActionHistoryObservation(channel, channel.max_total_delay, channel.initial_action)


def stochastic_view(channel: RandomDelay) -> ActionHistoryObservation:
    """PMDC's augmentation: the observation and the last ``stochastic_range`` actions."""
    return ActionHistoryObservation(channel, channel.stochastic_range, channel.initial_action)
