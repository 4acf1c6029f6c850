"""BPQL and the conservative agent beat plain SAC under delay on the point mass (slow).

Run with `make test-slow`, or `pytest -m slow` and this file: plain pytest leaves it out.

The NumPy twin on the teleoperation layout at ``teleop-90-130`` (a forward delay of 8-12 steps
and a return delay of 1-5, both random, the ``gains+setpoint`` action, the ``scene`` observation,
the human-like operator), 3 seeds trained together for 30,000 steps with the ``quick`` preset:
the configuration and seeds of ``benchmarks/teleop_point_mass_learners.py``, read from it, so
these runs are that benchmark's, whose table in the README they reproduce. Plain SAC, acting
on what the delayed link shows it, is trained in the same environment as the method it is set
against.

BPQL (Kim et al., 2023) learns its critic on the true state, in hindsight, and acts on the
augmented one; it needs a constant delay, so it runs behind the playout buffer. The
conservative agent (Lee et al., 2025) holds every observation and command to the link's
largest delay itself, so it runs behind the plain hold controller, as SAC does there.
"""

import dataclasses
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from pmdc.experiments.train import train_seeds

pytestmark = pytest.mark.slow

BENCHMARK = Path(__file__).resolve().parents[2] / "benchmarks" / "teleop_point_mass_learners.py"
STEPS = 30_000


def benchmark():
    """The benchmark's module: its runs' configuration and seeds, defined there once."""
    spec = importlib.util.spec_from_file_location(BENCHMARK.stem, BENCHMARK)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def tracking_errors(method: str, controller: str, out: Path) -> list[float]:
    """Each seed's deterministic evaluation: mean tracking error against the operator (m)."""
    bench = benchmark()
    base = bench.config(method, controller, STEPS)
    configs = [dataclasses.replace(base, seed=seed) for seed in bench.SEEDS]
    outs = [out / f"{method}-{controller}" / f"seed-{seed}" for seed in bench.SEEDS]
    return [summary["eval_tracking_error"] for summary in train_seeds(configs, outs)]


@pytest.mark.parametrize(
    ("method", "controller"), [("bpql", "buffer"), ("conservative-bpql", "hold")]
)
def test_a_delayed_rl_method_beats_plain_sac_under_delay(tmp_path, method, controller):
    sac = tracking_errors("sac", controller, tmp_path)
    learner = tracking_errors(method, controller, tmp_path)
    assert np.mean(learner) < np.mean(sac), (
        f"{method} tracks {np.round(1000 * np.array(learner), 1)} mm against plain SAC's "
        f"{np.round(1000 * np.array(sac), 1)} mm behind the {controller} controller"
    )
