import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from pmdc.experiments.baseline import (
    FixedGainRunConfig,
    evaluate_fixed_gains,
    run_fixed_gains,
    tune_fixed_gains,
)
from pmdc.experiments.evaluation import Evaluation
from pmdc.experiments.settings import SystemConfig

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


def test_evaluation_reports_the_per_step_tracking_error() -> None:
    result = evaluate_fixed_gains(POINT_MASS, 20.0, 0.0, episodes=3)
    assert result.episodes == 3
    assert 0.0 < result.mean_error < 0.05
    assert result.std_error > 0.0
    assert result.operator_success == 1.0


def test_tuning_ranks_the_gains_and_beats_a_sluggish_controller() -> None:
    results = tune_fixed_gains(POINT_MASS, [2.0, 20.0, 40.0], [0.0, 5.0], episodes=2)
    errors = [result.mean_error for result in results]
    assert errors == sorted(errors)
    assert len(results) == 6
    assert results[0].kp > 2.0


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: evaluate_fixed_gains("CartPole-v1", 1, 0), "env must be one of"),
        (lambda: evaluate_fixed_gains(POINT_MASS, 61, 0), r"kp must be in \[0, 60\], got 61"),
        (lambda: evaluate_fixed_gains(POINT_MASS, 5, 0, episodes=0), "episodes must be"),
        (lambda: tune_fixed_gains(POINT_MASS, [], [0.0]), "must be non-empty"),
        (lambda: tune_fixed_gains(POINT_MASS, [5, 20], [0, -1]), r"kd must be in \[0, 5\]"),
    ],
)
def test_bad_input_is_rejected(call, message: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=message):
        call()


def test_a_fixed_gain_run_writes_a_run_directory(tmp_path: Path) -> None:
    config = FixedGainRunConfig(
        env_id=POINT_MASS, delay="paper-90-130", kp_grid=(20.0, 60.0), kd_grid=(0.0,),
        tuning_episodes=2, eval_episodes=3,
    )  # fmt: skip
    summary = run_fixed_gains(config, tmp_path / "pd")
    assert summary["kp"] == 60.0 and summary["eval_episodes"] == 3
    evaluation = Evaluation.load(tmp_path / "pd" / "evaluation.npz")
    assert evaluation.rewards.shape == (3, 50) and evaluation.local_positions.shape == (3, 50, 3)
    assert np.isclose(evaluation.rewards.mean(), summary["eval_reward_mean"])
    assert json.loads((tmp_path / "pd" / "config.json").read_text())["method"] == "pd"
    run_fixed_gains(config, tmp_path / "pd")  # the same run again is fine
    with pytest.raises(ValueError, match="already holds a different run"):
        run_fixed_gains(dataclasses.replace(config, eval_episodes=4), tmp_path / "pd")
    with pytest.raises(ValueError, match="'slow' is neither a preset"):
        FixedGainRunConfig(delay="slow")
    with pytest.raises(ValueError, match=r"env\.command must be 'gains' for a fixed-gain PD"):
        FixedGainRunConfig(delay="teleop-90-130", env=SystemConfig(command="gains+setpoint"))


def test_tuning_covers_the_classical_controllers() -> None:
    settings = {"delay": "teleop-90-130", "env_kwargs": {"controller": "buffer"}}
    results = tune_fixed_gains(POINT_MASS, [20.0, 60.0], [0.0], episodes=2, **settings)
    assert [result.kp for result in results] in ([20.0, 60.0], [60.0, 20.0])
    best = results[0]
    assert best.mean_error <= results[1].mean_error
    # The buffer's constant 12-step lag: the remote follows its setpoint far more closely than
    # the operator.
    assert best.setpoint_error < best.mean_error / 3
    assert 0.0 <= best.remote_success <= 1.0
