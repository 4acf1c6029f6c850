"""The ensemble dynamics model of the paper's Section "Ensemble Learning", trained online.

``m`` feed-forward networks with different initial weights predict the next state from the
state and the applied action; the prediction is their mean (Algorithm 1, line 8) and their
spread is the ensemble variance of the paper's Fig. 2. All members are evaluated and trained in
one batched tensor operation (``torch.baddbmm`` over a leading member axis), never a Python loop
over models. Each member draws its own minibatch, so the members also see different data. The
ensembles of several seeds train as one network too (:func:`train_ensembles`).

Choices, measured by ``benchmarks/dynamics_choices.py``: the networks predict the state
*difference* ``s' - s`` and see inputs normalised by the running mean and standard deviation of
the transitions in their buffer; their targets are normalised the same way, so the Huber loss's
``delta`` is in standard deviations.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch.nn import functional

from pmdc.learning.nets import AdamState, BatchedMLP, adam_step, mlp_forward, stacked

#: Floor on the normalisers' standard deviation, in the state's units (m, m/s).
MIN_STD = 1e-4
#: A prediction whose normalised input or output is further than this many standard deviations
#: from the buffer's transitions means a diverged ensemble. The paper grid's SBSP runs recovered
#: from runaways with an ensemble variance of 2e5 (a spread of about 450 in the state's units,
#: whose per-step changes have standard deviations of millimetres to centimetres: up to roughly
#: 1e5-1e6 of them); the bound is a thousand times that and far below float overflow, which
#: would otherwise be the first sign.
DIVERGENCE_LIMIT = 1e9


class EnsembleDivergence(RuntimeError):
    """The ensemble's predictions left the states it has seen: training has diverged."""


@dataclass(frozen=True, kw_only=True)
class DynamicsConfig:
    """Hyper-parameters of the ensemble; defaults are the paper's public code where it states them.

    Attributes:
        members: number of networks ``m`` (paper: 5).
        hidden: hidden layer widths (public code: two of 128).
        learning_rate: Adam's learning rate (public code: 5e-5).
        batch_size: transitions per member per gradient step (public code: 256).
        buffer_size: transitions kept (public code: 10,000).
        learning_starts: transitions before the first gradient step (public code: 1,000).
        huber_delta: the threshold ``delta`` of eq. 7, in standard deviations of the target.
        predict_difference: predict ``s' - s`` rather than ``s'``.
        normalize: normalise inputs and targets by the buffer's running statistics.
    """

    members: int = 5
    hidden: tuple[int, ...] = (128, 128)
    learning_rate: float = 5e-5
    batch_size: int = 256
    buffer_size: int = 10_000
    learning_starts: int = 1_000
    huber_delta: float = 1.0
    predict_difference: bool = True
    normalize: bool = True

    def __post_init__(self) -> None:
        for name in ("members", "batch_size", "buffer_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.learning_starts < 0:
            raise ValueError(f"learning_starts must be >= 0, got {self.learning_starts}")
        if not self.learning_rate > 0 or not self.huber_delta > 0:
            raise ValueError(
                "learning_rate and huber_delta must be > 0, "
                f"got {self.learning_rate} and {self.huber_delta}"
            )


def huber_loss(
    prediction: torch.Tensor, target: torch.Tensor, delta: float, reduction: str = "mean"
) -> torch.Tensor:
    """Eq. 7: ``0.5 x^2`` where ``|x| < delta``, else ``delta (|x| - delta / 2)``.

    Averaged, or elementwise with ``reduction="none"``.
    """
    return functional.huber_loss(prediction, target, delta=delta, reduction=reduction)


#: The parts of an ensemble's :meth:`~EnsembleDynamics.state_dict` that predict: no optimiser,
#: buffer or generator. A published run keeps these (:mod:`pmdc.experiments.publish`).
PREDICTING = ("network", "moments", "gradient_steps")


def predicting_part(state: dict[str, Any]) -> dict[str, Any]:
    """The :data:`PREDICTING` parts of an ensemble's state (a whole one or a cut one)."""
    return {key: state[key] for key in PREDICTING}


class _RunningMoments:
    """Exact mean and standard deviation of the rows currently in a ring buffer."""

    def __init__(self, size: int) -> None:
        self.total = np.zeros(size)
        self.squares = np.zeros(size)
        self.count = 0

    def add(self, row: np.ndarray, removed: np.ndarray | None) -> None:
        self.total += row
        self.squares += row * row
        self.count += 1
        if removed is not None:
            self.total -= removed
            self.squares -= removed * removed
            self.count -= 1

    def mean_std(self) -> tuple[np.ndarray, np.ndarray]:
        mean = self.total / max(self.count, 1)
        variance = np.maximum(self.squares / max(self.count, 1) - mean * mean, 0.0)
        return mean, np.maximum(np.sqrt(variance), MIN_STD)


class EnsembleDynamics:
    """An ensemble of MLP dynamics models with its transition buffer, trained online.

    Args:
        state_dim: size of the state.
        action_dim: size of the applied action.
        config: hyper-parameters.
        seed: seeds the initial weights and the minibatch draws.
        state_features: maps a state to the networks' input features (the action is appended);
            the state itself by default. The local-remote systems add the tracking error and its
            rate, the PD controller's input (``LocalRemoteEnv.model_features``).
        action_features: maps ``(state, action)`` to the action's input features; the action
            itself by default. The teleoperation layout gives the remote's PD input, the
            packet's setpoint against the remote's position
            (:func:`pmdc.envs.teleop.pd_input_features`).

    Attributes:
        last_variance: the members' variance of the latest prediction, averaged over the state's
            dimensions (in the state's units squared).
        gradient_steps: gradient steps taken so far.

    Example:
        >>> import numpy as np
        >>> model = EnsembleDynamics(3, 1, DynamicsConfig(learning_starts=10), seed=0)
        >>> for _ in range(20):
        ...     model.add(np.zeros(3), np.ones(1), np.ones(3))
        >>> model.train_step() is not None
        True
        >>> model(np.zeros(3), np.ones(1)).shape
        (3,)
    """

    def __init__(
        self,
        state_dim: int,
        action_dim: int,
        config: DynamicsConfig | None = None,
        seed: int = 0,
        state_features: Callable[[np.ndarray], np.ndarray] | None = None,
        action_features: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    ) -> None:
        self.config = config or DynamicsConfig()
        self.state_dim, self.action_dim = state_dim, action_dim
        self.state_features = state_features or (lambda state: state)
        self.action_features = action_features or (lambda state, action: action)
        input_dim = len(self._row(np.zeros(state_dim), np.zeros(action_dim)))
        self._generator = torch.Generator().manual_seed(seed)
        sizes = [input_dim, *self.config.hidden, state_dim]
        self.network = BatchedMLP(self.config.members, sizes, self._generator)
        self.adam = AdamState(list(self.network.parameters()))
        capacity = self.config.buffer_size
        self._inputs = torch.zeros((capacity, input_dim))
        self._targets = torch.zeros((capacity, state_dim))
        self._size = self._next = 0
        self._input_moments = _RunningMoments(input_dim)
        self._target_moments = _RunningMoments(state_dim)
        self.last_variance = float("nan")
        self.gradient_steps = 0
        self._normalisers_cache: tuple[torch.Tensor, ...] | None = None
        # NumPy views of the parameters (the optimiser updates them in place), for prediction.
        self._layers = [
            (weight.detach().numpy(), bias.detach().numpy())
            for weight, bias in zip(self.network.weights, self.network.biases, strict=True)
        ]

    def __len__(self) -> int:
        return self._size

    def _row(self, state: np.ndarray, action: np.ndarray) -> np.ndarray:
        """The networks' input for ``(state, action)``, before normalisation."""
        return np.concatenate([self.state_features(state), self.action_features(state, action)])

    def add(self, state: np.ndarray, action: np.ndarray, next_state: np.ndarray) -> None:
        """Store one observed transition ``(s, u, s')``, replacing the oldest when full."""
        row = self._row(state, action).astype(np.float64)
        target = np.asarray(next_state, dtype=np.float64)
        if self.config.predict_difference:
            target = target - state
        if not (np.all(np.isfinite(row)) and np.all(np.isfinite(target))):
            raise ValueError("a transition must be finite, got NaN or infinite values")
        # The moments count the float32 values the buffer keeps, so that removing a row later
        # subtracts exactly what was added (no drift over long runs).
        row, target = row.astype(np.float32), target.astype(np.float32)
        full = self._size == len(self._inputs)
        removed_row = self._inputs[self._next].numpy().astype(np.float64) if full else None
        removed_target = self._targets[self._next].numpy().astype(np.float64) if full else None
        self._input_moments.add(row.astype(np.float64), removed_row)
        self._target_moments.add(target.astype(np.float64), removed_target)
        self._inputs[self._next] = torch.from_numpy(row)
        self._targets[self._next] = torch.from_numpy(target)
        self._next = (self._next + 1) % len(self._inputs)
        self._size = min(self._size + 1, len(self._inputs))
        self._normalisers_cache = None

    def _normalisers(self) -> tuple[torch.Tensor, ...]:
        """Input mean and std, target mean and std (cached until the buffer changes)."""
        if self._normalisers_cache is not None:
            return self._normalisers_cache
        # The moments count the buffer's rows; a published policy keeps them without the rows.
        if self.config.normalize and self._input_moments.count > 0:
            in_mean, in_std = self._input_moments.mean_std()
            out_mean, out_std = self._target_moments.mean_std()
        else:
            in_mean, in_std = np.zeros(self._inputs.shape[1]), np.ones(self._inputs.shape[1])
            out_mean, out_std = np.zeros(self.state_dim), np.ones(self.state_dim)
        self._normalisers_cache = tuple(
            torch.as_tensor(array, dtype=torch.float32)
            for array in (in_mean, in_std, out_mean, out_std)
        )
        return self._normalisers_cache

    def ready(self) -> bool:
        """Whether the buffer holds ``learning_starts`` transitions: training can begin."""
        return self._size >= max(self.config.learning_starts, 1)

    def train_step(self) -> float | None:
        """One gradient step on every member (each on its own minibatch); its Huber loss.

        Returns ``None`` until the buffer holds ``learning_starts`` transitions.
        """
        if not self.ready():
            return None
        return train_ensembles([self])[0]

    def _minibatch(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised inputs and targets, ``(members, batch, .)``: each member's own draws."""
        members, batch = self.config.members, self.config.batch_size
        index = torch.randint(self._size, (members, batch), generator=self._generator)
        in_mean, in_std, out_mean, out_std = self._normalisers()
        return (self._inputs[index] - in_mean) / in_std, (self._targets[index] - out_mean) / out_std

    def state_dict(self) -> dict[str, Any]:
        """Networks, optimiser, buffer, normalisers and generator, for checkpoints."""
        return {
            "network": self.network.state_dict(),
            "adam": self.adam.state_dict(),
            "inputs": self._inputs[: self._size].clone(),
            "targets": self._targets[: self._size].clone(),
            "next": self._next,
            "moments": [
                (moments.total.copy(), moments.squares.copy(), moments.count)
                for moments in (self._input_moments, self._target_moments)
            ],
            "generator": self._generator.get_state(),
            "gradient_steps": self.gradient_steps,
        }

    def load_predicting_state(self, state: dict[str, Any]) -> None:
        """Load the parts of ``state`` that predict (:data:`PREDICTING`); the rest stays.

        ``state`` is a whole :meth:`state_dict` or a published run's cut of it, which predicts
        as the whole does but cannot be trained on from.
        """
        self.load_state_dict({**self.state_dict(), **predicting_part(state)})

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved (the parameters are updated in place).

        Raises:
            ValueError: for the state of an older pmdc's ensemble (a ``torch.optim`` optimiser).
        """
        if "adam" not in state:
            raise ValueError(
                "the checkpoint holds a dynamics ensemble of an older pmdc (before seeds trained "
                "in batches); it cannot be continued: retrain the run"
            )
        self.network.load_state_dict(state["network"])
        self.adam.load_state_dict(state["adam"])
        self._size = len(state["inputs"])
        self._inputs[: self._size] = state["inputs"]
        self._targets[: self._size] = state["targets"]
        self._next = int(state["next"])
        for moments, (total, squares, count) in zip(
            (self._input_moments, self._target_moments), state["moments"], strict=True
        ):
            moments.total, moments.squares, moments.count = total.copy(), squares.copy(), count
        self._generator.set_state(state["generator"])
        self.gradient_steps = int(state["gradient_steps"])
        self._normalisers_cache = None

    def predict_members(self, state: np.ndarray, action: np.ndarray) -> np.ndarray:
        """Every member's next-state prediction, ``(members, state_dim)``.

        A single prediction is the per-step hot path of SBSP: it runs in NumPy on views of the
        networks' parameters, several times faster than PyTorch's per-operation overhead allows
        for one sample (the result is the same network, ``tests/test_dynamics.py`` checks).

        Before its first gradient step the ensemble predicts no change: every member returns
        ``state``. An untrained network's output must not reach the agent: rolled over 24
        steps by ABSP it reached 1e20 m, and the rewards of such states made SAC diverge.
        """
        if self.gradient_steps == 0:
            return np.repeat(np.asarray(state, dtype=np.float64)[None, :], self.config.members, 0)
        in_mean, in_std, out_mean, out_std = (t.numpy() for t in self._normalisers())
        row = self._row(state, action)
        x = ((row - in_mean) / in_std).astype(np.float32)[None, None, :]  # (1, 1, in)
        self._check_bounded("input", x)
        last = len(self._layers) - 1
        for index, (weight, bias) in enumerate(self._layers):
            x = x @ weight + bias  # (members, 1, out)
            if index < last:
                x = np.maximum(x, 0.0)
        self._check_bounded("output", x)
        predictions = (x[:, 0, :] * out_std + out_mean).astype(np.float64)
        if self.config.predict_difference:
            predictions = predictions + state
        return predictions

    def _check_bounded(self, where: str, normalised: np.ndarray) -> None:
        """Raise :class:`EnsembleDivergence` past :data:`DIVERGENCE_LIMIT` standard deviations.

        NaN counts as past it.
        """
        largest = float(np.max(np.abs(normalised)))
        if largest <= DIVERGENCE_LIMIT:
            return
        raise EnsembleDivergence(
            f"the PMDC dynamics ensemble diverged after {self.gradient_steps} gradient steps: a "
            f"prediction's {where} is {largest:.3g} standard deviations from the transitions "
            f"in its buffer (the bound is {DIVERGENCE_LIMIT:g}); lower the ensemble's "
            f"learning_rate (now {self.config.learning_rate:g}) or check its transitions"
        )

    def __call__(self, state: np.ndarray, action: np.ndarray) -> np.ndarray:
        """The ensemble's prediction: the members' mean (Algorithm 1, line 8)."""
        if self.gradient_steps == 0:  # untrained: no change, and no spread (predict_members)
            self.last_variance = 0.0
            return np.array(state, dtype=np.float64)
        predictions = self.predict_members(state, action)
        mean = predictions.mean(axis=0)
        self.last_variance = float(np.square(predictions - mean).mean())
        return mean


def train_ensembles(models: Sequence[EnsembleDynamics]) -> list[float]:
    """One gradient step of every ensemble (all ready, of one configuration): their losses.

    The members of all ensembles run as one batched network; the loss is the sum of each
    ensemble's own mean Huber loss (eq. 7), so each receives exactly its own gradient.
    """
    config = models[0].config
    if any(model.config != config or not model.ready() for model in models):
        raise ValueError("ensembles trained together must share one configuration and be ready")
    minibatches = [model._minibatch() for model in models]
    inputs, targets = (torch.cat(part) for part in zip(*minibatches, strict=True))
    prediction = mlp_forward(*stacked([model.network for model in models]), inputs)
    elementwise = huber_loss(prediction, targets, config.huber_delta, reduction="none")
    losses = elementwise.view(len(models), -1).mean(dim=1)
    losses.sum().backward()  # type: ignore[no-untyped-call]
    adam_step([model.adam for model in models], config.learning_rate)
    for model in models:
        model.gradient_steps += 1
    return losses.tolist()
