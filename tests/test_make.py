import gymnasium as gym
import numpy as np
import pytest

import pmdc
from pmdc.delays import PRESETS, RandomDelay, describe_preset, get_preset

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


def test_presets_are_the_papers_in_steps() -> None:
    steps = {}
    for name, preset in PRESETS.items():
        action, observation = preset.distributions(40)
        steps[name] = (repr(action), repr(observation))
    assert steps == {
        "none": ("ConstantDelay(0)", "ConstantDelay(0)"),
        "paper-90-130": ("ConstantDelay(8)", "UniformDelay(1, 5)"),
        "paper-170-210": ("ConstantDelay(16)", "UniformDelay(1, 5)"),
        "paper-250-290": ("ConstantDelay(24)", "UniformDelay(1, 5)"),
        "teleop-90-130": ("UniformDelay(8, 12)", "UniformDelay(1, 5)"),
        "teleop-170-210": ("UniformDelay(16, 20)", "UniformDelay(1, 5)"),
        "teleop-250-290": ("UniformDelay(24, 28)", "UniformDelay(1, 5)"),
        "teleop-wifi": (
            "EmpiricalDelay({1: 0.9009, 2: 0.0904, 3: 0.0087})",
            "EmpiricalDelay({1: 0.9009, 2: 0.0904, 3: 0.0087})",
        ),
    }
    assert {name for name, preset in PRESETS.items() if preset.layout == "teleop"} == {
        "teleop-90-130",
        "teleop-170-210",
        "teleop-250-290",
        "teleop-wifi",
    }
    assert describe_preset(get_preset("paper-250-290"), 40) == (
        "paper-250-290: action 24 + observation 1-5 steps = 1000-1160 ms at 40 ms/step "
        "(paper label 250-290 ms at 10 ms/step)"
    )


@pytest.mark.parametrize(
    ("method", "size"), [("sac", 12), ("asac", 12 + 2 * 29 + 1), ("asac-no-age", 12 + 2 * 29)]
)
def test_make_env_builds_the_view_of_each_method(method: str, size: int) -> None:
    env = pmdc.make_env(POINT_MASS, delay="paper-250-290", method=method, seed=0)
    assert env.observation_space.shape == (size,)
    while not isinstance(env, RandomDelay):
        env = env.env
    channel = env
    assert repr(channel.action_delay) == "ConstantDelay(24)"


def test_make_env_is_seeded() -> None:
    def episode() -> list[float]:
        env = pmdc.make_env(POINT_MASS, delay="paper-90-130", seed=4)
        env.reset()
        return [env.step(env.action_space.sample())[1] for _ in range(30)]

    assert episode() == episode()


def test_make_env_passes_environment_arguments() -> None:
    env = pmdc.make_env(POINT_MASS, control_period_ms=20, local_velocity=False)
    assert env.unwrapped.control_period_ms == 20 and env.observation_space.shape == (9,)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"method": "ppo"}, "method must be one of"),
        ({"delay": "paper-1-2"}, "'paper-1-2' is neither a preset"),
        ({"env_id": "NoSuchEnv-v9"}, "is not a registered environment"),
    ],
)
def test_make_env_rejects_bad_input(kwargs: dict, message: str) -> None:
    arguments = {"env_id": POINT_MASS, **kwargs}
    with pytest.raises(ValueError, match=message):
        pmdc.make_env(arguments.pop("env_id"), **arguments)


def make_thunk(seed: int):  # type: ignore[no-untyped-def]
    return lambda: pmdc.make_env(POINT_MASS, delay="paper-90-130", method="asac", seed=seed)


@pytest.mark.parametrize("vector_class", [gym.vector.SyncVectorEnv, gym.vector.AsyncVectorEnv])
def test_the_channel_runs_in_vector_environments(vector_class: type) -> None:
    envs = vector_class([make_thunk(seed) for seed in range(2)])
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, 12 + 2 * 13 + 1)
    ends = 0
    for _ in range(60):  # past the end of the first episodes (50 + up to 5 steps)
        obs, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())
        ends += int(np.sum(terminated | truncated))
        assert np.all(np.isfinite(obs)) and np.all(rewards <= 0.0)
    assert ends == 2
    assert "observation_age" in infos
    envs.close()
