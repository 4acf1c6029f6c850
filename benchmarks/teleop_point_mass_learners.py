"""The teleop learners on the point mass in short runs: what they learn, and whether it holds.

The NumPy twin at ``teleop-90-130`` with the human-like operator, the ``gains+setpoint`` action
and the ``scene`` observation: each method (behind the hold controller or the playout buffer)
trains 3 seeds together with the ``quick`` preset (64 x 64 networks, learning from step 500)
for each of ``--steps``, into ``OUT/<method>-<controller>-<steps>/seed-<s>`` (a rerun skips a
finished run). The table printed last gives, per run, the deterministic evaluation's tracking
error against the operator (mm, the run's own 10 evaluation episodes), the spread of the
actions of seed 0's policy over a held-out episode (the largest standard deviation of an action
component: near 0 for a policy that ignores what it sees), its entropy coefficient, and its
critics' mean value on its replay against the return its rewards imply. A cell
``method:controller:packets`` gives the method's view the packets in flight instead of its
actions (``run.action_history=packets``, A-SAC, BPQL and the conservative agent), into
``OUT/<method>-<controller>-packets-<steps>``.

    python benchmarks/teleop_point_mass_learners.py --out runs/teleop-point-mass \
        [--steps 5000 30000] [--cells sac:hold sac:buffer bpql:buffer asac:buffer:packets ...]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import torch

import pmdc
from pmdc.cli import HELD_OUT_SEED
from pmdc.experiments.inspection import critic_state
from pmdc.experiments.train import RunConfig, train_seeds

SEEDS = (0, 1, 2)
CELLS = (
    "sac:hold",
    "sac:buffer",
    "asac:hold",
    "asac:buffer",
    "bpql:buffer",
    "conservative-bpql:hold",
    "pmdc:buffer",
)


def config(method: str, controller: str, steps: int, history: str = "actions") -> RunConfig:
    return RunConfig(
        method=method,
        env_id="pmdc/LocalRemotePointMass-v0",
        delay="none",  # set last, once the controller is
        preset="quick",
        steps=steps,
        checkpoint_every=steps,
        eval_episodes=10,
    ).overridden(
        [
            f"env.controller={controller}",
            "env.command=gains+setpoint",
            "env.observation=scene",
            "env.operator=human",
            "run.delay=teleop-90-130",
            f"run.action_history={history}",
        ]
    )


def inspect(run_directory: Path) -> tuple[float, float, float, float]:
    """Action spread over a held-out episode, entropy coefficient, mean Q, implied return."""
    run = pmdc.load_run(run_directory)
    env = run.make_env()
    observation, _ = env.reset(seed=HELD_OUT_SEED)
    actions, done = [], False
    while not done:
        action = run.policy(observation)
        actions.append(action)
        observation, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    env.close()
    critic = critic_state(run, np.asarray(actions))
    spread = float(np.std(actions, axis=0).max())
    return spread, critic.entropy_coefficient, critic.mean_q, critic.implied_return


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--steps", type=int, nargs="+", default=[5000, 30000])
    parser.add_argument("--cells", nargs="+", default=list(CELLS))
    args = parser.parse_args()
    torch.set_num_threads(1)
    lines = [
        "| method | controller | steps | tracking error per seed (mm) | mean | action spread "
        "| entropy coefficient | mean Q / implied return |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for cell in args.cells:
        method, controller, *history = cell.split(":")
        for steps in args.steps:
            base = config(method, controller, steps, *history)
            folder = args.out / "-".join([method, controller, *history, str(steps)])
            outs = [folder / f"seed-{seed}" for seed in SEEDS]
            configs = [dataclasses.replace(base, seed=seed) for seed in SEEDS]
            summaries = train_seeds(configs, outs, resume=True, progress=False)
            errors = [1000 * summary["eval_tracking_error"] for summary in summaries]
            spread, alpha, q, implied = inspect(outs[0])
            lines.append(
                f"| {method} | {':'.join([controller, *history])} | {steps} | "
                + ", ".join(f"{error:.1f}" for error in errors)
                + f" | {np.mean(errors):.1f} | {spread:.2f} | {alpha:.3f} | "
                f"{q:+.1f} / {implied:+.1f} |"
            )
            print(lines[-1], flush=True)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
