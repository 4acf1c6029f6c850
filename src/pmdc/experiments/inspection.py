"""Look inside a trained teleop run: what its offset and gains do, and what its critic believes.

Three questions of issue 18's "look inside", each answered on the run's own held-out
evaluation episodes (:func:`pmdc.experiments.evaluation.evaluate`, deterministic policy, the
PMDC ensemble frozen):

* **Ablations** (:attr:`LookInside.ablations`): the tracking error of the policy as trained,
  and of the same policy with one part taken away: its setpoint offset set to zero (the remote
  then follows the position the packet left with), its gains held at their median over its own
  evaluation, and the whole action replaced by its mean there (a constant policy that ignores
  what it sees). "Do the gains matter once the setpoint is predicted" is the constant-gains row
  against the policy's (in PMDC's forecast setpoint frame the offset the frame adds is
  undone for ``no offset``, kept for the constant action, and counted in the lead below). A PMDC
  run (its ensemble predicts the operator when the packet lands)
  has two more: the policy's gains with its own ensemble's predicted operator as the setpoint
  (``predicted setpoint``), and that setpoint with the median gains held (``predictive PD``,
  :class:`~pmdc.correction.PredictivePD` on the run's ensemble, no lead), and if asked the
  predictive PD with given tuned gains and lead (``tuned predictive PD``: a sweep's
  ``pd-predictive`` row's, on the run's ensemble rather than the row's own) and the policy's
  offsets at those gains (``tuned gains``): "does the RL add anything over its own predictor"
  is the policy's row against these, the offsets and the gains each the policy's or the
  predictor's.
* **The offset's lead** (:func:`offset_lead`): how much of the operator's coming motion the
  offset anticipates. The packet of step ``t`` leaves with the operator's position after step
  ``t - 1``; an offset that anticipates the operator's position ``d`` steps later is the
  displacement over those ``d`` steps. The least-squares slope of the offset on that
  displacement (1: all of it, 0: none) and the share of the offset it explains, at the lead
  ``d`` that explains the most. Behind a constant forward delay ``k`` a perfect offset shows
  ``d = k + 1``: the packet lands after ``k`` steps and its setpoint is held over the next.
* **The critic** (:func:`critic_state`): the entropy coefficient; the twin critics' mean value
  on the replay's transitions against the return their rewards imply, ``mean reward /
  (1 - gamma)`` (what the critic would hold with the entropy bonus gone, for a policy as good
  as the replay's average behaviour: a policy better than its early transitions is valued above
  it without error); whether the critics fit their own targets: their mean error against
  SAC's training target over the replay (:func:`one_step_residual`: the target critics, a
  sampled next action and its entropy bonus, as in training; near 0 when they do, so that a
  gap between the mean value and the implied return is not their fitting error); where that
  gap comes from (:func:`value_gap`: the policy's soft value over the replay's actions', the
  episodes' ends and starts, the fitting error, which sum to it exactly); and the share of the
  policy's action components within 0.05 of the bounds (the tanh saturated).

Example:
    >>> import pmdc  # doctest: +SKIP
    >>> from pmdc.experiments.inspection import look_inside  # doctest: +SKIP
    >>> look_inside(pmdc.load_run("runs/teleop/pmdc/teleop-90-130/seed-0"))  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import torch

from pmdc.correction import PredictiveDelayCorrection, PredictivePD
from pmdc.delays import parse_delay
from pmdc.envs.teleop import GAINS, OFFSET, SENT, local_site_of
from pmdc.experiments.evaluation import Evaluation, evaluate
from pmdc.experiments.runs import TrainedRun
from pmdc.learning.sac import SAC

#: The tables' columns of :meth:`ValueGap.columns`.
VALUE_GAP_COLUMNS = (
    "gap: policy",
    "gap: entropy",
    "gap: boundary",
    "gap: residual",
    "V at starts",
    "V at ends",
)

#: A component this close to a bound of ``[-1, 1]`` counts as saturated.
SATURATION_MARGIN = 0.05

Policy = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Ablation:
    """One variant of the policy on the run's evaluation episodes.

    Attributes:
        tracking_error: mean ``||x_R - x_L||`` over the operator's episode (mm).
        remote_success: the share of episodes whose remote did its task.
    """

    tracking_error: float
    remote_success: float


@dataclass(frozen=True)
class OffsetLead:
    """How the policy's setpoint offset relates to the operator's coming motion.

    Attributes:
        mean_offset: the offset's mean length over the operator's episode (mm).
        lead: the lead (steps) whose displacement explains the offset best.
        slope: the least-squares slope of the offset on that displacement.
        explained: the share of the offset's squared length that ``slope`` times the
            displacement explains, in ``[0, 1]`` (0: an offset unrelated to the motion).
    """

    mean_offset: float
    lead: int
    slope: float
    explained: float


@dataclass(frozen=True)
class CriticState:
    """What the run's critic and entropy coefficient hold at its checkpoint.

    Attributes:
        entropy_coefficient: SAC's tuned ``alpha``.
        mean_q: the twin critics' mean value over every transition in the replay (NaN for a
            run loaded from its published policy, which keeps no critic or replay).
        implied_return: ``mean reward / (1 - gamma)`` over the same transitions (NaN too).
        residual: :func:`one_step_residual` of the replay, in reward units (NaN too).
        saturated: the share of the policy's action components within
            :data:`SATURATION_MARGIN` of a bound, over its evaluation.
        gap: :func:`value_gap` of the replay (its figures NaN too).
    """

    entropy_coefficient: float
    mean_q: float
    implied_return: float
    residual: float
    saturated: float
    gap: ValueGap


@dataclass(frozen=True)
class ValueGap:
    """Where the critics' mean value over the replay parts from its implied return.

    Averaged over the replay, SAC's Bellman equation ``Q(c, a) = r + gamma (1 - d) V(x') + e``
    (``V`` the soft value the target bootstraps from, :meth:`~pmdc.learning.sac.SAC.
    soft_values`; ``e`` the critics' error, :func:`one_step_residual`) gives, exactly,
    ``mean_q = implied_return + policy + boundary + residual``, in return units:

    Attributes:
        mean_q: the twin critics' mean value over every transition in the replay.
        implied_return: ``mean reward / (1 - gamma)`` over the same transitions.
        policy: ``gamma / (1 - gamma) (E[V(x)] - E[Q(c, a)])``: the policy's own soft value
            (its sampled action on the smaller target twin, with its entropy bonus) against
            the replay's action's, on the same states: a policy better than the behaviour
            that filled the replay, and the entropy bonus, raise the mean value.
        entropy: the entropy bonus's part of ``policy``, ``gamma / (1 - gamma) E[-alpha log
            pi(a | x)]``.
        boundary: ``gamma / (1 - gamma) (E[(1 - d) V(x')] - E[V(x)])``: the next states'
            value against the states'. Within an episode one transition's next state is the
            next one's state, so the two differ by the episodes' ends (the state after an
            episode's last step, bootstrapped as if it went on) and starts (a first state is
            no transition's next one).
        residual: the critics' mean error in return units, ``E[e] / (1 - gamma)``.
        start_value: the mean ``V`` at the episodes' first states (and at the oldest
            transition's, once the replay has overwritten the steps before it).
        end_value: the mean ``V`` at the states after their last steps (and after the newest
            transition's).
        mean_value: the mean ``V`` over every state of the replay.
        episodes: how many episodes the replay holds (its starts).
    """

    mean_q: float
    implied_return: float
    policy: float
    entropy: float
    boundary: float
    residual: float
    start_value: float
    end_value: float
    mean_value: float
    episodes: int

    def columns(self) -> dict[str, float]:
        """The split and the start and end values, by their table columns' names."""
        return dict(
            zip(
                VALUE_GAP_COLUMNS,
                (self.policy, self.entropy, self.boundary, self.residual, self.start_value,
                 self.end_value),
                strict=True,
            )
        )  # fmt: skip


@dataclass(frozen=True)
class LookInside:
    """:func:`look_inside`'s answer.

    Attributes:
        ablations: tracking and remote success of ``policy``, ``no offset`` (absent under
            ``command="gains"``), ``constant gains`` and ``constant action``; for a PMDC run
            with an offset also ``predicted setpoint`` and ``predictive PD`` (and, given
            ``tuned_pd``, ``tuned gains`` and ``tuned predictive PD``).
        gains: the median ``(Kp, Kd)`` the remote applied over the operator's episode, once
            the first sent packet had landed, and their interquartile ranges,
            ``(kp, kd, kp_iqr, kd_iqr)`` (NaN where none landed within it).
        offset: the offset's lead (``None`` under ``command="gains"``).
        critic: the critic's state.
    """

    ablations: dict[str, Ablation]
    gains: tuple[float, float, float, float]
    offset: OffsetLead | None
    critic: CriticState


class _ActionLog(gym.Wrapper[Any, Any, Any, Any]):
    """Each environment step's action and whether a sent packet (not the initial one) applied.

    The actions are clipped as the local site clips them; ``sent`` holds what the local site
    got (under PMDC's ``setpoint_frame="forecast"`` the offset plus the forecast's, else the
    clipped action). The channel goes on stepping after
    the environment's episode ends, until the last observation arrives; those steps run no
    environment step and are not logged. (The wrapper hides a PMDC view's ``learn`` from
    :func:`evaluate`: :meth:`TrainedRun.make_env` has already frozen the ensemble.)
    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.episodes: list[list[np.ndarray]] = []
        self.sent: list[list[np.ndarray]] = []
        self.landed: list[list[bool]] = []

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self.episodes.append([])
        self.sent.append([])
        self.landed.append([])
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        result = self.env.step(action)
        info = result[4]
        if "environment_info" in info:
            chosen = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
            self.episodes[-1].append(chosen)
            # What the local site got: a PMDC view's setpoint frame may add to the offset.
            sent = getattr(self.env, "last_sent", None)
            self.sent[-1].append(chosen if sent is None else np.asarray(sent, dtype=np.float64))
            self.landed[-1].append(bool(info["applied_action"][SENT] >= 0))
        return result


def _ablation(evaluation: Evaluation) -> Ablation:
    summary = evaluation.summary()
    return Ablation(1000 * summary["eval_tracking_error"], summary["eval_remote_success"])


def offset_lead(
    offsets: np.ndarray, local_positions: np.ndarray, operating: np.ndarray, max_lead: int
) -> OffsetLead:
    """The offset's relation to the operator's motion ``1 .. max_lead`` steps ahead.

    Args:
        offsets: the offset (m) sent at each step, ``(episodes, steps, 3)``.
        local_positions: the operator's position (m) after each step, same shape.
        operating: whether each step lies in the operator's episode, ``(episodes, steps)``.
        max_lead: the longest lead tried (steps).

    The packet of step ``t`` leaves with the position after step ``t - 1``; step 0's is left
    out. Only pairs whose later step lies in the operator's episode count.
    """
    if max_lead < 1:
        raise ValueError(f"max_lead must be >= 1, got {max_lead}")
    operating = np.asarray(operating)
    if operating.dtype != bool or operating.shape != offsets.shape[:2]:
        raise ValueError(
            f"operating must be booleans shaped {offsets.shape[:2]}, got {operating.dtype} "
            f"{operating.shape}"
        )
    if not operating.any():
        raise ValueError("operating holds no step of the operator's episode")
    steps = offsets.shape[1]
    mean = 1000 * float(np.linalg.norm(offsets[operating], axis=-1).mean())
    best: OffsetLead | None = None
    for lead in range(1, min(max_lead, steps - 1) + 1):
        sent = local_positions[:, : steps - lead]  # after step t - 1, for t = 1 .. steps - lead
        offset = offsets[:, 1 : steps - lead + 1]
        displacement = local_positions[:, lead:] - sent
        keep = operating[:, lead:]
        o, x = offset[keep], displacement[keep]
        scale = float(np.sum(x * x))
        total = float(np.sum(o * o))
        slope = float(np.sum(o * x)) / scale if scale > 0 else 0.0
        explained = 1.0 - float(np.sum((o - slope * x) ** 2)) / total if total > 0 else 0.0
        if best is None or explained > best.explained:
            best = OffsetLead(mean, lead, slope, explained)
    if best is None:
        raise ValueError(f"episodes of {steps} steps are too short for a lead")
    return best


def critic_state(run: TrainedRun, actions: np.ndarray) -> CriticState:
    """The run's critic on its replay's transitions, and the saturation of ``actions``."""
    agent, buffer = run.agent, run.agent.buffer
    saturated = float(np.mean(np.abs(actions) > 1.0 - SATURATION_MARGIN))
    alpha = agent.log_entropy_coefficient.exp().item()
    if buffer.size == 0:  # a published policy: no replay to value
        nan = float("nan")
        return CriticState(alpha, nan, nan, nan, saturated, ValueGap(*(nan,) * 9, episodes=0))
    residual = one_step_residual(agent)
    gap = _value_gap(agent, residual)
    return CriticState(alpha, gap.mean_q, gap.implied_return, residual, saturated, gap)


def value_gap(agent: SAC) -> ValueGap:
    """:class:`ValueGap` of the agent's non-empty replay.

    The soft values are drawn with a generator of their own (seed 1), so ``boundary`` carries
    the sampling noise of two draws of the policy's actions; the sum stays exact.
    """
    if agent.buffer.size == 0:
        raise ValueError("agent: its replay is empty: there is no value gap to measure")
    return _value_gap(agent, one_step_residual(agent))


def _value_gap(agent: SAC, residual: float, chunk: int = 10_000) -> ValueGap:
    """:func:`value_gap`, given the replay's one-step residual."""
    size, gamma = agent.buffer.size, agent.config.gamma
    buffer, generator = agent.buffer, torch.Generator().manual_seed(1)
    q = agent.q_values(buffer.critic_observations[:size], buffer.actions[:size])
    mean_q = q.mean().item()
    parts = [
        agent.soft_values(slice(start, min(start + chunk, size)), generator)
        for start in range(0, size, chunk)
    ]
    values = torch.cat([value for value, _ in parts])[:, 0]
    bonus = torch.cat([bonus for _, bonus in parts]).mean().item()
    observations, following = buffer.observations[:size], buffer.next_observations[:size]
    # A ring: row i's next state is row i + 1's state within an episode, the last row's the
    # first's once it has wrapped round; the newest row leads to no stored one (an end).
    linked = (following == observations.roll(-1, dims=0)).all(dim=1)
    linked[(buffer.position - 1) % size] = False
    ends, starts = ~linked, ~linked.roll(1)
    end_values, _ = agent.soft_values(torch.nonzero(ends)[:, 0], generator, following=True)
    reward, mean_value = buffer.rewards[:size].mean().item(), values.mean().item()
    # E[(1 - d) V(x')], from the residual; with gamma 0 nothing is bootstrapped.
    bootstrapped = (mean_q - reward - residual) / gamma if gamma else mean_value
    scale = gamma / (1.0 - gamma)
    return ValueGap(
        mean_q=mean_q,
        implied_return=reward / (1.0 - gamma),
        policy=scale * (mean_value - mean_q),
        entropy=scale * bonus,
        boundary=scale * (bootstrapped - mean_value),
        residual=residual / (1.0 - gamma),
        start_value=values[starts].mean().item(),
        end_value=end_values.mean().item(),
        mean_value=mean_value,
        episodes=int(starts.sum()),
    )


def one_step_residual(agent: SAC, chunk: int = 10_000) -> float:
    """The critics' mean error against their own training target over the agent's replay.

    :meth:`~pmdc.learning.sac.SAC.bellman_residuals` of every stored transition, in reward
    units; NaN for an empty replay. Near 0 for critics that fit their targets on average (a
    signed mean: errors of both signs cancel).
    """
    size = agent.buffer.size
    if size == 0:
        return float("nan")
    generator = torch.Generator().manual_seed(0)
    parts = [
        agent.bellman_residuals(slice(start, min(start + chunk, size)), generator).sum()
        for start in range(0, size, chunk)
    ]
    return float(sum(parts)) / size


def look_inside(
    run: TrainedRun,
    episodes: int | None = None,
    tuned_pd: tuple[float, float, float] | None = None,
) -> LookInside:
    """Ablations, gains, the offset's lead and the critic of ``run`` (see the module).

    Args:
        run: a teleop-layout run from :func:`pmdc.load_run`.
        episodes: evaluation episodes per variant (default: the run's own ``eval_episodes``).
        tuned_pd: a PMDC run's only: the gains and lead ``(kp, kd, lead_steps)`` of a tuned
            predictive PD (a sweep's ``pd-predictive`` row's) to run on the run's own ensemble,
            the ablation ``tuned predictive PD``, and the policy's offsets at those gains,
            ``tuned gains``.

    Raises:
        ValueError: for a run of the paper's layout, a bad ``episodes``, or a ``tuned_pd`` for
            a run that is not PMDC's with a setpoint offset or with gains out of bounds.
    """
    config = run.config
    episodes = config.eval_episodes if episodes is None else episodes
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    env = run.make_env()
    try:
        site = local_site_of(env)
        if site is None:
            raise ValueError(f"run {str(run.directory)!r} is not of the teleoperation layout")
        with_offset = site.system.command == "gains+setpoint"
        tuned = None
        if tuned_pd is not None:
            if not isinstance(env, PredictiveDelayCorrection) or not with_offset:
                raise ValueError(
                    "tuned_pd needs a PMDC run with command='gains+setpoint', got method "
                    f"{config.method!r} with command {site.system.command!r}"
                )
            tuned = PredictivePD(env, *tuned_pd)
        log = _ActionLog(env)
        trained = evaluate(log, run.policy, episodes, config.seed)
        assert trained.settling is not None  # the teleop layout's evaluation records it
        operating = ~trained.settling
        actions = np.asarray(log.episodes)  # (episodes, steps, action components)
        median_gains = np.median(actions[operating][:, GAINS], axis=0)
        mean_action = actions[operating].mean(axis=0)
        variants: dict[str, Policy] = {}
        if with_offset:  # the hand now as the setpoint, whatever the setpoint frame adds
            frame = getattr(env, "frame_offset", lambda _observation: np.zeros(3))
            variants["no offset"] = _replacing(run.policy, OFFSET, lambda o: -frame(o))
        variants["constant gains"] = _replacing(run.policy, GAINS, median_gains)
        variants["constant action"] = lambda _observation: mean_action
        if with_offset and isinstance(env, PredictiveDelayCorrection):
            kp, kd = site.system.gain_bounds.gains_from_action(median_gains)
            predictor = PredictivePD(env, float(kp), float(kd))
            variants["predicted setpoint"] = _replacing(run.policy, OFFSET, predictor.offset)
            variants["predictive PD"] = predictor
        if tuned is not None:
            variants["tuned gains"] = _replacing(run.policy, GAINS, tuned.gain_action)
            variants["tuned predictive PD"] = tuned
        results = {"policy": _ablation(trained)}
        for name, policy in variants.items():
            results[name] = _ablation(evaluate(env, policy, episodes, config.seed))
    finally:
        env.close()
    assert trained.gains is not None  # recorded by every evaluation since issue 16
    # Until the first sent packet lands the initial packet's gains apply: left out.
    applied = trained.gains[operating & np.asarray(log.landed)]
    if len(applied):
        q1, median, q3 = np.percentile(applied, [25, 50, 75], axis=0)
        gains = (float(median[0]), float(median[1]), float(q3[0] - q1[0]), float(q3[1] - q1[1]))
    else:  # no packet landed within the operator's episode
        gains = (float("nan"),) * 4
    offset = None
    if with_offset:
        offsets = np.asarray(log.sent)[..., OFFSET] * config.env.offset_bound
        forward, _ = parse_delay(config.delay).distributions(config.env.control_period_ms)
        max_lead = 2 * forward.max_steps + 2  # room for a lead past the packet's landing
        offset = offset_lead(offsets, trained.local_positions, operating, max_lead)
    return LookInside(results, gains, offset, critic_state(run, actions))


def _replacing(policy: Policy, part: slice, values: np.ndarray | Policy) -> Policy:
    """``policy`` with the components ``part`` of every action set to ``values``.

    ``values`` is an array, or a function of the observation that gives them.
    """

    def replaced(observation: np.ndarray) -> np.ndarray:
        action = np.array(policy(observation), dtype=np.float64)
        action[part] = values(observation) if callable(values) else values
        return action

    return replaced
