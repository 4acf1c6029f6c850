"""The extension rule: a cell whose training curve still falls at the grid's steps trains on."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from pmdc.experiments import extension
from pmdc.experiments.extension import extended, still_falls, training_curve
from pmdc.experiments.progress import sweep_progress
from pmdc.experiments.report import collect
from pmdc.experiments.rundir import read_metrics
from pmdc.experiments.sweep import prepare, run_sweep
from tests.experiments.sweeps import tiny, without_wall_time

STEPS = 800  # the rule's 8 windows of 100 steps
FALLING = [0.20, 0.19, 0.18, 0.17, 0.16, 0.15, 0.14, 0.12]  # -0.02 on 0.12: more than 3%
FLAT = [0.20, 0.18, 0.16, 0.15, 0.14, 0.14, 0.14, 0.14]


def _grid(**overrides: object):  # type: ignore[no-untyped-def]
    settings: dict[str, object] = {
        "methods": ("sac", "pmdc"),
        "delays": ("paper-90-130",),
        "delay_free_reference": False,
        "pd_kp_grid": (),
        "steps": STEPS,
        "extend_steps": 1600,
    }
    return tiny(**{**settings, **overrides})


def _write_run(run: Path, errors: list[float], steps: int = STEPS) -> None:
    """A finished run of ``steps`` whose episodes end every 50 steps, two to a window."""
    run.mkdir(parents=True)
    per_episode = np.repeat(errors, 2)
    rows = [
        {"env_steps": 50 * (k + 1), "mean_tracking_error": error}
        for k, error in enumerate(per_episode)
    ]
    with (run / "metrics.csv").open("w", newline="") as file:
        writer = csv.DictWriter(file, ["env_steps", "mean_tracking_error"])
        writer.writeheader()
        writer.writerows(rows)
    (run / "summary.json").write_text(json.dumps({"steps": steps}))


def _steps(jobs: list) -> dict[str, int]:  # type: ignore[type-arg]
    return {job.name: job.steps for job in jobs}


def test_the_curve_averages_the_episodes_ending_in_each_window_within_the_steps() -> None:
    metrics = [
        {"env_steps": str(100 * (k + 1)), "mean_tracking_error": str(error)}
        for k, error in enumerate([0.1, 0.3, 0.2, 0.2, 0.5, 0.9])
    ]  # episodes end at 100, ..., 600; the last after the 500 steps read
    curve = training_curve(metrics, steps=500, windows=5)
    assert curve == pytest.approx([0.1, 0.3, 0.2, 0.2, 0.5])
    curve = training_curve(metrics[:4], steps=800, windows=4)  # windows (0, 200], ...
    assert curve[:2] == pytest.approx([0.2, 0.2]) and np.all(np.isnan(curve[2:]))


def test_a_curve_still_falls_when_its_last_window_fell_by_more_than_three_percent() -> None:
    assert still_falls(np.array(FALLING)) is True
    assert still_falls(np.array(FLAT)) is False
    assert still_falls(np.array([0.2, 0.103, 0.1])) is False  # exactly 3% is flat
    assert still_falls(np.array([0.2, 0.12, 0.1])) is True
    assert still_falls(np.array([0.2, np.nan, 0.1])) is None


def test_the_cells_whose_curve_still_falls_get_the_extended_steps(tmp_path: Path) -> None:
    grid = _grid()
    for seed in (0, 1):
        _write_run(tmp_path / f"sac/paper-90-130/seed-{seed}", FALLING)
        _write_run(tmp_path / f"pmdc/paper-90-130/seed-{seed}", FLAT)
    assert _steps(extended(grid, grid.jobs(), tmp_path)) == {
        "sac/paper-90-130/seed-0": 1600,
        "pmdc/paper-90-130/seed-0": STEPS,
        "sac/paper-90-130/seed-1": 1600,
        "pmdc/paper-90-130/seed-1": STEPS,
    }
    # The rule reads the grid's steps alone: the runs gone on decide the same way.
    for seed in (0, 1):
        run = tmp_path / f"sac/paper-90-130/seed-{seed}"
        (run / "summary.json").write_text(json.dumps({"steps": 1600}))
        with (run / "metrics.csv").open("a", newline="") as file:
            csv.writer(file).writerows([50 * k, 0.5] for k in range(17, 33))
    assert _steps(extended(grid, grid.jobs(), tmp_path))["sac/paper-90-130/seed-1"] == 1600
    assert _steps(extended(_grid(extend_steps=None), grid.jobs(), tmp_path)) == _steps(grid.jobs())


def test_a_cell_is_read_only_once_all_its_seeds_have_finished(tmp_path: Path) -> None:
    grid = _grid(methods=("sac",))
    _write_run(tmp_path / "sac/paper-90-130/seed-0", FALLING)
    _write_run(tmp_path / "sac/paper-90-130/seed-1", FALLING[:4], steps=STEPS // 2)  # shorter
    assert set(_steps(extended(grid, grid.jobs(), tmp_path)).values()) == {STEPS}


def test_a_run_going_on_past_the_steps_counts_as_having_trained_them(tmp_path: Path) -> None:
    grid = _grid(methods=("sac",))
    for seed in (0, 1):
        _write_run(tmp_path / f"sac/paper-90-130/seed-{seed}", FALLING)
    # Going on to more steps, a run has no summary until it finishes them.
    (tmp_path / "sac/paper-90-130/seed-1/summary.json").unlink()
    assert set(_steps(extended(grid, grid.jobs(), tmp_path)).values()) == {1600}
    with (tmp_path / "sac/paper-90-130/seed-1/metrics.csv").open("w") as file:
        file.write("env_steps,mean_tracking_error\n700,0.1\n")  # short of the 800 steps
    assert set(_steps(extended(grid, grid.jobs(), tmp_path)).values()) == {STEPS}
    (tmp_path / "sac/paper-90-130/seed-1/metrics.csv").write_bytes(b"\xff\xfe\x00")  # damaged
    assert set(_steps(extended(grid, grid.jobs(), tmp_path)).values()) == {STEPS}


def test_a_cell_whose_steps_an_override_sets_keeps_them(tmp_path: Path) -> None:
    grid = _grid(methods=("sac",), overrides={"sac/paper-90-130": ("run.steps=1000",)})
    for seed in (0, 1):
        _write_run(tmp_path / f"sac/paper-90-130/seed-{seed}", FALLING, steps=1000)
    assert set(_steps(extended(grid, grid.jobs(), tmp_path)).values()) == {1000}


@pytest.mark.parametrize("steps", [800, 500, True, 1200.0])
def test_extend_steps_must_be_more_than_the_steps(steps: object) -> None:
    expected = r"^extend_steps must be an integer above steps \(800\), or absent \(0 in a grid"
    with pytest.raises(ValueError, match=expected):
        _grid(extend_steps=steps)


def test_the_sweep_extends_the_cells_its_pass_finished(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(extension, "still_falls", lambda curve: True)  # every curve falls
    grid = _grid(methods=("sac",), steps=600, extend_steps=900, checkpoint_every=300)
    out = tmp_path / "sweep"
    told: list[str] = []
    outcomes = run_sweep(grid, out, workers=2, seeds_per_process=1, on_extend=told.append)
    assert told == ["sac/paper-90-130"]
    assert [(outcome.name, outcome.status) for outcome in outcomes] == [
        ("sac/paper-90-130/seed-0", "done"),
        ("sac/paper-90-130/seed-1", "done"),
    ]
    for seed in (0, 1):
        run = out / f"sac/paper-90-130/seed-{seed}"
        assert json.loads((run / "summary.json").read_text())["steps"] >= 900
        rows = read_metrics(run / "metrics.csv")
        ends = [int(row["env_steps"]) for row in rows]
        assert ends == sorted(ends) and ends[-1] >= 900
        (kept,) = run.glob("summary-*.json")  # its figures at the grid's steps, set aside
        steps = json.loads(kept.read_text())["steps"]
        assert kept.name == f"summary-{steps}.json" and 600 <= steps < 900
        assert (run / f"evaluation-{steps}.npz").is_file()
    assert {cell.steps_per_run for cell in sweep_progress(out)} == {900}
    before = (out / "sac/paper-90-130/seed-0/metrics.csv").read_text().splitlines()
    again = run_sweep(grid, out, workers=2, on_extend=told.append)
    assert told == ["sac/paper-90-130"]  # finished at its extended steps: not told again
    assert {outcome.status for outcome in again} == {"skipped"}
    after = (out / "sac/paper-90-130/seed-0/metrics.csv").read_text().splitlines()
    assert [without_wall_time(row) for row in after] == [without_wall_time(row) for row in before]
    # A cell finished before the sweep began is read as it begins: the report and the progress
    # count its runs unfinished until they have the steps the rule gives them.
    longer = _grid(methods=("sac",), steps=600, extend_steps=1200, checkpoint_every=300)
    prepare(longer, out)
    assert {run.status for run in collect(out)[2]} == {"unfinished"}
    assert {cell.steps_per_run for cell in sweep_progress(out)} == {1200}
    outcomes = run_sweep(longer, out, workers=2, on_extend=told.append)
    assert {outcome.status for outcome in outcomes} == {"done"}
    assert told == ["sac/paper-90-130", "sac/paper-90-130"]
    assert {run.status for run in collect(out)[2]} == {"finished"}
    for seed in (0, 1):
        run = out / f"sac/paper-90-130/seed-{seed}"
        kept = sorted(json.loads(path.read_text())["steps"] for path in run.glob("summary-*"))
        assert len(kept) == 2 and kept[0] < 900 <= kept[1] < 1200  # at 600 steps, at 900
