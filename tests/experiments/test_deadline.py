"""`pmdc reproduce --until`: only the packs that the sweep's measured costs say end in time."""

import re
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest

from pmdc.cli import main
from pmdc.experiments.costs import MeasuredCosts, RunCost, relative_cost
from pmdc.experiments.deadline import Deadline, parse_until
from pmdc.experiments.grids import Job, load_grid
from pmdc.experiments.rundir import CHECKPOINT, cpu_model
from pmdc.experiments.sweep import prepare, run_sweep

from .sweeps import tiny
from .test_progress import metrics, write_run

CELL = "paper-90-130"
NOW = datetime(2026, 12, 23, 18, 30, tzinfo=UTC)


def test_a_time_of_day_is_its_next_occurrence() -> None:
    assert parse_until("20:45", NOW) == NOW.replace(hour=20, minute=45)
    assert parse_until("7:05", NOW) == NOW.replace(day=24, hour=7, minute=5)
    local = parse_until("12:00")  # this machine's zone, at its offset on that day
    assert local.tzinfo is not None and (local.hour, local.minute) == (12, 0)


def test_a_date_and_time_is_taken_as_given() -> None:
    assert parse_until("2026-12-24T01:15+00:00", NOW) == datetime(2026, 12, 24, 1, 15, tzinfo=UTC)
    local = parse_until("2999-01-01T00:00")  # no zone: this machine's
    assert local.tzinfo is not None and local.year == 2999


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("tonight", "until must be HH:MM"),
        ("25:00", "until must be HH:MM"),
        ("12:60", "until must be HH:MM"),
        ("2026-12-24", "until must be HH:MM"),  # a date alone: no time to stop at
        ("2026-12-23T18:00+00:00", "until must be a time to come, got '2026-12-23T18:00+00:00'"),
    ],
)
def test_a_bad_deadline_is_refused_by_name(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        parse_until(text, NOW)


@pytest.fixture
def sweep(tmp_path: Path) -> Path:
    """SAC and PMDC at one delay, 3 seeds, a PD row; SAC's seed 0 finished alone at 20 ms a
    seed-step, PMDC's seeds 0 and 1 together at 40 ms, PD's seed 0 in 30 s."""
    prepare(GRID, tmp_path)
    write_run(tmp_path / f"sac/{CELL}/seed-0", summary={"steps": 1_100, "wall_time": 22.0})
    together = {"steps": 1_100, "wall_time": 88.0, "seeds_together": 2}
    for seed in (0, 1):
        write_run(tmp_path / f"pmdc/{CELL}/seed-{seed}", summary=together)
    write_run(tmp_path / f"pd/{CELL}/seed-0", summary={"steps": 0, "wall_time": 30.0})
    return tmp_path


GRID = tiny(methods=("sac", "pmdc"), delays=(CELL,), delay_free_reference=False, seeds=3)


def jobs_of(rows: tuple[str, ...] = ("sac", "pmdc", "pd")) -> list[Job]:
    """The fixture's jobs of ``rows``, in seed order."""
    return [job for job in GRID.jobs() if job.name.split("/")[0] in rows]


def deadline_in(seconds: float, sweep: Path) -> Deadline:
    return Deadline(datetime.now().astimezone() + timedelta(seconds=seconds), sweep, jobs_of())


def test_a_packs_time_is_its_steps_left_at_its_rows_measured_cost(sweep: Path) -> None:
    deadline = deadline_in(3600, sweep)
    costs = MeasuredCosts.of(sweep, deadline.runs)
    sac = [job for job in jobs_of(("sac",)) if not job.name.endswith("seed-0")]
    assert deadline.seconds(sac[:1], costs) == pytest.approx(1_100 * 0.02)  # a seed alone
    # Two seeds together: SAC has no such run, so at its seed alone's cost.
    assert deadline.seconds(sac, costs) == pytest.approx(2 * 1_100 * 0.02)
    pmdc = jobs_of(("pmdc",))[2:]
    write_run(sweep / pmdc[0].name, metrics_csv=metrics(300, 560, 700))
    assert deadline.seconds(pmdc, costs) == pytest.approx(1_100 * 0.04)  # no checkpoint: all
    (sweep / pmdc[0].name / CHECKPOINT).parent.mkdir()
    (sweep / pmdc[0].name / CHECKPOINT).write_bytes(b"")
    # From its checkpoint: the first episode's end past 550 steps (checkpoint_every).
    assert deadline.seconds(pmdc, costs) == pytest.approx((1_100 - 560) * 0.04)
    write_run(sweep / pmdc[0].name, metrics_csv=metrics(300, 500))
    assert deadline.seconds(pmdc, costs) == pytest.approx(1_100 * 0.04)  # before the first one
    # Finished at fewer steps than the grid gives it now: from its final checkpoint.
    write_run(sweep / pmdc[0].name, summary={"steps": 800, "wall_time": 32.0})
    write_run(sweep / pmdc[0].name, metrics_csv=metrics(300, 560, 800))
    assert deadline.seconds(pmdc, costs) == pytest.approx(300 * 0.04)
    pd = jobs_of(("pd",))[1:2]
    assert deadline.seconds(pd, costs) == pytest.approx(30.0)


def test_a_row_not_measured_yet_is_charged_the_costliest_of_its_kind(sweep: Path) -> None:
    for seed in (0, 1):
        (sweep / f"pmdc/{CELL}/seed-{seed}/summary.json").unlink()
    deadline = deadline_in(3600, sweep)
    costs = MeasuredCosts.of(sweep, deadline.runs)
    pmdc = jobs_of(("pmdc",))
    assert deadline.seconds(pmdc[:1], costs) == pytest.approx(1_100 * 0.02)  # SAC's
    (sweep / f"sac/{CELL}/seed-0/summary.json").unlink()
    assert deadline.seconds(pmdc, MeasuredCosts.of(sweep, deadline.runs)) is None


def test_a_row_measured_on_this_machines_cpu_is_costed_by_those_runs(sweep: Path) -> None:
    faster = {"steps": 1_100, "wall_time": 22.0, "cpu": "another CPU"}
    write_run(sweep / f"sac/{CELL}/seed-0", summary=faster)
    write_run(sweep / f"sac/{CELL}/seed-1", summary={**faster, "wall_time": 88.0, "cpu": "ours"})
    runs = deadline_in(3600, sweep).runs
    assert MeasuredCosts.of(sweep, runs, "ours").median("sac") == pytest.approx(0.08)
    assert MeasuredCosts.of(sweep, runs, "a third").median("sac") == pytest.approx(0.05)
    assert MeasuredCosts.of(sweep, runs).median("sac") == pytest.approx(0.05)
    write_run(
        sweep / f"sac/{CELL}/seed-1", summary={**faster, "wall_time": 88.0, "cpu": cpu_model()}
    )
    queue = [jobs_of(("sac",))[2:]]
    assert deadline_in(60, sweep).take(queue) is None  # 88 s here; 55 s the median of both
    assert names(deadline_in(100, sweep).take(queue)) == [f"sac/{CELL}/seed-2"]


def test_a_row_not_measured_on_this_cpu_is_scaled_by_the_rows_measured_on_both(
    sweep: Path,
) -> None:
    # SAC: 20 ms a seed-step elsewhere (the fixture's seed 0), 10 ms here; PMDC measured only
    # elsewhere (40 ms, seeds together), so here at half that.
    write_run(
        sweep / f"sac/{CELL}/seed-1", summary={"steps": 1_100, "wall_time": 11.0, "cpu": "ours"}
    )
    runs = deadline_in(3600, sweep).runs
    assert (
        relative_cost([[RunCost(0.02, False, None), RunCost(0.01, False, "ours")]], "ours") == 0.5
    )
    assert MeasuredCosts.of(sweep, runs, "ours").median("pmdc") == pytest.approx(0.02)
    assert MeasuredCosts.of(sweep, runs, "a third").median("pmdc") == pytest.approx(0.04)
    assert MeasuredCosts.of(sweep, runs).median("pmdc") == pytest.approx(0.04)
    # Reference rows scale by the reference rows measured on both alone: PD has none here.
    assert MeasuredCosts.of(sweep, runs, "ours").median("pd") == pytest.approx(30.0)
    write_run(sweep / f"pd/{CELL}/seed-1", summary={"steps": 0, "wall_time": 10.0, "cpu": "ours"})
    assert MeasuredCosts.of(sweep, runs, "ours").median("pd") == pytest.approx(10.0)
    assert MeasuredCosts.of(sweep, runs, "ours").median("pmdc") == pytest.approx(0.02)


def test_the_relative_cost_compares_seeds_together_with_seeds_together() -> None:
    row = [
        RunCost(0.04, True, "theirs"),
        RunCost(0.10, False, "theirs"),
        RunCost(0.01, True, "ours"),
        RunCost(0.07, False, "ours"),
    ]
    assert relative_cost([row], "ours") == pytest.approx(0.25)
    alone = [
        RunCost(0.04, True, "theirs"),
        RunCost(0.10, False, "theirs"),
        RunCost(0.07, False, "ours"),
    ]
    assert relative_cost([alone], "ours") == pytest.approx(0.7)
    mixed = [RunCost(0.04, True, "theirs"), RunCost(0.03, False, "ours")]
    assert relative_cost([mixed], "ours") == pytest.approx(0.75)
    assert relative_cost([row[:2]], "ours") is None  # nothing measured here
    assert relative_cost([row, mixed], None) is None
    assert relative_cost([row, alone, mixed], "ours") == pytest.approx(0.7)  # their median


def names(pack: list[Job] | None) -> list[str] | None:
    return None if pack is None else [job.name for job in pack]


def test_the_first_pack_that_fits_starts_and_one_that_fits_in_part_is_split(sweep: Path) -> None:
    job = {job.name: job for job in jobs_of()}
    queue = [
        [job[f"sac/{CELL}/seed-1"], job[f"sac/{CELL}/seed-2"]],  # 44 s
        [job[f"pmdc/{CELL}/seed-2"]],  # 44 s
        [job[f"pd/{CELL}/seed-1"]],  # 30 s
        [job[f"pd/{CELL}/seed-2"]],
    ]
    assert names(deadline_in(40, sweep).take(queue)) == [f"sac/{CELL}/seed-1"]
    assert [job.name for job in queue[0]] == [f"sac/{CELL}/seed-2"]
    assert names(deadline_in(35, sweep).take(queue)) == [f"sac/{CELL}/seed-2"]
    assert names(deadline_in(35, sweep).take(queue)) == [f"pd/{CELL}/seed-1"]
    assert deadline_in(10, sweep).take(queue) is None
    assert [pack[0].name for pack in queue] == [f"pmdc/{CELL}/seed-2", f"pd/{CELL}/seed-2"]


def test_each_run_held_back_is_told_once_with_what_it_needs(sweep: Path) -> None:
    job = {job.name: job for job in jobs_of()}
    queue = [[job[f"sac/{CELL}/seed-1"], job[f"sac/{CELL}/seed-2"]], [job[f"pmdc/{CELL}/seed-2"]]]
    held: list[tuple[str, float, float]] = []
    at = datetime.now().astimezone() + timedelta(seconds=30)
    deadline = Deadline(at, sweep, jobs_of(), lambda job, *times: held.append((job.name, *times)))
    assert names(deadline.take(queue)) == [f"sac/{CELL}/seed-1"]  # 22 of its 44 s fit
    assert [(name, needs) for name, needs, left in held] == [(f"sac/{CELL}/seed-2", 44.0)]
    assert 0 < held[0][2] <= 30
    assert names(deadline.take(queue)) == [f"sac/{CELL}/seed-2"]
    assert deadline.take(queue) is None  # PMDC's 44 s do not fit: told once, however asked
    assert deadline.take(queue) is None
    assert [name for name, needs, left in held] == [f"sac/{CELL}/seed-2", f"pmdc/{CELL}/seed-2"]
    assert held[1][1] == pytest.approx(44.0)


def test_a_split_pack_starts_the_seeds_furthest_on(sweep: Path) -> None:
    job = {job.name: job for job in jobs_of()}
    for seed, ends in ((1, (100,)), (2, (300, 560, 1_000))):
        run = sweep / f"sac/{CELL}/seed-{seed}"
        write_run(run, metrics_csv=metrics(*ends))
        (run / CHECKPOINT).parent.mkdir()
        (run / CHECKPOINT).write_bytes(b"")
    queue = [[job[f"sac/{CELL}/seed-1"], job[f"sac/{CELL}/seed-2"]]]  # 22 s and 10.8 s left
    held: list[tuple[str, float]] = []
    soon = datetime.now().astimezone() + timedelta(seconds=10)
    told = Deadline(soon, sweep, jobs_of(), lambda job, needs, left: held.append((job.name, needs)))
    assert told.take([list(queue[0])]) is None  # neither fits: each is told its own seconds
    assert held == [(f"sac/{CELL}/seed-2", pytest.approx(10.8)), (f"sac/{CELL}/seed-1", 22.0)]
    held.clear()
    told = Deadline(
        soon + timedelta(seconds=5),
        sweep,
        jobs_of(),
        lambda job, needs, left: held.append((job.name, needs)),
    )
    assert names(told.take(queue)) == [f"sac/{CELL}/seed-2"]
    assert names(queue[0]) == [f"sac/{CELL}/seed-1"]
    assert held == [(f"sac/{CELL}/seed-1", pytest.approx(32.8))]  # with the seed that starts


def test_nothing_starts_once_the_deadline_has_passed(sweep: Path) -> None:
    for path in sweep.rglob("summary.json"):
        path.unlink()  # nothing measured: a pack would start, before the deadline
    queue = [jobs_of(("sac",))[:1]]
    assert deadline_in(-1, sweep).take(queue) is None
    assert names(deadline_in(1, sweep).take(queue)) == [f"sac/{CELL}/seed-0"]


def test_a_sweep_with_a_deadline_defers_what_would_not_end_in_time(tmp_path: Path) -> None:
    grid = tiny(methods=("sac",), delays=(CELL,), delay_free_reference=False)
    prepare(grid, tmp_path)
    slow = {"steps": 1_100, "wall_time": 1e6, "seeds_together": 1}  # SAC: 15 minutes a step
    write_run(tmp_path / f"sac/{CELL}/seed-0", summary=slow)
    until = datetime.now().astimezone() + timedelta(hours=1)
    outcomes = {o.name: o.status for o in run_sweep(grid, tmp_path, workers=1, until=until)}
    assert outcomes == {
        f"pd/{CELL}/seed-0": "done",  # no reference row measured: nothing says it won't fit
        f"pd/{CELL}/seed-1": "done",
        f"sac/{CELL}/seed-0": "skipped",
        f"sac/{CELL}/seed-1": "deferred",
    }
    assert not (tmp_path / f"sac/{CELL}/seed-1").exists()  # not begun


def test_reproduce_says_what_it_left_and_refuses_a_bad_deadline_first(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sweep"
    assert main(["reproduce", "--grid", "quick", "--out", str(out), "--until", "noon"]) == 2
    assert "reproduce: error: until must be HH:MM" in capsys.readouterr().err
    assert not out.exists()
    grid_file = tmp_path / "grid.toml"
    grid_file.write_text(
        'base = "quick"\nname = "tiny"\nenv_id = "pmdc/LocalRemotePointMass-v0"\n'
        f'methods = ["sac"]\ndelays = ["{CELL}"]\nsteps = 1100\ndelay_free_reference = false\n'
    )
    command = ["reproduce", "--grid", str(grid_file), "--out", str(out), "--no-report"]
    prepare(load_grid(str(grid_file)), out)
    for seed in (0, 1):  # the reference rows finished, SAC's seed 0 at 15 minutes a step
        write_run(out / f"pd/{CELL}/seed-{seed}", summary={"steps": 0, "wall_time": 1.0})
    write_run(out / f"sac/{CELL}/seed-0", summary={"steps": 1_100, "wall_time": 1e6})
    assert main([*command, "--until", "23:59"]) == 0
    printed = capsys.readouterr().out
    assert re.search(
        rf"waiting sac/{CELL}/seed-1: a pack with it needs about 1000000 s, \d+ s left", printed
    )
    assert f"deferred sac/{CELL}/seed-1" in printed
    assert "3 of 4 runs finished" in printed
    assert "1 runs not begun: they would not end before 23:59" in printed
    assert not (out / f"sac/{CELL}/seed-1").exists()
