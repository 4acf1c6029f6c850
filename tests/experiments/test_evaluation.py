from pathlib import Path

import numpy as np
import pytest

import pmdc
from pmdc.experiments.evaluation import (
    Evaluation,
    episode_seed,
    evaluate,
    evaluate_episodes,
    evaluation_seed,
)

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


def test_the_evaluation_measures_at_the_environment_and_round_trips(tmp_path: Path) -> None:
    env = pmdc.make_env(POINT_MASS, delay="paper-250-290", method="pmdc", seed=0)
    action = np.array([0.5, -0.5])
    evaluation = evaluate(env, lambda obs: action, episodes=2, seed=3)
    assert env.learn  # the model was frozen during the evaluation only
    assert evaluation.rewards.shape == (2, 50)  # environment steps, not the channel's extra ones
    distance = np.linalg.norm(evaluation.remote_positions - evaluation.local_positions, axis=2)
    np.testing.assert_allclose(-distance, evaluation.rewards)
    evaluation.save(tmp_path / "evaluation.npz")
    loaded = Evaluation.load(tmp_path / "evaluation.npz")
    np.testing.assert_array_equal(loaded.rewards, evaluation.rewards)
    assert evaluation.gains is not None and evaluation.gains.shape == (2, 50, 2)
    np.testing.assert_array_equal(loaded.gains, evaluation.gains)  # type: ignore[arg-type]
    bounds = env.unwrapped.gain_bounds
    initial, chosen = bounds.gains_from_action(np.zeros(2)), bounds.gains_from_action(action)
    np.testing.assert_allclose(evaluation.gains[:, :24], np.broadcast_to(initial, (2, 24, 2)))
    np.testing.assert_allclose(evaluation.gains[:, 24:], np.broadcast_to(chosen, (2, 26, 2)))
    assert loaded.best_episode() == int(np.argmax(evaluation.rewards.mean(axis=1)))
    assert not list(tmp_path.glob("*.tmp"))


def test_evaluation_seeds_are_held_out_and_repeatable() -> None:
    assert evaluation_seed(0, 0) == evaluation_seed(0, 0)
    assert evaluation_seed(0, 0) != evaluation_seed(1, 0) != evaluation_seed(0, 1)


def test_any_episodes_are_measured_as_the_held_out_ones_are() -> None:
    env = pmdc.make_env("pmdc/LocalRemotePointMass-v0", delay="teleop-90-130", seed=0)
    action = np.zeros(env.action_space.shape)
    held_out = evaluate(env, lambda _: action, 2, seed=4)
    reversed_ = evaluate_episodes(
        env, lambda _: action, [evaluation_seed(4, 1), evaluation_seed(4, 0)]
    )
    np.testing.assert_array_equal(reversed_.rewards, held_out.rewards[::-1])
    assert reversed_.summary() == pytest.approx(held_out.summary())
    training = evaluate_episodes(env, lambda _: action, [episode_seed(4, 0)])
    assert training.summary()["eval_tracking_error"] != held_out.summary()["eval_tracking_error"]


def test_the_teleoperation_layout_s_metrics_are_recorded_and_read_back(tmp_path: Path) -> None:
    env = pmdc.make_env(
        "pmdc/LocalRemotePointMass-v0", delay="teleop-90-130", seed=0, settle_steps=10
    )
    action = np.zeros(2, dtype=np.float32)
    evaluation = evaluate(env, lambda _: action, 2, seed=0)
    assert evaluation.setpoint_errors is not None and evaluation.settling is not None
    assert evaluation.setpoint_errors.shape == (2, 60)
    assert evaluation.settling.sum(axis=1).tolist() == [10, 10]
    summary = evaluation.summary()
    operating = -evaluation.rewards[:, :50].mean()
    assert summary["eval_tracking_error"] == pytest.approx(operating)
    assert 0.0 <= summary["eval_remote_success"] <= 1.0
    assert evaluation.operator_success is not None and evaluation.setpoints is not None
    assert summary["eval_operator_success"] == evaluation.operator_success.mean()
    # The setpoint and its error are the same record: the remote's distance from what it held.
    distance = np.linalg.norm(evaluation.remote_positions - evaluation.setpoints, axis=-1)
    np.testing.assert_allclose(distance, evaluation.setpoint_errors)
    evaluation.save(tmp_path / "evaluation.npz")
    again = Evaluation.load(tmp_path / "evaluation.npz")
    assert again.summary() == summary
    np.testing.assert_array_equal(again.setpoints, evaluation.setpoints)
    paper = evaluate(pmdc.make_env("pmdc/LocalRemotePointMass-v0", seed=0), lambda _: action, 1, 0)
    assert paper.setpoint_errors is None and "eval_tracking_error" not in paper.summary()
