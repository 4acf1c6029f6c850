import json
from pathlib import Path

import pytest

from pmdc.cli import main
from pmdc.experiments.grids import GRIDS

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


def test_eval_prints_the_tracking_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["eval", "--env", POINT_MASS, "--kp", "20", "--kd", "2", "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "Kp=20 Kd=2: tracking error 0.0" in out and "over 2 episodes" in out


def test_tune_pd_prints_the_best_gains_on_held_out_seeds(
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = ["tune-pd", "--env", POINT_MASS, "--kp-grid", "5,20", "--kd-grid", "0"]
    assert main([*argv, "--episodes", "1", "--eval-episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "2 fixed-gain PD controllers, best first" in out
    assert "best fixed gains on held-out seeds" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["eval", "--env", POINT_MASS, "--kp", "99", "--kd", "0"], "kp must be in [0, 60]"),
        (
            ["eval", "--env", POINT_MASS, "--kp", "9", "--kd", "0", "--control-period-ms", "3"],
            "control_period_ms must be a multiple of the 2 ms physics step in",
        ),
        (["tune-pd", "--env", POINT_MASS, "--eval-episodes", "0"], "--eval-episodes must be >= 1"),
        (["eval", "--kp", "9", "--kd", "0", "--seed", "-1"], "seed must be an integer in [0, "),
        (
            ["eval", "--kp", "9", "--kd", "0", "--seed", str(2**64)],
            "seed must be an integer in [0, 4294967295], got 18446744073709551616",
        ),
        (
            ["tune-pd", "--env", POINT_MASS, "--seed", str(2**64)],
            "seed must be an integer in [0, 4294967295]",
        ),
        (
            ["eval", "--kp", "9", "--kd", "0", "--control-period-ms", "2e8"],
            "in [2, 1000] ms, got 200000000.0",
        ),
        (
            ["delays", "--control-period-ms", "3"],
            "control_period_ms must be a multiple of the 2 ms physics step in",
        ),
    ],
)
def test_bad_input_exits_with_a_one_line_error(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_unknown_environment_is_refused_by_the_parser() -> None:
    with pytest.raises(SystemExit):
        main(["eval", "--env", "CartPole-v1", "--kp", "1", "--kd", "0"])


def test_delays_lists_the_presets_in_steps_and_milliseconds(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["delays", "--control-period-ms", "40"]) == 0
    out = capsys.readouterr().out
    assert "paper-90-130: action 8 + observation 1-5 steps = 360-520 ms at 40 ms/step" in out


def test_eval_under_a_delay_preset(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["eval", "--env", POINT_MASS, "--kp", "50", "--kd", "0", "--episodes", "2"]
    assert main([*argv, "--delay", "paper-250-290"]) == 0
    delayed = capsys.readouterr().out
    assert main(argv) == 0
    direct = capsys.readouterr().out
    assert "paper-250-290: action 24 steps (960 ms)" in delayed

    def error(out: str) -> float:
        return float(out.split("tracking error ")[1].split(" ")[0])

    # The gains sent take 24 steps to arrive; until then the remote site runs mid-range gains.
    assert error(delayed) > error(direct)


def test_reproduce_and_report_refuse_bad_input_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["report", str(tmp_path)]) == 2
    assert "is not a sweep directory (no sweep.json)" in capsys.readouterr().err
    for record in ('{"grid": {}}', '{"grid": {}, "seeds": true}', '{"grid": {}, "seeds": 0}'):
        (tmp_path / "sweep.json").write_text(record)
        assert main(["report", str(tmp_path)]) == 2
        assert "sweep.json' is not a sweep record" in capsys.readouterr().err
    for grid in ('{"overrides": []}', '{"overrides": {"sac": 5}}'):
        (tmp_path / "sweep.json").write_text(f'{{"grid": {grid}, "seeds": 1}}')
        assert main(["report", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "sweep.json' holds a damaged grid: " in err
    (tmp_path / "sweep.json").unlink()
    argv = ["reproduce", "--grid", "quick", "--out", str(tmp_path / "sweep")]
    assert main([*argv, "--steps", "0"]) == 2
    assert "steps must be an integer >= 1, got 0" in capsys.readouterr().err
    assert main([*argv, "--address", "ray://head:10001"]) == 2
    assert "address is for the ray backend only" in capsys.readouterr().err
    assert main([*argv, "--seeds", "1000000000"]) == 2
    assert "seeds must be an integer in [1, 1000], got 1000000000" in capsys.readouterr().err
    assert not (tmp_path / "sweep").exists()
    assert main(["reproduce", "--grid", "quick", "--out", ""]) == 2
    assert "out must name a directory, got ''" in capsys.readouterr().err
    assert main(["reproduce", "--grid", "huge", "--out", str(tmp_path)]) == 2
    expected = f"grid must be one of {list(GRIDS)} or a .toml grid file"
    assert expected in capsys.readouterr().err


def test_train_refuses_out_of_range_numbers_before_writing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["train", "--env", POINT_MASS, "--preset", "quick", "--steps", "50"]
    assert main([*argv, "--seed", str(2**64), "--out", str(tmp_path / "run")]) == 2
    assert "seed must be an integer in [0, 4294967295]" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
    before = set(Path.cwd().iterdir())
    assert main([*argv, "--out", ""]) == 2
    assert "out must name a directory, got ''" in capsys.readouterr().err
    assert set(Path.cwd().iterdir()) == before


def test_delays_explains_a_specification(capsys: pytest.CaptureFixture[str]) -> None:
    spec = "action=320ms observation=40ms-200ms observation_loss=0.05"
    assert main(["delays", spec, "--control-period-ms", "20"]) == 0
    assert capsys.readouterr().out == (
        f"{spec}: action 16 steps (320 ms) + observation 2-10 steps (40-200 ms), "
        "observation loss 5% at 20 ms/step\n"
    )
    assert main(["delays", "action=30ms observation=0"]) == 2
    assert "must be a whole number of 40 ms control periods" in capsys.readouterr().err
    assert main(["delays", "action=fast"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "action delay must be steps (24), milliseconds" in err


def test_eval_takes_the_delay_flags(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["eval", "--env", POINT_MASS, "--kp", "50", "--kd", "0", "--episodes", "1"]
    assert main([*argv, "--delay", "paper-250-290", "--observation-loss", "0.05"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("action=24 observation=1-5 observation_loss=0.05: action 24 steps")
    assert main([*argv, "--action-delay", "8", "--observation-delay", "1-5"]) == 0
    assert capsys.readouterr().out.startswith("paper-90-130: ")  # the same as the preset
    assert main([*argv, "--observation-loss", "1.5"]) == 2
    assert "observation_loss must be a probability in [0, 1), got 1.5" in capsys.readouterr().err


def test_the_issue_s_example_command_trains(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [
        "train", "--method", "pmdc-absp", "--env", POINT_MASS, "--preset", "quick",
        "--action-delay", "320ms", "--observation-delay", "40ms-200ms",
        "--observation-loss", "0.05", "--set", "env.control_period_ms=20", "--steps", "300",
        "--eval-episodes", "1", "--out", str(tmp_path / "x"),
    ]  # fmt: skip
    assert main(argv) == 0
    config = json.loads((tmp_path / "x" / "config.json").read_text())
    assert config["delay"] == "action=320ms observation=40ms-200ms observation_loss=0.05"
    assert config["env"]["control_period_ms"] == 20.0
    assert "pmdc-absp under action=320ms" in capsys.readouterr().out


def test_the_readme_s_three_line_grid_reads(tmp_path: Path) -> None:
    from pmdc.experiments.grids import load_grid

    path = tmp_path / "my.toml"
    path.write_text('base = "quick"\nmethods = ["sac", "pmdc"]\ndelays = ["paper-90-130"]\n')
    grid = load_grid(path)
    assert (grid.name, grid.methods, grid.delays, grid.steps) == (
        "my",
        ("sac", "pmdc"),
        ("paper-90-130",),
        3_000,
    )
    assert len(grid.jobs()) == 2 * (1 + 2 + 1)  # per seed: the PD row, two methods, no delay


def test_eval_runs_a_classical_controller_and_writes_a_video(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    video = tmp_path / "clip.gif"
    argv = ["eval", "--env", POINT_MASS, "--kp", "40", "--kd", "0", "--episodes", "2"]
    argv += ["--delay", "teleop-90-130", "--controller", "buffer", "--operator", "reach"]
    assert main([*argv, "--video", str(video)]) == 0
    out = capsys.readouterr().out
    assert "forward link (command) 8-12 steps" in out
    assert "m against the setpoint held" in out and "remote success" in out
    assert "(91 frames)" in out and video.stat().st_size > 1000
    assert not list(tmp_path.glob("*.tmp"))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["--delay", "teleop-90-130", "--controller", "smith"],
            "controller must be one of ['hold', 'extrapolation', 'buffer', 'buffer+extrapolation']",
        ),
        (["--controller", "buffer"], "controller 'buffer' needs layout='teleop'"),
        (["--operator", "puppet"], "operator must be one of ['scripted', 'human', 'reach']"),
        (["--video", "clip.avi"], "--video must end in one of ['.mp4', '.gif'], got 'clip.avi'"),
        (["--video", "/no/such/folder/clip.mp4"], "the folder '/no/such/folder' does not exist"),
        (
            ["--delay", "action=8-60 layout=teleop", "--controller", "buffer"],
            "would hold every action past the episode's 50 steps",
        ),
    ],
)
def test_eval_refuses_bad_teleoperation_input_in_one_line(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["eval", "--env", POINT_MASS, "--kp", "9", "--kd", "0", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_tune_pd_tunes_a_classical_controller(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["tune-pd", "--env", POINT_MASS, "--kp-grid", "20,60", "--kd-grid", "0"]
    argv += ["--delay", "teleop-wifi", "--controller", "buffer+extrapolation"]
    assert main([*argv, "--episodes", "1", "--eval-episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "forward link (command) 1-3 steps" in out and "remote success" in out
