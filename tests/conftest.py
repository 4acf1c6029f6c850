"""Test-wide settings: headless MuJoCo and one intra-op thread."""

import os
from collections.abc import Iterator

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest
import torch

torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _denormal_floats_restored() -> Iterator[None]:
    """Training flushes denormal floats for the whole process; Hypothesis needs them back."""
    yield
    torch.set_flush_denormal(False)
