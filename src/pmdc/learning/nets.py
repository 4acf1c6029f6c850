"""Networks shared by the dynamics ensemble and the SAC critics."""

from __future__ import annotations

import itertools

import numpy as np
import torch
from torch import nn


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
        x = inputs
        last = len(self.weights) - 1
        for index, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.baddbmm(bias, x, weight)
            if index < last:
                x = torch.relu(x)
        return x
