import csv
import json
from pathlib import Path

import pytest

import pmdc
from pmdc.cli import main
from pmdc.experiments.train import RunConfig, train

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


def quick(**overrides: object) -> RunConfig:
    settings = {
        "env_id": POINT_MASS,
        "delay": "paper-90-130",
        "preset": "quick",
        "steps": 600,
        "checkpoint_every": 300,
        "eval_episodes": 2,
    }
    return RunConfig(**{**settings, **overrides})  # type: ignore[arg-type]


def rows(path: Path) -> list[dict[str, str]]:
    with (path / "metrics.csv").open() as file:
        return [{k: v for k, v in row.items() if k != "wall_time"} for row in csv.DictReader(file)]


# forecast-residual trains on the teleop layout: tests/experiments/test_residual.py.
@pytest.mark.parametrize("method", [m for m in pmdc.METHODS if m != "forecast-residual"])
def test_each_method_trains_and_writes_its_run_directory(tmp_path: Path, method: str) -> None:
    summary = train(quick(method=method), tmp_path / method, progress=False)
    run = tmp_path / method
    assert json.loads((run / "config.json").read_text())["method"] == method
    assert (run / "checkpoints" / "latest.pt").is_file()
    assert any((run / "tensorboard").iterdir())
    assert summary["steps"] >= 600 and summary["eval_episodes"] == 2
    assert json.loads((run / "summary.json").read_text())["eval_reward_mean"] < 0
    metrics = rows(run)
    assert int(metrics[-1]["env_steps"]) == summary["steps"]
    assert all(float(row["mean_tracking_error"]) > 0 for row in metrics)
    if method.startswith("pmdc"):
        assert all(int(row["model_evaluations"]) > 0 for row in metrics)


@pytest.mark.parametrize("method", ["pmdc", "pmdc-absp", "bpql"])
def test_resuming_gives_the_same_metrics_as_training_straight(tmp_path: Path, method: str) -> None:
    # 1,200 steps: past SAC's learning_starts (500) and the ensemble's (1,000 transitions).
    straight = tmp_path / "straight"
    train(quick(method=method, steps=1200, checkpoint_every=600), straight, progress=False)
    resumed = tmp_path / "resumed"
    train(quick(method=method, steps=600, checkpoint_every=600), resumed, progress=False)
    train(
        quick(method=method, steps=1200, checkpoint_every=600), resumed, resume=True, progress=False
    )
    assert rows(resumed) == rows(straight)
    first = json.loads((straight / "summary.json").read_text())
    second = json.loads((resumed / "summary.json").read_text())
    assert first["eval_reward_mean"] == second["eval_reward_mean"]


def test_a_run_stopped_in_its_final_evaluation_evaluates_on_resume(tmp_path: Path) -> None:
    run = tmp_path / "run"
    first = train(quick(steps=300), run, progress=False)
    (run / "summary.json").unlink()  # as if killed after the final checkpoint, evaluating
    before = rows(run)
    again = train(quick(steps=300), run, resume=True, progress=False)
    assert again["eval_reward_mean"] == first["eval_reward_mean"]
    assert again["steps"] == first["steps"] and rows(run) == before  # no step trained again


def test_a_run_stopped_past_its_steps_is_refused_on_resume(tmp_path: Path) -> None:
    run = tmp_path / "run"
    train(quick(steps=600, checkpoint_every=300), run, progress=False)
    (run / "summary.json").unlink()  # as if stopped while going on to 600 from 300
    with pytest.raises(ValueError, match=r"has trained 6\d\d steps, past the 300 asked for"):
        train(quick(steps=300, checkpoint_every=300), run, resume=True, progress=False)
    assert not (run / "summary.json").exists()


def test_a_directory_with_another_run_is_refused(tmp_path: Path) -> None:
    train(quick(steps=100, checkpoint_every=100), tmp_path, progress=False)
    with pytest.raises(ValueError, match="already holds a run; pass resume=True"):
        train(quick(steps=100), tmp_path, progress=False)
    with pytest.raises(ValueError, match="configuration: method was 'pmdc', now 'asac'"):
        train(quick(steps=100, method="asac"), tmp_path, resume=True, progress=False)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="exists and is not a pmdc run directory"):
        train(quick(), tmp_path / "other", progress=False)
    with pytest.raises(ValueError, match=r"notes\.txt' is a file, not a run directory"):
        train(quick(), tmp_path / "other" / "notes.txt", progress=False)
    (tmp_path / "config.json").write_text("{")
    with pytest.raises(ValueError, match=r"config\.json' is not valid JSON"):
        train(quick(steps=100), tmp_path, resume=True, progress=False)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"method": "ppo"}, "method must be one of"),
        ({"delay": "paper-1-2"}, "'paper-1-2' is neither a preset"),
        ({"steps": 0}, "steps must be an integer >= 1, got 0"),
        ({"seed": -1}, r"seed must be an integer in \[0, 4294967295\], got -1"),
        ({"preset": "huge"}, "preset must be one of"),
        ({"action_history": "sent"}, r"action_history must be one of \['actions', 'packets'\]"),
    ],
)
def test_bad_configurations_are_refused(overrides: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        quick(**overrides)


def test_the_cli_trains_and_reports(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = [
        "train",
        "--method",
        "sac",
        "--env",
        POINT_MASS,
        "--delay",
        "none",
        "--preset",
        "quick",
        "--steps",
        "120",
        "--eval-episodes",
        "1",
        "--out",
        str(tmp_path / "run"),
    ]
    assert main(argv) == 0
    assert "deterministic evaluation over 1 episodes" in capsys.readouterr().out
    assert main([*argv[:-2], "--steps", "-5", "--out", str(tmp_path / "bad")]) == 2
    assert "steps must be an integer >= 1, got -5" in capsys.readouterr().err
    assert main([*argv[:-2], "--out", str(tmp_path / "fresh"), "--resume"]) == 0
    assert f"no checkpoint in {tmp_path / 'fresh'}; starting from step 0" in capsys.readouterr().err


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (Linux)."""
    children = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            children.append(int(stat.parent.name))
    return children


@pytest.mark.parametrize(
    ("signal_name", "parallel"),
    [("SIGINT", False), ("SIGKILL", False), ("SIGINT", True), ("SIGKILL", True)],
)
def test_an_interrupted_run_leaves_a_directory_that_resumes(
    tmp_path: Path, signal_name: str, parallel: bool
) -> None:
    import signal
    import subprocess
    import sys
    import time

    run = tmp_path / "run"
    argv = [
        sys.executable,
        "-m",
        "pmdc.cli",
        "train",
        "--method",
        "sac",
        "--env",
        POINT_MASS,
        "--delay",
        "paper-90-130",
        "--preset",
        "quick",
        "--steps",
        "100000",
        "--checkpoint-every",
        "200",
        "--eval-episodes",
        "1",
        "--out",
        str(run),
        *(["--parallel-env"] if parallel else []),
    ]
    # As from a terminal: a runner started in the background (`cmd &` in a script) ignores
    # SIGINT, and a child would inherit that.
    process = subprocess.Popen(
        argv,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 60
        while not (run / "checkpoints" / "latest.pt").exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(1.0)
        children = _children(process.pid)
        assert bool(children) == parallel  # the environment's process (and spawn's tracker)
        process.send_signal(getattr(signal, signal_name))
        _, err = process.communicate(timeout=60)
    finally:  # a failed check must not leave a 100,000-step run behind
        if process.poll() is None:
            process.kill()
            process.communicate()
    if signal_name == "SIGINT":
        assert process.returncode == 130 and "continue with --resume" in err
        assert "Traceback" not in err
    deadline = time.monotonic() + 10  # after SIGKILL, the environment's process sees EOF
    while any(Path(f"/proc/{child}").exists() for child in children):
        assert time.monotonic() < deadline, "the environment's process outlived the run"
        time.sleep(0.1)
    assert not (run / "summary.json").exists()
    finished = rows(run)  # readable, whole rows only
    assert finished and [int(r["episode"]) for r in finished] == list(range(len(finished)))
    summary = train(
        quick(
            method="sac",
            steps=int(finished[-1]["env_steps"]) + 300,
            checkpoint_every=200,
            eval_episodes=1,
            parallel_env=parallel,
        ),
        run,
        resume=True,
        progress=False,
    )
    resumed = rows(run)
    assert [int(r["episode"]) for r in resumed] == list(range(len(resumed)))
    assert summary["steps"] >= int(finished[-1]["env_steps"])


@pytest.mark.parametrize("method", ["bpql", "conservative-bpql"])
def test_a_packet_history_run_trains_and_loads_with_its_view(tmp_path: Path, method: str) -> None:
    buffer = ["env.controller=buffer"] if method == "bpql" else []
    teleop = ["env.command=gains+setpoint", "run.delay=teleop-90-130"]
    config = quick(method=method, steps=200).overridden(
        [*buffer, *teleop, "run.action_history=packets"]
    )
    train(config, tmp_path / method, progress=False)
    run = pmdc.load_run(tmp_path / method)
    env = run.make_env()
    assert run.config.action_history == "packets"
    assert env.observation_space.shape == (run.agent.obs_dim,)
    assert type(env.env.env).__name__ == "PacketHistoryObservation"  # under ages and hindsight
    env.close()


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"method": "sac"}, "action_history 'packets' is for methods"),
        ({"delay": "paper-90-130"}, "action_history 'packets' is for methods"),
    ],
)
def test_a_packet_history_the_view_lacks_is_refused_before_any_work(
    tmp_path: Path, overrides: dict, message: str
) -> None:
    config = quick(**{"delay": "teleop-90-130", "action_history": "packets", **overrides})
    with pytest.raises(ValueError, match=message):
        train(config, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_bpql_in_the_environments_own_process_is_refused(tmp_path: Path) -> None:
    # That process does not send back the true transitions BPQL's critic learns from.
    config = quick(method="bpql", parallel_env=True)
    with pytest.raises(ValueError, match="parallel_env must be False for method 'bpql'"):
        train(config, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()
