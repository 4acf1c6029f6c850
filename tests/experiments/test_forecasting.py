"""The forecast PD's reference row: recorded, fitted, tuned, evaluated, replayable, in a grid."""

import dataclasses
import json
import shutil
from pathlib import Path

import pytest

from pmdc.experiments.evaluation import evaluate
from pmdc.experiments.forecasting import (
    ForecastPDRunConfig,
    UnbufferedForecastPDRunConfig,
    finished_rows,
    median_changes,
    replay,
    run_forecast_pd,
)
from pmdc.experiments.grids import GRIDS
from pmdc.experiments.runs import load_run
from pmdc.experiments.settings import SystemConfig

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


def _config(
    row: type[ForecastPDRunConfig] = ForecastPDRunConfig, **changes: object
) -> ForecastPDRunConfig:
    settings: dict[str, object] = {
        "env_id": POINT_MASS,
        "delay": "teleop-90-130",
        "record_episodes": 6,
        "gradient_steps": 100,
        "extra_horizon": 2,
        "kp_grid": (30.0, 60.0),
        "kd_grid": (0.0,),
        "tuning_episodes": 1,
        "eval_episodes": 2,
        "env": SystemConfig(operator="human"),
    }
    return row(**{**settings, **changes})  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def finished_row(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("row") / "pd-forecast"
    run_forecast_pd(_config(), out)
    return out


def test_a_row_is_tuned_on_its_grids_and_replays_its_own_evaluation(finished_row: Path) -> None:
    summary = json.loads((finished_row / "summary.json").read_text())
    assert summary["kp"] in (30.0, 60.0) and summary["kd"] == 0.0
    assert [point[:2] for point in summary["gains_tuning"]] == [[30.0, 0.0], [60.0, 0.0]]
    best = min(summary["gains_tuning"], key=lambda point: point[2])
    assert best == [summary["kp"], summary["kd"], summary["tuning_error_at_landing"]]
    horizons = [point[0] for point in summary["horizon_tuning"]]
    assert horizons[0] == 1 and horizons[-1] == 12 + 1 + 2 and 13 in horizons  # alpha 12
    assert [13, summary["tuning_error_at_landing"]] in summary["horizon_tuning"]
    assert summary["tuning_error"] <= summary["tuning_error_at_landing"]
    assert summary["horizon"] in horizons and summary["forecaster_loss"] > 0
    saved = json.loads((finished_row / "config.json").read_text())
    assert saved["method"] == "pd-forecast"
    assert saved["env"]["command"] == "gains+setpoint" and saved["env"]["controller"] == "buffer"
    assert saved["env"]["observation"] == "scene"  # the forecaster reads the scene
    env, policy = replay(_config(), finished_row)
    try:
        again = evaluate(env, policy, 2, seed=0)
    finally:
        env.close()
    assert again.summary()["eval_tracking_error"] == summary["eval_tracking_error"]


def test_the_unbuffered_row_holds_the_newest_packet_and_is_tuned_alike(
    finished_row: Path, tmp_path: Path
) -> None:
    out = tmp_path / "pd-forecast-hold"
    config = _config(UnbufferedForecastPDRunConfig)
    run_forecast_pd(config, out)
    saved = json.loads((out / "config.json").read_text())
    assert saved["method"] == "pd-forecast-hold" and saved["env"]["controller"] == "hold"
    buffered = json.loads((finished_row / "config.json").read_text())
    assert {**saved, "method": "pd-forecast", "env": buffered["env"]} == buffered
    summary = json.loads((out / "summary.json").read_text())
    tried = [point[0] for point in summary["horizon_tuning"]]
    assert tried == [
        point[0]
        for point in json.loads((finished_row / "summary.json").read_text())["horizon_tuning"]
    ]
    env, policy = replay(config, out)
    try:
        assert env.unwrapped.controller.name == "hold"
        again = evaluate(env, policy, 2, seed=0)
    finally:
        env.close()
    assert again.summary()["eval_tracking_error"] == summary["eval_tracking_error"]


def test_a_row_is_not_taken_for_a_learned_run(finished_row: Path) -> None:
    with pytest.raises(ValueError, match=r"not a learned run's \(a PD reference row\?\)"):
        load_run(finished_row)


def test_a_row_without_its_forecaster_cannot_be_replayed(
    finished_row: Path, tmp_path: Path
) -> None:
    unfitted = tmp_path / "unfitted"
    unfitted.mkdir()
    for name in ("config.json", "summary.json"):
        (unfitted / name).write_bytes((finished_row / name).read_bytes())
    with pytest.raises(ValueError, match=r"not a finished forecast PD row \(it lacks forecaster"):
        replay(_config(), unfitted)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"delay": "paper-90-130"}, "delay must be in the teleoperation layout for a forecast PD"),
        ({"kp_grid": (30.0, 90.0)}, r"kp must be in \[0, 60\], got 90.0"),
        ({"record_episodes": 0}, "record_episodes must be an integer >= 1, got 0"),
        ({"extra_horizon": -1}, "extra_horizon must be an integer >= 0, got -1"),
        ({"delay": "preset=teleop-90-130 action_loss=0.05"}, "needs a constant, lossless action"),
    ],
)
def test_bad_settings_are_refused_before_any_file(
    changes: dict[str, object], message: str, tmp_path: Path
) -> None:
    with pytest.raises(ValueError, match=message):
        run_forecast_pd(_config(**changes), tmp_path / "row")
    assert not (tmp_path / "row").exists()


def test_a_grid_gets_a_forecast_row_per_delay_and_seed() -> None:
    grid = dataclasses.replace(GRIDS["teleop"], pd_controllers=("hold", "forecast"))
    rows = [job for job in grid.jobs(2) if job.name.startswith("pd-forecast/")]
    assert len(rows) == 8 and all(isinstance(job.config, ForecastPDRunConfig) for job in rows)
    assert rows[0].name == "pd-forecast/teleop-90-130/seed-0" and rows[0].steps is None
    assert {job.config.env.operator for job in rows} == {"human"}


def test_a_grid_gets_an_unbuffered_forecast_row_beside_the_buffered_one() -> None:
    grid = dataclasses.replace(GRIDS["teleop"], pd_controllers=("forecast", "forecast+hold"))
    rows = {job.name: job.config for job in grid.jobs(1) if "teleop-90-130" in job.name}
    held = rows["pd-forecast-hold/teleop-90-130/seed-0"]
    assert isinstance(held, UnbufferedForecastPDRunConfig) and held.env.controller == "hold"
    assert type(rows["pd-forecast/teleop-90-130/seed-0"]) is ForecastPDRunConfig


def test_a_sweeps_finished_rows_are_found_by_row_and_delay(
    finished_row: Path, tmp_path: Path
) -> None:
    grid = dataclasses.replace(GRIDS["teleop"], pd_controllers=("forecast", "forecast+hold"))
    shutil.copytree(finished_row, tmp_path / "pd-forecast/teleop-170-210/seed-1")
    (tmp_path / "pd-forecast/teleop-90-130/seed-0").mkdir(parents=True)  # begun, not finished
    [(delay, config, run)] = finished_rows(grid, 2, tmp_path, "pd-forecast", ["teleop-170-210"])
    assert (delay, config.seed, run) == (
        "teleop-170-210",
        1,
        tmp_path / "pd-forecast/teleop-170-210/seed-1",
    )
    assert type(config) is ForecastPDRunConfig
    assert finished_rows(grid, 2, tmp_path, "pd-forecast-hold", ["teleop-170-210"]) == []
    assert finished_rows(grid, 2, tmp_path, "pd-forecast", ["teleop-90-130"]) == []
    with pytest.raises(ValueError, match=r"delays must be among .*, got \['paper-90-130'\]"):
        finished_rows(grid, 2, tmp_path, "pd-forecast", ["paper-90-130"])
    with pytest.raises(
        ValueError, match="row must be 'pd-forecast' or 'pd-forecast-hold', got 'pd'"
    ):
        finished_rows(grid, 2, tmp_path, "pd", ["teleop-90-130"])


def test_the_median_change_is_said_per_delay_with_seeds() -> None:
    changes = {"teleop-90-130": [-0.2, -0.1, 0.05], "teleop-wifi": []}
    assert median_changes(changes, "hold against the buffer") == [
        "teleop-90-130: 3 seeds, hold against the buffer: median change -10.0%"
    ]
