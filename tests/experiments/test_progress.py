"""`pmdc progress`: a sweep's cells, their steps so far and the compute left, from its files."""

import json
from pathlib import Path

import pytest

from pmdc.cli import main
from pmdc.experiments.lockstep import METRIC_COLUMNS
from pmdc.experiments.progress import core_seconds_left, describe, sweep_progress
from pmdc.experiments.rundir import core_seconds
from pmdc.experiments.sweep import prepare

from .sweeps import tiny

CELL = "paper-90-130"


def metrics(*steps: int, cut: str = "") -> str:
    """A ``metrics.csv`` with an episode ending at each of ``steps``, and a cut-short row."""
    rows = [f"{k},{step},-1,0.1,{step / 100},0,0\n" for k, step in enumerate(steps)]
    return ",".join(METRIC_COLUMNS) + "\n" + "".join(rows) + cut


def write_run(run: Path, *, summary: object = None, metrics_csv: str = "") -> None:
    run.mkdir(parents=True, exist_ok=True)
    if summary is not None:
        (run / "summary.json").write_text(json.dumps(summary))
    if metrics_csv:
        (run / "metrics.csv").write_text(metrics_csv)


@pytest.fixture
def sweep(tmp_path: Path) -> Path:
    """A sweep of 2 methods x 1 delay x 2 seeds and a PD row, part-way through, by hand."""
    grid = tiny(methods=("sac", "pmdc"), delays=(CELL,), delay_free_reference=False)
    prepare(grid, tmp_path)
    finished = {"steps": 1_100, "wall_time": 44.0, "seeds_together": 2}
    for seed in (0, 1):  # 44 s for 2 x 1,100 seed-steps: 20 ms a seed-step
        write_run(tmp_path / f"sac/{CELL}/seed-{seed}", summary=finished)
    write_run(tmp_path / f"pmdc/{CELL}/seed-0", metrics_csv=metrics(100, 220))
    write_run(tmp_path / f"pmdc/{CELL}/seed-1", metrics_csv=metrics(100, cut="1,22"))
    write_run(tmp_path / f"pd/{CELL}/seed-0", summary={"steps": 0, "wall_time": 30.0})
    return tmp_path


def test_progress_counts_each_cells_runs_and_steps(sweep: Path) -> None:
    cells = sweep_progress(sweep)
    assert [(cell.row, cell.delay) for cell in cells] == [
        ("pd", CELL),
        ("sac", CELL),
        ("pmdc", CELL),
    ]
    pd, sac, pmdc = cells
    assert (sac.finished, sac.total_steps_done, sac.steps_per_run, sac.left) == (2, 2_200, 1_100, 0)
    assert (pmdc.finished, pmdc.total_steps_done) == (0, 220 + 100)  # each one's last whole row
    assert (len(pd.runs), pd.finished, pd.steps_per_run, pd.learned, pd.left) == (
        2,
        1,
        None,
        False,
        1,
    )


def test_a_run_past_its_steps_or_extended_counts_what_it_has(sweep: Path) -> None:
    # Past its steps while it is evaluated (an episode ends after the last step), no summary yet:
    write_run(sweep / f"pmdc/{CELL}/seed-0", metrics_csv=metrics(600, 1_150))
    # Finished with fewer steps than the grid now gives it: unfinished, at its metrics' steps.
    write_run(sweep / f"sac/{CELL}/seed-1", summary={"steps": 900, "wall_time": 9.0})
    write_run(sweep / f"sac/{CELL}/seed-1", metrics_csv=metrics(450, 900))
    cells = {cell.row: cell for cell in sweep_progress(sweep)}
    assert (cells["pmdc"].total_steps_done, cells["pmdc"].left) == (1_100 + 100, 1_000)
    assert (cells["sac"].finished, cells["sac"].total_steps_done) == (1, 1_100 + 900)
    seconds, unmeasured = core_seconds_left(sweep, list(cells.values()))
    # The extended run measures a seed alone; SAC's seeds trained together set its cost.
    assert seconds == pytest.approx(30.0 + 200 * 0.02)
    assert unmeasured == ["pmdc"]


def test_the_compute_left_is_at_the_sweeps_measured_costs(sweep: Path) -> None:
    seconds, unmeasured = core_seconds_left(sweep, sweep_progress(sweep))
    assert seconds == pytest.approx(30.0)  # the PD row's last run; SAC is done
    assert unmeasured == ["pmdc"]  # unfinished, and no finished run to measure it by
    finished = {"steps": 1_100, "wall_time": 66.0, "seeds_together": 1}
    write_run(sweep / f"pmdc/{CELL}/seed-1", summary=finished)
    seconds, unmeasured = core_seconds_left(sweep, sweep_progress(sweep))
    assert unmeasured == []
    assert seconds == pytest.approx(30.0 + (1_100 - 220) * 66.0 / 1_100)


def test_the_compute_left_is_at_one_cpus_costs_where_measured_on_it(tmp_path: Path) -> None:
    grid = tiny(methods=("pmdc",), delays=(CELL,), delay_free_reference=False, seeds=3)
    prepare(grid, tmp_path)
    for seed, (wall_time, cpu) in enumerate(((22.0, "faster"), (66.0, "ours"))):
        summary = {"steps": 1_100, "wall_time": wall_time, "cpu": cpu}  # 20 and 60 ms a step
        write_run(tmp_path / f"pmdc/{CELL}/seed-{seed}", summary=summary)
    write_run(tmp_path / f"pmdc/{CELL}/seed-2", metrics_csv=metrics(100, 220))
    for seed in range(3):
        write_run(tmp_path / f"pd/{CELL}/seed-{seed}", summary={"steps": 0, "wall_time": 30.0})
    cells, left = sweep_progress(tmp_path), 1_100 - 220
    assert core_seconds_left(tmp_path, cells, "ours")[0] == pytest.approx(left * 0.06)
    assert core_seconds_left(tmp_path, cells, "a third")[0] == pytest.approx(left * 0.04)
    assert core_seconds_left(tmp_path, cells)[0] == pytest.approx(left * 0.04)


def test_a_runs_recorded_share_of_its_processes_is_its_cost(sweep: Path) -> None:
    # Part of it alone, part with another seed: its core_time, not wall_time / seeds_together.
    finished = {"steps": 1_100, "wall_time": 66.0, "seeds_together": 2, "core_time": 55.0}
    write_run(sweep / f"pmdc/{CELL}/seed-1", summary=finished)
    seconds, _ = core_seconds_left(sweep, sweep_progress(sweep))
    assert seconds == pytest.approx(30.0 + (1_100 - 220) * 55.0 / 1_100)


def test_runs_trained_together_set_the_cost_once_there_are_any(tmp_path: Path) -> None:
    grid = tiny(methods=("pmdc",), delays=(CELL,), delay_free_reference=False, seeds=3)
    prepare(grid, tmp_path)
    alone = {"steps": 1_100, "wall_time": 66.0, "seeds_together": 1}  # 60 ms a seed-step
    write_run(tmp_path / f"pmdc/{CELL}/seed-0", summary=alone)
    write_run(tmp_path / f"pmdc/{CELL}/seed-2", metrics_csv=metrics(100, 220))
    write_run(tmp_path / f"pd/{CELL}/seed-0", summary={"steps": 0, "wall_time": 30.0})
    for seed in (1, 2):
        write_run(tmp_path / f"pd/{CELL}/seed-{seed}", summary={"steps": 0, "wall_time": 30.0})
    left = 1_100 + 1_100 - 220
    seconds, _ = core_seconds_left(tmp_path, sweep_progress(tmp_path))
    assert seconds == pytest.approx(left * 0.06)
    together = {"steps": 1_100, "wall_time": 110.0, "seeds_together": 2, "core_time": 44.0}
    write_run(tmp_path / f"pmdc/{CELL}/seed-1", summary=together)  # 40 ms a seed-step
    seconds, _ = core_seconds_left(tmp_path, sweep_progress(tmp_path))
    assert seconds == pytest.approx((1_100 - 220) * 0.04)


@pytest.mark.parametrize(
    ("summary", "finished"),
    [
        ({}, 0),
        ({"steps": 0, "wall_time": 1.0}, 0),
        ({"steps": "1100", "wall_time": 1.0}, 0),
        ({"steps": 1_100, "wall_time": None}, 1),  # finished, as the sweep counts it
    ],
)
def test_a_damaged_summary_is_no_measure(sweep: Path, summary: dict, finished: int) -> None:
    write_run(sweep / f"pmdc/{CELL}/seed-1", summary=summary)
    write_run(sweep / f"pd/{CELL}/seed-1")
    (sweep / f"pd/{CELL}/seed-1/summary.json").write_text("{not json")
    cells = {cell.row: cell for cell in sweep_progress(sweep)}
    assert cells["pmdc"].finished == finished
    assert cells["pd"].finished == 2  # the sweep skips it too: it has its summary file
    assert core_seconds_left(sweep, list(cells.values())) == (0.0, ["pmdc"])


def test_the_command_prints_each_cell_and_what_is_left(
    sweep: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["progress", str(sweep), "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert f"sac/{CELL}" in out and "2/2  1.1k of 1.1k" in out
    assert f"pmdc/{CELL}" in out and "0/2  0.2k of 1.1k" in out
    assert "pd (reference row, every delay)" in out
    last = out.strip().splitlines()[-1]
    assert last.startswith("3 of 6 runs finished; at least 0.0 core-hours left (0.0 h on 2")
    assert last.endswith("not counting pmdc (no finished run yet)")


def test_progress_refuses_bad_input_before_reading(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["progress", str(tmp_path)]) == 2
    assert "is not a sweep directory (no sweep.json); `pmdc reproduce` makes one" in (
        capsys.readouterr().err
    )
    assert main(["progress", str(tmp_path), "--workers", "0"]) == 2
    assert "--workers must be an integer >= 1, got 0" in capsys.readouterr().err
    assert main(["progress", ""]) == 2
    assert "directory must name a directory" in capsys.readouterr().err
    with pytest.raises(ValueError, match="workers must be an integer >= 1"):
        describe(tmp_path, workers=0)


def test_the_reports_core_time_is_the_recorded_share_where_there_is_one() -> None:
    assert core_seconds({"wall_time": 66.0, "seeds_together": 2, "core_time": 55.0}) == 55.0
    assert core_seconds({"wall_time": 66.0, "seeds_together": 2}) == 33.0  # older runs
    assert core_seconds({"wall_time": 66.0}) == 66.0
