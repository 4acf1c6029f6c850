"""A ``forecast-residual`` run: its forecast PD fitted once, kept, and trained around."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest
import torch

from pmdc.experiments import forecasting, residual
from pmdc.experiments.evaluation import evaluate
from pmdc.experiments.runs import load_run
from pmdc.experiments.settings import SystemConfig
from pmdc.experiments.train import RunConfig, train

POINT_MASS = "pmdc/LocalRemotePointMass-v0"
TELEOP = SystemConfig(
    command="gains+setpoint", observation="scene", controller="buffer", operator="human"
)


def quick(**overrides: object) -> RunConfig:
    settings = {
        "method": "forecast-residual",
        "env_id": POINT_MASS,
        "delay": "teleop-90-130",
        "preset": "quick",
        "steps": 600,
        "checkpoint_every": 300,
        "eval_episodes": 2,
        "env": TELEOP,
    }
    return RunConfig(**{**settings, **overrides})  # type: ignore[arg-type]


@pytest.fixture
def fits(monkeypatch: pytest.MonkeyPatch) -> list[forecasting.ForecastPDRunConfig]:
    """A small forecast PD (the real one records 222 episodes); the rows it was fitted as."""
    fitted: list[forecasting.ForecastPDRunConfig] = []
    real_row, real_fit = residual.base_row, forecasting.fit_and_tune

    def small_row(config: RunConfig) -> forecasting.ForecastPDRunConfig:
        return dataclasses.replace(
            real_row(config),
            record_episodes=4,
            gradient_steps=50,
            kp_grid=(30.0, 60.0),
            kd_grid=(1.25,),
            tuning_episodes=1,
        )

    def counted_fit(row: forecasting.ForecastPDRunConfig) -> Any:
        fitted.append(row)
        return real_fit(row)

    monkeypatch.setattr(residual, "base_row", small_row)
    monkeypatch.setattr(residual, "fit_and_tune", counted_fit)
    return fitted


def rows(path: Path) -> list[dict[str, str]]:
    with (path / "metrics.csv").open() as file:
        return [{k: v for k, v in row.items() if k != "wall_time"} for row in csv.DictReader(file)]


def test_the_base_is_fitted_once_as_the_seeds_forecast_row_and_resumed_from(
    tmp_path: Path, fits: list[forecasting.ForecastPDRunConfig]
) -> None:
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    train(quick(steps=900, seed=3), straight, progress=False)
    assert len(fits) == 1 and fits[0].seed == 3 and fits[0].delay == "teleop-90-130"
    saved = torch.load(straight / residual.BASE, weights_only=False)
    assert saved["kp"] in (30.0, 60.0) and saved["kd"] == 1.25 and saved["horizon"] >= 1
    train(quick(steps=600, seed=3), resumed, progress=False)
    train(quick(steps=900, seed=3), resumed, resume=True, progress=False)
    assert len(fits) == 2  # the resumed run loaded its base
    assert rows(resumed) == rows(straight)
    assert all(float(row["mean_tracking_error"]) > 0 for row in rows(straight))
    run = load_run(straight)  # the policy acts around the saved forecast PD again
    env = run.make_env()
    try:
        again = evaluate(env, run.policy, 2, seed=3)
    finally:
        env.close()
    summary = json.loads((straight / "summary.json").read_text())
    assert again.summary()["eval_tracking_error"] == summary["eval_tracking_error"]
    (straight / residual.BASE).unlink()
    with pytest.raises(ValueError, match=r"has no forecast PD \(forecast-base.pt\)"):
        load_run(straight)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"env": dataclasses.replace(TELEOP, observation="paper")}, "env.observation must be"),
        ({"env": dataclasses.replace(TELEOP, command="gains")}, "env.command must be"),
        ({"delay": "paper-90-130", "env": SystemConfig()}, "delay must be a teleop one"),
    ],
)
def test_a_run_its_base_cannot_serve_is_refused_before_any_work(
    tmp_path: Path, fits: list[forecasting.ForecastPDRunConfig], changes: Any, message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        train(quick(**changes), tmp_path / "run", progress=False)
    assert not fits and not (tmp_path / "run").exists()


@pytest.mark.parametrize("scale", [0, 2.5, True])
def test_a_residual_scale_out_of_range_is_refused(scale: object) -> None:
    with pytest.raises(ValueError, match=r"residual_scale must be a number in \(0, 2\]"):
        quick(residual_scale=scale)


def test_the_parallel_environment_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="parallel_env must be False for method"):
        train(quick(parallel_env=True), tmp_path / "run", progress=False)


def test_the_packets_setting_must_be_a_bool() -> None:
    with pytest.raises(TypeError, match="residual_packets must be True or False, got 'yes'"):
        quick(residual_packets="yes")


def test_a_hindsight_critic_run_learns_on_the_true_state_and_resumes_to_the_same_rows(
    tmp_path: Path, fits: list[forecasting.ForecastPDRunConfig]
) -> None:
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    train(quick(steps=900, residual_critic="hindsight"), straight, progress=False)
    train(quick(steps=600, residual_critic="hindsight"), resumed, progress=False)
    train(quick(steps=900, residual_critic="hindsight"), resumed, resume=True, progress=False)
    assert rows(resumed) == rows(straight)
    run = load_run(straight)
    assert run.agent.critic_dim == 15 + 3 + 3 + 5  # BPQL's teleop critic and the base packet
    assert run.config.residual_critic == "hindsight"
    assert run.agent.buffer.size > 0 and run.agent.buffer.critic_observations[0].abs().sum() > 0


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"residual_critic": "bpql"}, r"residual_critic must be one of \['view', 'hindsight'\]"),
        (
            {"residual_critic": "hindsight", "method": "sac"},
            "residual_critic 'hindsight' is for method 'forecast-residual'",
        ),
    ],
)
def test_a_residual_critic_it_cannot_have_is_refused(
    settings: dict[str, object], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        quick(**settings)
