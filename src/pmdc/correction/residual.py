"""Reinforcement learning on top of the forecast PD: the agent learns a residual to its packet.

The forecast PD (:class:`~pmdc.correction.forecast.ForecastPD`) is the strongest controller of
the teleoperation grid so far, and it learns nothing from the remote: its forecaster is fitted
on the operator alone and its gains and horizon are tuned by a grid search. An agent that starts
from it only has to learn what it misses, the way residual policy learning starts from a
hand-made controller (Silver et al., 2018; Johannink et al., 2019): the forecast PD's packet is
the agent's zero action, and the agent's action moves it by up to ``residual_scale`` of the
action space on every axis (the gains' actions and the setpoint's offset). The agent sees what
the forecast PD acts on besides its own view: the forecast PD's packet and the forecaster's
every horizon, as displacements from the hand in units of the offset bound. And, as A-SAC's
augmented state has them (Bouteiller et al.'s random-delay MDP), the packets it sent over the
link's longest round trip and the observation's age: what the remote does between the state
it last reported and the landing of the packet now sent is settled by them, so without them
the critic cannot tell its action's effect, which lands ``alpha + 1`` steps later, from theirs.
"""

from __future__ import annotations

from collections import deque
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from pmdc.correction.forecast import LOCAL_START, ForecastPD
from pmdc.delays.views import channel_of, initial_action_of

#: What a residual agent's critics read: ``view``, the agent's own view (SAC's critic), or
#: ``hindsight``, BPQL's: the true state at the step its packet is applied, learnt once it has
#: arrived, with the forecast PD's packet it moved (:class:`~pmdc.delays.HindsightTransitions`).
RESIDUAL_CRITICS = ("view", "hindsight")


def check_residual_scale(value: Any) -> float:
    """``residual_scale`` as a float, or a one-line ``ValueError``: a number in (0, 2]."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 < value <= 2.0:
        raise ValueError(f"residual_scale must be a number in (0, 2], got {value!r}")
    return float(value)


class ForecastResidual(
    gym.Wrapper[np.ndarray, np.ndarray, np.ndarray, np.ndarray], gym.utils.RecordConstructorArgs
):
    """The local site's view with the forecast PD's packet as the zero action.

    The observation is the view's, then the forecast PD's packet (its action, ``2 + 3``), then
    the forecast displacement from the hand at every horizon from 1 to the forecaster's
    ``max_horizon``, divided by the offset bound; with ``packets``, then the packets sent over
    the channel's longest round trip (oldest first) and the observation's age over the
    observation link's longest delay. The packet sent for action ``a`` is
    ``clip(base + residual_scale * a, -1, 1)``; ``info["base_action"]`` is the forecast PD's.

    Args:
        env: the local site's own view (``method="sac"``), as :class:`ForecastPD` takes it.
        base: the forecast PD the residual moves (built on ``env``).
        residual_scale: how far the agent may move each of the packet's actions, in (0, 2]
            (2: to anywhere in the action space).
        packets: add the packets in flight and the observation's age to the observation.

    Raises:
        ValueError: for a scale out of range or a base built on another view.

    Example:
        >>> import pmdc
        >>> from pmdc.correction import ForecastPD, OperatorForecaster
        >>> env = pmdc.make_env("pmdc/LocalRemotePointMass-v0", delay="teleop-90-130",
        ...                     command="gains+setpoint", observation="scene",
        ...                     controller="buffer")
        >>> base = ForecastPD(env, OperatorForecaster(9, max_horizon=4), 20.0, 1.25, horizon=4)
        >>> ForecastResidual(env, base, packets=False).observation_space.shape  # 15, 5, 4 x 3
        (32,)
        >>> ForecastResidual(env, base).observation_space.shape  # and 5 x (12 + 5) packets, age
        (118,)
    """

    def __init__(
        self,
        env: gym.Env[np.ndarray, np.ndarray],
        base: ForecastPD,
        residual_scale: float = 0.5,
        *,
        packets: bool = True,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, residual_scale=residual_scale, packets=packets
        )
        gym.Wrapper.__init__(self, env)
        scale = check_residual_scale(residual_scale)
        if base.env is not env:
            raise ValueError("base must be a ForecastPD built on the env it wraps")
        space = env.observation_space
        assert isinstance(space, gym.spaces.Box)
        channel = channel_of(env)
        self._in_flight = channel.max_total_delay if packets else 0
        self._oldest_age = max(channel.observation_delay.max_steps, 1)
        self._initial_packet = initial_action_of(env).astype(np.float64)
        size = len(base.gain_action) + 3
        extra = size + 3 * base.forecaster.max_horizon + (size * self._in_flight + 1) * packets
        self.observation_space = gym.spaces.Box(
            low=np.concatenate([space.low, np.full(extra, -np.inf)]),
            high=np.concatenate([space.high, np.full(extra, np.inf)]),
            dtype=np.float64,
        )
        self.base, self.residual_scale, self.packets = base, scale, bool(packets)
        self._base_action = np.zeros(size, dtype=np.float32)
        self._sent: deque[np.ndarray] = deque(maxlen=self._in_flight)  # empty without packets

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the view; the observation adds the forecast PD's packet and forecasts."""
        observation, info = self.env.reset(seed=seed, options=options)
        self._sent.clear()
        self._sent.extend([self._initial_packet] * self._in_flight)
        return self._augmented(observation, info), info

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Send the forecast PD's packet moved by ``residual_scale * action``."""
        base = self._base_action
        packet = np.clip(base + self.residual_scale * np.asarray(action), -1.0, 1.0)
        observation, reward, terminated, truncated, info = self.env.step(packet.astype(np.float32))
        self._sent.append(packet.astype(np.float64))
        return (
            self._augmented(observation, info),
            reward,
            terminated,
            truncated,
            {**info, "base_action": base},
        )

    def _augmented(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        local = np.asarray(observation[LOCAL_START:], dtype=np.float64)
        forecasts = self.base.forecaster.predict(local)
        self._base_action = self.base.action_from(local, forecasts)
        moved = (forecasts - local[:3]) / self.base.offset_bound
        parts = [observation, self._base_action, moved.reshape(-1)]
        if self.packets:
            age = info.get("observation_age", 0) / self._oldest_age
            parts += [*self._sent, np.array([age])]
        return np.concatenate(parts)
