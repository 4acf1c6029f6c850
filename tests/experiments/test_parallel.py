import json
import multiprocessing
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import pmdc
from pmdc.experiments.parallel import EnvProcess, on_env
from pmdc.experiments.train import train
from tests.experiments.test_train import POINT_MASS, quick, rows


def _raise_value_error(env: Any, text: str) -> None:
    raise ValueError(text)


def _observation_size(env: Any) -> int:
    return int(env.observation_space.shape[0])


def test_an_env_process_steps_like_the_local_environment() -> None:
    local = pmdc.make_env(POINT_MASS, delay="paper-90-130", method="pmdc", seed=3)
    remote = EnvProcess(POINT_MASS, delay="paper-90-130", method="pmdc", seed=3)
    try:
        assert remote.observation_space == local.observation_space
        assert remote.learn is True
        actions = np.random.default_rng(0).uniform(-1, 1, size=(60, 2))
        for env_seed in (3, 4):
            expected, _ = local.reset(seed=env_seed)
            observed, _ = remote.reset(seed=env_seed)
            np.testing.assert_array_equal(observed, expected)
            for action in actions:
                expected, reward, terminated, truncated, info = local.step(action)
                remote.step_async(action)
                observed, remote_reward, *_, remote_info = remote.step_wait()
                np.testing.assert_array_equal(observed, expected)
                assert remote_reward == reward
                assert remote_info["model_evaluations"] == info["model_evaluations"]
                if terminated or truncated:
                    break
        assert on_env(remote, _observation_size) == on_env(local, _observation_size)
    finally:
        remote.close()
        local.close()
    remote.close()  # closing twice is harmless


def test_an_env_process_raises_its_errors_and_refuses_misuse() -> None:
    env = EnvProcess(POINT_MASS, method="sac", seed=0)
    try:
        assert env.learn is None  # only the PMDC views have the switch
        with pytest.raises(ValueError, match="from the environment"):
            env.call(_raise_value_error, "from the environment")
        with pytest.raises(RuntimeError, match="no step is in flight"):
            env.step_wait()
        env.reset(seed=0)
        env.step_async(env.action_space.sample())
        with pytest.raises(RuntimeError, match="a step is in flight"):
            env.step_async(env.action_space.sample())
        with pytest.raises(RuntimeError, match="a step is in flight"):
            env.reset(seed=1)
        env.step_wait()
        env.step_async(env.action_space.sample())  # close() collects a step in flight
    finally:
        env.close()
    assert not env._process.is_alive()


def test_a_daemonic_process_is_refused_before_any_work(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setitem(multiprocessing.current_process()._config, "daemon", True)  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match="parallel_env cannot be used in a daemonic process"):
        EnvProcess(POINT_MASS)
    with pytest.raises(ValueError, match="parallel_env cannot be used in a daemonic process"):
        train(quick(parallel_env=True), tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_a_parallel_run_resumes_exactly_and_learns(tmp_path: Path) -> None:
    settings = {"method": "pmdc", "parallel_env": True, "checkpoint_every": 600}
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    summary = train(quick(steps=1200, **settings), straight, progress=False)
    train(quick(steps=600, **settings), resumed, progress=False)
    train(quick(steps=1200, **settings), resumed, resume=True, progress=False)
    assert rows(resumed) == rows(straight)
    assert (
        json.loads((resumed / "summary.json").read_text())["eval_reward_mean"]
        == (summary["eval_reward_mean"])
    )
    assert json.loads((straight / "config.json").read_text())["parallel_env"] is True
    # The overlapped updates differ from the sequential ones only by the replay's newest step.
    sequential = train(quick(steps=1200, method="pmdc", checkpoint_every=600), tmp_path / "seq")
    assert rows(tmp_path / "seq")[:9] == rows(straight)[:9]  # before SAC's first update
    assert summary["eval_reward_mean"] != sequential["eval_reward_mean"]


def test_parallel_env_must_match_on_resume_and_defaults_for_older_runs(tmp_path: Path) -> None:
    train(quick(steps=100, checkpoint_every=100), tmp_path, progress=False)
    with pytest.raises(ValueError, match="parallel_env was False, now True"):
        train(quick(steps=200, parallel_env=True), tmp_path, resume=True, progress=False)
    config = json.loads((tmp_path / "config.json").read_text())
    del config["parallel_env"]  # a run directory written before the setting existed
    (tmp_path / "config.json").write_text(json.dumps(config))
    assert train(quick(steps=200), tmp_path, resume=True, progress=False)["steps"] >= 200
    with pytest.raises(TypeError, match="parallel_env must be True or False, got 1"):
        quick(parallel_env=1)
