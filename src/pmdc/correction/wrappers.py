"""PMDC as a Gymnasium wrapper: the delay channel, a state predictor and the augmentation."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from pmdc.correction.predictors import ABSP, SBSP, KnownPart, Model, StatePredictor
from pmdc.correction.teleop import COMMAND_SIZE, LOCAL_PART, AppliedCommands, pd_input_features
from pmdc.delays import RandomDelay
from pmdc.delays.views import channel_of, initial_action_of
from pmdc.envs.teleop import OFFSET, LocalSite, local_site_of
from pmdc.learning.dynamics import DynamicsConfig, EnsembleDynamics

PREDICTORS: dict[str, type[StatePredictor]] = {"sbsp": SBSP, "absp": ABSP}
#: What the teleop action's setpoint offset is relative to (``setpoint_frame``).
SETPOINT_FRAMES = ("local", "forecast")
#: The operator's position in the predicted state.
FORECAST = slice(6, 9)


class PredictiveDelayCorrection(
    gym.Wrapper[np.ndarray, np.ndarray, Any, Any], gym.utils.RecordConstructorArgs
):
    """Predictive Model Delay Correction: the agent acts on the state ``alpha`` steps ahead.

    Wraps a :class:`~pmdc.delays.RandomDelay` channel whose action delay ``alpha`` is constant
    (the paper's setting; its observation delay may be random), or held constant at its largest
    value by a playout buffer. Each step the agent sees

    * the predicted state ``s_{t + alpha}``, where the system will be when the action it now
      chooses takes effect, from :class:`~pmdc.correction.predictors.SBSP`
      (``predictor="sbsp"``, the paper's method) or :class:`~pmdc.correction.predictors.ABSP`
      (``"absp"``), recalibrated against every new observation at the true time the channel
      reports (``info["observation_age"]``);
    * followed by its last ``stochastic_range`` actions (oldest first): the actions over the
      random part of the delay only, where A-SAC carries every action of the round trip.

    The reward is the known reward function applied to the predicted state (the paper assumes
    the reward is known), so the agent is credited in the same step as its prediction.

    **The teleoperation layout** (``env`` the :class:`~pmdc.envs.teleop.LocalSite` in front of
    the channel, :mod:`pmdc.correction.teleop`): the forward link's delay must be constant, or
    made so by the ``buffer`` controllers' playout buffer, so that the packet sent now lands
    exactly ``alpha`` steps later. The state predicted is the system's whole observation then:
    the remote's position and velocity *when the packet lands* and the operator's position,
    velocity (and scene) *then*, so the ensemble learns the operator's motion besides the
    remote's. The model's action is what the remote's PD receives, the applied packet's gains
    and setpoint (:class:`~pmdc.correction.teleop.AppliedCommands`); the local part of the state,
    known now at the local site, is recalibrated every step like a real observation
    (:class:`~pmdc.correction.predictors.KnownPart`). The agent's observation adds the local arm's
    position now between the prediction and the actions, since its setpoint offset is relative
    to it.

    **Model training schedule.** With the default ensemble, every transition the channel
    reveals enters the model's buffer: two observations of consecutive times, with the action
    applied in between, from every packet that arrives (``info["arrivals"]``). Every
    ``train_every`` agent steps the wrapper then takes ``gradient_steps`` gradient steps, once
    the buffer holds ``learning_starts`` transitions. ``train_every=0`` switches the steps off
    (the buffer still fills, and :meth:`train_model` lets the caller drive training);
    ``learn=False`` freezes the model altogether. ``defer_training=True`` keeps the schedule but
    leaves its gradient steps to the caller: they add up in ``due_gradient_steps``, which a
    trainer of several seeds takes (:meth:`take_due_gradient_steps`) to train their ensembles
    as one batched network (:func:`pmdc.learning.dynamics.train_ensembles`). A learning PMDC
    environment changes as its
    model learns, so the same seed gives the same episode only with ``learn=False`` or from the
    same model state.

    ``info`` adds ``model_evaluations`` (this episode so far), ``ensemble_variance`` (of this
    step's newest prediction, for the default ensemble; 0 when no prediction was needed) and
    ``model_loss`` (of the latest gradient step, once there is one);
    ``predictor.total_evaluations`` counts across episodes.

    Args:
        env: the delay channel (a :class:`~pmdc.delays.RandomDelay`) around the system, or the
            teleoperation layout's local site in front of it.
        predictor: ``"sbsp"`` or ``"absp"``.
        model: ``model(state, action) -> next state``; by default an
            :class:`~pmdc.learning.dynamics.EnsembleDynamics` built from ``dynamics_config``
            and ``seed``.
        dynamics_config: hyper-parameters of the default ensemble.
        reward_fn: the known reward of a state; by default the environment's
            ``reward_from_observation``.
        train_every: agent steps between training calls (0: never).
        gradient_steps: gradient steps per training call.
        learn: collect transitions and train at all (``False``: a frozen model).
        defer_training: count the scheduled gradient steps instead of taking them.
        seed: seeds the default ensemble.
        setpoint_frame: the teleop layout's setpoint offset is the agent's action relative to
            the local arm now (``"local"``, what the local site applies) or relative to the
            ensemble's forecast of the operator when the packet lands (``"forecast"``: the
            wrapper adds the forecast's offset to the action's, clipped to the bound, before
            it sends the packet, so the zero offset puts the setpoint at the forecast, as
            :class:`~pmdc.correction.PredictivePD` does; the agent's history keeps its own
            actions). ``"forecast"`` needs ``command="gains+setpoint"``.

    Example:
        >>> import pmdc
        >>> env = pmdc.make_env("pmdc/LocalRemotePointMass-v0", delay="paper-90-130",
        ...                     method="pmdc", seed=0)
        >>> env.observation_space.shape  # predicted state + 4 actions of the 1-5 step range
        (20,)
        >>> obs, info = env.reset()
        >>> info["model_evaluations"]  # alpha = 8 predictions fill the state buffer
        8
    """

    def __init__(
        self,
        env: RandomDelay | LocalSite,
        predictor: str = "sbsp",
        model: Model | None = None,
        *,
        dynamics_config: DynamicsConfig | None = None,
        reward_fn: Callable[[np.ndarray], float] | None = None,
        train_every: int = 1,
        gradient_steps: int = 1,
        learn: bool = True,
        defer_training: bool = False,
        seed: int = 0,
        setpoint_frame: str = "local",
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self,
            predictor=predictor,
            train_every=train_every,
            gradient_steps=gradient_steps,
            learn=learn,
            defer_training=defer_training,
            seed=seed,
            setpoint_frame=setpoint_frame,
        )
        gym.Wrapper.__init__(self, env)
        if not isinstance(env, (RandomDelay, LocalSite)) or not isinstance(
            env.env if isinstance(env, LocalSite) else env, RandomDelay
        ):
            raise TypeError(
                "env must be a RandomDelay channel or the teleop LocalSite in front of one, got "
                f"{type(env).__name__}"
            )
        channel = channel_of(env)
        alpha = channel.constant_action_delay
        if alpha is None:
            raise ValueError(
                f"PMDC needs a constant action delay with every action arriving, got "
                f"{channel.action_delay!r} with action_loss={channel.action_loss}; in the teleop "
                "layout a playout buffer makes a random delay constant (controller='buffer')"
            )
        if predictor not in PREDICTORS:
            raise ValueError(f"predictor must be one of {list(PREDICTORS)}, got {predictor!r}")
        for name, value in (("train_every", train_every), ("gradient_steps", gradient_steps)):
            if value < 0:
                raise ValueError(f"{name} must be >= 0, got {value}")
        state_space, action_space = channel.observation_space, env.action_space
        if not isinstance(state_space, gym.spaces.Box) or not isinstance(
            action_space, gym.spaces.Box
        ):
            raise TypeError("PMDC needs Box observation and action spaces")
        self.site = local_site_of(env)
        if setpoint_frame not in SETPOINT_FRAMES:
            raise ValueError(
                f"setpoint_frame must be one of {list(SETPOINT_FRAMES)}, got {setpoint_frame!r}"
            )
        if setpoint_frame == "forecast" and (
            self.site is None or self.site.system.command != "gains+setpoint"
        ):
            raise ValueError(
                "setpoint_frame='forecast' needs the teleop layout with command='gains+setpoint'"
            )
        self.setpoint_frame = setpoint_frame
        self._forecast_offset = np.zeros(3)  # the forecast's offset, in action units
        # The forecast frame's last sent action (the offset with the forecast's); ``None`` in
        # the local frame, where the action is what is sent.
        self.last_sent: np.ndarray | None = None
        self.alpha = alpha
        state_dim = self.state_dim = state_space.shape[0]
        self._commands = (
            None if self.site is None else AppliedCommands(self.site.system, steps_ahead=self.alpha)
        )
        if model is None:
            features = getattr(channel.unwrapped, "model_features", None)
            model = EnsembleDynamics(
                state_dim,
                action_space.shape[0] if self.site is None else COMMAND_SIZE,
                dynamics_config,
                seed=seed,
                state_features=features,
                action_features=None if self.site is None else pd_input_features,
            )
        if reward_fn is None:
            reward_fn = getattr(channel.unwrapped, "reward_from_observation", None)
            if reward_fn is None:
                raise ValueError("reward_fn is needed for an environment without one")
        self.model = model
        self.reward_fn = reward_fn
        self.channel = channel
        self.initial_action = initial_action_of(env)
        model_initial = channel.initial_action if self._commands is None else np.zeros(COMMAND_SIZE)
        self.predictor = PREDICTORS[predictor](model, self.alpha, model_initial)
        self.train_every, self.gradient_steps = int(train_every), int(gradient_steps)
        self.learn = bool(learn)
        self.defer_training = bool(defer_training)
        self.due_gradient_steps = 0
        self.history_length = channel.stochastic_range
        predicted = state_dim + (0 if self.site is None else 3)  # and the local position now
        self.observation_space = gym.spaces.Box(
            low=np.concatenate(
                [np.full(predicted, -np.inf), np.tile(action_space.low, self.history_length)]
            ),
            high=np.concatenate(
                [np.full(predicted, np.inf), np.tile(action_space.high, self.history_length)]
            ),
            dtype=np.float64,
        )
        self._history: deque[np.ndarray] = deque(maxlen=max(self.history_length, 1))
        self._step = 0
        self._latest_time = 0
        self._observed: dict[int, np.ndarray] = {}  # recent real states by time, for the model
        self.last_model_loss = float("nan")
        self._predicted = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the channel and fill the future-state buffer from the reset observation."""
        observation, info = self.env.reset(seed=seed, options=options)
        self._step = self._latest_time = 0
        self._observed = {0: np.asarray(observation, dtype=np.float64)}
        self._history.clear()
        self._history.extend([self.initial_action.astype(np.float64)] * self.history_length)
        if self._commands is not None:
            self.predictor.initial_action = self._commands.reset(self._observed[0])
        prediction = self.predictor.reset(self._observed[0])
        self._predicted = self.alpha > 0
        return self._augmented(prediction, observation), self._info(info)

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Send ``action`` through the channel and predict one step further."""
        sent = action
        if self.setpoint_frame == "forecast":  # the offset clipped once, with the forecast's
            raw = np.asarray(action, dtype=np.float64)
            sent = self.last_sent = np.clip(raw, -1.0, 1.0)
            sent[OFFSET] = np.clip(raw[OFFSET] + self._forecast_offset, -1.0, 1.0)
        observation, _, terminated, truncated, info = self.env.step(sent)
        time = self._step + 1 - info["observation_age"]
        self._step += 1
        new_state = None
        if time > self._latest_time:
            # The teleop site puts the local arm now into what it returns: the state of time
            # `time` is the packet as it arrived.
            new_state = np.asarray(
                observation if self.site is None else dict(info["arrivals"])[time],
                dtype=np.float64,
            )
        applied, known = np.asarray(action), None
        if self._commands is not None:
            applied = self._commands.sent(info["command"])
            if info["environment_steps"] == self._step:  # the system still runs: its time
                known = KnownPart(LOCAL_PART, np.asarray(observation[LOCAL_PART], np.float64))
        calls_before = self.predictor.evaluations
        prediction = self.predictor.step(applied, new_state, time, known)
        self._predicted = self.predictor.evaluations > calls_before
        if new_state is not None:
            self._latest_time = time
        if self.learn:
            self._collect(info["arrivals"])
        if self.history_length:
            self._history.append(np.array(action, dtype=np.float64))  # a copy
        if self.learn and self.train_every and self._step % self.train_every == 0:
            if self.defer_training:
                self.due_gradient_steps += self.gradient_steps
            else:
                self.train_model(self.gradient_steps)
        reward = self.reward_fn(prediction)
        augmented = self._augmented(prediction, observation)
        return augmented, reward, terminated, truncated, self._info(info)

    def _collect(self, arrivals: list[tuple[int, np.ndarray]]) -> None:
        """Give the model every true transition revealed: observations of consecutive times."""
        if not isinstance(self.model, EnsembleDynamics):
            return
        for time, observation in arrivals:
            state = np.asarray(observation, dtype=np.float64)
            self._observed[time] = state
            for start in (time - 1, time):
                if start in self._observed and start + 1 in self._observed:
                    applied = self.predictor.applied_action(start)
                    self.model.add(self._observed[start], applied, self._observed[start + 1])
        horizon = self._latest_time - self.channel.observation_delay.max_steps - 1
        for time in [time for time in self._observed if time < horizon]:
            del self._observed[time]

    def train_model(self, gradient_steps: int = 1) -> float | None:
        """Take up to ``gradient_steps`` gradient steps on the default ensemble; the last loss.

        Returns ``None`` while the buffer is still below ``learning_starts`` (or for a model that
        is not an :class:`~pmdc.learning.dynamics.EnsembleDynamics`).
        """
        loss = None
        if isinstance(self.model, EnsembleDynamics):
            for _ in range(gradient_steps):
                loss = self.model.train_step()
                if loss is None:
                    break
                self.last_model_loss = loss
        return loss

    def take_due_gradient_steps(self) -> int:
        """The gradient steps deferred since the last call (``defer_training``), now owed."""
        due, self.due_gradient_steps = self.due_gradient_steps, 0
        return due

    def _augmented(self, prediction: np.ndarray, observation: np.ndarray) -> np.ndarray:
        parts = [prediction]
        if self.site is not None:  # the local position now, which the setpoint offset adds to
            local_now = np.asarray(observation[LOCAL_PART][:3], dtype=np.float64)
            parts.append(local_now)
            if self.setpoint_frame == "forecast":
                self._forecast_offset = self._forecast_offset_of(prediction, local_now)
        if len(parts) == 1 and not self.history_length:
            return prediction
        return np.concatenate([*parts, *self._history])

    def frame_offset(self, observation: np.ndarray) -> np.ndarray:
        """The offset (action units) the setpoint frame adds to an action for ``observation``.

        Zeros in the ``"local"`` frame; in the ``"forecast"`` frame the forecast's offset from
        the hand now, so that ``offset - frame_offset(observation)`` is the action that sends a
        local-frame ``offset`` (within the bound).
        """
        if self.setpoint_frame == "local":
            return np.zeros(3)
        now = observation[self.state_dim : self.state_dim + 3]
        return self._forecast_offset_of(observation[: self.state_dim], now)

    def _forecast_offset_of(self, prediction: np.ndarray, local_now: np.ndarray) -> np.ndarray:
        assert self.site is not None  # the forecast frame is the teleop layout's
        offset = (prediction[FORECAST] - local_now) / self.site.system.offset_bound
        return np.clip(offset, -1.0, 1.0)

    def _info(self, info: dict[str, Any]) -> dict[str, Any]:
        extra: dict[str, Any] = {"model_evaluations": self.predictor.evaluations}
        if hasattr(self.model, "last_variance"):
            # No model call this step (the state was observed, not predicted): no spread.
            variance = float(self.model.last_variance) if self._predicted else 0.0
            extra["ensemble_variance"] = variance
        if not np.isnan(self.last_model_loss):
            extra["model_loss"] = self.last_model_loss
        return {**info, **extra}
