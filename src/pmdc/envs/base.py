"""What every local–remote system shares: the loop of the paper's Section "Local-Remote Control".

A subclass supplies two identical "arms" (a local one the operator drives and a remote one the PD
controller drives); this base class supplies the rest, identically for all systems: the gain
action, the PD controller at the remote site (eq. 6), where its setpoint comes from (the paper's
operator link, with its optional delay, or the command packets of the teleoperation layout,
:mod:`pmdc.envs.teleop`), the remote agent's observation (eq. 4), the reward (eq. 5), ``info``
and input validation.
"""

from __future__ import annotations

from abc import abstractmethod
from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np

from pmdc.envs import teleop
from pmdc.envs.operators import (
    LocalObservation,
    OperatorLike,
    ResettableOperator,
    fork_operator,
)
from pmdc.envs.pd import GainBounds, pd_action
from pmdc.validation import check_choice, check_integer

#: Both simulations integrate in steps of this length; a control period must be a multiple.
PHYSICS_STEP_MS = 2
#: The control period of both systems unless told otherwise: FetchPush's native 20 substeps.
DEFAULT_CONTROL_PERIOD_MS = 40
#: The longest control period: a second per step is already far slower than any arm is steered.
MAX_CONTROL_PERIOD_MS = 1000


def substeps_for(control_period_ms: float) -> int:
    """Number of 2 ms physics steps in one control period.

    Raises:
        ValueError: if ``control_period_ms`` is not a positive multiple of 2 ms.
    """
    substeps = control_period_ms / PHYSICS_STEP_MS
    if (
        isinstance(control_period_ms, bool)
        or not np.isfinite(control_period_ms)
        or substeps < 1
        or abs(substeps - round(substeps)) > 1e-9
        or control_period_ms > MAX_CONTROL_PERIOD_MS
    ):
        raise ValueError(
            f"control_period_ms must be a multiple of the {PHYSICS_STEP_MS} ms physics step in "
            f"[{PHYSICS_STEP_MS}, {MAX_CONTROL_PERIOD_MS}] ms, got {control_period_ms!r}"
        )
    return round(substeps)


class LocalRemoteEnv(gym.Env[np.ndarray, np.ndarray]):
    """Base class of the local–remote systems; see the subclasses for the spaces table.

    Subclasses implement the two arms through the abstract methods below; ``local`` and
    ``remote`` positions and velocities are 3-D, in metres and metres per second.

    The layout's settings, the same on both systems (:mod:`pmdc.envs.teleop` explains them):

    | Argument       | Default   | Meaning                                                  |
    |----------------|-----------|----------------------------------------------------------|
    | `layout`       | `"paper"` | `"teleop"`: the action is a packet with the setpoint     |
    | `command`      | `"gains"` | teleop: the agent's action, or `"gains+setpoint"`        |
    | `observation`  | `"paper"` | teleop: `"scene"` adds the local scene (block, goal)     |
    | `offset_bound` | 0.25      | teleop: the largest setpoint offset per axis (m)         |
    | `controller`   | `"hold"`  | teleop: `hold`, `extrapolation`, `buffer`, or both last  |
    | `settle_steps` | `None`    | steps after the operator's episode: 0 paper, 40 teleop   |

    ``info`` holds, in both layouts, ``setpoint`` and ``setpoint_error`` (the remote against
    the setpoint it held: what a controller leaves of the lag), ``remote_success`` (the remote's
    own copy of the operator's task done) and ``settling``.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"]}  # noqa: RUF012 (Gymnasium's API)
    #: Length of the local arm's action, which the operator returns.
    local_action_size: int

    def __init__(
        self,
        *,
        operator: OperatorLike,
        gain_bounds: GainBounds,
        operator_link_delay: int,
        local_velocity: bool,
        control_period_ms: float,
        episode_steps: int,
        render_mode: str | None,
        layout: str = "paper",
        command: str = "gains",
        observation: str = "paper",
        offset_bound: float = teleop.DEFAULT_OFFSET_BOUND,
        controller: str = "hold",
        settle_steps: int | None = None,
    ) -> None:
        self.substeps = substeps_for(control_period_ms)
        self.control_period_ms = float(self.substeps * PHYSICS_STEP_MS)
        check_integer("operator_link_delay", operator_link_delay, minimum=0)
        check_integer("episode_steps", episode_steps, minimum=1)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        if not isinstance(gain_bounds, GainBounds):
            raise TypeError(f"gain_bounds must be a GainBounds, got {type(gain_bounds).__name__}")
        self.operator = operator
        self.gain_bounds = gain_bounds
        self.operator_link_delay = int(operator_link_delay)
        self.local_velocity = bool(local_velocity)
        self.episode_steps = int(episode_steps)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": 1000.0 / self.control_period_ms}
        self._configure_layout(layout, command, observation, offset_bound, controller, settle_steps)

        size = (12 if self.local_velocity else 9) + (self.scene_size if self.scene else 0)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float64)
        if self.layout == "teleop":
            self.action_space = teleop.packet_space()
        else:
            self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

        self._local_observation: LocalObservation = {}
        # The local (position, velocity) the remote site has received, oldest first.
        self._link: deque[tuple[np.ndarray, np.ndarray]] = deque(
            maxlen=self.operator_link_delay + 1
        )
        self._previous_error = np.zeros(3)
        self._start = np.zeros(3)  # where both arms began: the remote's setpoint before a packet
        self._setpoint = np.zeros(3)
        self._latest = np.zeros(self.observation_space.shape)  # the last observation returned
        self._steps = 0

    def _configure_layout(
        self,
        layout: str,
        command: str,
        observation: str,
        offset_bound: float,
        controller: str,
        settle_steps: int | None,
    ) -> None:
        """Check and keep the layout's settings (:mod:`pmdc.envs.teleop`)."""
        self.layout = check_choice("layout", layout, teleop.LAYOUTS)
        self.command = check_choice("command", command, teleop.COMMANDS)
        self.scene = check_choice("observation", observation, teleop.OBSERVATIONS) == "scene"
        self.controller = teleop.CONTROLLERS[
            check_choice("controller", controller, teleop.CONTROLLERS)
        ]
        if (
            isinstance(offset_bound, bool)
            or not isinstance(offset_bound, (int, float))
            or not 0.0 < offset_bound <= 1.0
        ):
            raise ValueError(
                f"offset_bound must be a number of metres in (0, 1], got {offset_bound!r}"
            )
        self.offset_bound = float(offset_bound)
        if settle_steps is None:
            settle_steps = teleop.TELEOP_SETTLE_STEPS if self.layout == "teleop" else 0
        self.settle_steps = check_integer("settle_steps", settle_steps, minimum=0)
        if self.layout == "paper":
            for name, value, default in (
                ("command", command, "gains"),
                ("observation", observation, "paper"),
                ("controller", controller, "hold"),
            ):
                if value != default:
                    raise ValueError(
                        f"{name} {value!r} needs layout='teleop' (a delay such as teleop-90-130); "
                        f"the paper's layout takes only {default!r}"
                    )
        elif self.operator_link_delay:
            raise ValueError(
                "operator_link_delay must be 0 in the teleop layout, where the setpoint crosses "
                f"the forward link; got {self.operator_link_delay}"
            )

    @property
    def dt(self) -> float:
        """Control period in seconds."""
        return self.control_period_ms / 1000.0

    @property
    def initial_command(self) -> np.ndarray:
        """What the remote applies before any action arrives: mid-range gains (and no setpoint)."""
        if self.layout == "teleop":
            return teleop.no_packet(np.zeros(2))
        return np.zeros(2, dtype=np.float32)

    def local_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The local end effector's position (m) and velocity (m/s) now, at the local site."""
        return self._arm_state("local")

    def operator_futures(self, steps: int, samples: int, rng: np.random.Generator) -> np.ndarray:
        """Where the operator's hand may be after each of the next ``steps`` steps, sampled.

        Each sample runs the local arm on from now under a fork of the operator
        (:func:`~pmdc.envs.operators.fork_operator`: its state now, its coming random draws
        from ``rng``), holding still after the operator's episode as :meth:`step` does; the
        local arm is put back as it was, so the episode goes on unchanged. The remote plays no
        part: the local site does not depend on it.

        Returns:
            The local end effector's positions (m), ``(samples, steps, 3)``.

        Raises:
            ValueError: for ``steps`` or ``samples`` below 1.
        """
        check_integer("steps", steps, minimum=1)
        check_integer("samples", samples, minimum=1)
        saved = self._local_checkpoint()
        futures = np.empty((samples, steps, 3))
        for sample in range(samples):
            operator = fork_operator(self.operator, rng)
            observation = self._local_observation
            for ahead in range(steps):
                if self._steps + ahead >= self.episode_steps:
                    action = np.zeros(self.local_action_size)
                else:
                    action = np.asarray(operator(observation), dtype=np.float64)
                observation = self._step_local(action)
                futures[sample, ahead] = self._arm_state("local")[0]
            self._local_restore(saved)
        return futures

    @property
    def latest_observation(self) -> np.ndarray:
        """The observation the last ``reset`` or ``step`` returned (read it, do not change it).

        In the teleop layout its local part (from index 6) is the local arm as it is now.
        """
        return self._latest

    @property
    def previous_error(self) -> np.ndarray:
        """The remote PD's memory: the error it measured the step before (eq. 6's ``e_prev``).

        With its arms' states it makes the system's state Markov: the next step's derivative
        term reads it. Read it, do not change it.
        """
        return self._previous_error

    # The two arms, supplied by a subclass.

    @abstractmethod
    def _reset_arms(self, seed: int) -> LocalObservation:
        """Reset both arms identically from ``seed``; return the local observation."""

    @abstractmethod
    def _step_arms(self, local_action: np.ndarray, remote_action: np.ndarray) -> LocalObservation:
        """Advance both arms one control period; return the new local observation."""

    @abstractmethod
    def _local_checkpoint(self) -> Any:
        """The local arm's whole state, for :meth:`_local_restore` (the remote's is not in it)."""

    @abstractmethod
    def _local_restore(self, checkpoint: Any) -> None:
        """Put the local arm back into a state :meth:`_local_checkpoint` took."""

    @abstractmethod
    def _step_local(self, local_action: np.ndarray) -> LocalObservation:
        """Advance the local arm alone one control period; return its new observation."""

    @abstractmethod
    def _arm_state(self, arm: str) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity of the ``"local"`` or ``"remote"`` end effector."""

    @abstractmethod
    def _operator_success(self) -> bool:
        """Whether the operator's task is accomplished at this moment."""

    @abstractmethod
    def _remote_success(self) -> bool:
        """Whether the remote's own task (its copy of the operator's) is accomplished now."""

    #: Length of :meth:`_scene`.
    scene_size: int

    @abstractmethod
    def _scene(self) -> np.ndarray:
        """What the operator acts on at the local site (its block and goal, say)."""

    @abstractmethod
    def _render_arms(self) -> np.ndarray:
        """An RGB image of both arms."""

    # The loop of Section "Local-Remote Control".

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset both arms from one seed, so that local and remote scenes start identical."""
        super().reset(seed=seed)
        scene_seed = int(self.np_random.integers(2**31 - 1))
        self._local_observation = self._reset_arms(scene_seed)
        if isinstance(self.operator, ResettableOperator):
            self.operator.reset(self._local_observation, self.np_random)
        self._link.clear()
        local = self._arm_state("local")
        for _ in range(self.operator_link_delay + 1):
            self._link.append(local)
        remote_position, _ = self._arm_state("remote")
        self._start = remote_position
        self._setpoint = self._link[0][0] if self.layout == "paper" else remote_position
        self._previous_error = self._setpoint - remote_position
        self._steps = 0
        info = self._info(np.zeros(2))
        del info["kp"], info["kd"]  # no gains are applied before the first step
        self._latest = self._observation()  # a new array every step
        return self._latest, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply the gains (and, in the teleop layout, the setpoint) in ``action`` for one step.

        Args:
            action: the paper's layout: the gain pair in ``[-1, 1]^2`` (values outside are
                clipped), mapped onto ``[0, kp_max] x [0, kd_max]``. The teleop layout: a
                command packet (:mod:`pmdc.envs.teleop`), as the forward link delivers it.

        Returns:
            The observation, the reward ``-tracking_error`` and ``info``: ``tracking_error``
            (m, against the operator's current position), ``setpoint`` and ``setpoint_error``
            (m, against the setpoint the remote held this step), the true ``remote_position``
            and ``local_position`` (m), the applied ``kp`` and ``kd``, ``operator_success``,
            ``remote_success``, ``settling`` (the step lies after the operator's episode) and
            the PD law's ``remote_action``.
        """
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(
                f"action must have shape {self.action_space.shape} "
                f"({'a command packet' if self.layout == 'teleop' else 'Kp, Kd'}), "
                f"got shape {action.shape}"
            )
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action must be finite, got {action.tolist()}")
        gains = self.gain_bounds.gains_from_action(action[teleop.GAINS])
        self._setpoint = (
            self._link[0][0] if self.layout == "paper" else self._packet_setpoint(action)
        )

        # Eq. 5-6 at the remote site: the error it measures against the setpoint it holds.
        remote_position, _ = self._arm_state("remote")
        error = self._setpoint - remote_position
        remote_action = pd_action(error, self._previous_error, gains[0], gains[1])
        self._previous_error = error

        settling = self._steps >= self.episode_steps
        if settling:  # the operator's episode is over: its arm holds still
            local_action = np.zeros(self.local_action_size)
        else:
            local_action = np.asarray(self.operator(self._local_observation), dtype=np.float64)
        if local_action.shape != (self.local_action_size,) or not np.all(np.isfinite(local_action)):
            raise ValueError(
                f"operator must return a finite action of shape ({self.local_action_size},), "
                f"got {local_action.tolist()}"
            )
        self._local_observation = self._step_arms(local_action, remote_action)
        self._link.append(self._arm_state("local"))

        info = self._info(gains)
        info["remote_action"] = remote_action
        info["settling"] = settling
        self._steps += 1
        # The paper's fixed 50-step episodes, and then the settling steps.
        truncated = self._steps >= self.episode_steps + self.settle_steps
        self._latest = self._observation()
        return self._latest, -info["tracking_error"], False, truncated, info

    def _packet_setpoint(self, packet: np.ndarray) -> np.ndarray:
        """The setpoint of the newest packet arrived, extrapolated if the controller does.

        A negative send step means no packet yet: the remote holds its start. The packet's age
        is measured on the remote's clock, ``steps - sent``, never below 0.
        """
        sent = packet[teleop.SENT]
        if sent < 0:
            return self._start
        setpoint = packet[teleop.SETPOINT]
        if self.controller.extrapolates:
            age = max(self._steps - sent, 0.0)
            setpoint = setpoint + packet[teleop.VELOCITY] * age * self.dt
        return setpoint

    @staticmethod
    def reward_from_observation(observation: np.ndarray) -> float:
        """Eq. 5 computed from an observation: ``-||x_R - x_L||`` (the local part as received).

        It equals the step's reward when ``operator_link_delay`` is 0 (the default); with a link
        delay the observation holds the local position the remote site received, older than the
        true one the reward measures.
        """
        return -float(np.linalg.norm(observation[0:3] - observation[6:9]))

    @staticmethod
    def model_features(observation: np.ndarray) -> np.ndarray:
        """Inputs for a learned dynamics model: the observation, the tracking error and its rate.

        The remote arm moves by the PD's response to ``e = x_L - x_R``, a small difference of two
        large positions that a network finds hard to form from normalised absolute positions
        (``benchmarks/dynamics_choices.py`` measures the difference).
        """
        error = observation[6:9] - observation[0:3]
        parts = [observation, error]
        if len(observation) >= 12:
            parts.append(observation[9:12] - observation[3:6])
        return np.concatenate(parts)

    def _observation(self) -> np.ndarray:
        """Eq. 4 for the remote agent, the local part as received at the remote site."""
        remote_position, remote_velocity = self._arm_state("remote")
        local_position, local_velocity = self._link[0]
        parts = [remote_position, remote_velocity, local_position]
        if self.local_velocity:
            parts.append(local_velocity)
        if self.scene:
            parts.append(self._scene())
        return np.concatenate(parts).astype(np.float64)

    def _info(self, gains: np.ndarray) -> dict[str, Any]:
        remote_position, _ = self._arm_state("remote")
        local_position, _ = self._arm_state("local")
        return {
            "tracking_error": float(np.linalg.norm(remote_position - local_position)),
            "setpoint": self._setpoint.copy(),
            "setpoint_error": float(np.linalg.norm(remote_position - self._setpoint)),
            "remote_position": remote_position,
            "local_position": local_position,
            "kp": float(gains[0]),
            "kd": float(gains[1]),
            "operator_success": self._operator_success(),
            "remote_success": self._remote_success(),
        }

    def render(self) -> np.ndarray | None:
        """Both arms side by side (local left, remote right) for ``render_mode="rgb_array"``."""
        if self.render_mode is None:
            return None
        return self._render_arms()
