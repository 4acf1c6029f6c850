"""The predictive PD's reference row: learnt, tuned, evaluated, replayable, and in a grid."""

import dataclasses
import json
import shutil
from pathlib import Path

import pytest

from pmdc.experiments.evaluation import evaluate
from pmdc.experiments.grids import GRIDS, refused_changes
from pmdc.experiments.predictive import PredictivePDRunConfig, replay, run_predictive_pd
from pmdc.experiments.publish import publish
from pmdc.experiments.runs import load_run
from pmdc.experiments.settings import SystemConfig
from pmdc.experiments.sweep import prepare

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


def _config(**changes: object) -> PredictivePDRunConfig:
    settings: dict[str, object] = {
        "env_id": POINT_MASS,
        "delay": "teleop-90-130",
        "learn_steps": 1_100,  # past the ensemble's start (1,000 transitions)
        "kp_grid": (30.0, 60.0),
        "kd_grid": (0.0,),
        "lead_grid": (0.0, 4.0),
        "tuning_episodes": 1,
        "eval_episodes": 2,
        "env": SystemConfig(operator="human", observation="scene"),
    }
    return PredictivePDRunConfig(**{**settings, **changes})  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def finished_row(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("row") / "pd-predictive"
    run_predictive_pd(_config(), out)
    return out


def test_a_row_is_tuned_on_its_grids_and_replays_its_own_evaluation(finished_row: Path) -> None:
    summary = json.loads((finished_row / "summary.json").read_text())
    assert summary["kp"] in (30.0, 60.0) and summary["kd"] == 0.0
    assert summary["lead_steps"] in (0.0, 4.0)
    assert summary["tuning_error"] <= summary["tuning_error_without_lead"]
    assert [point[:2] for point in summary["gains_tuning"]] == [[30.0, 0.0], [60.0, 0.0]]
    best = min(summary["gains_tuning"], key=lambda point: point[2])
    assert best == [summary["kp"], summary["kd"], summary["tuning_error_without_lead"]]
    assert [point[0] for point in summary["lead_tuning"]] == [0.0, 4.0]
    assert [0.0, summary["tuning_error_without_lead"]] in summary["lead_tuning"]
    assert summary["model_loss"] > 0 and summary["learn_steps"] == 1_100
    saved = json.loads((finished_row / "config.json").read_text())
    assert saved["method"] == "pd-predictive"
    assert saved["env"]["command"] == "gains+setpoint" and saved["env"]["controller"] == "buffer"
    env, policy = replay(_config(), finished_row)
    try:
        again = evaluate(env, policy, 2, seed=0)
    finally:
        env.close()
    assert again.summary()["eval_tracking_error"] == summary["eval_tracking_error"]


def test_a_row_is_not_taken_for_a_learned_run(finished_row: Path) -> None:
    with pytest.raises(ValueError, match=r"not a learned run's \(a PD reference row\?\)"):
        load_run(finished_row)


def test_a_row_without_its_ensemble_cannot_be_replayed(finished_row: Path, tmp_path: Path) -> None:
    untrained = tmp_path / "untrained"
    untrained.mkdir()
    for name in ("config.json", "summary.json"):
        (untrained / name).write_bytes((finished_row / name).read_bytes())
    with pytest.raises(
        ValueError, match=r"is not a finished predictive PD row \(it lacks ensemble"
    ):
        replay(_config(), untrained)


def test_a_directory_of_another_row_is_refused(finished_row: Path) -> None:
    before = (finished_row / "summary.json").read_text()
    with pytest.raises(ValueError, match="already holds a different run"):
        run_predictive_pd(_config(seed=1), finished_row)
    assert (finished_row / "summary.json").read_text() == before


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"delay": "paper-90-130"}, "delay must be in the teleoperation layout"),
        ({"lead_grid": (0.0, -2.0)}, r"lead_grid must hold numbers >= 0, got \[0.0, -2.0\]"),
        ({"kp_grid": (30.0, 90.0)}, r"kp must be in \[0, 60\], got 90.0"),
        ({"kd_grid": ()}, r"kd_grid must be non-empty, got \[\]"),
        ({"learn_steps": 0}, "learn_steps must be an integer >= 1, got 0"),
        ({"delay": "preset=teleop-90-130 action_loss=0.05"}, "needs a constant, lossless action"),
    ],
)
def test_bad_settings_are_refused_before_any_file(
    changes: dict[str, object], message: str, tmp_path: Path
) -> None:
    with pytest.raises(ValueError, match=message):
        run_predictive_pd(_config(**changes), tmp_path / "row")
    assert not (tmp_path / "row").exists()


def test_a_grid_gets_a_predictive_row_per_delay_and_seed() -> None:
    grid = dataclasses.replace(GRIDS["teleop"], pd_controllers=("hold", "predictive"))
    rows = [job for job in grid.jobs(2) if job.name.startswith("pd-predictive/")]
    assert [job.name for job in rows[:2]] == [
        "pd-predictive/teleop-90-130/seed-0",
        "pd-predictive/teleop-170-210/seed-0",
    ]
    assert len(rows) == 8 and all(isinstance(job.config, PredictivePDRunConfig) for job in rows)
    assert {job.config.env.operator for job in rows} == {"human"}
    with pytest.raises(ValueError, match="pd_controllers predictive need the teleoperation"):
        dataclasses.replace(GRIDS["paper"], pd_controllers=("hold", "predictive"))


def test_a_sweep_may_gain_rows_but_not_change_or_lose_one(tmp_path: Path) -> None:
    grown = GRIDS["teleop"]
    assert "predictive" in grown.pd_controllers
    teleop = dataclasses.replace(
        grown, pd_controllers=tuple(c for c in grown.pd_controllers if c != "predictive")
    )
    assert refused_changes(teleop, grown) == []
    assert refused_changes(grown, teleop) == ["pd_controllers"]
    assert refused_changes(teleop, dataclasses.replace(teleop, pd_tuning_episodes=3)) == [
        "pd_tuning_episodes"
    ]
    prepare(teleop, tmp_path)
    assert len(prepare(grown, tmp_path)) == len(teleop.jobs()) + 20
    prepare(teleop, tmp_path)  # a row no run of which has begun may go
    prepare(grown, tmp_path)
    (tmp_path / "pd-predictive" / "teleop-wifi" / "seed-3").mkdir(parents=True)
    with pytest.raises(ValueError, match=r"differs in pd_controllers\); a sweep may grow"):
        prepare(teleop, tmp_path)


def test_a_sweep_may_change_a_cell_it_has_not_begun_and_no_other(tmp_path: Path) -> None:
    teleop = GRIDS["teleop"]
    overrides = {**teleop.overrides, "asac": (*teleop.overrides.get("asac", ()), "sac.tau=0.01")}
    changed = dataclasses.replace(teleop, overrides=overrides)
    prepare(teleop, tmp_path)
    (tmp_path / "sac" / "teleop-90-130" / "seed-0").mkdir(parents=True)
    assert prepare(changed, tmp_path)  # no A-SAC run has begun
    prepare(teleop, tmp_path)  # nor back
    (tmp_path / "asac" / "teleop-wifi" / "seed-4").mkdir(parents=True)
    with pytest.raises(ValueError, match=r"differs in overrides\).*change a cell it has not"):
        prepare(changed, tmp_path)


def test_a_published_row_replays_from_its_ensembles_predicting_part(
    finished_row: Path, tmp_path: Path
) -> None:
    sweep, published = tmp_path / "runs", tmp_path / "results"
    prepare(GRIDS["quick"], sweep)
    shutil.copytree(finished_row, sweep / "pd-predictive" / "teleop-90-130" / "seed-0")
    assert publish(sweep, published) == 1
    row = published / "pd-predictive" / "teleop-90-130" / "seed-0"
    assert (row / "ensemble.pt").stat().st_size < (finished_row / "ensemble.pt").stat().st_size / 3
    env, policy = replay(_config(), row)
    try:
        again = evaluate(env, policy, 2, seed=0)
    finally:
        env.close()
    summary = json.loads((row / "summary.json").read_text())
    assert again.summary()["eval_tracking_error"] == summary["eval_tracking_error"]
