"""Whether the reward a teleop PMDC run trains on ranks fixed gains as the real tracking does.

PMDC credits each step with the known reward of its predicted state (the predicted remote's
distance from the predicted operator, when the packet lands). For a finished ``pmdc`` or
``pmdc-absp`` run of the teleoperation layout this drives the run's own environment (its frozen
ensemble) with the predictive PD (:class:`pmdc.correction.PredictivePD`: the ensemble's
forecast of the operator as the setpoint, no lead) at each of a few fixed gain pairs, on the
run's own held-out evaluation episodes, and prints per pair the credited tracking error (the
mean of minus the credited reward over the operator's episode) beside the true one (the
evaluation's, at the environment). Last, the Spearman rank correlation between the two over the
pairs (1: the credited reward orders the gains as the true tracking does).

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
from pmdc.experiments.evaluation import evaluate, evaluation_seed
from pmdc.experiments.runs import load_run

DEFAULT_GAINS = ("5,3.75", "10,2.5", "20,2.5", "40,0", "60,0")


def credited_error(env: PredictiveDelayCorrection, policy: PredictivePD, seeds: list[int]) -> float:
    """Mean of minus the credited reward (m) over the operator's episode, past its settling."""
    credited = []
    for seed in seeds:
        observation, _ = env.reset(seed=seed)
        done = False
        while not done:
            observation, reward, terminated, truncated, info = env.step(policy(observation))
            done = terminated or truncated
            system = info.get("environment_info")
            if system is not None and not system["settling"]:
                credited.append(-float(reward))
    return float(np.mean(credited))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a finished teleop pmdc or pmdc-absp run")
    parser.add_argument("--gains", nargs="+", default=list(DEFAULT_GAINS), help="KP,KD pairs")
    args = parser.parse_args()
    pairs = []
    for text in args.gains:
        try:
            kp, kd = (float(value) for value in text.split(","))
        except ValueError:
            parser.error(f"--gains must be KP,KD pairs of numbers, got {text!r}")
        pairs.append((kp, kd))
    if len(pairs) < 2:
        parser.error(f"--gains needs at least two pairs to rank, got {len(pairs)}")
    run = load_run(args.run)
    teleop = parse_delay(run.config.delay).layout == "teleop"
    if run.config.method not in ("pmdc", "pmdc-absp") or not teleop:
        parser.error(f"run must be a teleop pmdc or pmdc-absp run, got {run.config.method}")
    torch.set_num_threads(1)
    env = run.make_env()
    assert isinstance(env, PredictiveDelayCorrection)
    episodes, seed = run.config.eval_episodes, run.config.seed
    try:
        policies = [PredictivePD(env, kp, kd) for kp, kd in pairs]  # gains checked before work
        seeds = [evaluation_seed(seed, episode) for episode in range(episodes)]
        credited, true = [], []
        for (kp, kd), policy in zip(pairs, policies, strict=True):
            credited.append(1000 * credited_error(env, policy, seeds))
            evaluation = evaluate(env, policy, episodes, seed)
            true.append(1000 * evaluation.summary()["eval_tracking_error"])
            print(f"Kp {kp:g} Kd {kd:g}: credited {credited[-1]:.1f} mm, true {true[-1]:.1f} mm")
    finally:
        env.close()
    print(f"rank correlation, credited against true: {spearmanr(credited, true).statistic:+.2f}")


if __name__ == "__main__":
    main()
