"""Delay-corrected state prediction: SBSP (the paper's Algorithm 1) and ABSP, the prior method.

Pure logic, apart from any neural network: a predictor calls ``model(state, action)``, any
function that returns the next state, and counts its calls.

Time is counted in environment steps: ``s_k`` is the state after ``k`` steps (``s_0`` at reset)
and ``u_k`` the action the environment applies at step ``k``. With a constant action delay
``alpha``, the action the agent chooses at its step ``n`` is applied at step ``n + alpha``, so the
agent wants ``s_{n + alpha}``: where the system will be when its action takes effect. The actions
``u_0 .. u_{alpha - 1}`` are the channel's initial action.

Each step the predictor receives the action just chosen and, when one has arrived, the newest
real observation ``s_m`` with its true time ``m`` (the channel reports its age, which is random
under a random observation delay), and returns the prediction one step further. A part of the
state may also be known *now*, undelayed (:class:`KnownPart`: in the teleoperation layout the
agent sits beside the local arm); the prediction then starts that part from its true value.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pmdc.validation import check_integer

Model = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class KnownPart:
    """Components of the current state ``s_now`` known without delay, and their values.

    Attributes:
        indices: which components (a slice of the state vector).
        values: their true values at the agent's current step.
    """

    indices: slice
    values: np.ndarray


def _checked_state(name: str, state: np.ndarray) -> np.ndarray:
    state = np.asarray(state, dtype=np.float64)
    if not np.all(np.isfinite(state)):
        raise ValueError(f"{name} must be finite, got {state.tolist()}")
    return state


class StatePredictor(ABC):
    """Predicts the state ``alpha`` steps ahead of the agent, counting model evaluations.

    Args:
        model: ``model(state, action) -> next state``.
        alpha: the constant action delay in steps (>= 0).
        initial_action: applied by the environment before the first action arrives.

    Attributes:
        evaluations: model calls since the last reset.
        total_evaluations: model calls since construction.
    """

    def __init__(self, model: Model, alpha: int, initial_action: np.ndarray) -> None:
        self.model = model
        self.alpha = check_integer("alpha", alpha, minimum=0)
        self.initial_action = np.asarray(initial_action, dtype=np.float64)
        self.evaluations = 0
        self.total_evaluations = 0
        self._applied: list[np.ndarray] = []  # u_0, u_1, ... of this episode
        self._now = 0  # the agent's step: predictions are for time now + alpha
        self._latest_time = 0  # time of the newest observation received

    def applied_action(self, time: int) -> np.ndarray:
        """``u_time``: the action the environment applies at step ``time``."""
        return self._applied[time]

    def _predict(self, state: np.ndarray, time: int) -> np.ndarray:
        """One model call: ``s_{time + 1}`` from ``s_time`` and ``u_time``."""
        self.evaluations += 1
        self.total_evaluations += 1
        return _checked_state("the model's prediction", self.model(state, self._applied[time]))

    def reset(self, state: np.ndarray) -> np.ndarray:
        """Start an episode from the reset observation ``s_0``; return ``s_alpha``."""
        self.evaluations = 0
        self._applied = [self.initial_action] * self.alpha
        self._now = self._latest_time = 0
        return self._start(_checked_state("the reset observation", state))

    def step(
        self,
        action: np.ndarray,
        observation: np.ndarray | None,
        observed_time: int | None,
        known: KnownPart | None = None,
    ) -> np.ndarray:
        """Take the action just chosen (applied ``alpha`` steps later) and the newest arrival.

        Args:
            action: the agent's action at this step; it becomes ``u_{now + alpha}``.
            observation: the newest real state received this step, or ``None``.
            observed_time: its time ``m`` (environment steps since reset).
            known: the part of ``s_{now + 1}`` known undelayed, if any: the prediction starts
                that part from its true value (after the recalibration against ``s_m``).

        Returns:
            The prediction of ``s_{now + 1 + alpha}``, for the agent's next step.
        """
        self._applied.append(np.array(action, dtype=np.float64))  # a copy: callers reuse arrays
        if observation is None:
            observed_time = None
        else:
            if observed_time is None or not self._latest_time <= observed_time <= self._now + 1:
                raise ValueError(
                    f"observed_time must be in [{self._latest_time}, {self._now + 1}] for this "
                    f"step (observations never go back in time), got {observed_time!r}"
                )
            observation = _checked_state("the observation", observation)
            self._latest_time = observed_time
        self._now += 1
        return self._advance(observation, observed_time, known)

    @abstractmethod
    def _start(self, state: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def _advance(
        self, observation: np.ndarray | None, time: int | None, known: KnownPart | None
    ) -> np.ndarray: ...


class SBSP(StatePredictor):
    """State-Buffer based State Prediction (Algorithm 1): ``alpha + T`` calls per episode.

    (``T`` counts the agent's steps, which run up to the observation delay past the
    environment's episode, while its last observations arrive.)

    The future-state buffer ``F`` holds a prediction for every time from the newest observation
    to ``now + alpha``. At reset ``alpha`` calls fill it from ``s_0``; afterwards each step makes
    one call, from the newest buffered state and the action just chosen. When a real observation
    ``s_m`` arrives, the error ``s_m - F_m`` is added to every buffered state from ``m`` on (the
    recalibration step), before the new prediction, so that it builds on corrected states. A
    part known now is recalibrated the same way, at the current time: its error shifts that part
    of every buffered state from now on.
    """

    def __init__(self, model: Model, alpha: int, initial_action: np.ndarray) -> None:
        super().__init__(model, alpha, initial_action)
        self._buffer: list[np.ndarray] = []  # F_{first}, ..., F_{now + alpha}
        self._first = 0

    def _start(self, state: np.ndarray) -> np.ndarray:
        self._buffer, self._first = [state], 0
        for time in range(self.alpha):  # Algorithm 1, lines 7-9
            self._buffer.append(self._predict(self._buffer[-1], time))
        return self._buffer[-1].copy()

    def _advance(
        self, observation: np.ndarray | None, time: int | None, known: KnownPart | None
    ) -> np.ndarray:
        newest = self._first + len(self._buffer) - 1  # = now - 1 + alpha
        if observation is not None and time is not None and time > newest:
            # alpha = 0 and no observation delay: the state is observed, nothing to predict.
            self._buffer, self._first = [observation], time
            return observation.copy()
        if observation is not None and time is not None:
            self._recalibrate(observation, time)
        if known is not None and self._now <= newest:
            self._recalibrate_part(known)
        self._buffer.append(self._predict(self._buffer[-1], newest))  # line 16
        if known is not None and self._now > newest:  # alpha = 0: the prediction is s_now
            self._recalibrate_part(known)
        return self._buffer[-1].copy()

    def _recalibrate_part(self, known: KnownPart) -> None:
        """Lines 13-15 for the part known now: shift it in ``F_now, ...`` by its error."""
        offset = self._now - self._first
        error = known.values - self._buffer[offset][known.indices]
        for index in range(offset, len(self._buffer)):
            state = self._buffer[index].copy()  # the buffer may hold the caller's observation
            state[known.indices] += error
            self._buffer[index] = state

    def _recalibrate(self, observation: np.ndarray, time: int) -> None:
        """Algorithm 1, lines 13-15: shift ``F_m, ..., F_{now + alpha}`` by ``s_m - F_m``."""
        offset = time - self._first
        error = observation - self._buffer[offset]
        self._buffer = [state + error for state in self._buffer[offset:]]
        self._first = time


class ABSP(StatePredictor):
    """Action-Buffer based State Prediction: each step rolls the model through every action.

    Each step starts again from the newest observation ``s_m`` and rolls through the actions in
    flight to ``s_{now + alpha}``: ``now + alpha - m`` calls, ``alpha`` per step when observations
    arrive at once, ``alpha (T + 1)`` per episode counting the reset.
    """

    def __init__(self, model: Model, alpha: int, initial_action: np.ndarray) -> None:
        super().__init__(model, alpha, initial_action)
        self._observed, self._observed_time = np.zeros(0), 0

    def _start(self, state: np.ndarray) -> np.ndarray:
        self._observed, self._observed_time = state, 0
        return self._rollout()

    def _advance(
        self, observation: np.ndarray | None, time: int | None, known: KnownPart | None
    ) -> np.ndarray:
        if observation is not None and time is not None:
            self._observed, self._observed_time = observation, time
        return self._rollout(known)

    def _rollout(self, known: KnownPart | None = None) -> np.ndarray:
        state = self._observed.copy()
        for time in range(self._observed_time, self._now + self.alpha):
            if known is not None and time == self._now:
                state[known.indices] = known.values  # the part known now replaces its roll
            state = self._predict(state, time)
        if known is not None and self.alpha == 0:  # the prediction is s_now itself
            state[known.indices] = known.values
        return state.copy()
