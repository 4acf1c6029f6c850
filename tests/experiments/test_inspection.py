"""``pmdc.experiments.inspection``: a teleop run's ablations, offset lead and critic."""

import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

import pmdc
from pmdc.correction import PredictiveDelayCorrection, PredictivePD
from pmdc.experiments.evaluation import evaluate
from pmdc.experiments.inspection import (
    OFFSET,
    _ActionLog,
    look_inside,
    offset_lead,
    one_step_residual,
    value_gap,
)
from pmdc.experiments.rundir import CHECKPOINT, POLICY, SUMMARY, read_json
from pmdc.experiments.runs import policy_of
from pmdc.experiments.train import RunConfig, train
from pmdc.learning.sac import SAC, SACConfig
from tests.learning.test_sac import bandit_agent

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


def teleop_run(out: Path, command: str, method: str = "sac", frame: str = "local") -> Path:
    # PMDC behind a playout buffer, its ensemble trained within the run's few steps; BPQL too.
    buffered = {
        "pmdc": [
            "env.controller=buffer", "pmdc.dynamics.learning_starts=50",
            f"pmdc.setpoint_frame={frame}",
        ],
        "bpql": ["env.controller=buffer"],
    }.get(method, [])  # fmt: skip
    config = RunConfig(
        method=method, env_id=POINT_MASS, preset="quick", delay="none", steps=200,
        eval_episodes=2,
    ).overridden([
        f"env.command={command}", "env.observation=scene", "env.operator=human", *buffered,
        "run.delay=teleop-90-130",
    ])  # fmt: skip
    train(config, out, progress=False)
    return out


@pytest.fixture(scope="module")
def setpoint_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return teleop_run(tmp_path_factory.mktemp("runs") / "sac", "gains+setpoint")


def test_the_policy_row_is_the_runs_own_evaluation(setpoint_run: Path) -> None:
    run = pmdc.load_run(setpoint_run)
    inside = look_inside(run)
    summary = read_json(setpoint_run / SUMMARY)
    assert run.steps == summary["steps"] >= 200
    assert set(inside.ablations) == {"policy", "no offset", "constant gains", "constant action"}
    policy = inside.ablations["policy"]
    assert policy.tracking_error == pytest.approx(1000 * summary["eval_tracking_error"], abs=0)
    assert policy.remote_success == summary["eval_remote_success"]
    assert inside.ablations["no offset"].tracking_error != policy.tracking_error
    kp, kd, kp_iqr, kd_iqr = inside.gains
    assert 0 < kp <= 60 and 0 <= kd and kp_iqr >= 0 and kd_iqr >= 0
    assert inside.offset is not None and 0 < inside.offset.mean_offset <= 1000 * 0.25 * 3**0.5
    critic = inside.critic
    assert critic.implied_return < 0 and np.isfinite(critic.mean_q) and np.isfinite(critic.residual)
    assert 0 <= critic.saturated <= 1 and critic.entropy_coefficient == pytest.approx(1.0)


@pytest.mark.parametrize("method", ["bpql", "conservative-bpql"])
def test_a_hindsight_critics_run_is_looked_inside_through_its_own_critic(
    tmp_path: Path, method: str
) -> None:
    # BPQL's critic reads the true state the channel revealed later, not the actor's view.
    run = pmdc.load_run(teleop_run(tmp_path / method, "gains+setpoint", method))
    inside = look_inside(run)
    summary = read_json(tmp_path / method / SUMMARY)
    assert set(inside.ablations) == {"policy", "no offset", "constant gains", "constant action"}
    policy = inside.ablations["policy"].tracking_error
    assert policy == pytest.approx(1000 * summary["eval_tracking_error"], abs=0)
    assert inside.offset is not None
    assert inside.critic.implied_return < 0 and np.isfinite(inside.critic.mean_q)


def test_a_gains_run_has_no_offset_to_look_at(tmp_path: Path) -> None:
    inside = look_inside(pmdc.load_run(teleop_run(tmp_path / "sac", "gains")), episodes=1)
    assert set(inside.ablations) == {"policy", "constant gains", "constant action"}
    assert inside.offset is None


@pytest.mark.parametrize("frame", ["local", "forecast"])
def test_a_pmdc_run_is_set_against_its_own_predictor(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, frame: str
) -> None:
    run = pmdc.load_run(teleop_run(tmp_path / "pmdc", "gains+setpoint", "pmdc", frame))
    inside = look_inside(run, episodes=1)
    assert {"predicted setpoint", "predictive PD"} <= set(inside.ablations)
    # A policy that is the predictive PD: both rows replace its action by itself.
    env = run.make_env()
    assert isinstance(env, PredictiveDelayCorrection)
    monkeypatch.setattr(run, "policy", PredictivePD(env, kp=20.0, kd=2.5))
    env.close()
    inside = look_inside(run, episodes=1, tuned_pd=(20.0, 2.5, 0.0))
    policy = inside.ablations["policy"].tracking_error
    assert inside.ablations["tuned predictive PD"].tracking_error == policy
    assert inside.ablations["tuned gains"].tracking_error == pytest.approx(policy, rel=1e-6)
    with pytest.raises(ValueError, match="kp must be in"):
        look_inside(run, tuned_pd=(1000.0, 0.0, 0.0))
    # Equal but for float32 rounding: the predictive PD sends float32 actions.
    assert inside.ablations["predicted setpoint"].tracking_error == pytest.approx(policy, rel=1e-6)
    assert inside.ablations["predictive PD"].tracking_error == pytest.approx(policy, rel=1e-4)
    assert inside.ablations["no offset"].tracking_error != policy  # it predicts a motion
    # The lead reads the offsets sent, the frame's included (the actions' are zero there).
    assert inside.offset is not None and inside.offset.mean_offset > 0


def test_a_paper_run_and_bad_episodes_are_refused(setpoint_run: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="episodes must be an integer >= 1, got 0"):
        look_inside(pmdc.load_run(setpoint_run), episodes=0)
    with pytest.raises(ValueError, match=r"tuned_pd needs a PMDC run .* got method 'sac'"):
        look_inside(pmdc.load_run(setpoint_run), tuned_pd=(20.0, 2.5, 0.0))
    config = RunConfig(
        method="sac", env_id=POINT_MASS, preset="quick", delay="paper-90-130", steps=100,
        eval_episodes=1,
    )  # fmt: skip
    train(config, tmp_path / "paper", progress=False)
    with pytest.raises(ValueError, match="is not of the teleoperation layout"):
        look_inside(pmdc.load_run(tmp_path / "paper"))


def walk(episodes: int = 3, steps: int = 60) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    positions = np.cumsum(rng.normal(0.0, 0.01, (episodes, steps, 3)), axis=1)
    operating = np.ones((episodes, steps), dtype=bool)
    operating[:, -10:] = False
    return positions, operating


def ahead(positions: np.ndarray, lead: int) -> np.ndarray:
    """The offset that anticipates the motion ``lead`` steps past each packet's position."""
    offsets = np.zeros_like(positions)
    steps = positions.shape[1]
    offsets[:, 1 : steps - lead + 1] = positions[:, lead:] - positions[:, : steps - lead]
    return offsets


def test_an_offset_that_anticipates_is_found_at_its_lead() -> None:
    positions, operating = walk()
    exact = offset_lead(ahead(positions, 3), positions, operating, max_lead=8)
    assert (exact.lead, exact.slope, exact.explained) == (3, pytest.approx(1.0), pytest.approx(1.0))
    half = offset_lead(0.5 * ahead(positions, 5), positions, operating, max_lead=8)
    assert (half.lead, half.slope, half.explained) == (5, pytest.approx(0.5), pytest.approx(1.0))
    noise = np.random.default_rng(1).normal(0.0, 0.01, positions.shape)
    unrelated = offset_lead(noise, positions, operating, max_lead=8)
    assert unrelated.explained < 0.05 and abs(unrelated.slope) < 0.2
    assert unrelated.mean_offset == pytest.approx(
        1000 * np.linalg.norm(noise[operating], axis=-1).mean()
    )
    still = offset_lead(np.zeros_like(positions), positions, operating, max_lead=8)
    assert (still.slope, still.explained, still.mean_offset) == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="max_lead must be >= 1, got 0"):
        offset_lead(noise, positions, operating, max_lead=0)


def test_an_offset_replaying_the_operators_motion_shows_its_lead_in_the_real_layout() -> None:
    """The alignment of packets and positions, end to end on the point mass's teleop layout."""
    lead, bound = 4, 0.25
    make = lambda: pmdc.make_env(  # noqa: E731
        POINT_MASS, delay="teleop-90-130", method="sac", seed=0, operator="human",
        command="gains+setpoint", observation="scene", offset_bound=bound,
    )  # fmt: skip
    still = evaluate(make(), lambda _obs: np.zeros(5), 1, seed=0)
    positions = still.local_positions[0]
    calls = iter(range(10_000))

    def replaying(_observation: np.ndarray) -> np.ndarray:
        t = next(calls)
        action = np.zeros(5)
        if 1 <= t <= len(positions) - lead:  # the motion over the next `lead` steps
            action[OFFSET] = (positions[t - 1 + lead] - positions[t - 1]) / bound
        return action

    log = _ActionLog(make())
    replayed = evaluate(log, replaying, 1, seed=0)
    np.testing.assert_array_equal(replayed.local_positions, still.local_positions)
    offsets = np.asarray(log.episodes)[..., OFFSET] * bound
    assert np.abs(offsets).max() < bound  # none clipped
    assert replayed.settling is not None
    found = offset_lead(offsets, replayed.local_positions, ~replayed.settling, max_lead=10)
    assert found.lead == lead
    assert (found.slope, found.explained) == (pytest.approx(1.0), pytest.approx(1.0))
    landed = np.asarray(log.landed)[0]
    assert not landed[:8].any() and landed[24:].all()  # the forward link takes 8 to 12 steps


def test_a_published_run_is_looked_inside_alike_but_for_its_critic(
    setpoint_run: Path, tmp_path: Path
) -> None:
    published = tmp_path / "published"
    shutil.copytree(setpoint_run, published, ignore=shutil.ignore_patterns("checkpoints"))
    checkpoint = torch.load(setpoint_run / CHECKPOINT, weights_only=False)
    torch.save(policy_of(checkpoint), published / POLICY)
    whole, cut = look_inside(pmdc.load_run(setpoint_run)), look_inside(pmdc.load_run(published))
    assert cut.ablations == whole.ablations and cut.gains == whole.gains
    assert cut.offset == whole.offset
    assert np.isnan(cut.critic.mean_q) and np.isnan(cut.critic.implied_return)
    assert np.isnan(cut.critic.residual)
    assert cut.critic.entropy_coefficient == whole.critic.entropy_coefficient


def test_critics_that_fit_their_targets_leave_no_one_step_residual() -> None:
    # One-step episodes (terminal): the target is the reward alone, which training fits.
    agent = bandit_agent()
    buffer = agent.buffer
    q = agent.q_values(buffer.observations, buffer.actions).mean(0)[: buffer.size]
    by_hand = float((q - buffer.rewards[: buffer.size]).mean())  # the twins' mean less r
    before = one_step_residual(agent, chunk=128)
    assert before == pytest.approx(by_hand, rel=1e-4) and abs(before) > 0.05
    for _ in range(1_500):
        agent.update()
    assert abs(one_step_residual(agent)) < 0.2 * abs(before)


def test_the_residual_bootstraps_from_the_critics_next_observations() -> None:
    config = SACConfig(hidden=(32, 32), learning_starts=0, batch_size=64, gamma=0.5)
    agent = SAC(2, 1, config, seed=0, critic_dim=3)
    rng = np.random.default_rng(0)
    for _ in range(300):
        critic, next_critic = rng.normal(size=3), rng.normal(size=3)
        x, next_x, a = rng.normal(size=2), rng.normal(size=2), rng.uniform(-1, 1, 1)
        agent.buffer.add(x, a, -float(critic[0] ** 2), next_x, False, critic, next_critic)
    before = one_step_residual(agent)
    for _ in range(1_500):
        agent.update()
    fitted = one_step_residual(agent)
    assert abs(fitted) < 0.2 * abs(before)
    agent.buffer.next_critic_observations[:300] += 3.0  # other next states: other targets
    assert abs(one_step_residual(agent) - fitted) > 5 * abs(fitted)


def chain_agent(episodes: int, buffer_size: int = 10_000) -> SAC:
    """Critics fitted on episodes of 10 steps whose first 3 cost 1 each, cut and bootstrapped.

    The state is the step's place in the episode; the action does nothing.
    """
    config = SACConfig(
        hidden=(32, 32), learning_starts=0, batch_size=64, gamma=0.9, buffer_size=buffer_size,
        initial_entropy_coefficient=1e-3,
    )  # fmt: skip
    agent = SAC(1, 1, config, seed=0)
    rng = np.random.default_rng(0)
    for _ in range(episodes):
        for t in range(10):
            reward = -1.0 if t < 3 else 0.0
            agent.buffer.add(
                np.array([t / 10]), rng.uniform(-1, 1, 1), reward, np.array([(t + 1) / 10]), False
            )
    for _ in range(3_000):
        agent.update()
    return agent


def test_the_value_gap_is_the_episodes_costly_starts_and_sums_exactly() -> None:
    agent = chain_agent(30)
    gap, size = value_gap(agent), agent.buffer.size
    q = agent.q_values(agent.buffer.observations[:size], agent.buffer.actions[:size]).mean()
    implied = float(agent.buffer.rewards[:size].mean()) / (1 - 0.9)  # -3
    parts = implied + gap.policy + gap.boundary + gap.residual
    assert parts == pytest.approx(float(q), abs=1e-4)
    assert gap.episodes == 30
    assert abs(gap.entropy) < 0.5 * abs(gap.policy) + 0.05  # a coefficient of 1e-3 at most
    # Fitted, the first state is worth about -2.71 (three costs, discounted), the state after
    # the last about 0: the mean value lies far above the implied return, for the boundary.
    assert gap.start_value == pytest.approx(-2.71, abs=0.4)
    assert gap.end_value == pytest.approx(0.0, abs=0.4)
    assert float(q) - implied > 1.5
    assert gap.boundary == pytest.approx(float(q) - implied, rel=0.25)


def test_a_wrapped_replay_counts_its_oldest_transition_as_a_start() -> None:
    agent = chain_agent(30, buffer_size=155)  # the last 15 episodes and 5 steps of the one before
    assert value_gap(agent).episodes == 16
    empty = SAC(1, 1, SACConfig(hidden=(8,)), seed=0)
    with pytest.raises(ValueError, match="agent: its replay is empty"):
        value_gap(empty)


def test_the_residual_bootstraps_from_the_soft_value_at_the_next_state() -> None:
    agent = SAC(2, 1, SACConfig(hidden=(16, 16), gamma=0.8), seed=0, critic_dim=3)
    rng = np.random.default_rng(1)
    for k in range(50):
        x, next_x, critic, next_critic = (rng.normal(size=n) for n in (2, 2, 3, 3))
        agent.buffer.add(
            x, rng.uniform(-1, 1, 1), float(k), next_x, k % 7 == 0, critic, next_critic
        )
    rows, buffer = slice(0, 50), agent.buffer
    value, bonus = agent.soft_values(rows, torch.Generator().manual_seed(0), following=True)
    assert bonus.shape == value.shape and not torch.equal(bonus, value)
    q = agent.q_values(buffer.critic_observations[rows], buffer.actions[rows]).mean(0)
    target = buffer.rewards[rows] + 0.8 * (1 - buffer.terminations[rows]) * value
    residuals = agent.bellman_residuals(rows, torch.Generator().manual_seed(0))
    assert torch.allclose(residuals, q - target, atol=1e-5)


def test_without_a_discount_nothing_is_bootstrapped_and_the_gap_still_sums() -> None:
    agent = SAC(1, 1, SACConfig(hidden=(8,), gamma=0.0), seed=0)
    for t in range(20):
        agent.buffer.add(np.array([t / 20]), np.array([0.5]), -1.0, np.array([(t + 1) / 20]), False)
    gap = value_gap(agent)
    assert gap.policy == gap.boundary == gap.entropy == 0.0
    assert gap.implied_return == -1.0
    assert gap.mean_q == pytest.approx(gap.implied_return + gap.residual)
