"""The teleoperation layout: the operator's command crosses the link, not only the gains.

In the paper's layout the remote PD sees the operator's current position instantly and only the
gains cross the delayed channel. In the teleoperation layout (``layout="teleop"`` of both
systems) the two sites are apart:

* the **local site** holds the operator, the local arm and the agent. Each step it sends one
  *command packet* over the **forward link** (the channel's action direction): the gains, the
  setpoint (the operator's position at send time, plus the agent's bounded offset under
  ``command="gains+setpoint"``), the operator's velocity at send time (its displacement over the
  last step divided by the control period: what a position encoder gives) and the send step;
* the **remote site** applies the newest packet that has arrived (the channel's rule): its PD
  law drives ``e = setpoint - x_R`` (eq. 6 with the setpoint in place of ``x_L``). Before the
  first packet it holds its start, where both arms begin;
* the remote's state returns over the **feedback link** (the channel's observation direction),
  while the agent sees the local arm as it is now, with no delay: :class:`LocalSite` puts the
  current local state into every observation it receives.

The paper's layout is the special case in which the setpoint travels on a separate operator link
(``operator_link_delay``, 0 in the paper) and only the gains on the forward link; one class of
each system implements both, so a fixed-gain PD behind a forward delay of ``d`` steps and the
hold controller follows exactly the paths of the paper's layout with ``operator_link_delay=d``
(``tests/envs/test_teleop.py`` pins it).

The classical controllers (``controller=``) are what a learned method must beat:

* ``hold``: the packet's setpoint, as it arrived;
* ``extrapolation``: the setpoint moved along the packet's operator velocity over the packet's
  measured age, ``p + v * (t - sent) * dt`` (exact for an operator at constant velocity);
* ``buffer``: a playout (jitter) buffer at the remote site releases each packet exactly the
  forward link's largest delay after it was sent, so every delay in range becomes that maximum
  (constant delay, no reordering; :class:`~pmdc.delays.RandomDelay` ``playout=True``);
* ``buffer+extrapolation``: both, the extrapolation then over the constant buffered delay.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, SupportsFloat

import gymnasium as gym
import numpy as np

if TYPE_CHECKING:
    from pmdc.envs.base import LocalRemoteEnv

LAYOUTS = ("paper", "teleop")
#: What the agent's action holds: the gains, or the gains and an offset of the setpoint.
COMMANDS = ("gains", "gains+setpoint")
#: What the observation holds: eq. 4, or eq. 4 and the local scene the operator acts on.
OBSERVATIONS = ("paper", "scene")

#: The largest setpoint offset (m) per axis under ``command="gains+setpoint"``: how far ahead of
#: the operator's reported position an agent may aim, so it can lead the operator by as much as
#: the delay lags it. The push expert's hand travels up to 0.17, 0.24 and 0.29 m per axis over 12,
#: 20 and 28 steps (95th percentiles, the teleop presets' largest forward delays; the human-like
#: operator's 0.13, 0.17 and 0.19 m; ``benchmarks/teleop_offsets.py``), so 0.25 m covers the two
#: smaller presets and nearly the largest. It also bounds the harm: a wrong offset moves the remote
#: at most this far per axis from where the operator was.
DEFAULT_OFFSET_BOUND = 0.25
#: Steps after the operator's episode in which the operator holds still and the remote may
#: finish: the longest teleop preset's forward delay (28 steps) plus 12 to settle, 1.6 s at 40 ms.
TELEOP_SETTLE_STEPS = 40

# The command packet as the forward link carries it: one float64 vector.
GAINS = slice(0, 2)  # the gain action in [-1, 1]^2 (GainBounds maps it to Kp, Kd)
SETPOINT = slice(2, 5)  # m
#: The action's setpoint offset under ``command="gains+setpoint"`` (after its two gains).
OFFSET = slice(2, 5)
VELOCITY = slice(5, 8)  # the operator's velocity at send time, m/s
SENT = 8  # the local step at which it was sent; -1 for "no packet yet"
PACKET_SIZE = 9


@dataclass(frozen=True)
class Controller:
    """A classical rule at the remote site for what to do with the packets that arrive.

    Attributes:
        name: its name for ``controller=`` and ``--controller``.
        extrapolates: move the setpoint along the operator's velocity over the packet's age.
        buffers: release packets at the forward link's largest delay (a playout buffer).
    """

    name: str
    extrapolates: bool
    buffers: bool


CONTROLLERS: dict[str, Controller] = {
    controller.name: controller
    for controller in (
        Controller("hold", extrapolates=False, buffers=False),
        Controller("extrapolation", extrapolates=True, buffers=False),
        Controller("buffer", extrapolates=False, buffers=True),
        Controller("buffer+extrapolation", extrapolates=True, buffers=True),
    )
}


def packet_space() -> gym.spaces.Box:
    """The forward link's packets: gains in ``[-1, 1]``, positions and velocities, send step."""
    low = np.full(PACKET_SIZE, -np.inf)
    high = np.full(PACKET_SIZE, np.inf)
    low[GAINS], high[GAINS], low[SENT] = -1.0, 1.0, -1.0
    return gym.spaces.Box(low, high, dtype=np.float64)


Vector = Sequence[float] | np.ndarray


def command_packet(
    gain_action: Vector, setpoint: Vector, velocity: Vector, sent: int
) -> np.ndarray:
    """One packet: the gain action, the setpoint, the operator's velocity, the send step.

    Lists of floats are the fast input (the local site sends one packet a step); arrays work too.
    """
    return np.array([*gain_action, *setpoint, *velocity, sent], dtype=np.float64)


def no_packet(gain_action: np.ndarray) -> np.ndarray:
    """The forward link's initial action: no setpoint yet (the remote holds its start)."""
    return command_packet(gain_action, np.zeros(3), np.zeros(3), -1)


class LocalSite(
    gym.Wrapper[np.ndarray, np.ndarray, np.ndarray, np.ndarray], gym.utils.RecordConstructorArgs
):
    """The local site of the teleoperation layout, in front of the channel's forward link.

    Each step it turns the agent's action into a command packet, stamped with the local step it
    is sent at, and sends it through the channel (``env``); each observation the feedback link
    delivers gets the local arm's current state (and the local scene) in place of the one the
    packet carried, since the agent sits beside the local arm. The agent's action is the gain
    pair (``command="gains"``) or the gain pair and a setpoint offset in ``[-1, 1]^3`` scaled by
    the system's ``offset_bound`` (``command="gains+setpoint"``), both in ``[-1, 1]`` (values
    outside are clipped). ``info["command"]`` holds the packet sent.

    The system is read through ``env.unwrapped``: the local arm is at this site.

    Args:
        env: a delay channel (:class:`~pmdc.delays.RandomDelay`) around a system built with
            ``layout="teleop"``.

    Example:
        >>> import pmdc
        >>> env = pmdc.make_env("pmdc/LocalRemotePointMass-v0", delay="teleop-90-130", seed=0)
        >>> type(env).__name__, env.action_space.shape, env.observation_space.shape
        ('LocalSite', (2,), (12,))
        >>> obs, info = env.reset()
        >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        >>> int(info["command"][8])  # the packet's send step
        0
    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        system = env.unwrapped
        if getattr(system, "layout", None) != "teleop":
            raise ValueError(
                "LocalSite needs a system built with layout='teleop', got layout "
                f"{getattr(system, 'layout', None)!r}"
            )
        self.system: LocalRemoteEnv = system  # type: ignore[assignment]
        size = 5 if self.system.command == "gains+setpoint" else 2
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(size,), dtype=np.float32)
        self._shape = (size,)
        self._offsets = size == 5
        #: What the agent's view assumes was sent before the first step: mid-range gains, no
        #: offset (the forward link's own initial packet holds the same gains).
        self.initial_action = np.zeros(size, dtype=np.float32)
        self._step = 0
        self._rate = 1.0 / self.system.dt
        self._position = [0.0, 0.0, 0.0]  # the local arm's position now
        self._last_position = [0.0, 0.0, 0.0]  # and as the last packet left
        self._local_start = 6  # eq. 4: remote position and velocity, then the local parts

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the channel and the system; the step count starts again."""
        observation, info = self.env.reset(seed=seed, options=options)
        self._step = 0
        observation = self._with_local_now(observation)
        self._last_position = self._position
        return observation, info

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Send one command packet; return what the feedback link delivers, local part now."""
        if not isinstance(action, np.ndarray):
            action = np.asarray(action, dtype=np.float64)
        if action.shape != self._shape:
            raise ValueError(
                f"action must have shape {self._shape} ({self.system.command}), "
                f"got shape {action.shape}"
            )
        # Python floats: on vectors of 2 to 5 entries they cost a fraction of NumPy's calls, and
        # this wrapper must stay under a tenth of the point mass's step (teleop_step_cost.py).
        values = action.tolist()
        if not math.isfinite(sum(values)) and not all(map(math.isfinite, values)):
            raise ValueError(f"action must be finite, got {values}")
        values = [v if -1.0 <= v <= 1.0 else (1.0 if v > 1.0 else -1.0) for v in values]
        x, y, z = position = self._position  # the local arm has not moved since the last step
        last_x, last_y, last_z = self._last_position
        rate = self._rate
        self._last_position = position
        if self._offsets:
            bound = self.system.offset_bound
            setpoint = [x + bound * values[2], y + bound * values[3], z + bound * values[4]]
        else:
            setpoint = position
        velocity = [(x - last_x) * rate, (y - last_y) * rate, (z - last_z) * rate]
        packet = command_packet(values[GAINS], setpoint, velocity, self._step)
        observation, reward, terminated, truncated, info = self.env.step(packet)
        self._step += 1
        info["command"] = packet
        return self._with_local_now(observation), reward, terminated, truncated, info

    @property
    def position(self) -> list[float]:
        """The local arm's position now (m): where the next packet's setpoint starts from."""
        return self._position

    def _with_local_now(self, observation: np.ndarray) -> np.ndarray:
        """``observation`` (the channel's own copy) with the local part as it is now."""
        local = self.system.latest_observation[self._local_start :]  # read, not kept
        observation[self._local_start :] = local
        self._position = local[:3].tolist()
        return observation


#: What an augmented view's history holds in the teleoperation layout: the agent's actions, or
#: the packets it sent, as the remote applies them (:class:`PacketHistoryObservation`).
HISTORIES = ("actions", "packets")


class PacketHistoryObservation(
    gym.Wrapper[np.ndarray, np.ndarray, np.ndarray, np.ndarray], gym.utils.RecordConstructorArgs
):
    """Appends the last ``length`` packets sent, oldest first, as the remote applies them.

    In the teleoperation layout the remote applies a packet's setpoint: the local position it
    left from plus the agent's offset. A history of the agent's actions
    (:class:`~pmdc.delays.views.ActionHistoryObservation`) leaves out where the hand was as each
    packet left, which the hand now does not tell once the operator pauses or turns, so an
    augmented state of actions alone is not Markov: the packets in flight, which settle the
    remote's coming motion, are not in it. Each entry here is a packet's gain action and its
    setpoint relative to the local position now, divided by the system's ``offset_bound``: for
    a packet just sent under ``command="gains+setpoint"``, from a hand that has not moved since,
    the agent's action itself. Before the first packet the history holds what the remote does
    then: mid-range gains (the channel's initial packet) and the start position it holds.

    Args:
        env: the :class:`LocalSite` (it reports each packet in ``info["command"]``).
        length: number of past packets to append (0 leaves the observation as it is).

    Example:
        >>> import pmdc
        >>> env = pmdc.make_env("pmdc/LocalRemotePointMass-v0", delay="teleop-90-130",
        ...                     method="asac", action_history="packets")
        >>> env.observation_space.shape  # 12 + 17 packets x (2 gains + 3 setpoint) + 2 ages
        (99,)
    """

    def __init__(self, env: gym.Env[Any, Any], length: int) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, length=length)
        gym.Wrapper.__init__(self, env)
        if not isinstance(env, LocalSite):
            raise TypeError(f"PacketHistoryObservation needs the LocalSite under it, got {env}")
        observation_space = env.observation_space
        assert isinstance(observation_space, gym.spaces.Box)
        self.site, self.length = env, length
        self._bound = env.system.offset_bound
        entry_low = np.array([-1.0, -1.0, -np.inf, -np.inf, -np.inf])
        self.observation_space = gym.spaces.Box(
            low=np.concatenate([observation_space.low, np.tile(entry_low, length)]),
            high=np.concatenate([observation_space.high, np.tile(-entry_low, length)]),
            dtype=observation_space.dtype,
        )
        self._sent = np.zeros((length, 5))  # gains, absolute setpoint; oldest first

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the site; the history holds the no-packet, from the start position."""
        observation, info = self.env.reset(seed=seed, options=options)
        self._sent[:, GAINS] = self.site.initial_action[GAINS]
        self._sent[:, 2:] = self.site.position
        return self._augmented(observation), info

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Send the action's packet and record it."""
        observation, reward, terminated, truncated, info = self.env.step(action)
        if self.length:
            packet = info["command"]
            self._sent[:-1] = self._sent[1:]
            self._sent[-1, GAINS], self._sent[-1, 2:] = packet[GAINS], packet[SETPOINT]
        return self._augmented(observation), reward, terminated, truncated, info

    def _augmented(self, observation: np.ndarray) -> np.ndarray:
        entries = self._sent.copy()
        entries[:, 2:] -= self.site.position
        entries[:, 2:] /= self._bound
        return np.concatenate([observation, entries.ravel()]).astype(self.observation_space.dtype)


def local_site_of(env: gym.Env[Any, Any]) -> LocalSite | None:
    """The teleop layout's local site at or under ``env``; ``None`` in the paper's layout."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, LocalSite):
            return env
        env = env.env
    return None
