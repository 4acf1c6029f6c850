"""``--set`` overrides: every section, typed values, clear errors, resume refusal."""

from pathlib import Path

import pytest

from pmdc.experiments.settings import SystemConfig, parse_value, setting_keys
from pmdc.experiments.train import RunConfig, train
from pmdc.learning.dynamics import DynamicsConfig
from pmdc.learning.sac import SACConfig

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


def base() -> RunConfig:
    return RunConfig(method="pmdc", env_id=POINT_MASS, preset="quick", delay="paper-90-130")


def test_each_section_is_overridden() -> None:
    config = base().overridden(
        [
            "run.steps=300",
            "run.eval_episodes=1",
            "env.control_period_ms=20",
            "env.local_velocity=false",
            "sac.learning_starts=100",
            "sac.hidden=32,32",
            "pmdc.train_every=10",
            "pmdc.dynamics.learning_rate=1e-4",
        ]
    )
    assert (config.steps, config.eval_episodes) == (300, 1)
    assert config.env == SystemConfig(control_period_ms=20.0, local_velocity=False)
    assert config.sac.learning_starts == 100 and config.sac.hidden == (32, 32)
    assert config.sac.buffer_size == base().sac.buffer_size  # the rest stays the preset's
    assert config.pmdc.train_every == 10 and config.pmdc.dynamics.learning_rate == 1e-4
    assert config.as_dict()["pmdc"]["dynamics"]["learning_rate"] == 1e-4
    assert base().overridden(["run.preset=paper"]).sac == SACConfig()  # the new preset's


@pytest.mark.parametrize(
    ("assignment", "message"),
    [
        ("sac.learning_start=5", "unknown setting 'sac.learning_start'; valid ones: run.method"),
        ("run.sac=5", "unknown setting 'run.sac'"),
        ("speed=3", "unknown setting 'speed'"),
        ("sac=3", "'sac' is a section"),
        ("sac.learning_starts=1e3x", "sac.learning_starts must be an integer, got '1e3x'"),
        ("sac.tau=fast", "sac.tau must be a number, got 'fast'"),
        ("env.local_velocity=maybe", "env.local_velocity must be true or false, got 'maybe'"),
        ("sac.batch_size=0", "batch_size must be >= 1, got 0"),
        ("env.control_period_ms=3", "control_period_ms must be a multiple of the 2 ms"),
        ("sac.tau", "an override is KEY=VALUE"),
    ],
)
def test_bad_overrides_are_refused(assignment: str, message: str) -> None:
    with pytest.raises(ValueError) as caught:
        base().overridden([assignment])
    assert message in str(caught.value)


def test_the_valid_keys_are_listed() -> None:
    with pytest.raises(ValueError) as caught:
        base().overridden(["nope.x=1"])
    listed = str(caught.value).split("valid ones: ")[1].split(", ")
    assert "run.steps" in listed and "pmdc.dynamics.huber_delta" in listed
    assert [f"env.{key}" for key in setting_keys(SystemConfig())] == [
        key for key in listed if key.startswith("env.")
    ]


def test_values_parse_by_type() -> None:
    assert parse_value("k", "(64, 64)", tuple[int, ...]) == (64, 64)
    assert parse_value("k", "none", int | None) is None
    assert parse_value("k", "3", int | None) == 3
    assert parse_value("k", "yes", bool) is True
    assert DynamicsConfig().hidden == parse_value("k", "128,128", tuple[int, ...])


def test_resume_refuses_a_changed_setting_and_names_it(tmp_path: Path) -> None:
    config = base().overridden(["run.steps=100", "run.eval_episodes=1", "sac.tau=0.01"])
    train(config, tmp_path / "run", progress=False)
    changed = config.overridden(["sac.tau=0.02", "env.episode_steps=40"])
    with pytest.raises(
        ValueError, match=r"env\.episode_steps was 50, now 40, sac\.tau was 0\.01, now"
    ):
        train(changed, tmp_path / "run", resume=True, progress=False)
    train(config.overridden(["run.steps=200"]), tmp_path / "run", resume=True, progress=False)


def test_a_preset_goes_first_so_sac_overrides_stay() -> None:
    config = base().overridden(["sac.tau=0.01", "run.preset=paper"])
    assert config.sac.tau == 0.01 and config.sac.learning_starts == SACConfig().learning_starts
