"""PMDC in the teleoperation layout: the command applied, the local part known now, the PD."""

from pathlib import Path

import numpy as np
import pytest

import pmdc
from pmdc.correction import SBSP, KnownPart, PredictiveDelayCorrection, PredictivePD
from pmdc.correction.predictors import ABSP
from pmdc.correction.teleop import pd_input_features
from pmdc.experiments.settings import SystemConfig
from pmdc.experiments.train import RunConfig, train
from pmdc.learning.dynamics import DynamicsConfig

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


def teleop_pmdc(method: str = "pmdc", **system: object) -> PredictiveDelayCorrection:
    settings = {"controller": "buffer", "command": "gains+setpoint", "observation": "scene"}
    env = pmdc.make_env(
        POINT_MASS, delay="teleop-90-130", method=method, seed=0, **{**settings, **system}
    )
    assert isinstance(env, PredictiveDelayCorrection)
    return env


def drift(state: np.ndarray, action: np.ndarray) -> np.ndarray:
    """A model that is wrong by 0.01 in every component each step."""
    return state + 0.01


@pytest.mark.parametrize("predictor", [SBSP, ABSP])
def test_a_part_known_now_starts_its_prediction_from_the_truth(predictor: type) -> None:
    # The state is constant at 0; the model drifts 0.01 a step. The newest observation is from
    # step 0 throughout, so the unknown part has drifted over now + alpha steps, the part known
    # now over alpha only.
    alpha = 4
    predicted = predictor(drift, alpha, np.zeros(1))
    predicted.reset(np.zeros(3))
    for now in range(1, 6):
        prediction = predicted.step(np.zeros(1), None, None, KnownPart(slice(1, 3), np.zeros(2)))
        np.testing.assert_allclose(prediction, [0.01 * (now + alpha), 0.01 * alpha, 0.01 * alpha])


def test_the_model_is_given_the_command_the_remote_applies() -> None:
    for controller in ("buffer", "buffer+extrapolation"):
        env = teleop_pmdc(controller=controller)
        env.reset(seed=3)
        held = []
        for _ in range(60):
            *_, info = env.step(env.action_space.sample())
            held.append(info["environment_info"]["setpoint"])
        for step, setpoint in enumerate(held):
            command = env.predictor.applied_action(step)
            np.testing.assert_allclose(command[2:5], setpoint, atol=1e-12)
            if step:
                np.testing.assert_allclose(command[5:8], held[step - 1], atol=1e-12)


def test_the_pd_inputs_are_the_gains_the_error_and_the_setpoints_change() -> None:
    state = np.arange(15.0)
    command = np.array([0.5, -0.5, 1.0, 2.0, 3.0, 0.5, 2.0, 4.0])
    features = pd_input_features(state, command)
    np.testing.assert_allclose(features, [0.5, -0.5, 1.0, 1.0, 1.0, 0.5, 0.0, -1.0])


def test_an_untrained_model_predicts_the_remote_as_last_seen_and_the_operator_as_now() -> None:
    env = teleop_pmdc()
    # The point mass's view: the 15-D state predicted, the local position now, 4 actions of 5.
    assert env.observation_space.shape == (15 + 3 + 4 * 5,)
    assert env.alpha == 12 and env.history_length == 4  # the playout buffer: 12 steps, constant
    observation, _ = env.reset(seed=1)
    for _ in range(30):
        observation, _, _, _, info = env.step(env.action_space.sample())
        system = env.site.system  # type: ignore[union-attr]
        now = system.latest_observation
        np.testing.assert_allclose(observation[6:15], now[6:], atol=1e-12)  # the local part: now
        np.testing.assert_array_equal(observation[15:18], now[6:9])
        received = dict(info["arrivals"]).get(env._latest_time)
        if received is not None:
            np.testing.assert_allclose(observation[:6], received[:6], atol=1e-12)


def test_the_learned_ensemble_predicts_the_operator_better_than_holding_its_position() -> None:
    # The point mass's operator follows a smooth path to its goal, which the scene holds; an
    # ensemble trained for 3,000 steps must predict where it will be when a packet lands, 12
    # steps on, better than the position at send time that the hold and buffer controllers use
    # (measured: 47.9 against 58.5 mm; the untrained ensemble, which holds, gives 58.5).
    config = DynamicsConfig(learning_rate=2e-4, learning_starts=500)
    env = teleop_pmdc(pmdc_kwargs={"dynamics_config": config})
    policy = PredictivePD(env, kp=40.0, kd=0.0)
    steps = 0
    for episode in range(100):
        observation, _ = env.reset(seed=episode)
        done = False
        while not done and steps < 3000:
            observation, _, terminated, truncated, _ = env.step(policy(observation))
            done, steps = terminated or truncated, steps + 1
    env.learn = False
    predicted, held = [], []
    for episode in range(5):
        observation, _ = env.reset(seed=10_000 + episode)
        guesses, true, step, done = {}, {}, 0, False
        while not done:
            guesses[step + env.alpha] = (observation[6:9], observation[15:18])
            observation, _, terminated, truncated, info = env.step(policy(observation))
            step, done = step + 1, terminated or truncated
            if "environment_info" in info:
                true[info["environment_steps"]] = info["environment_info"]["local_position"]
        for landing in range(env.alpha, 51):
            prediction, sent = guesses[landing]
            predicted.append(np.linalg.norm(prediction - true[landing]))
            held.append(np.linalg.norm(sent - true[landing]))
    assert np.mean(predicted) < 0.9 * np.mean(held)


def test_the_predictive_pd_sends_the_predicted_operator_position() -> None:
    env = teleop_pmdc()
    policy = PredictivePD(env, kp=30.0, kd=2.5, lead_steps=1)
    observation = np.zeros(env.observation_space.shape)
    observation[6:9] = [0.1, 0.0, -0.5]  # the operator's predicted position
    observation[9:12] = [1.0, 0.0, 0.0]  # and velocity, m/s
    observation[15:18] = [0.0, 0.0, 0.0]  # its position now
    action = policy(observation)
    np.testing.assert_allclose(action[:2], env.site.system.gain_bounds.action_from_gains(30, 2.5))  # type: ignore[union-attr]
    # 0.1 m ahead plus one 40 ms step at 1 m/s, over the 0.25 m bound; z clipped to -1.
    np.testing.assert_allclose(action[2:], [(0.1 + 0.04) / 0.25, 0.0, -1.0], rtol=1e-6)


def test_the_forecast_frame_sends_what_the_predictive_pd_sends_from_a_zero_offset() -> None:
    def pmdc_env(frame: str) -> PredictiveDelayCorrection:
        env = pmdc.make_env(
            POINT_MASS, delay="teleop-90-130", method="pmdc", seed=0, controller="buffer",
            command="gains+setpoint", observation="scene",
            pmdc_kwargs={"model": drift, "setpoint_frame": frame},
        )  # fmt: skip
        assert isinstance(env, PredictiveDelayCorrection)
        return env

    # The same packets: a zero offset in the forecast frame, the predictive PD in either (with
    # a lead too, which may point away from the forecast).
    envs = {name: pmdc_env(name.split("/")[0]) for name in ("forecast/zero", "forecast/pd",
            "local/pd", "forecast/lead", "local/lead")}  # fmt: skip
    policies = {
        name: PredictivePD(env, kp=30.0, kd=2.5, lead_steps=12 if "lead" in name else 0)
        for name, env in envs.items()
    }
    zero_offset = np.concatenate([policies["forecast/zero"].gain_action, np.zeros(3)])
    policies["forecast/zero"] = lambda _observation: zero_offset  # type: ignore[assignment]
    observations = {name: env.reset(seed=3)[0] for name, env in envs.items()}
    offsets = []
    for _ in range(30):
        offsets.append(PredictivePD(envs["local/pd"], 30.0, 2.5).offset(observations["local/pd"]))
        assert not envs["local/pd"].frame_offset(observations["local/pd"]).any()
        commands = {}
        for name, env in envs.items():
            observations[name], *_, info = env.step(policies[name](observations[name]))
            commands[name] = info["command"]
        for framed, local in (("forecast/zero", "local/pd"), ("forecast/pd", "local/pd"),
                              ("forecast/lead", "local/lead")):  # fmt: skip
            np.testing.assert_allclose(commands[framed], commands[local], atol=1e-6)
        seen = envs["local/pd"].state_dim + 3  # the prediction and the hand now
        np.testing.assert_allclose(
            observations["forecast/zero"][:seen], observations["local/pd"][:seen], atol=1e-6
        )
    assert np.abs(offsets).max() > 0.05  # the drifting model's forecast is not the hand now
    with pytest.raises(ValueError, match="setpoint_frame must be one of"):
        pmdc_env("remote")


def test_the_forecast_frame_clips_the_offset_once_with_the_forecasts() -> None:
    env = pmdc.make_env(
        POINT_MASS, delay="teleop-90-130", method="pmdc", seed=0, controller="buffer",
        command="gains+setpoint", observation="scene", pmdc_kwargs={"setpoint_frame": "forecast"},
    )  # fmt: skip
    assert isinstance(env, PredictiveDelayCorrection)
    env.reset(seed=0)
    env._forecast_offset = np.array([0.8, -0.8, 0.0])  # a forecast far from the hand
    # What a predictive PD leading against the forecast sends: beyond [-1, 1] before the frame.
    env.step(np.array([0.0, 0.0, -1.3, 1.5, 2.0]))
    assert env.last_sent is not None
    np.testing.assert_allclose(env.last_sent[2:], [-0.5, 0.7, 1.0])


def test_the_predictive_pd_refuses_what_it_cannot_steer() -> None:
    paper = pmdc.make_env(POINT_MASS, delay="paper-90-130", method="pmdc", seed=0)
    with pytest.raises(ValueError, match="PredictivePD needs PMDC's view of the teleop layout"):
        PredictivePD(paper, 30, 0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="PredictivePD needs PMDC's view"):
        PredictivePD(teleop_pmdc(command="gains"), 30, 0)
    with pytest.raises(ValueError, match=r"kp must be in \[0, 60\], got 70"):
        PredictivePD(teleop_pmdc(), 70, 0)
    with pytest.raises(ValueError, match="lead_steps must be a number >= 0, got -1"):
        PredictivePD(teleop_pmdc(), 30, 0, lead_steps=-1)


@pytest.mark.parametrize(
    ("method", "frame"), [("pmdc", "local"), ("pmdc-absp", "local"), ("pmdc", "forecast")]
)
def test_pmdc_trains_in_the_teleop_layout(tmp_path: Path, method: str, frame: str) -> None:
    config = RunConfig(
        method=method,
        env_id=POINT_MASS,
        delay="none",  # set last, once the controller buffers (as the CLI and grids do)
        preset="quick",
        steps=400,
        checkpoint_every=200,
        eval_episodes=1,
    ).overridden(
        [
            "env.controller=buffer",
            "env.command=gains+setpoint",
            "env.observation=scene",
            "run.delay=teleop-90-130",
            f"pmdc.setpoint_frame={frame}",
        ]
    )
    summary = train(config, tmp_path / method, progress=False)
    assert summary["steps"] >= 400 and np.isfinite(summary["eval_reward_mean"])
    env = pmdc.load_run(tmp_path / method).make_env()
    assert isinstance(env, PredictiveDelayCorrection) and env.setpoint_frame == frame


def test_a_setpoint_frame_without_a_forecast_is_refused_before_any_work(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"pmdc\.setpoint_frame must be one of"):
        RunConfig(method="pmdc").overridden(["pmdc.setpoint_frame=remote"])
    sac = RunConfig(method="sac", env_id=POINT_MASS, delay="teleop-90-130").overridden(
        ["pmdc.setpoint_frame=forecast"]
    )
    with pytest.raises(ValueError, match="is for methods 'pmdc' and 'pmdc-absp'"):
        train(sac, tmp_path / "sac", progress=False)
    paper = RunConfig(method="pmdc", env_id=POINT_MASS, delay="paper-90-130").overridden(
        ["pmdc.setpoint_frame=forecast"]
    )
    with pytest.raises(ValueError, match=r"needs a teleop delay and env\.command='gains\+"):
        train(paper, tmp_path / "paper", progress=False)
    assert not any(tmp_path.iterdir())  # nothing written


def test_a_random_forward_delay_without_the_buffer_is_refused_before_any_work() -> None:
    with pytest.raises(ValueError, match="controller='buffer'"):
        RunConfig(method="pmdc", delay="teleop-90-130")
    with pytest.raises(ValueError, match="needs a constant, lossless action delay"):
        RunConfig(
            method="pmdc",
            delay="preset=teleop-90-130 action_loss=0.1",
            env=SystemConfig(controller="buffer"),
        )
