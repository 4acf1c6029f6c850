"""What PMDC's model sees of the teleoperation layout: the command the remote's PD applies.

In the teleoperation layout (:mod:`pmdc.envs.teleop`) the agent's action is not what moves the
remote: the local site turns it into a command packet (gains, a setpoint, the operator's
velocity, the send step) and the remote's PD drives ``e = setpoint - x_R``. PMDC's dynamics
model therefore takes, as its action, the command as the remote applies it, one vector of
:data:`COMMAND_SIZE`:

* the packet's gain action (2);
* the setpoint the remote holds, the packet's own, moved along its operator velocity over the
  forward delay where the controller extrapolates, or the remote's start before any packet (3);
* the setpoint of the step before, for the PD's derivative term, which acts on the change of
  the error (3).

The network reads them as the PD's inputs (:func:`pd_input_features`): the gains, the error
``setpoint - x_R`` and the setpoint's change, differences of positions that a network finds hard
to form from normalised absolute ones (``benchmarks/dynamics_choices.py``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pmdc.envs import teleop

if TYPE_CHECKING:
    from pmdc.correction.wrappers import PredictiveDelayCorrection
    from pmdc.envs.base import LocalRemoteEnv

#: Length of the model's action: gain action, setpoint held, setpoint of the step before.
COMMAND_SIZE = 8
#: The part of the system's observation at the local site: the local arm (and the scene), which
#: the agent knows undelayed.
LOCAL_PART = slice(6, None)
_REMOTE_POSITION = slice(0, 3)


def pd_input_features(state: np.ndarray, command: np.ndarray) -> np.ndarray:
    """The remote PD's inputs: gain action, ``setpoint - x_R``, the setpoint's change."""
    setpoint = command[2:5]
    return np.concatenate(
        [command[:2], setpoint - state[_REMOTE_POSITION], setpoint - command[5:8]]
    )


class AppliedCommands:
    """Turns the packets the local site sends into the commands the remote applies on landing.

    The forward delay is constant (``steps_ahead``; a playout buffer makes a random one so), so
    the packet sent now is applied exactly then, after the one sent a step before.

    Args:
        system: the teleop system (its controller, start and period).
        steps_ahead: the constant forward delay in steps.
    """

    def __init__(self, system: LocalRemoteEnv, steps_ahead: int) -> None:
        self.extrapolates = system.controller.extrapolates
        self.lead = steps_ahead * system.dt  # seconds the extrapolating remote leads by
        self._start = np.zeros(3)
        self._previous = np.zeros(3)

    def reset(self, state: np.ndarray) -> np.ndarray:
        """Start an episode at the reset state; the command applied before any packet lands."""
        self._start = np.array(state[_REMOTE_POSITION], dtype=np.float64)
        self._previous = self._start
        return np.concatenate([np.zeros(2), self._start, self._start])

    def sent(self, packet: np.ndarray) -> np.ndarray:
        """The command the remote will apply for ``packet``, just sent."""
        setpoint = self._setpoint(packet)
        command = np.concatenate([packet[teleop.GAINS], setpoint, self._previous])
        self._previous = setpoint
        return command

    def _setpoint(self, packet: np.ndarray) -> np.ndarray:
        if packet[teleop.SENT] < 0:
            return self._start
        setpoint = np.asarray(packet[teleop.SETPOINT], dtype=np.float64)
        if self.extrapolates:
            setpoint = setpoint + np.asarray(packet[teleop.VELOCITY]) * self.lead
        return setpoint


class PredictivePD:
    """The model-based classical controller: fixed gains, the setpoint where the operator will be.

    A policy for PMDC's teleop view (``command="gains+setpoint"``): every packet carries the
    fixed gains and, as its setpoint, the operator's position the ensemble predicts for when the
    packet lands, moved ``lead_steps`` further along the predicted velocity (the PD itself lags
    its setpoint). No reinforcement learning: it is the control for whether an RL agent on the
    same prediction adds anything over the predictor. The offset is clipped to the system's
    ``offset_bound``.

    Args:
        env: a :class:`~pmdc.correction.wrappers.PredictiveDelayCorrection` in the teleop layout.
        kp: proportional gain, within the system's bounds.
        kd: derivative gain, within the system's bounds.
        lead_steps: control periods to lead the predicted position by (>= 0).

    Raises:
        ValueError: for an environment of another layout or command, gains outside the bounds or
            a negative lead.
    """

    def __init__(
        self, env: PredictiveDelayCorrection, kp: float, kd: float, lead_steps: float = 0.0
    ) -> None:
        site = getattr(env, "site", None)
        if site is None or site.system.command != "gains+setpoint":
            raise ValueError(
                "PredictivePD needs PMDC's view of the teleop layout with command='gains+setpoint'"
            )
        if not (isinstance(lead_steps, (int, float)) and 0 <= lead_steps < float("inf")):
            raise ValueError(f"lead_steps must be a number >= 0, got {lead_steps!r}")
        system = site.system
        self.gain_action = system.gain_bounds.action_from_gains(kp, kd)
        self.kp, self.kd, self.lead_steps = float(kp), float(kd), float(lead_steps)
        self._bound = system.offset_bound
        self._lead = float(lead_steps) * system.dt if system.local_velocity else 0.0
        self._now = slice(env.state_dim, env.state_dim + 3)
        self._env = env

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The packet's action for PMDC's observation: the gains and the setpoint's offset."""
        return np.concatenate([self.gain_action, self.offset(observation)]).astype(np.float32)

    def offset(self, observation: np.ndarray) -> np.ndarray:
        """The setpoint's offset (action units) that puts it at the predicted operator.

        In the environment's setpoint frame: under ``setpoint_frame="forecast"`` less the
        forecast's offset, which the environment adds back.
        """
        predicted = observation[6:9] + self._lead * observation[9:12]
        offset = np.clip((predicted - observation[self._now]) / self._bound, -1.0, 1.0)
        return offset - self._env.frame_offset(observation)
