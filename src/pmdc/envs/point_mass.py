"""The dependency-free twin: the local–remote system on two 3-D point-mass "arms" in NumPy."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from pmdc.envs.base import DEFAULT_CONTROL_PERIOD_MS, PHYSICS_STEP_MS, LocalRemoteEnv
from pmdc.envs.operators import LocalObservation, PathOperator, resolve_operator
from pmdc.envs.pd import FETCH_DISPLACEMENT_PER_ACTION, GainBounds

#: Where both point masses start (near FetchPush's initial gripper position).
HOME = np.array([1.34, 0.75, 0.53])
#: The local mass has reached its goal within this distance (m), FetchPush's threshold.
SUCCESS_DISTANCE = 0.05


@dataclass(frozen=True, kw_only=True)
class PointMassDynamics:
    """A double integrator pulled towards a displacement target, like FetchPush's mocap arm.

    An action ``a in [-1, 1]^3`` sets the target ``x* = x + 0.05 a`` (the displacement FetchPush
    commands); for each 2 ms physics step the mass accelerates by
    ``omega^2 (x* - x) - 2 zeta omega v`` (semi-implicit Euler). With the defaults about 60% of a
    command arrives within a 40 ms step, as on the real arm. Deterministic and pure, so tests can
    compute the true next state exactly.

    Attributes:
        omega: natural frequency (rad/s) of the servo.
        zeta: damping ratio of the servo.
    """

    omega: float = 50.0
    zeta: float = 1.0

    def step(
        self, position: np.ndarray, velocity: np.ndarray, action: np.ndarray, substeps: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """One control period: the next ``(position, velocity)``."""
        target = position + FETCH_DISPLACEMENT_PER_ACTION * np.clip(action, -1.0, 1.0)
        position, velocity = self.transition(substeps) @ np.stack([position, velocity, target])
        return position, velocity

    def transition(self, substeps: int) -> np.ndarray:
        """The control period as one linear map: ``[x', v'] = M @ [x, v, x*]``, per axis.

        The semi-implicit Euler substeps are linear in ``(x, v, x*)``, so composing them once
        gives the same map that stepping them one by one would.
        """
        return _transition(self.omega, self.zeta, substeps)


@functools.cache
def _transition(omega: float, zeta: float, substeps: int) -> np.ndarray:
    h = PHYSICS_STEP_MS / 1000.0
    x, v, target = np.eye(3)  # each row: how x, v and x* depend on the initial (x, v, x*)
    for _ in range(substeps):
        v = v + h * (omega**2 * (target - x) - 2.0 * zeta * omega * v)
        x = x + h * v
    matrix = np.stack([x, v])
    matrix.setflags(write=False)
    return matrix


class LocalRemotePointMassEnv(LocalRemoteEnv):
    """``pmdc/LocalRemotePointMass-v0``: the local–remote loop on two point masses.

    The same interface as ``pmdc/LocalRemotePush-v0`` (observation layout, gain action, PD
    controller at the remote site, reward, operator) at a fraction of the cost and with no
    MuJoCo: each arm is a :class:`PointMassDynamics`. At reset both masses start at the same
    seeded position near ``HOME`` and a goal is drawn up to 15 cm away per axis; the default
    operator (:class:`~pmdc.envs.operators.PathOperator`) follows a smooth random path to it.

    ## Action space

    ``Box(-1, 1, (2,), float32)``: the gains, mapped linearly onto ``[0, kp_max] x [0, kd_max]``
    (:class:`~pmdc.envs.pd.GainBounds`, default 60 and 5).

    ## Observation space

    ``Box(-inf, inf, (12,), float64)`` (9 with ``local_velocity=False``):

    | Index | Observation                                 | Unit |
    |-------|---------------------------------------------|------|
    | 0-2   | remote end-effector position x_R            | m    |
    | 3-5   | remote end-effector velocity                | m/s  |
    | 6-8   | local end-effector position x_L (received)  | m    |
    | 9-11  | local end-effector velocity (received)      | m/s  |

    "Received" is what the remote site has of the local arm: ``operator_link_delay`` steps old.

    ## Reward

    ``-||x_R - x_L||`` (eq. 5), against the true current local position. ``info`` holds
    ``tracking_error`` (m), ``kp``, ``kd``, ``operator_success`` (the local mass within 5 cm of
    its goal) and, after a step, ``remote_action``.

    ## Arguments

    | Argument              | Default      | Meaning                                           |
    |-----------------------|--------------|---------------------------------------------------|
    | `operator`            | `"scripted"` | the operator, a trajectory file or a callable     |
    | `gain_bounds`         | 60, 5        | :class:`~pmdc.envs.pd.GainBounds`                 |
    | `operator_link_delay` | 0            | steps before the remote site sees the local state |
    | `local_velocity`      | `True`       | include the local velocity in the observation     |
    | `control_period_ms`   | 40           | control period, a multiple of 2 ms                |
    | `episode_steps`       | 50           | steps before the episode is truncated             |
    | `dynamics`            | default      | :class:`PointMassDynamics` of both masses         |
    | `render_mode`         | `None`       | `"rgb_array"`: a top view of both masses          |
    | `layout`, ...         | `"paper"`    | the teleoperation layout's settings, see          |
    |                       |              | :class:`~pmdc.envs.base.LocalRemoteEnv`           |

    Example:
        >>> import gymnasium as gym, pmdc
        >>> env = gym.make("pmdc/LocalRemotePointMass-v0")
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape
        (12,)
        >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        >>> reward == -info["tracking_error"]
        True
    """

    local_action_size = 3

    def __init__(
        self,
        *,
        operator: Any = "scripted",
        gain_bounds: GainBounds | None = None,
        operator_link_delay: int = 0,
        local_velocity: bool = True,
        control_period_ms: float = DEFAULT_CONTROL_PERIOD_MS,
        episode_steps: int = 50,
        dynamics: PointMassDynamics | None = None,
        render_mode: str | None = None,
        **layout: Any,
    ) -> None:
        super().__init__(
            operator=resolve_operator(
                operator,
                lambda: PathOperator(episode_steps=episode_steps),
                action_size=self.local_action_size,
                control_period_ms=control_period_ms,
                episode_steps=episode_steps,
            ),
            gain_bounds=gain_bounds or GainBounds(),
            operator_link_delay=operator_link_delay,
            local_velocity=local_velocity,
            control_period_ms=control_period_ms,
            episode_steps=episode_steps,
            render_mode=render_mode,
            **layout,
        )
        self.dynamics = dynamics or PointMassDynamics()
        self._state = {arm: (HOME.copy(), np.zeros(3)) for arm in ("local", "remote")}
        self._goal = HOME.copy()

    def _reset_arms(self, seed: int) -> LocalObservation:
        rng = np.random.default_rng(seed)
        start = HOME + rng.uniform(-0.05, 0.05, size=3)
        goal = start
        while np.linalg.norm(goal - start) < 0.05:
            goal = start + rng.uniform(-0.15, 0.15, size=3)
        self._goal = goal
        self._state = {arm: (start.copy(), np.zeros(3)) for arm in ("local", "remote")}
        return self._local_obs()

    def _step_arms(self, local_action: np.ndarray, remote_action: np.ndarray) -> LocalObservation:
        self._state["remote"] = self.dynamics.step(
            *self._state["remote"], remote_action, self.substeps
        )
        return self._step_local(local_action)

    def _step_local(self, local_action: np.ndarray) -> LocalObservation:
        self._state["local"] = self.dynamics.step(
            *self._state["local"], local_action[:3], self.substeps
        )
        return self._local_obs()

    def _local_checkpoint(self) -> tuple[np.ndarray, np.ndarray]:
        return self._arm_state("local")

    def _local_restore(self, checkpoint: tuple[np.ndarray, np.ndarray]) -> None:
        position, velocity = checkpoint
        self._state["local"] = (position.copy(), velocity.copy())

    def _local_obs(self) -> LocalObservation:
        position, velocity = self._state["local"]
        return {
            "observation": np.concatenate([position, velocity]),
            "achieved_goal": position.copy(),
            "desired_goal": self._goal.copy(),
        }

    def _arm_state(self, arm: str) -> tuple[np.ndarray, np.ndarray]:
        position, velocity = self._state[arm]
        return position.copy(), velocity.copy()

    def _operator_success(self) -> bool:
        return bool(np.linalg.norm(self._state["local"][0] - self._goal) < SUCCESS_DISTANCE)

    def _remote_success(self) -> bool:
        return bool(np.linalg.norm(self._state["remote"][0] - self._goal) < SUCCESS_DISTANCE)

    scene_size = 3

    def _scene(self) -> np.ndarray:
        return self._goal.copy()  # the point mass has no block: the goal is its whole task

    def _render_arms(self) -> np.ndarray:
        """Top views (x right, y up, 40 cm wide) of the local and remote mass, side by side.

        The remote panel marks the setpoint the remote held in the last step with a dark ring.
        """
        size, half_width = 200, 0.2
        rows, cols = np.mgrid[0:size, 0:size]

        def disc(point: np.ndarray, radius: float) -> np.ndarray:
            col = (point[0] - HOME[0] + half_width) / (2 * half_width) * size
            row = (HOME[1] + half_width - point[1]) / (2 * half_width) * size
            return np.asarray((rows - row) ** 2 + (cols - col) ** 2 <= radius**2)

        panels = []
        for arm, colour in (("local", (40, 110, 220)), ("remote", (220, 80, 40))):
            panel = np.full((size, size, 3), 245, dtype=np.uint8)
            panel[disc(self._goal, 6)] = (60, 180, 60)
            panel[disc(self._state[arm][0], 8)] = colour
            if arm == "remote":
                panel[disc(self._setpoint, 5) & ~disc(self._setpoint, 3)] = (30, 30, 30)
            panels.append(panel)
        return np.concatenate(panels, axis=1)
