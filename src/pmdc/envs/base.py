"""What every local–remote system shares: the loop of the paper's Section "Local-Remote Control".

A subclass supplies two identical "arms" (a local one the operator drives and a remote one the PD
controller drives); this base class supplies the rest, identically for all systems: the gain
action, the PD controller at the remote site (eq. 6), the optional delay on the operator link, the
remote agent's observation (eq. 4), the reward (eq. 5), ``info`` and input validation.
"""

from __future__ import annotations

from abc import abstractmethod
from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np

from pmdc.envs.operators import LocalObservation, OperatorLike, ResettableOperator
from pmdc.envs.pd import GainBounds, pd_action
from pmdc.validation import check_integer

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

        size = 12 if self.local_velocity else 9
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

        self._local_observation: LocalObservation = {}
        # The local (position, velocity) the remote site has received, oldest first.
        self._link: deque[tuple[np.ndarray, np.ndarray]] = deque(
            maxlen=self.operator_link_delay + 1
        )
        self._previous_error = np.zeros(3)
        self._steps = 0

    @property
    def dt(self) -> float:
        """Control period in seconds."""
        return self.control_period_ms / 1000.0

    # The two arms, supplied by a subclass.

    @abstractmethod
    def _reset_arms(self, seed: int) -> LocalObservation:
        """Reset both arms identically from ``seed``; return the local observation."""

    @abstractmethod
    def _step_arms(self, local_action: np.ndarray, remote_action: np.ndarray) -> LocalObservation:
        """Advance both arms one control period; return the new local observation."""

    @abstractmethod
    def _arm_state(self, arm: str) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity of the ``"local"`` or ``"remote"`` end effector."""

    @abstractmethod
    def _operator_success(self) -> bool:
        """Whether the operator's task is accomplished at this moment."""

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
        self._previous_error = self._link[0][0] - remote_position
        self._steps = 0
        info = self._info(np.zeros(2))
        del info["kp"], info["kd"]  # no gains are applied before the first step
        return self._observation(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply the gains in ``action`` for one control period.

        Args:
            action: the gain pair in ``[-1, 1]^2`` (values outside are clipped), mapped onto
                ``[0, kp_max] x [0, kd_max]``.

        Returns:
            The observation, the reward ``-tracking_error`` and ``info``: ``tracking_error``
            (m), the true ``remote_position`` and ``local_position`` (m), the applied ``kp``
            and ``kd``, ``operator_success`` and the PD law's ``remote_action``.
        """
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (2,):
            raise ValueError(f"action must have shape (2,) (Kp, Kd), got shape {action.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action must be finite, got {action.tolist()}")
        gains = self.gain_bounds.gains_from_action(action)

        # Eq. 5-6 at the remote site: the error it measures against the local position received.
        remote_position, _ = self._arm_state("remote")
        error = self._link[0][0] - remote_position
        remote_action = pd_action(error, self._previous_error, gains[0], gains[1])
        self._previous_error = error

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
        self._steps += 1
        truncated = self._steps >= self.episode_steps  # the paper's fixed 50-step episodes
        return self._observation(), -info["tracking_error"], False, truncated, info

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
        return np.concatenate(parts).astype(np.float64)

    def _info(self, gains: np.ndarray) -> dict[str, Any]:
        remote_position, _ = self._arm_state("remote")
        local_position, _ = self._arm_state("local")
        return {
            "tracking_error": float(np.linalg.norm(remote_position - local_position)),
            "remote_position": remote_position,
            "local_position": local_position,
            "kp": float(gains[0]),
            "kd": float(gains[1]),
            "operator_success": self._operator_success(),
        }

    def render(self) -> np.ndarray | None:
        """Both arms side by side (local left, remote right) for ``render_mode="rgb_array"``."""
        if self.render_mode is None:
            return None
        return self._render_arms()
