"""``pmdc/LocalRemotePush-v0``: two FetchPush simulations, a local one and a remote one."""

from __future__ import annotations

import contextlib
import functools
import io
import os
from typing import Any

import numpy as np

from pmdc.envs.base import DEFAULT_CONTROL_PERIOD_MS, PHYSICS_STEP_MS, LocalRemoteEnv, substeps_for
from pmdc.envs.operators import LocalObservation, ScriptedPushOperator, resolve_operator
from pmdc.envs.pd import GainBounds

# Slices of FetchPush's 25-D "observation" vector (gymnasium-robotics' fetch_env).
GRIP_POSITION = slice(0, 3)
GRIP_VELOCITY_PER_STEP = slice(20, 23)  # metres per control period (velocity times dt)


@functools.cache
def _fetch_push_class() -> Any:
    """Import FetchPush lazily, so that ``pmdc`` and the point-mass twin work without MuJoCo."""
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering
    # gymnasium-robotics prints a notice about unrelated Adroit environments on import.
    with contextlib.redirect_stderr(io.StringIO()):
        import mujoco
        from gymnasium_robotics.envs.fetch.push import MujocoFetchPushEnv
        from gymnasium_robotics.utils import rotations

    class FetchPush(MujocoFetchPushEnv):  # type: ignore[misc]
        """FetchPush-v4 whose observation reads its sites and joints by indices found once.

        gymnasium-robotics' ``generate_mujoco_observations`` looks each site and joint up by
        name at every step, and reads all of the robot's joints to keep the gripper fingers'
        two: about a third of a FetchPush step here (``benchmarks/fetch_observation.py``).
        This is the same arithmetic on the same numbers, so the observation is bit-identical
        (``tests/envs/test_local_remote_envs.py``).
        """

        def _initialize_simulation(self) -> None:  # the model loads here, before any step
            super()._initialize_simulation()
            model = self.model

            def index(kind: Any, name: str) -> int:
                found = int(mujoco.mj_name2id(model, kind, name))
                assert found != -1, f"FetchPush's model has no {name!r}"  # as the library asserts
                return found

            site = mujoco.mjtObj.mjOBJ_SITE
            self._grip, self._object = index(site, "robot0:grip"), index(site, "object0")
            robot = [name for name in self._model_names.joint_names if name.startswith("robot")]
            fingers = [index(mujoco.mjtObj.mjOBJ_JOINT, name) for name in robot[-2:]]
            self._finger_qpos = model.jnt_qposadr[fingers]
            self._finger_qvel = model.jnt_dofadr[fingers]

        def _site_velocities(self, site: int) -> tuple[np.ndarray, np.ndarray]:
            jacp, jacr = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
            mujoco.mj_jacSite(self.model, self.data, jacp, jacr, site)
            return jacp @ self.data.qvel, jacr @ self.data.qvel

        def generate_mujoco_observations(self) -> tuple[np.ndarray, ...]:
            data = self.data
            dt = self.n_substeps * self.model.opt.timestep
            grip_pos = data.site_xpos[self._grip]
            grip_velp = self._site_velocities(self._grip)[0] * dt
            object_pos = data.site_xpos[self._object]
            object_rot = rotations.mat2euler(data.site_xmat[self._object].reshape(3, 3))
            object_velp, object_velr = (v * dt for v in self._site_velocities(self._object))
            object_rel_pos = object_pos - grip_pos
            object_velp -= grip_velp
            gripper_state = data.qpos[self._finger_qpos]
            gripper_vel = data.qvel[self._finger_qvel] * dt
            return (
                grip_pos,
                object_pos,
                object_rel_pos,
                gripper_state,
                object_rot,
                object_velp,
                object_velr,
                grip_velp,
                gripper_vel,
            )

    return FetchPush


class LocalRemotePushEnv(LocalRemoteEnv):
    """``pmdc/LocalRemotePush-v0``: the paper's local–remote FetchPush system (Fig. 1, eq. 4-6).

    Two FetchPush-v4 simulations are reset from the same seed, so their scenes (block, goal, arm)
    start identical. The operator drives the local arm; the remote arm is moved by a PD controller
    at the remote site, ``a = Kp e + Kd (e_t - e_{t-1})`` with ``e = x_L - x_R`` (eq. 6), clipped to
    FetchPush's action range; the agent picks ``(Kp, Kd)`` every step. The remote gripper pushes
    its own block, wherever it goes.

    ## Action space

    ``Box(-1, 1, (2,), float32)``: the gains, mapped linearly onto ``[0, kp_max] x [0, kd_max]``
    (:class:`~pmdc.envs.pd.GainBounds`, default 60 and 5; its docstring says why).

    ## Observation space

    ``Box(-inf, inf, (12,), float64)`` (9 with ``local_velocity=False``):

    | Index | Observation                                    | Unit |
    |-------|------------------------------------------------|------|
    | 0-2   | remote gripper position x_R                    | m    |
    | 3-5   | remote gripper velocity                        | m/s  |
    | 6-8   | local gripper position x_L (received)          | m    |
    | 9-11  | local gripper velocity (received)              | m/s  |

    Indices 0-8 are the paper's eq. 4 for the remote agent. "Received" is what the remote site has
    of the local arm: ``operator_link_delay`` steps old (0 by default, as in the paper).

    ## Reward

    ``-||x_R - x_L||`` (eq. 5), against the true current local position. ``info`` holds
    ``tracking_error`` (m), ``kp``, ``kd``, ``operator_success`` (the local block within 5 cm of
    its goal, FetchPush's criterion) and, after a step, ``remote_action``.

    ## Episodes and time

    50 steps, truncated, as in the paper. The control period defaults to FetchPush's native
    40 ms (20 substeps of 2 ms), which is what the paper's code ran; its text says 10 ms, at which
    a 50-step episode lasts 0.5 s and a push rarely finishes.

    The default operator is :meth:`ScriptedPushOperator.for_control_period
    <pmdc.envs.operators.ScriptedPushOperator.for_control_period>`, whose gain suits the period.

    ## Arguments

    | Argument              | Default      | Meaning                                            |
    |-----------------------|--------------|----------------------------------------------------|
    | `operator`            | `"scripted"` | the push expert, a `.npy`/`.csv` trajectory of     |
    |                       |              | local actions, or a callable (see above)           |
    | `gain_bounds`         | 60, 5        | :class:`~pmdc.envs.pd.GainBounds`                  |
    | `operator_link_delay` | 0            | steps before the remote site sees the local state  |
    | `local_velocity`      | `True`       | include the local velocity in the observation      |
    | `control_period_ms`   | 40           | control period, a multiple of 2 ms                 |
    | `episode_steps`       | 50           | steps before the episode is truncated              |
    | `render_mode`         | `None`       | `"rgb_array"`: both arms side by side              |
    | `width`, `height`     | 480          | size of each arm's rendered image                  |
    | `layout`, ...         | `"paper"`    | the teleoperation layout's settings, see           |
    |                       |              | :class:`~pmdc.envs.base.LocalRemoteEnv`            |

    Example:
        >>> import gymnasium as gym, pmdc
        >>> env = gym.make("pmdc/LocalRemotePush-v0")
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape
        (12,)
        >>> bool(np.allclose(obs[0:3], obs[6:9]))  # both grippers start at the same place
        True
    """

    local_action_size = 4

    def __init__(
        self,
        *,
        operator: Any = "scripted",
        gain_bounds: GainBounds | None = None,
        operator_link_delay: int = 0,
        local_velocity: bool = True,
        control_period_ms: float = DEFAULT_CONTROL_PERIOD_MS,
        episode_steps: int = 50,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        **layout: Any,
    ) -> None:
        period = substeps_for(control_period_ms) * PHYSICS_STEP_MS
        super().__init__(
            operator=resolve_operator(
                operator,
                lambda: ScriptedPushOperator.for_control_period(period),
                action_size=self.local_action_size,
                control_period_ms=period,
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
        fetch_push = _fetch_push_class()
        self._sims = {
            arm: fetch_push(
                reward_type="dense", render_mode=render_mode, width=width, height=height
            )
            for arm in ("local", "remote")
        }
        for sim in self._sims.values():
            sim.n_substeps = self.substeps
        self._last: dict[str, LocalObservation] = {}

    def _reset_arms(self, seed: int) -> LocalObservation:
        for arm, sim in self._sims.items():
            self._last[arm], _ = sim.reset(seed=seed)
        return self._last["local"]

    def _step_arms(self, local_action: np.ndarray, remote_action: np.ndarray) -> LocalObservation:
        remote_command = np.append(remote_action, 0.0)  # the gripper stays blocked
        self._last["remote"], *_ = self._sims["remote"].step(remote_command)
        return self._step_local(local_action)

    def _step_local(self, local_action: np.ndarray) -> LocalObservation:
        self._last["local"], *_ = self._sims["local"].step(local_action)
        return self._last["local"]

    def _local_checkpoint(self) -> tuple[np.ndarray, LocalObservation]:
        """MuJoCo's integration state of the local simulation, and its last observation."""
        import mujoco

        sim = self._sims["local"]
        signature = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(sim.model, signature))
        mujoco.mj_getState(sim.model, sim.data, state, signature)
        return state, self._last["local"]

    def _local_restore(self, checkpoint: tuple[np.ndarray, LocalObservation]) -> None:
        import mujoco

        sim = self._sims["local"]
        state, self._last["local"] = checkpoint
        mujoco.mj_setState(sim.model, sim.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(sim.model, sim.data)  # positions derived from the state, as after a step

    def _arm_state(self, arm: str) -> tuple[np.ndarray, np.ndarray]:
        observation = self._last[arm]["observation"]
        velocity = observation[GRIP_VELOCITY_PER_STEP] / self.dt
        return observation[GRIP_POSITION].copy(), velocity

    def _operator_success(self) -> bool:
        local = self._last["local"]
        distance = np.linalg.norm(local["achieved_goal"] - local["desired_goal"])
        return bool(distance < self._sims["local"].distance_threshold)

    def _remote_success(self) -> bool:
        remote = self._last["remote"]
        distance = np.linalg.norm(remote["achieved_goal"] - remote["desired_goal"])
        return bool(distance < self._sims["remote"].distance_threshold)

    scene_size = 6

    def _scene(self) -> np.ndarray:
        local = self._last["local"]
        return np.concatenate([local["achieved_goal"], local["desired_goal"]])  # block, goal

    def _render_arms(self) -> np.ndarray:
        """Both scenes, local left; a yellow sphere in the remote one marks its setpoint."""
        import mujoco

        # Gymnasium's renderer draws its markers once, in the next frame.
        viewer = self._sims["remote"].mujoco_renderer._get_viewer("rgb_array")
        viewer.add_marker(
            pos=self._setpoint,
            size=np.full(3, 0.02),
            rgba=np.array([1.0, 0.85, 0.0, 0.9]),
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            label="",
        )
        frames = [self._sims[arm].render() for arm in ("local", "remote")]
        return np.concatenate(frames, axis=1)

    def close(self) -> None:
        """Close both simulations."""
        for sim in self._sims.values():
            sim.close()
        super().close()
