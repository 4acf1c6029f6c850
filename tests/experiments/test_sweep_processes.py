"""Sweeps as processes: killed, terminated, or on Ray, against the local backend."""

import json
import os
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import pytest

from pmdc.experiments import extension
from pmdc.experiments.report import collect, write_report
from pmdc.experiments.sweep import run_sweep
from tests.experiments.sweeps import reproduce_command, run_files, tiny


def test_a_killed_sweep_loses_no_finished_run(tmp_path: Path) -> None:
    out = tmp_path / "killed"
    command = reproduce_command(out, steps=400, workers=1)
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 300  # a guard against a hang, generous for a loaded machine
    while len(list(out.glob("*/*/*/summary.json"))) < 5:  # the three PD rows and two runs
        assert time.monotonic() < deadline and process.poll() is None
        time.sleep(0.1)
    process.send_signal(signal.SIGKILL)  # the harshest: no handler runs in the sweep
    process.wait()
    time.sleep(3.0)  # the orphaned worker notices within a second that its parent is gone
    sizes = {path: path.stat().st_size for path in out.rglob("*") if path.is_file()}
    time.sleep(2.0)
    assert {path: path.stat().st_size for path in out.rglob("*") if path.is_file()} == sizes
    finished = {path: path.read_text() for path in out.glob("*/*/*/summary.json")}
    assert len(finished) >= 5

    rerun = subprocess.run(command[:-1], capture_output=True, text=True, check=True)
    skipped = [line for line in rerun.stdout.splitlines() if line.strip().startswith("skipped")]
    assert len(skipped) == len(finished)
    for path, text in finished.items():
        assert path.read_text() == text  # not recomputed
    _, _, runs = collect(out)
    assert all(run.status == "finished" for run in runs)
    assert "Not in the tables" not in write_report(out).read_text()


def test_a_terminated_sweep_stops_its_workers(tmp_path: Path) -> None:
    out = tmp_path / "terminated"
    command = reproduce_command(out, steps=2000, workers=2)
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300  # a guard against a hang, generous for a loaded machine
    while not list(out.glob("sac/*/*/metrics.csv")):
        assert time.monotonic() < deadline and process.poll() is None
        time.sleep(0.1)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == 143  # 128 + SIGTERM, as the shell reports it
    assert "rerun the same command to continue" in stderr
    sizes = {path: path.stat().st_size for path in out.rglob("*") if path.is_file()}
    time.sleep(2.0)  # a worker still alive would go on writing its metrics
    assert {path: path.stat().st_size for path in out.rglob("*") if path.is_file()} == sizes


def test_the_ray_backend_writes_what_the_local_one_does(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ray = pytest.importorskip("ray")
    # Every learned cell's curve "still falls": both backends extend them as their runs end.
    monkeypatch.setattr(extension, "still_falls", lambda curve: True)
    grid = tiny(seeds=1, delays=("paper-90-130",), methods=("sac", "pmdc"), extend_steps=1200)
    told: dict[str, list[str]] = {"local": [], "ray": []}
    run_sweep(grid, tmp_path / "local", workers=2, on_extend=told["local"].append)
    temporary = tempfile.mkdtemp(prefix="ray", dir="/tmp")  # Ray's socket paths must be short
    old_home = os.environ.get("HOME")
    os.environ["HOME"] = temporary
    try:
        ray.init(num_cpus=2, include_dashboard=False, _temp_dir=temporary, log_to_driver=False)
        outcomes = run_sweep(grid, tmp_path / "ray", backend="ray", on_extend=told["ray"].append)
    finally:
        ray.shutdown()
        if old_home is not None:
            os.environ["HOME"] = old_home
    assert {outcome.status for outcome in outcomes} == {"done"}
    local, remote = run_files(tmp_path / "local"), run_files(tmp_path / "ray")
    assert local == remote and len(local) == 3 + 3 * 4  # PD: no metrics.csv
    learned = ["pmdc/paper-90-130", "sac/none", "sac/paper-90-130"]  # the quick grid's cells
    assert sorted(told["ray"]) == sorted(told["local"]) == learned
    for cell in learned:
        summary = json.loads((tmp_path / f"ray/{cell}/seed-0/summary.json").read_text())
        assert summary["steps"] >= 1200
