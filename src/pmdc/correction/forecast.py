"""Forecasting the operator directly: where its hand will be, 1 to ``max_horizon`` steps on.

PMDC's ensemble predicts the operator by rolling a one-step model of the whole system forward
``alpha`` times, each step its mean: a human-like operator's pauses and hesitations make that
mean a poor guide to where the hand will be, and its errors compound. The local site can learn
the operator's future directly instead: its own arm's recorded episodes are undelayed, so
pairs of (what it sees now, where the hand was ``h`` steps later) are plain supervised data.
:class:`OperatorForecaster` is one network for every horizon at once, trained on the mean
Euclidean distance, the tracking error's own metric (its minimiser is the geometric median of
the future, not its mean); :class:`ForecastPD` puts its forecast into each packet's setpoint.

The forecaster reads the local part of the teleop layout's ``scene`` observation (the hand's
position and velocity, then the scene's positions: the block and its goal on FetchPush) and
sees every position relative to the hand, so it generalises over where the scene lies.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from pmdc.envs.base import LocalRemoteEnv
from pmdc.envs.operators import HumanLikeOperator
from pmdc.envs.teleop import LocalSite, local_site_of
from pmdc.validation import check_integer

#: Where the local part starts in the teleop layout's observation (eq. 4's remote part first).
LOCAL_START = 6


def forecast_inputs(local: np.ndarray, extra: int = 0) -> np.ndarray:
    """The forecaster's inputs from local parts ``(..., 6 + 3k + extra)``.

    The hand, its velocity and each scene position less the hand's; the last ``extra`` columns
    (a feature the caller adds: the hand's past, say) pass through as they are.
    """
    local = np.asarray(local, dtype=np.float64)
    check_integer("extra", extra, minimum=0, maximum=max(local.shape[-1] - 6, 0))
    end = local.shape[-1] - extra
    position, velocity, scene = local[..., :3], local[..., 3:6], local[..., 6:end]
    relative = scene.reshape(*scene.shape[:-1], -1, 3) - position[..., None, :]
    return np.concatenate(
        [position, velocity, relative.reshape(scene.shape), local[..., end:]], axis=-1
    )


def record_operator(
    system: LocalRemoteEnv, seeds: Sequence[int], *, hidden_state: bool = False
) -> np.ndarray:
    """The local site's view of one operator episode per reset seed, the remote left at rest.

    The system must be built with ``layout="teleop"`` and ``observation="scene"``. The local
    site does not depend on the remote, so these are the episodes any controller would see.
    With ``hidden_state`` each time also holds what the operator (a
    :class:`~pmdc.envs.operators.HumanLikeOperator`) holds then and the local site does not
    see, :meth:`~pmdc.envs.operators.HumanLikeOperator.hidden_state`, last: at each time,
    what the operator holds for its commands to come. The operator is not called over the
    settling steps, so its state stays there as the episode's last command left it.

    Returns:
        The local part of the observation at every time, ``(episodes, steps + 1, 6 + scene)``
        (plus :data:`~pmdc.envs.operators.HIDDEN_STATE_SIZE` with ``hidden_state``), the
        settling steps included.
    """
    if system.layout != "teleop" or not system.scene:
        raise ValueError(
            "record_operator needs a system built with layout='teleop' and observation='scene'"
        )
    state: Callable[[], np.ndarray] | None = None
    if hidden_state:
        if not isinstance(system.operator, HumanLikeOperator):
            raise ValueError(
                "hidden_state needs the human-like operator (operator='human'), got "
                f"{type(system.operator).__name__}"
            )
        state = system.operator.hidden_state

    def now() -> np.ndarray:
        local = system.latest_observation[LOCAL_START:]
        return local.copy() if state is None else np.concatenate([local, state()])

    episodes = []
    for seed in seeds:
        system.reset(seed=int(seed))
        times = [now()]
        truncated = False
        while not truncated:
            _, _, _, truncated, _ = system.step(system.initial_command)
            times.append(now())
        episodes.append(times)
    return np.array(episodes)


def horizons_to_try(alpha: int, extra: int = 8) -> list[int]:
    """About a dozen horizons from 1 to ``alpha + 1 + extra``, the landing (``alpha + 1``) too.

    What a tuner tries behind the playout buffer, where a packet lands ``alpha`` steps after it
    leaves: the tuned horizon has fallen short of the landing (the README's forecast PD).
    """
    check_integer("alpha", alpha, minimum=0)
    check_integer("extra", extra, minimum=0)
    spread = np.linspace(1, alpha + 1 + extra, 12).round().astype(int)
    return sorted({*spread.tolist(), alpha + 1})


class OperatorForecaster:
    """A network from the local part now to the hand's displacement at each horizon.

    Args:
        input_size: length of the local part (12 on FetchPush with its scene), plus
            ``extra_inputs``.
        max_horizon: the furthest horizon forecast (steps); every horizon from 1 is.
        hidden: the hidden layers' widths.
        seed: seeds the weights and the minibatches.
        extra_inputs: columns after the local part that are inputs as they are
            (:func:`forecast_inputs`).

    Example:
        >>> forecaster = OperatorForecaster(9, max_horizon=4)
        >>> forecaster.predict(np.zeros(9)).shape  # a position per horizon
        (4, 3)
    """

    def __init__(
        self,
        input_size: int,
        max_horizon: int,
        *,
        hidden: Sequence[int] = (256, 256),
        seed: int = 0,
        extra_inputs: int = 0,
    ) -> None:
        check_integer("extra_inputs", extra_inputs, minimum=0)
        check_integer("input_size", input_size, minimum=6 + extra_inputs)
        check_integer("max_horizon", max_horizon, minimum=1)
        if (input_size - extra_inputs - 6) % 3:
            raise ValueError(
                "input_size must be 6 plus 3 per scene position plus extra_inputs "
                f"({extra_inputs}), got {input_size}"
            )
        self.input_size, self.max_horizon = int(input_size), int(max_horizon)
        self.extra_inputs = int(extra_inputs)
        self._generator = torch.Generator().manual_seed(seed)
        layers: list[nn.Module] = []
        width = input_size
        with torch.random.fork_rng():  # its own seed, not the caller's stream
            torch.manual_seed(seed)
            for size in hidden:
                layers += [nn.Linear(width, size), nn.ReLU()]
                width = size
            layers.append(nn.Linear(width, 3 * max_horizon))
        self.network = nn.Sequential(*layers)
        self._mean = torch.zeros(input_size)
        self._scale = torch.ones(input_size)

    def fit(
        self,
        episodes: np.ndarray,
        *,
        gradient_steps: int = 6000,
        batch_size: int = 256,
        learning_rate: float = 1e-3,
    ) -> list[float]:
        """Train on recorded episodes (:func:`record_operator`); the loss every 100 steps.

        Every time of every episode is an example, its targets the displacements to each later
        time within ``max_horizon`` steps; horizons past the episode's end are left out of the
        loss.

        Raises:
            ValueError: for episodes of another width or shorter than two times.
        """
        episodes = np.asarray(episodes, dtype=np.float64)
        if episodes.ndim != 3 or episodes.shape[2] != self.input_size or episodes.shape[1] < 2:
            raise ValueError(
                f"episodes must be shaped (episodes, times >= 2, {self.input_size}), got "
                f"{episodes.shape}"
            )
        check_integer("gradient_steps", gradient_steps, minimum=1)
        inputs, targets, known = self._examples(episodes)
        self._mean = inputs.mean(dim=0)
        self._scale = inputs.std(dim=0) + 1e-6
        optimiser = torch.optim.Adam(self.network.parameters(), lr=learning_rate)
        losses = []
        for step in range(gradient_steps):
            rows = torch.randint(0, len(inputs), (batch_size,), generator=self._generator)
            loss = self._loss(inputs[rows], targets[rows], known[rows])
            optimiser.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            optimiser.step()
            if step % 100 == 99:
                losses.append(loss.item())
        return losses

    def _examples(self, episodes: np.ndarray) -> tuple[torch.Tensor, ...]:
        count, times, _ = episodes.shape
        positions = episodes[..., :3]
        targets = np.zeros((count, times, self.max_horizon, 3))
        known = np.zeros((count, times, self.max_horizon), dtype=bool)
        for ahead in range(1, self.max_horizon + 1):
            if ahead < times:
                targets[:, :-ahead, ahead - 1] = positions[:, ahead:] - positions[:, :-ahead]
                known[:, :-ahead, ahead - 1] = True
        keep = known.any(axis=-1).reshape(-1)
        inputs = forecast_inputs(episodes, self.extra_inputs).reshape(count * times, -1)[keep]
        return (
            torch.as_tensor(inputs, dtype=torch.float32),
            torch.as_tensor(targets.reshape(count * times, -1)[keep], dtype=torch.float32),
            torch.as_tensor(known.reshape(count * times, -1)[keep]),
        )

    def _loss(
        self, inputs: torch.Tensor, targets: torch.Tensor, known: torch.Tensor
    ) -> torch.Tensor:
        predicted = self._forward(inputs).reshape(len(inputs), self.max_horizon, 3)
        distance = torch.linalg.norm(predicted - targets.reshape(predicted.shape), dim=-1)
        return (distance * known).sum() / known.sum()

    def _forward(self, inputs: torch.Tensor) -> torch.Tensor:
        return self.network((inputs - self._mean) / self._scale)

    def predict(self, local: np.ndarray) -> np.ndarray:
        """The hand's forecast positions ``(..., max_horizon, 3)`` from local parts ``(..., d)``."""
        local = np.asarray(local, dtype=np.float64)
        with torch.no_grad():
            inputs = torch.as_tensor(forecast_inputs(local, self.extra_inputs), dtype=torch.float32)
            moved = self._forward(inputs).numpy().astype(np.float64)
        moved = moved.reshape(*local.shape[:-1], self.max_horizon, 3)
        return local[..., None, :3] + moved

    def state_dict(self) -> dict[str, Any]:
        """The weights and the input normaliser."""
        return {"network": self.network.state_dict(), "mean": self._mean, "scale": self._scale}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Load what :meth:`state_dict` gave."""
        self.network.load_state_dict(state["network"])
        self._mean, self._scale = state["mean"], state["scale"]


class ForecastPD:
    """Fixed gains, the setpoint where the forecaster says the operator will be.

    A policy for the teleop layout's local site with ``command="gains+setpoint"`` (any method's
    view whose observation is the local site's: ``method="sac"``). Each packet carries the fixed
    gains and, as its setpoint, the forecast ``horizon`` steps on, clipped to the system's
    ``offset_bound`` around the hand now. Behind the playout buffer (``controller="buffer"``)
    a packet lands exactly ``alpha`` steps after it is sent and the remote is scored at the end
    of the step it applies it in: ``horizon = alpha + 1``, plus what the PD lags, which a tuner
    may add.

    Args:
        env: the local site's view (a :class:`~pmdc.envs.teleop.LocalSite` outermost).
        forecaster: a trained :class:`OperatorForecaster`.
        kp: proportional gain, within the system's bounds.
        kd: derivative gain, within the system's bounds.
        horizon: the steps ahead forecast for the setpoint, 1 to ``forecaster.max_horizon``.

    Raises:
        ValueError: for a view that is not the local site's with ``command="gains+setpoint"``
            and ``observation="scene"``, gains outside the bounds, a horizon out of range or a
            forecaster that reads other inputs than the local part.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        forecaster: OperatorForecaster,
        kp: float,
        kd: float,
        horizon: int,
    ) -> None:
        site = local_site_of(env)
        if not isinstance(env, LocalSite) or site is None:
            raise ValueError("ForecastPD needs the local site's own view (method='sac')")
        system = site.system
        if system.command != "gains+setpoint" or not system.scene:
            raise ValueError(
                "ForecastPD needs the teleop layout with command='gains+setpoint' and "
                "observation='scene'"
            )
        check_integer("horizon", horizon, minimum=1, maximum=forecaster.max_horizon)
        if forecaster.extra_inputs or forecaster.input_size != 6 + system.scene_size:
            raise ValueError(
                f"ForecastPD's forecaster must read the local part alone ({6 + system.scene_size} "
                f"inputs, no extra_inputs), got {forecaster.input_size} inputs with "
                f"extra_inputs={forecaster.extra_inputs}"
            )
        self.gain_action = system.gain_bounds.action_from_gains(kp, kd)
        self.kp, self.kd, self.horizon = float(kp), float(kd), int(horizon)
        self.env, self.forecaster = env, forecaster
        self.offset_bound = system.offset_bound

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The packet's action: the gains and the offset to the forecast position."""
        local = observation[LOCAL_START:]
        return self.action_from(local, self.forecaster.predict(local))

    def action_from(self, local: np.ndarray, forecasts: np.ndarray) -> np.ndarray:
        """The packet's action for the local part and its forecasts (``predict``'s)."""
        offset = np.clip((forecasts[self.horizon - 1] - local[:3]) / self.offset_bound, -1.0, 1.0)
        return np.concatenate([self.gain_action, offset]).astype(np.float32)
