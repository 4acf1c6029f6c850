"""``pmdc.load_run`` and ``pmdc eval --run``: a trained policy under any delay or system."""

from pathlib import Path

import numpy as np
import pytest

import pmdc
from pmdc.cli import main
from pmdc.experiments.evaluation import evaluate
from pmdc.experiments.rundir import EVALUATION
from pmdc.experiments.train import RunConfig, train

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("runs") / "pmdc"
    config = RunConfig(
        method="pmdc", env_id=POINT_MASS, preset="quick", delay="paper-90-130", steps=1200,
        checkpoint_every=600, eval_episodes=2,
    ).overridden(["pmdc.train_every=2"])  # fmt: skip
    train(config, run, progress=False)
    return run


def test_a_run_loads_in_one_call_and_reproduces_its_evaluation(trained: Path) -> None:
    run = pmdc.load_run(trained)
    assert run.config.method == "pmdc" and run.config.pmdc.train_every == 2
    assert run.summary is not None and run.dynamics is not None
    env = run.make_env()
    assert env.model.gradient_steps == run.dynamics["gradient_steps"]  # type: ignore[attr-defined]
    again = evaluate(env, run.policy, run.config.eval_episodes, run.config.seed)
    np.testing.assert_array_equal(again.rewards, np.load(trained / EVALUATION)["rewards"])


def test_a_policy_is_evaluated_under_another_delay(
    trained: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["eval", "--env", POINT_MASS, "--run", str(trained), "--episodes", "2"]
    assert main(argv) == 0
    own = capsys.readouterr().out
    assert own.startswith("paper-90-130: ") and "pmdc trained under paper-90-130" in own
    assert main([*argv, "--delay", "paper-250-290", "--observation-loss", "0.1"]) == 0
    other = capsys.readouterr().out
    assert other.startswith("action=24 observation=1-5 observation_loss=0.1: ")
    assert "operator success" in other and "mean gains applied over all steps" in other


def test_a_view_of_another_size_is_refused(tmp_path: Path) -> None:
    run = tmp_path / "asac"
    config = RunConfig(
        method="asac", env_id=POINT_MASS, preset="quick", delay="paper-90-130", steps=100,
        eval_episodes=1,
    )  # fmt: skip
    train(config, run, progress=False)
    with pytest.raises(ValueError, match="reads 39 inputs, but asac's view under 'paper-250-290'"):
        pmdc.load_run(run).make_env(delay="paper-250-290")


def test_what_is_not_a_run_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ValueError, match=r"has no config\.json"):
        pmdc.load_run(tmp_path)
    assert main(["eval", "--kp", "10"]) == 2
    assert "eval needs --kp and --kd (a fixed-gain PD) or --run DIR" in capsys.readouterr().err
