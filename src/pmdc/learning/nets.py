"""Networks shared by the dynamics ensemble and SAC, and the pieces that batch them over seeds.

Every network here is a :class:`BatchedMLP`: ``members`` independent MLPs evaluated in one
``torch.baddbmm`` per layer. Several learners (one per seed) train together by concatenating
their networks' members (:func:`stacked`) into one batched network for the forward pass; each
learner keeps its own parameters and :class:`AdamState`, so that one seed's arithmetic is the
same whether it trains alone or with others (``tests/learning/test_batched.py`` checks).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.optim.adam import adam


def fast_cpu_settings() -> None:
    """The process's PyTorch settings for these small networks on a CPU, set once per process.

    One intra-op thread (measured here: 2 are about 6x slower on these networks; independent
    runs go in parallel processes instead), and denormals flushed to zero (tiny Adam moments
    turn denormal: about 20% of an update's time).
    """
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)


#: Adam's defaults (Kingma & Ba, 2015; PyTorch's and SB3's).
BETAS, EPS = (0.9, 0.999), 1e-8


class BatchedMLP(nn.Module):
    """``members`` independent MLPs with ReLU, evaluated together on ``(members, batch, in)``.

    Each member is initialised like ``torch.nn.Linear`` (uniform in ``+-1/sqrt(fan_in)``), from
    its own draws, so the members start from different weights.
    """

    def __init__(self, members: int, sizes: list[int], generator: torch.Generator) -> None:
        super().__init__()
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in itertools.pairwise(sizes):
            bound = 1.0 / np.sqrt(fan_in)
            shape = (members, fan_in, fan_out)
            weight = (torch.rand(shape, generator=generator) * 2.0 - 1.0) * bound
            bias = (torch.rand((members, 1, fan_out), generator=generator) * 2.0 - 1.0) * bound
            self.weights.append(nn.Parameter(weight))
            self.biases.append(nn.Parameter(bias))

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        """``(members, batch, in) -> (members, batch, out)``."""
        return mlp_forward(list(self.weights), list(self.biases), inputs)


def mlp_forward(
    weights: Sequence[torch.Tensor], biases: Sequence[torch.Tensor], inputs: torch.Tensor
) -> torch.Tensor:
    """The batched MLP of these layers: ReLU between them, none after the last."""
    x = inputs
    last = len(weights) - 1
    for index, (weight, bias) in enumerate(zip(weights, biases, strict=True)):
        x = torch.baddbmm(bias, x, weight)
        if index < last:
            x = torch.relu(x)
    return x


def stacked(
    networks: Sequence[BatchedMLP], *, detach: bool = False
) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """The layers of one network whose members are every network's members, in order.

    The concatenation is differentiable: a loss on the stacked network's output sends each
    network's gradient to its own parameters. ``detach`` cuts that path (the networks act as
    constants, as SAC's critics in the actor's loss).
    """

    def join(tensors: Sequence[torch.Tensor]) -> torch.Tensor:
        joined = tensors[0] if len(tensors) == 1 else torch.cat(list(tensors))
        return joined.detach() if detach else joined

    layers = range(len(networks[0].weights))
    weights = [join([network.weights[i] for network in networks]) for i in layers]
    biases = [join([network.biases[i] for network in networks]) for i in layers]
    return weights, biases


class AdamState:
    """One learner's Adam moments and step counts for a list of parameters.

    :func:`adam_step` updates the parameters of many learners in one fused call; each parameter
    keeps its own step count, so a learner that skips a step (not yet learning, or finished)
    stays exactly where it was, and resumes with its own bias correction.
    """

    def __init__(self, parameters: Sequence[torch.Tensor]) -> None:
        self.parameters = list(parameters)
        self.exp_avgs = [torch.zeros_like(p) for p in self.parameters]
        self.exp_avg_sqs = [torch.zeros_like(p) for p in self.parameters]
        self.steps = [torch.zeros(()) for _ in self.parameters]

    def state_dict(self) -> dict[str, Any]:
        """The moments and step counts, for checkpoints."""
        return {
            "exp_avgs": [t.clone() for t in self.exp_avgs],
            "exp_avg_sqs": [t.clone() for t in self.exp_avg_sqs],
            "steps": [t.clone() for t in self.steps],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved, in place."""
        for name in ("exp_avgs", "exp_avg_sqs", "steps"):
            for mine, saved in zip(getattr(self, name), state[name], strict=True):
                mine.copy_(saved)


def adam_step(states: Sequence[AdamState], lr: float) -> None:
    """One Adam step (PyTorch's fused kernel) of every parameter in ``states`` with a gradient."""
    chosen = [
        (p, p.grad, m, v, s)
        for state in states
        for p, m, v, s in zip(
            state.parameters, state.exp_avgs, state.exp_avg_sqs, state.steps, strict=True
        )
        if p.grad is not None
    ]
    if not chosen:
        return
    params, grads, exp_avgs, exp_avg_sqs, steps = (
        list(column) for column in zip(*chosen, strict=True)
    )
    with torch.no_grad():
        adam(
            params,
            grads,
            exp_avgs,
            exp_avg_sqs,
            [],
            steps,
            fused=True,
            amsgrad=False,
            beta1=BETAS[0],
            beta2=BETAS[1],
            lr=lr,
            weight_decay=0.0,
            eps=EPS,
            maximize=False,
        )
    for p in params:
        p.grad = None
