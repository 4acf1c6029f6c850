"""What a kill, a full disk or a damaged file does to a run, a sweep and a report."""

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from pmdc.cli import main
from pmdc.experiments.report import collect, write_report
from pmdc.experiments.rundir import atomic_write_text, exclusive
from pmdc.experiments.sweep import run_sweep
from pmdc.experiments.train import RunConfig, train
from pmdc.learning.dynamics import DynamicsConfig, EnsembleDivergence
from tests.experiments.sweeps import POINT_MASS, reproduce_command, tiny


def quick(**overrides: object) -> RunConfig:
    settings = {
        "method": "sac",
        "env_id": POINT_MASS,
        "delay": "paper-90-130",
        "preset": "quick",
        "steps": 300,
        "checkpoint_every": 100,
        "eval_episodes": 1,
    }
    return RunConfig(**{**settings, **overrides})  # type: ignore[arg-type]


def _descendants(pid: int) -> set[int]:
    """Every process below ``pid`` (Linux)."""
    parents: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            parents[int(stat.parent.name)] = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError):
            continue
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def test_a_killed_sweep_leaves_no_process_behind(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    process = subprocess.Popen(reproduce_command(out, steps=20_000, workers=1))
    deadline = time.monotonic() + 60
    while not list(out.glob("sac/*/seed-0/metrics.csv")):
        assert time.monotonic() < deadline, "the sweep never started training"
        time.sleep(0.2)
    workers = _descendants(process.pid)
    assert workers  # the forkserver and the worker training
    process.kill()  # SIGKILL: nothing of the sweep's own code runs
    process.wait()
    deadline = time.monotonic() + 10
    while alive := [pid for pid in workers if Path(f"/proc/{pid}").exists()]:
        assert time.monotonic() < deadline, f"processes {alive} outlived the killed sweep"
        time.sleep(0.1)


def test_a_run_directory_has_one_trainer(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    with exclusive(run):
        with pytest.raises(
            ValueError, match=rf"is being trained by another process \(pid {os.getpid()}"
        ):
            train(quick(), run, progress=False)
    assert not (run / "config.json").exists()  # refused before writing
    train(quick(steps=100), run, progress=False)  # free again once the holder is gone


def test_a_second_trainer_from_another_command_is_refused(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    holder = subprocess.Popen(
        [
            sys.executable, "-c",
            "import sys, time; from pmdc.experiments.rundir import exclusive\n"
            f"with exclusive({str(run)!r}):\n    print('held', flush=True); time.sleep(60)",
        ],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "held\n"
        with pytest.raises(ValueError, match=rf"another process \(pid {holder.pid}: -c\)"):
            train(quick(), run, progress=False)
    finally:
        holder.kill()
        holder.wait()


def _finished_run(tmp_path: Path) -> Path:
    run = tmp_path / "run"
    train(quick(), run, progress=False)
    return run


def test_resume_refuses_metrics_that_disagree_with_the_checkpoint(tmp_path: Path) -> None:
    run = tmp_path / "run"
    train(quick(steps=300), run, progress=False)
    (run / "summary.json").unlink()  # as if killed after its last checkpoint
    metrics = run / "metrics.csv"
    lines = metrics.read_bytes().splitlines(keepends=True)
    metrics.write_bytes(b"".join(lines[:2]))  # rows lost
    with pytest.raises(ValueError, match=r"metrics\.csv' holds 1 episodes, where the checkpoint"):
        train(quick(steps=600), run, resume=True, progress=False)
    metrics.write_bytes(lines[0] + b"garbage,here\n" + b"".join(lines[2:]))
    with pytest.raises(ValueError, match=r"metrics\.csv' line 2 is damaged"):
        train(quick(steps=600), run, resume=True, progress=False)
    metrics.write_bytes(b"".join(lines))
    train(quick(steps=600), run, resume=True, progress=False)  # whole again: it resumes
    text = metrics.read_bytes()
    assert text.count(b"\r\n") == text.count(b"\n")  # one line end throughout, after a resume


def test_resuming_a_finished_run_changes_nothing(tmp_path: Path) -> None:
    run = _finished_run(tmp_path)
    files = {path: path.read_bytes() for path in run.rglob("*") if path.is_file()}
    summary = train(quick(steps=100), run, resume=True, progress=False)
    assert summary == json.loads((run / "summary.json").read_text())
    assert {path: path.read_bytes() for path in files} == files  # no re-evaluation, same config


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (b"", r"latest\.pt' cannot be read"),
        (b"PK\x03\x04truncated", r"latest\.pt' cannot be read"),
        (None, r"latest\.pt' is not a pmdc checkpoint \(it lacks agent"),
    ],
)
def test_a_damaged_checkpoint_is_one_line_naming_it(
    tmp_path: Path, damage: bytes | None, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _finished_run(tmp_path)
    (run / "summary.json").unlink()
    checkpoint = run / "checkpoints" / "latest.pt"
    if damage is None:
        torch.save({"something": "else"}, checkpoint)
    else:
        checkpoint.write_bytes(damage)
    argv = ["train", "--method", "sac", "--env", POINT_MASS, "--delay", "paper-90-130"]
    argv += ["--preset", "quick", "--steps", "300", "--checkpoint-every", "100"]
    argv += ["--eval-episodes", "1", "--out", str(run), "--resume"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "start the run over" in err
    assert re.search(message, err)


def test_a_failed_checkpoint_write_is_one_line_and_leaves_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def full_disk(state: object, path: object) -> None:
        Path(str(path)).write_bytes(b"partial")
        raise RuntimeError("PytorchStreamWriter failed writing file data/0: file write failed")

    monkeypatch.setattr(torch, "save", full_disk)
    run = tmp_path / "run"
    with pytest.raises(OSError, match=r"could not write the checkpoint .*latest\.pt' \(Pytorch"):
        train(quick(), run, progress=False)
    assert not list(run.rglob("*.tmp"))
    assert not (run / "summary.json").exists()


def test_a_refused_reproduce_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    out.mkdir()
    grid = tiny(seeds=1)
    record = {"grid": grid.as_dict(), "seeds": 1}
    (out / "sweep.json").write_text(json.dumps(record))
    import fcntl

    with (out / ".lock").open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)  # another sweep holds it
        with pytest.raises(ValueError, match="in use by another pmdc reproduce"):
            run_sweep(grid, out, seeds=3)
    assert json.loads((out / "sweep.json").read_text()) == record


def _sweep_with_runs(tmp_path: Path) -> Path:
    out = tmp_path / "sweep"
    grid = tiny(seeds=1, methods=("sac",), delays=("paper-90-130",), steps=200)
    assert {o.status for o in run_sweep(grid, out, workers=2)} == {"done"}
    return out


@pytest.mark.parametrize(
    ("file", "content", "problem"),
    [
        ("metrics.csv", None, "metrics.csv cannot be read (FileNotFoundError)"),
        ("metrics.csv", b"", "metrics.csv does not start with its header"),
        ("metrics.csv", "truncate", "metrics.csv holds 2 episodes, summary.json says"),
        ("metrics.csv", "garbage", "metrics.csv line 3 is damaged"),
        ("summary.json", b"{}", "summary.json lacks steps, wall_time"),
        ("summary.json", b"\xff\xfe", "is not a text (UTF-8) JSON file"),
        ("evaluation.npz", "truncate", "evaluation.npz cannot be read"),
    ],
)
def test_the_report_lists_every_run_it_cannot_read(
    tmp_path: Path, file: str, content: bytes | str | None, problem: str
) -> None:
    out = _sweep_with_runs(tmp_path)
    path = out / "sac/paper-90-130/seed-0" / file
    data = path.read_bytes()
    if content is None:
        path.unlink()
    elif content == "truncate":
        lines = data.splitlines(keepends=True)
        path.write_bytes(b"".join(lines[:3]) if file.endswith(".csv") else data[: len(data) // 2])
    elif content == "garbage":
        lines = data.splitlines(keepends=True)
        path.write_bytes(b"".join([*lines[:2], b"not a row\r\n", *lines[3:]]))
    else:
        path.write_bytes(content)
    _, _, runs = collect(out)
    damaged = [run for run in runs if run.status == "damaged"]
    assert [run.directory for run in damaged] == [path.parent]
    assert problem in damaged[0].problem
    report = write_report(out).read_text()
    listed = report.split("`sac/paper-90-130/seed-0`: damaged: ")[1].split("\n")[0]
    assert problem in listed and listed.endswith("rerun `pmdc reproduce` to train it again")
    assert "| SAC | no run finished |" in report  # its cell is empty, not averaged around it


def test_report_update_keeps_the_files_permissions(tmp_path: Path) -> None:
    target = tmp_path / "README.md"
    target.write_text("old\n")
    target.chmod(0o600)
    atomic_write_text(target, "new\n")
    assert target.read_text() == "new\n" and target.stat().st_mode & 0o777 == 0o600


def test_a_diverging_ensemble_stops_with_a_message_naming_it(tmp_path: Path) -> None:
    import pmdc

    env = pmdc.make_env(
        POINT_MASS,
        delay="paper-90-130",
        method="pmdc",
        seed=0,
        pmdc_kwargs={
            "dynamics_config": DynamicsConfig(
                learning_rate=1.0, learning_starts=200, buffer_size=1_000
            )
        },
    )
    rng = np.random.default_rng(0)
    with pytest.raises(EnsembleDivergence, match=r"learning_rate \(now 1\)") as caught:
        for episode in range(40):
            env.reset(seed=episode)
            done = False
            while not done:
                *_, terminated, truncated, info = env.step(rng.uniform(-1, 1, size=2))
                assert np.isfinite(info.get("ensemble_variance", 0.0))
                done = terminated or truncated
    assert "standard deviations from the transitions in its buffer" in str(caught.value)


def test_a_temporary_left_by_a_killed_write_is_removed_by_the_next_trainer(
    tmp_path: Path,
) -> None:
    run = tmp_path / "run"
    train(quick(steps=100), run, progress=False)
    (run / "summary.json").unlink()
    stale = run / "checkpoints" / "latest.pt.tmp"
    stale.write_bytes(b"cut short by kill -9")
    train(quick(steps=200), run, resume=True, progress=False)
    assert not list(run.rglob("*.tmp"))


def test_a_run_that_cannot_be_built_writes_nothing(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="needs a constant, lossless action delay"):
        quick(method="pmdc", delay="action=8-12 observation=1")
    run = tmp_path / "run"
    with pytest.raises((ValueError, FileNotFoundError)):
        train(quick().overridden(["env.operator=/no/such.csv"]), run, progress=False)
    assert not run.exists()


def test_a_finished_run_without_its_checkpoint_is_not_extended(tmp_path: Path) -> None:
    run = _finished_run(tmp_path)
    (run / "checkpoints" / "latest.pt").unlink()  # as `make results` leaves a run
    files = {path: path.read_bytes() for path in run.rglob("*") if path.is_file()}
    with pytest.raises(ValueError, match="has no checkpoint to go on from to 600"):
        train(quick(steps=600), run, resume=True, progress=False)
    assert {path: path.read_bytes() for path in files} == files
