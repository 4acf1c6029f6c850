"""`pmdc progress`: a sweep's cells, their steps so far and the compute left, from its files."""

import json
from pathlib import Path

import pytest

from pmdc.cli import main
from pmdc.experiments.progress import compute_left, sweep_progress
from pmdc.experiments.sweep import prepare

from .sweeps import tiny

HEADER = "episode,env_steps,episode_reward,mean_tracking_error,wall_time\n"


def write_run(run: Path, *, summary: dict | None = None, metrics: str = "") -> None:
    run.mkdir(parents=True)
    if summary is not None:
        (run / "summary.json").write_text(json.dumps(summary))
    if metrics:
        (run / "metrics.csv").write_text(HEADER + metrics)


@pytest.fixture
def sweep(tmp_path: Path) -> Path:
    """A sweep of 2 methods x 1 delay x 2 seeds and a PD row, part-way through, by hand."""
    grid = tiny(methods=("sac", "pmdc"), delays=("paper-90-130",), delay_free_reference=False)
    prepare(grid, tmp_path)
    finished = {"steps": 1_100, "wall_time": 44.0, "seeds_together": 2}
    for seed in (0, 1):  # 44 s for 2 x 1,100 seed-steps: 20 ms a seed-step
        write_run(tmp_path / f"sac/paper-90-130/seed-{seed}", summary=finished)
    write_run(tmp_path / "pmdc/paper-90-130/seed-0", metrics="0,100,-1,0.1,2\n1,220,-1,0.1,4\n")
    write_run(tmp_path / "pmdc/paper-90-130/seed-1", metrics="0,100,-1,0.1,2\n1,22")  # cut short
    write_run(tmp_path / "pd/paper-90-130/seed-0", summary={"steps": 0, "wall_time": 30.0})
    return tmp_path


def test_progress_counts_each_cells_runs_and_steps(sweep: Path) -> None:
    cells = {(cell.row, cell.delay): cell for cell in sweep_progress(sweep)}
    assert set(cells) == {(row, "paper-90-130") for row in ("pd", "sac", "pmdc")}
    sac, pmdc, pd = (cells[row, "paper-90-130"] for row in ("sac", "pmdc", "pd"))
    assert (sac.finished, sac.steps_done, sac.steps) == (2, 2_200, 1_100)
    assert (pmdc.finished, pmdc.steps_done) == (0, 220 + 100)  # the last whole row of each
    assert (pd.runs, pd.finished, pd.steps, pd.learned) == (2, 1, None, False)


def test_the_compute_left_is_at_the_sweeps_measured_costs(sweep: Path) -> None:
    cells = sweep_progress(sweep)
    seconds, unmeasured = compute_left(sweep, cells)
    assert seconds == pytest.approx(30.0)  # the PD row's last run; SAC is done
    assert unmeasured == ["pmdc"]  # unfinished, and no finished run to measure it by
    finished = {"steps": 1_100, "wall_time": 66.0, "seeds_together": 1}
    (sweep / "pmdc/paper-90-130/seed-1/summary.json").write_text(json.dumps(finished))
    seconds, unmeasured = compute_left(sweep, sweep_progress(sweep))
    assert unmeasured == []
    assert seconds == pytest.approx(30.0 + (1_100 - 220) * 66.0 / 1_100)


def test_the_command_prints_each_cell_and_what_is_left(
    sweep: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["progress", str(sweep), "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert "sac/paper-90-130" in out and "2/2  1.1k of 1.1k" in out
    assert "pmdc/paper-90-130" in out and "0/2  0.2k of 1.1k" in out
    assert "pd (reference row, every delay)" in out
    assert out.strip().splitlines()[-1].startswith("3 of 6 runs finished; about 0.0 core-hours")
    assert "not counting pmdc" in out


def test_progress_refuses_a_directory_without_a_sweep(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["progress", str(tmp_path)]) == 2
    assert "holds no sweep (no sweep.json)" in capsys.readouterr().err
    assert main(["progress", str(tmp_path), "--workers", "0"]) == 2
    assert "--workers must be an integer >= 1, got 0" in capsys.readouterr().err
