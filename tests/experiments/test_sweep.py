import dataclasses
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from pmdc.cli import main
from pmdc.experiments.blocks import blocks
from pmdc.experiments.evaluation import Evaluation, evaluate
from pmdc.experiments.publish import publish, restore
from pmdc.experiments.report import (
    BLOCKS,
    Run,
    collect,
    improvement_probability,
    same_seed_wins,
    write_report,
)
from pmdc.experiments.report.document import _absent_lines, _steps_per_run
from pmdc.experiments.report.tables import _failed_episodes
from pmdc.experiments.rundir import EVALUATION, cpu_model
from pmdc.experiments.runs import load_run
from pmdc.experiments.sweep import GRIDS, in_grid_order, pack_jobs, prepare, run_sweep
from tests.experiments.sweeps import run_files, tiny, without_wall_time


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sweep")
    outcomes = run_sweep(tiny(), out, workers=2)
    assert {outcome.status for outcome in outcomes} == {"done"}
    return out


def test_the_quick_grid_machinery_gives_a_complete_report(finished_sweep: Path) -> None:
    _, seeds, runs = collect(finished_sweep)
    # 2 seeds x (3 PD rows + 5 methods x 3 delays + the delay-free SAC)
    assert seeds == 2 and len(runs) == 2 * (3 + 15 + 1)
    assert all(run.status == "finished" for run in runs)
    report = write_report(finished_sweep).read_text()
    assert "Not in the tables" not in report and "no run finished" not in report
    for name in ("fig3_training.png", "fig3_trajectories.png", "fig2_variance.png"):
        assert (finished_sweep / name).stat().st_size > 10_000
        assert f"]({name})" in report
    for label in ("PMDC (SBSP)", "PMDC-ABSP", "A-SAC", "SAC", "fixed-gain PD, grid-tuned"):
        assert f"| {label} | -0.0" in report
    assert "ratio PMDC (SBSP) / SAC" in report
    assert "**38 of 38 runs finished** (seeds 0, 1 complete)" in report
    paper_layout = tuple(name for name in BLOCKS if not name.startswith("teleop-"))
    assert tuple(blocks(report, "REPORT.md")) == paper_layout  # what --update can copy
    assert "| PMDC (SBSP) > A-SAC | " in report and "(p = " in report and "; same seed " in report
    failed = report.split("<!-- pmdc:failed-episodes -->")[1].split("<!-- /pmdc:")[0]
    assert "| PMDC (SBSP) | " in failed and "(peak variance " in failed and "| SAC | " in failed
    seeds_table = report.split("<!-- pmdc:table-ii-seeds -->")[1].split("<!-- /pmdc:")[0]
    assert seeds_table.count(", -0.0") == 19  # 19 finished cells, each with 2 seeds
    assert "| SAC | -0.0" in seeds_table and seeds_table.rstrip().endswith("| – |")
    gains = report.split("## Gains in the evaluation")[1].split("## ")[0]
    for label in ("PMDC (SBSP)", "PMDC-ABSP", "A-SAC", "A-SAC, no ages", "SAC"):
        assert re.search(rf"\| {re.escape(label)} \| Kp \d+\.\d ± \d+\.\d, Kd \d\.\d\d ± ", gains)
    # past the delay's first alpha steps only the PD's own, constant gains apply
    assert re.search(
        r"\| fixed-gain PD, grid-tuned \| Kp (30|60)\.0 ± 0\.0, Kd 0\.00 ± 0\.00 \|", gains
    )


def test_the_report_leaves_out_gains_that_older_runs_did_not_record(
    finished_sweep: Path, tmp_path: Path
) -> None:
    old = tmp_path / "old"
    shutil.copytree(finished_sweep, old)
    for path in old.rglob(EVALUATION):
        evaluation = Evaluation.load(path)
        dataclasses.replace(evaluation, gains=None).save(path)
    report = write_report(old).read_text()
    assert "Gains in the evaluation" not in report and "| PMDC-ABSP | -0.0" in report


def test_the_probability_of_improvement_and_its_exact_p_value() -> None:
    assert improvement_probability([3.0, 4.0, 5.0], [0.0, 1.0, 2.0]) == pytest.approx((1.0, 0.1))
    assert improvement_probability([0.0, 1.0, 2.0], [3.0, 4.0, 5.0]) == pytest.approx((0.0, 0.1))
    probability, p_value = improvement_probability([1.0, 3.0], [2.0, 2.0])
    assert probability == 0.5 and p_value == pytest.approx(1.0)


def test_same_seed_wins_count_the_seeds_both_methods_have() -> None:
    assert same_seed_wins({0: -1.0, 1: -2.0, 2: -3.0}, {0: -2.0, 1: -1.0}) == (1, 2)
    assert same_seed_wins({0: -1.0}, {1: -2.0}) == (0, 0)
    assert same_seed_wins({0: -1.0}, {0: -1.0}) == (0, 1)  # a tie is no win


def test_a_failed_episode_is_one_far_over_its_runs_median(tmp_path: Path) -> None:
    errors = [0.02] * 9 + [0.059]  # median 0.02: an episode over 0.06 has failed
    metrics = [{"mean_tracking_error": str(e), "ensemble_variance": ""} for e in errors]
    run = Run("sac", "none", 0, tmp_path, "finished", metrics=metrics)
    assert _failed_episodes(run) == (0, 0.0)
    metrics[-1] = {"mean_tracking_error": "0.061", "ensemble_variance": "2.5"}
    assert _failed_episodes(run) == (1, 2.5)


def test_report_update_copies_the_tables_into_a_readme(
    finished_sweep: Path, tmp_path: Path
) -> None:
    readme = tmp_path / "README.md"
    readme.write_text(
        "# Results\n\n<!-- pmdc:summary -->\nstale\n<!-- /pmdc:summary -->\n\nprose\n"
        "<!-- pmdc:table-ii -->\n<!-- /pmdc:table-ii -->\nend\n"
    )
    assert main(["report", str(finished_sweep), "--update", str(readme)]) == 0
    text = readme.read_text()
    report = (finished_sweep / "REPORT.md").read_text()
    assert text.startswith("# Results\n\n<!-- pmdc:summary -->\n**38 of 38 runs finished**")
    assert "stale" not in text and "\nprose\n" in text and text.endswith("-->\nend\n")
    table = report.split("<!-- pmdc:table-ii -->")[1].split("<!-- /pmdc:table-ii -->")[0]
    assert "| PMDC (SBSP) | -0.0" in table and table in text
    # Blocks naming a grid: this grid's (quick) are updated, another grid's are left alone.
    readme.write_text(
        "<!-- pmdc:quick/table-ii -->\n<!-- /pmdc:quick/table-ii -->\n"
        "<!-- pmdc:paper/table-ii -->\npaper's\n<!-- /pmdc:paper/table-ii -->\n"
    )
    assert main(["report", str(finished_sweep), "--update", str(readme)]) == 0
    assert readme.read_text() == (
        f"<!-- pmdc:quick/table-ii -->{table}<!-- /pmdc:quick/table-ii -->\n"
        "<!-- pmdc:paper/table-ii -->\npaper's\n<!-- /pmdc:paper/table-ii -->\n"
    )


def test_report_update_refuses_a_block_the_report_lacks_before_writing(
    finished_sweep: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sweep = tmp_path / "sweep"
    shutil.copytree(finished_sweep, sweep, ignore=shutil.ignore_patterns("REPORT.md", "*.png"))
    readme = tmp_path / "README.md"
    readme.write_text("<!-- pmdc:table-iii -->\n<!-- /pmdc:table-iii -->\n")
    assert main(["report", str(sweep), "--update", str(readme)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--update {readme}: block(s) table-iii are not among" in err
    assert err.endswith(", ".join(BLOCKS) + "\n") and "table-ii-policy" in err
    readme.write_text("no blocks here\n")
    assert main(["report", str(sweep), "--update", str(readme)]) == 2
    assert (
        "the file has no block to update from the report of grid 'quick'" in capsys.readouterr().err
    )
    readme.write_text("<!-- pmdc:paper/summary -->\n<!-- /pmdc:paper/summary -->\n")
    assert main(["report", str(sweep), "--update", str(readme)]) == 2
    assert capsys.readouterr().err.endswith("; its blocks are: paper/summary\n")
    assert main(["report", str(sweep), "--update", str(tmp_path)]) == 2
    assert f"--update {tmp_path}: not a file" in capsys.readouterr().err
    assert not (sweep / "REPORT.md").exists()


def test_a_second_run_skips_every_finished_run(finished_sweep: Path) -> None:
    before = run_files(finished_sweep)
    outcomes = run_sweep(tiny(), finished_sweep, workers=2)
    assert {outcome.status for outcome in outcomes} == {"skipped"}
    assert run_files(finished_sweep) == before


def test_a_sweep_resumes_with_another_checkpoint_interval(tmp_path: Path) -> None:
    resumed = tmp_path / "resumed"
    prepare(tiny(), resumed)
    assert len(prepare(tiny(checkpoint_every=200), resumed)) == len(tiny().jobs())
    assert json.loads((resumed / "sweep.json").read_text())["grid"]["checkpoint_every"] == 200
    (resumed / "sac" / "paper-90-130" / "seed-1").mkdir(parents=True)  # a cell begun
    with pytest.raises(ValueError, match=r"differs in eval_episodes, steps\)"):
        prepare(tiny(checkpoint_every=300, steps=240, eval_episodes=3), resumed)


def test_a_sweep_gives_a_cell_more_steps(finished_sweep: Path, tmp_path: Path) -> None:
    longer = tmp_path / "longer"
    shutil.copytree(finished_sweep, longer, ignore=shutil.ignore_patterns(".lock"))
    cell = "sac/paper-90-130"
    extended = tiny(overrides={cell: ("run.steps=1650",)})
    prepare(extended, longer)
    statuses = {f"{run.method}/{run.delay}": run.status for run in collect(longer)[2]}
    assert statuses.pop(cell) == "unfinished"  # until it has its new steps
    assert set(statuses.values()) == {"finished"}
    outcomes = {outcome.name: outcome.status for outcome in run_sweep(extended, longer)}
    assert {name for name, status in outcomes.items() if status == "done"} == {
        f"{cell}/seed-0",
        f"{cell}/seed-1",
    }
    assert {status for name, status in outcomes.items() if not name.startswith(cell)} == {"skipped"}
    for seed in (0, 1):
        run = f"{cell}/seed-{seed}"
        assert json.loads((longer / run / "summary.json").read_text())["steps"] >= 1650
        before = (finished_sweep / run / "metrics.csv").read_text().splitlines()
        after = (longer / run / "metrics.csv").read_text().splitlines()
        assert len(after) > len(before)
        assert [without_wall_time(line) for line in after[: len(before)]] == [
            without_wall_time(line) for line in before
        ]
    assert (
        _steps_per_run(extended, longer, 2)
        == "1100 steps per learned run (1650 for sac at paper-90-130)"
    )
    for refused in ("run.steps=1200", "sac.tau=0.01"):  # fewer steps, another learner
        with pytest.raises(ValueError, match=r"differs in overrides\); a sweep may grow"):
            prepare(tiny(overrides={cell: (refused,)}), longer)
    assert json.loads((longer / "sweep.json").read_text())["grid"]["overrides"] == {
        cell: ["run.steps=1650"]
    }


def test_the_report_says_what_is_missing(finished_sweep: Path, tmp_path: Path) -> None:
    partial = tmp_path / "partial"
    partial.mkdir()
    (partial / "sweep.json").write_text((finished_sweep / "sweep.json").read_text())
    for run in ("sac/paper-90-130/seed-0", "pmdc/paper-250-290/seed-1"):
        source, target = finished_sweep / run, partial / run
        target.mkdir(parents=True)
        for name in ("config.json", "metrics.csv", "summary.json", "evaluation.npz"):
            (target / name).write_bytes((source / name).read_bytes())
    (partial / "asac/paper-90-130/seed-0").mkdir(parents=True)
    (partial / "asac/paper-90-130/seed-0/config.json").write_text("{}")
    report = write_report(partial).read_text()
    assert "**2 of 38 runs finished** (no seed complete)" in report
    assert "- `asac/paper-90-130`: seed 0 unfinished (0 of 1100 steps); seed 1 missing" in report
    assert "- `pmdc-absp/paper-250-290`: seeds 0, 1 missing" in report
    assert "- `pd/paper-90-130`: seeds 0, 1 missing" in report
    assert "(1/2 seeds)" in report and "no run finished" in report


def test_what_is_not_finished_is_a_line_per_cell(tmp_path: Path) -> None:
    def run(method: str, seed: int, status: str, steps: int | None, done: int = 0) -> Run:
        rows = [{"env_steps": str(done)}] if done else []
        directory = tmp_path / f"{method}/d/seed-{seed}"
        return Run(method, "d", seed, directory, status, metrics=rows, steps=steps, problem="x")

    runs = [
        run("pmdc", 0, "unfinished", 160, 80),
        run("pmdc", 1, "finished", 160),
        run("pmdc", 2, "failed", 160),
        run("pmdc", 3, "unfinished", 160, 90),
        run("pmdc", 4, "damaged", 160),
        *(run("sac", seed, "missing", 80) for seed in range(5)),
        run("pd", 0, "unfinished", None),
        run("pd", 1, "missing", None),
        run("asac", 0, "unfinished", 80, 10),
        run("asac", 1, "unfinished", 160, 20),
    ]
    assert _absent_lines(runs, tmp_path) == [
        "- `pmdc/d`: seeds 0, 3 unfinished (80, 90 of 160 steps); seed 2 failed",
        "- `pmdc/d/seed-4`: damaged: x; delete the run's directory and rerun `pmdc reproduce` "
        "to train it again",
        "- `sac/d`: seeds 0–4 missing",
        "- `pd/d`: seed 0 unfinished; seed 1 missing",
        "- `asac/d`: seeds 0, 1 unfinished (10 of 80, 20 of 160 steps)",
    ]
    idle = [
        run("sac", 0, "finished", 80),
        run("sac", 1, "missing", 80),
        run("pd", 1, "missing", None),
    ]
    assert _absent_lines(idle, tmp_path) == ["- seed 1: none of its 2 runs has started"]


def test_errors_come_before_any_work(finished_sweep: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"holds a sweep of another grid \(differs in steps"):
        prepare(tiny(steps=240), finished_sweep)
    (tmp_path / "stray.txt").write_text("not a sweep")
    with pytest.raises(ValueError, match="is not a pmdc sweep directory"):
        prepare(tiny(), tmp_path)
    with pytest.raises(ValueError, match="backend must be one of"):
        run_sweep(tiny(), tmp_path / "new", backend="slurm")
    with pytest.raises(ValueError, match="workers must be an integer >= 1, got 0"):
        run_sweep(tiny(), tmp_path / "new", workers=0)
    with pytest.raises(ValueError, match="methods must be a non-empty subset"):
        tiny(methods=("ppo",))
    with pytest.raises(ValueError, match="not a sweep directory"):
        write_report(tmp_path)
    assert not (tmp_path / "new").exists()


def test_more_seeds_extend_a_sweep(finished_sweep: Path, tmp_path: Path) -> None:
    jobs = prepare(tiny(), tmp_path / "more", seeds=3)
    assert len(jobs) == 3 * 19
    assert json.loads((tmp_path / "more" / "sweep.json").read_text())["seeds"] == 3


def test_two_sweeps_cannot_share_a_directory(finished_sweep: Path) -> None:
    import fcntl

    with (finished_sweep / ".lock").open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(ValueError, match="is in use by another pmdc reproduce"):
            run_sweep(tiny(), finished_sweep)
    assert {outcome.status for outcome in run_sweep(tiny(), finished_sweep)} == {"skipped"}


def test_a_teleoperation_grid_reports_its_three_metrics(tmp_path: Path) -> None:
    grid = tiny(
        methods=("sac",),
        delays=("teleop-90-130",),
        steps=300,
        checkpoint_every=300,
        seeds=1,
        delay_free_reference=False,
        pd_controllers=("hold", "buffer+extrapolation"),
    )
    outcomes = run_sweep(grid, tmp_path, workers=2)
    assert {outcome.status for outcome in outcomes} == {"done"}
    assert (tmp_path / "pd-buffer-extrapolation" / "teleop-90-130" / "seed-0").is_dir()
    report = write_report(tmp_path).read_text()
    section = report[report.index("### Teleoperation metrics") :].split("\n## ")[0]
    rows = [line for line in section.splitlines() if line.startswith("| ")]
    assert rows[0] == "| method | teleop-90-130 |" and len(rows) == 4  # header, SAC, 2 PD rows
    assert rows[3].startswith("| PD, buffer + extrapolation |")
    assert all(re.fullmatch(r"\| .+ \| \d+\.\d / \d+\.\d, \d+% \|", row) for row in rows[1:])
    teleop = [name for name in blocks(report, "REPORT.md") if name.startswith("teleop-")]
    assert teleop == [
        "teleop-tracking",
        "teleop-against-classical",
        "teleop-goal",
        "teleop-training",
        "teleop-setpoint",
    ]
    assert set(teleop) <= set(BLOCKS)  # what pmdc report --update can copy
    assert "![teleop training curves](teleop_training.png)" in report
    assert (tmp_path / "teleop_training.png").is_file()
    goal = report[report.index("<!-- pmdc:teleop-goal -->") :].splitlines()[3]
    assert goal.startswith("| teleop-90-130 | SAC |") and goal.endswith("| none |")


def test_a_published_sweep_restored_on_a_new_machine_trains_nothing_again(
    finished_sweep: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    published, restored = tmp_path / "results", tmp_path / "runs"
    runs = len(tiny().jobs())
    assert main(["publish", str(finished_sweep), str(published)]) == 0
    assert f"published {runs} finished runs" in capsys.readouterr().out
    assert not [path for path in published.rglob("*") if path.name in ("checkpoints", ".lock")]
    assert run_files(published) == run_files(finished_sweep)
    assert main(["restore", str(published), str(restored)]) == 0
    assert f"restored {runs} finished runs" in capsys.readouterr().out
    outcomes = run_sweep(tiny(), restored, workers=2)
    assert {outcome.status for outcome in outcomes} == {"skipped"}
    assert restore(published, restored) == 0  # what it has already is left alone


def test_publishing_leaves_out_unfinished_runs_and_restoring_keeps_the_sweeps_own(
    finished_sweep: Path, tmp_path: Path
) -> None:
    running = tmp_path / "running"
    shutil.copytree(finished_sweep, running, ignore=shutil.ignore_patterns(".lock"))
    (running / "sac/paper-90-130/seed-1/summary.json").unlink()
    published = tmp_path / "results"
    assert publish(running, published) == len(tiny().jobs()) - 1
    assert not (published / "sac/paper-90-130/seed-1").exists()
    (published / "pmdc/paper-90-130/seed-0/config.json").write_text("{}")
    assert restore(published, running) == 0  # the unfinished run is the sweep's to resume
    assert json.loads((running / "pmdc/paper-90-130/seed-0/config.json").read_text()) != {}


def test_a_run_trained_again_stays_published_as_it_was_until_it_finishes(
    finished_sweep: Path, tmp_path: Path
) -> None:
    running, published = tmp_path / "running", tmp_path / "results"
    shutil.copytree(finished_sweep, running, ignore=shutil.ignore_patterns(".lock"))
    publish(running, published)
    extended, removed = "sac/paper-90-130/seed-1", "pmdc/paper-90-130/seed-0"
    before = (published / extended / "summary.json").read_text()
    (running / extended / "summary.json").unlink()  # as an extended run's training begins
    shutil.rmtree(running / removed)
    assert publish(running, published) == len(tiny().jobs()) - 1
    assert (published / extended / "summary.json").read_text() == before
    assert not (published / removed).exists()
    other = tmp_path / "other"
    publish(running, other)
    assert not (other / extended).exists()  # nothing was published there before


def test_publish_and_restore_refuse_what_is_not_theirs_before_copying(
    finished_sweep: Path, tmp_path: Path
) -> None:
    with pytest.raises(ValueError, match=r"^sweep '.*' is not a sweep directory \(it has no"):
        publish(tmp_path, tmp_path / "results")
    with pytest.raises(ValueError, match=r"^sweep '.*' and destination '.*' overlap"):
        publish(finished_sweep, finished_sweep / "results")
    other = tmp_path / "other"
    prepare(tiny(steps=1_650), other)
    with pytest.raises(ValueError, match=r"holds a sweep of another grid \(differs in steps"):
        restore(finished_sweep, other)
    assert sorted(path.name for path in other.iterdir()) == ["sweep.json"]


def test_a_restored_run_given_more_steps_trains_again_to_the_same_run(
    finished_sweep: Path, tmp_path: Path
) -> None:
    cell = "sac/paper-90-130"
    extended = tiny(overrides={cell: ("run.steps=1650",)})
    in_place, restored = tmp_path / "in-place", tmp_path / "restored"
    shutil.copytree(finished_sweep, in_place, ignore=shutil.ignore_patterns(".lock"))
    publish(finished_sweep, tmp_path / "results")
    restore(tmp_path / "results", restored)
    for out in (in_place, restored):
        outcomes = {outcome.name: outcome.status for outcome in run_sweep(extended, out)}
        assert {name for name, status in outcomes.items() if status == "done"} == {
            f"{cell}/seed-0",
            f"{cell}/seed-1",
        }
    assert run_files(restored) == run_files(in_place)  # metrics, rewards: the same runs


def test_a_published_run_acts_from_its_policy_as_from_its_checkpoint(
    finished_sweep: Path, tmp_path: Path
) -> None:
    published = tmp_path / "results"
    publish(finished_sweep, published)
    run = "pmdc/paper-170-210/seed-1"
    policy, checkpoint = (
        published / run / "policy.pt",
        finished_sweep / run / "checkpoints/latest.pt",
    )
    assert policy.stat().st_size < checkpoint.stat().st_size / 3
    original, slim = load_run(finished_sweep / run), load_run(published / run)
    assert slim.steps == original.steps and slim.agent.buffer.size == 0
    critics = slim.agent.state_dict()["critics"].values()
    assert all(torch.isnan(weights).all() for weights in critics)  # not kept: NaN, not random
    rewards = []
    for trained in (original, slim):
        env = trained.make_env()
        rewards.append(evaluate(env, trained.policy, 2, seed=5).rewards)
        env.close()
    np.testing.assert_array_equal(rewards[0], rewards[1])


def test_every_run_records_its_cpu_and_the_report_names_them(finished_sweep: Path) -> None:
    summaries = [json.loads(path.read_text()) for path in finished_sweep.rglob("summary.json")]
    assert {summary["cpu"] for summary in summaries} == {cpu_model()}
    report = write_report(finished_sweep).read_text()
    assert f"Finished runs made on: {cpu_model()} ({len(summaries)})." in report


def test_the_cpu_recorded_names_its_kind_and_pytorchs_kernels() -> None:
    cpu = cpu_model()
    assert cpu.endswith(f"PyTorch {torch.backends.cpu.get_cpu_capability()})")
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():  # the first processor's name, then its family, model and stepping
        first = cpuinfo.read_text().split("\n\n")[0]
        fields = dict(line.split(":", 1) for line in first.splitlines() if ":" in line)
        fields = {key.strip(): value.strip() for key, value in fields.items()}
        assert cpu.startswith(fields.get("model name", ""))
        for key in ("cpu family", "model", "stepping"):
            if key in fields:
                assert f"{key.split()[-1]} {fields[key]}" in cpu


def test_a_report_of_runs_that_did_not_record_their_cpu_does_not_claim_this_one(
    finished_sweep: Path, tmp_path: Path
) -> None:
    sweep = tmp_path / "sweep"
    shutil.copytree(finished_sweep, sweep, ignore=shutil.ignore_patterns("*.png", "*.pt"))
    paths = list(sweep.rglob("summary.json"))
    for path in paths:
        summary = json.loads(path.read_text())
        del summary["cpu"]
        path.write_text(json.dumps(summary))
    report = write_report(sweep).read_text()
    assert f"Report written on: {cpu_model()}, " in report
    assert f"Finished runs made on: not recorded ({len(paths)}, runs older than" in report


def test_a_resumed_sweep_finishes_the_cells_it_had_begun_first() -> None:
    jobs, pd_rows = GRIDS["teleop"].jobs(), GRIDS["teleop"].pd_rows
    done = {
        *(f"sac/teleop-90-130/seed-{seed}" for seed in range(4)),
        "asac/teleop-90-130/seed-0",
        *(job.name for job in jobs if job.steps is None and job.name.endswith("seed-0")),
    }
    pending = [job for job in jobs if job.name not in done]
    order = [pack[0].name for pack in pack_jobs(in_grid_order(pending, jobs), 2, 1)]
    rows = [f"{row}/teleop-90-130/seed-{seed}" for seed in range(1, 5) for row, _ in pd_rows]
    assert order[: len(rows)] == rows  # the column's classical rows of the other seeds first
    assert order[len(rows) : len(rows) + 6] == [
        "sac/teleop-90-130/seed-4",
        *(f"asac/teleop-90-130/seed-{seed}" for seed in range(1, 5)),
        "pmdc/teleop-90-130/seed-0",
    ]


def test_a_column_runs_every_seed_of_its_classical_rows_before_its_learned_cells() -> None:
    grid = GRIDS["teleop"]
    order = [job.name for job in in_grid_order(grid.jobs(), grid.jobs())]
    for delay in grid.delays:
        column = [index for index, name in enumerate(order) if f"/{delay}/" in name]
        rows = [order[i] for i in column[: len(grid.pd_rows) * grid.seeds]]
        assert {name.split("/")[0] for name in rows} == {row for row, _ in grid.pd_rows}
        assert {name.split("/")[2] for name in rows} == {f"seed-{s}" for s in range(grid.seeds)}
        assert column == list(range(column[0], column[-1] + 1))  # a column is contiguous


def test_the_report_of_a_sweep_with_no_finished_run_says_so(tmp_path: Path) -> None:
    prepare(tiny(), tmp_path)
    report = write_report(tmp_path).read_text()
    assert f"Report written on: {cpu_model()}, " in report and "No run has finished yet." in report
