"""Whether the reward a teleop PMDC run trains on ranks fixed gains as the real tracking does.

PMDC credits each step with the known reward of its predicted state (the predicted remote's
distance from the predicted operator, when the packet lands). For a finished ``pmdc`` or
``pmdc-absp`` run of the teleoperation layout this drives the run's own environment (its frozen
ensemble) with the predictive PD (:class:`pmdc.correction.PredictivePD`: the ensemble's
forecast of the operator as the setpoint, no lead) at each of a few fixed gain pairs, on the
run's own held-out evaluation episodes, and prints per pair the credited tracking error (minus
the credited reward) beside the true one (at the environment), both averaged
over the same environment steps: the credit of agent step ``t`` is that of the state after
environment step ``t + alpha``, so the steps compared are ``alpha`` to the operator episode's
end (the first ``alpha`` steps, before any sent packet lands, and the settling steps left out).
Last, the Spearman rank correlation between the two over the pairs (1: the credited reward
orders the gains as the true tracking does).

    python benchmarks/teleop_credit_by_gains.py runs/teleop/pmdc/teleop-90-130/seed-0 \\
        [--gains 5,3.75 10,2.5 20,2.5 40,0 60,0]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from scipy.stats import spearmanr

from pmdc.correction import PredictiveDelayCorrection, PredictivePD
from pmdc.delays import parse_delay
from pmdc.envs.pd import GainBounds
from pmdc.experiments.evaluation import evaluation_seed
from pmdc.experiments.runs import load_run

DEFAULT_GAINS = ("5,3.75", "10,2.5", "20,2.5", "40,0", "60,0")


def aligned_errors(
    env: PredictiveDelayCorrection, policy: PredictivePD, episodes: int, seed: int
) -> tuple[float, float]:
    """The credited and the true tracking error (m), over the same environment steps.

    One rollout per evaluation episode (the frozen ensemble makes it the evaluation's): each
    step that runs the system gives its credit and its true error; step ``t``'s credit is the
    state's after step ``t + alpha``.
    """
    alpha, credited, true = env.alpha, [], []
    for episode in range(episodes):
        observation, _ = env.reset(seed=evaluation_seed(seed, episode))
        rewards, errors, settling, done = [], [], [], False
        while not done:
            observation, reward, terminated, truncated, info = env.step(policy(observation))
            done = terminated or truncated
            system = info.get("environment_info")
            if system is not None:  # the channel steps on, with no system step, at the end
                rewards.append(-float(reward))
                errors.append(system["tracking_error"])
                settling.append(system["settling"])
        end = len(settling) - sum(settling)  # the operator's episode's steps come first
        credited += rewards[: end - alpha]
        true += errors[alpha:end]
    return float(np.mean(credited)), float(np.mean(true))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a finished teleop pmdc or pmdc-absp run")
    parser.add_argument("--gains", nargs="+", default=list(DEFAULT_GAINS), help="KP,KD pairs")
    args = parser.parse_args()
    pairs = []
    for text in args.gains:
        try:
            kp, kd = (float(value) for value in text.split(","))
            GainBounds().action_from_gains(kp, kd)  # both systems' bounds
        except ValueError as error:
            parser.error(
                f"--gains must be KP,KD pairs within the gain bounds, got {text!r} ({error})"
            )
        pairs.append((kp, kd))
    if len(pairs) < 2:
        parser.error(f"--gains needs at least two pairs to rank, got {len(pairs)}")
    run = load_run(args.run)
    teleop = parse_delay(run.config.delay).layout == "teleop"
    if run.config.method not in ("pmdc", "pmdc-absp") or not teleop:
        parser.error(f"run must be a teleop pmdc or pmdc-absp run, got {run.config.method}")
    if run.config.env.command != "gains+setpoint":
        parser.error(
            f"run must send a setpoint (command gains+setpoint), got {run.config.env.command}"
        )
    torch.set_num_threads(1)
    env = run.make_env()
    assert isinstance(env, PredictiveDelayCorrection)
    credited, true = [], []
    try:
        for kp, kd in pairs:
            policy = PredictivePD(env, kp, kd)
            errors = aligned_errors(env, policy, run.config.eval_episodes, run.config.seed)
            credited.append(1000 * errors[0])
            true.append(1000 * errors[1])
            print(f"Kp {kp:g} Kd {kd:g}: credited {credited[-1]:.1f} mm, true {true[-1]:.1f} mm")
    finally:
        env.close()
    print(f"rank correlation, credited against true: {spearmanr(credited, true).statistic:+.2f}")


if __name__ == "__main__":
    main()
