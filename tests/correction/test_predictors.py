"""SBSP and ABSP on systems whose true dynamics are known."""

import copy
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from pmdc.correction.predictors import ABSP, SBSP
from pmdc.correction.wrappers import PredictiveDelayCorrection
from pmdc.delays import RandomDelay
from pmdc.envs.base import LocalRemoteEnv

STEP = 0.1


class IntegratorEnv(gym.Env[np.ndarray, np.ndarray]):
    """``s' = s + 0.1 a`` in 2-D: a system whose next state a model can know exactly."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, length: int = 50) -> None:
        self.length = length
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.states: list[np.ndarray] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple:
        super().reset(seed=seed)
        self.states = [self.np_random.uniform(-1, 1, size=2)]
        return self.states[0].copy(), {}

    def step(self, action: np.ndarray) -> tuple:
        self.states.append(self.states[-1] + STEP * np.asarray(action, dtype=np.float64))
        truncated = len(self.states) > self.length
        return self.states[-1].copy(), 0.0, False, truncated, {}


def exact(state: np.ndarray, action: np.ndarray) -> np.ndarray:
    return state + STEP * action


def biased(state: np.ndarray, action: np.ndarray) -> np.ndarray:
    return state + STEP * action + 0.01


def run(env: PredictiveDelayCorrection, seed: int) -> tuple[list[np.ndarray], list[dict]]:
    """Predictions for times alpha, 1 + alpha, ... and the infos, over one episode."""
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    predictions, infos = [obs[:2]], [info]
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        predictions.append(obs[:2])
        infos.append(info)
        done = terminated or truncated
    return predictions, infos


def pmdc_on(system: gym.Env, model: Any, observation_delay: Any, predictor: str = "sbsp"):  # type: ignore[no-untyped-def]
    channel = RandomDelay(system, 6, observation_delay)
    return PredictiveDelayCorrection(
        channel, predictor, model, reward_fn=lambda s: 0.0, train_every=0
    )


@pytest.mark.parametrize("predictor", ["sbsp", "absp"])
@pytest.mark.parametrize("observation_delay", [0, 3, (1, 5)])
def test_an_exact_model_predicts_the_true_state_alpha_steps_ahead(
    predictor: str, observation_delay: Any
) -> None:
    system = IntegratorEnv()
    env = pmdc_on(system, exact, observation_delay, predictor)
    predictions, _ = run(env, seed=1)
    for n, prediction in enumerate(predictions):
        if n + 6 < len(system.states):
            np.testing.assert_allclose(prediction, system.states[n + 6], rtol=0, atol=1e-12)


class PointMassOracle:
    """The point-mass twin's true dynamics: steps a copy of the system from the given state."""

    def __init__(self, system: LocalRemoteEnv) -> None:
        self.system = system
        self.snapshots: dict[bytes, Any] = {}

    def capture(self) -> None:
        self.snapshots[self.system._observation().tobytes()] = copy.deepcopy(self.system)

    def __call__(self, state: np.ndarray, action: np.ndarray) -> np.ndarray:
        clone = copy.deepcopy(self.snapshots[state.tobytes()])  # KeyError: off the true path
        next_state, *_ = clone.step(action)
        self.snapshots[next_state.tobytes()] = clone
        return next_state


@pytest.mark.parametrize("predictor", ["sbsp", "absp"])
@pytest.mark.parametrize("observation_delay", [0, (1, 5)])
def test_the_point_mass_oracle_makes_predictions_exact(
    predictor: str, observation_delay: Any
) -> None:
    base = gym.make("pmdc/LocalRemotePointMass-v0")
    system = base.unwrapped
    oracle = PointMassOracle(system)
    truth: list[np.ndarray] = []

    class Recorder(gym.Wrapper):
        def reset(self, **kwargs: Any) -> tuple:
            result = self.env.reset(**kwargs)
            oracle.capture()
            truth[:] = [result[0]]
            return result

        def step(self, action: np.ndarray) -> tuple:
            result = self.env.step(action)
            truth.append(result[0])
            return result

    channel = RandomDelay(Recorder(base), 6, observation_delay)
    env = PredictiveDelayCorrection(channel, predictor, oracle, train_every=0)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    predictions = [obs[:12]]
    for _ in range(40):
        obs, *_ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        predictions.append(obs[:12])
    for n in range(0, 40 - 6):
        np.testing.assert_array_equal(predictions[n], truth[n + 6])


def test_recalibration_keeps_a_biased_model_bounded() -> None:
    system = IntegratorEnv(length=200)
    corrected, _ = run(pmdc_on(system, biased, (1, 5)), seed=2)
    errors = [
        np.abs(p - system.states[n + 6]).max()
        for n, p in enumerate(corrected)
        if n + 6 < len(system.states)
    ]
    # Uncorrected, the bias of 0.01 per call accumulates over every step of the episode.
    uncorrected = SBSP(biased, 6, np.zeros(2))
    drift = uncorrected.reset(system.states[0])
    for _ in range(150):
        drift = uncorrected.step(np.zeros(2), None, None)
    assert max(errors) <= 0.01 * (6 + 5 + 1) + 1e-9  # at most alpha + max age calls of bias
    assert np.abs(drift - system.states[0]).max() > 1.5  # 156 calls of 0.01


@pytest.mark.parametrize("alpha", [8, 16, 24])
def test_the_counts_are_alpha_plus_t_and_alpha_times_t(alpha: int) -> None:
    counts = {}
    for predictor in ("sbsp", "absp"):
        channel = RandomDelay(IntegratorEnv(length=50), alpha, 0)
        env = PredictiveDelayCorrection(
            channel, predictor, exact, reward_fn=lambda s: 0.0, train_every=0
        )
        _, infos = run(env, seed=0)
        assert len(infos) == 51  # the reset and T = 50 steps
        counts[predictor] = infos[-1]["model_evaluations"]
    assert counts["sbsp"] == alpha + 50
    # ABSP rolls alpha steps at the reset and at each of the T steps: the paper's alpha x T,
    # plus the reset's alpha that SBSP's count includes too.
    assert counts["absp"] == alpha * 50 + alpha


def test_absp_pays_for_the_observation_age_too() -> None:
    channel = RandomDelay(IntegratorEnv(length=50), 8, (1, 5))
    env = PredictiveDelayCorrection(channel, "absp", exact, reward_fn=lambda s: 0.0, train_every=0)
    _, infos = run(env, seed=0)
    ages = [info["observation_age"] for info in infos]
    assert infos[-1]["model_evaluations"] == sum(8 + age for age in ages)


def test_nan_observations_and_predictions_raise_clear_errors() -> None:
    predictor = SBSP(exact, 2, np.zeros(2))
    predictor.reset(np.zeros(2))
    with pytest.raises(ValueError, match="the observation must be finite"):
        predictor.step(np.zeros(2), np.array([np.nan, 0.0]), 1)
    with pytest.raises(ValueError, match="the reset observation must be finite"):
        predictor.reset(np.array([np.inf, 0.0]))
    broken = ABSP(lambda s, a: s * np.nan, 2, np.zeros(2))
    with pytest.raises(ValueError, match="the model's prediction must be finite"):
        broken.reset(np.zeros(2))


def test_observations_may_not_go_back_in_time() -> None:
    predictor = SBSP(exact, 3, np.zeros(2))
    predictor.reset(np.zeros(2))
    predictor.step(np.zeros(2), np.zeros(2), 1)
    with pytest.raises(ValueError, match="never go back in time"):
        predictor.step(np.zeros(2), np.zeros(2), 0)
    with pytest.raises(ValueError, match="alpha must be an integer >= 0"):
        SBSP(exact, -1, np.zeros(2))


def test_alpha_zero_uses_an_observation_of_the_same_step() -> None:
    # With no delay at all every prediction is replaced by the real state.
    channel = RandomDelay(IntegratorEnv(), 0, 0)
    env = PredictiveDelayCorrection(channel, "sbsp", biased, reward_fn=lambda s: 0.0, train_every=0)
    predictions, _ = run(env, seed=0)
    states = channel.env.unwrapped.states
    np.testing.assert_allclose(predictions, states, atol=1e-12)


def test_a_reused_action_array_is_copied() -> None:
    system = IntegratorEnv()
    env = pmdc_on(system, exact, 0)
    env.reset(seed=0)
    action = np.zeros(2, dtype=np.float32)
    predictions = []
    for value in (0.5, -0.5, 0.25, *[0.0] * 10):
        action[:] = value
        predictions.append(env.step(action)[0][:2])
    # Step k predicts the state at time k + 1 + alpha, which the system reaches later.
    for k in range(len(system.states) - 7):
        np.testing.assert_allclose(predictions[k], system.states[k + 7], atol=1e-12)


def test_alpha_zero_makes_no_model_call_when_the_state_is_observed() -> None:
    predictor = SBSP(exact, 0, np.zeros(2))
    predictor.reset(np.zeros(2))
    assert predictor.step(np.ones(2), np.full(2, 5.0), 1).tolist() == [5.0, 5.0]
    assert predictor.evaluations == 0
